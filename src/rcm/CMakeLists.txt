# Libraries, bottom to top. Each module folder adds its sources and tests to one of them.
#   rcm_util      util/                         header-level helpers, no dependencies
#   rcm_core      io/safetensors, model/, matching/ (core), train/     LibTorch, no OpenCV
#   rcm_geometry  geometry/                     OpenCV only
#   rcm_cv        io/ (images, output), matching/ (OpenCV), eval/    OpenCV + rcm_core + rcm_geometry
#   rcm_sfm       sfm/                          rcm_cv + SQLite (+ the colmap CLI at run time)

add_library(rcm_util INTERFACE)
target_include_directories(rcm_util INTERFACE ${PROJECT_SOURCE_DIR}/src)

add_library(rcm_core)
target_include_directories(rcm_core PUBLIC ${PROJECT_SOURCE_DIR}/src)
target_link_libraries(rcm_core PUBLIC rcm_util ${TORCH_LIBRARIES} nlohmann_json::nlohmann_json Threads::Threads)
target_compile_options(rcm_core PRIVATE ${RCM_WARNINGS})

if(RCM_WITH_OPENCV)
  add_library(rcm_geometry)
  target_include_directories(rcm_geometry PUBLIC ${PROJECT_SOURCE_DIR}/src)
  target_link_libraries(rcm_geometry PUBLIC rcm_util ${OpenCV_LIBS})
  target_include_directories(rcm_geometry SYSTEM PUBLIC ${OpenCV_INCLUDE_DIRS})
  target_compile_options(rcm_geometry PRIVATE ${RCM_WARNINGS})

  add_library(rcm_cv)
  target_link_libraries(rcm_cv PUBLIC rcm_core rcm_geometry ${OpenCV_LIBS} nlohmann_json::nlohmann_json)
  target_compile_options(rcm_cv PRIVATE ${RCM_WARNINGS})
endif()

add_subdirectory(util)
add_subdirectory(io)
add_subdirectory(model)
add_subdirectory(matching)
add_subdirectory(train)
if(RCM_WITH_OPENCV)
  add_subdirectory(geometry)
  add_subdirectory(eval)
  add_subdirectory(sfm)  # rcm_sfm: above rcm_cv
endif()
