# Libraries, bottom to top. Each module folder adds its sources and tests to one of them.
#   rcm_util      util/                         header-level helpers, no dependencies
#   rcm_config    model/config                  the model's option enums and their names
#   rcm_core      io/safetensors, model/, train/   LibTorch, no OpenCV
#   rcm_geometry  geometry/                     OpenCV only
#   rcm_cv        io/ (images, photo folders), matching/ (the interface, the OpenCV
#                 matchers, match files), eval/  OpenCV, no LibTorch
#   rcm_sfm       sfm/                          rcm_cv + SQLite (+ the colmap CLI at run time)
#   rcm_learned   matching/ (RCM, ALIKE), eval/training_validation, packs/ (training packs)
#                                               rcm_cv + rcm_core: OpenCV and LibTorch
#   rcm_localization localization/              rcm localize: rcm_sfm (maps, cameras)
#   rcm_reconstruction reconstruction/          depth pairs from a COLMAP model: rcm_sfm +
#                                               rcm_learned
#   rcm_adapt     adapt/                        rcm adapt: a model fitted to a map's scene:
#                                               rcm_reconstruction + rcm_localization
#   rcm_serve     serve/                        rcm serve: HTTP (cpp-httplib) + the page, over
#                                               rcm_cv's matchers
# They are shared libraries, so that each lives once in a process. LibTorch's
# libraries take about 0.5 s to load and run their initialisers before main;
# rcm_cv does not link them, and loads rcm_learned (matching/learned_matchers.h)
# the first time RCM or ALIKE is asked for, so that `rcm --help` and the OpenCV
# matchers start in a tenth of that.

add_library(rcm_util INTERFACE)
target_include_directories(rcm_util INTERFACE $<BUILD_INTERFACE:${PROJECT_SOURCE_DIR}/src>
                                              $<INSTALL_INTERFACE:${CMAKE_INSTALL_INCLUDEDIR}>)
set_target_properties(rcm_util PROPERTIES EXPORT_NAME util)
add_library(rcm::util ALIAS rcm_util)

# rcm_add_library(name): a shared library in build/lib (where rcm_cv looks for
# rcm_learned), compiled with the flags of the rest of the tree (no
# <name>_EXPORTS define), refusing undefined symbols at its own link. Its SONAME
# carries the project's major.minor (librcm_cv.so.0.2: before 1.0 each minor
# release may change the ABI); installed and exported as rcm::<name without
# rcm_> (rcm_cv -> rcm::cv), with rcm::<...> aliases so that the build tree is
# used as the installed package is.
set(RCM_LIBRARY_TARGETS "")
function(rcm_add_library name)
  add_library(${name} SHARED)
  string(REGEX REPLACE "^rcm_" "" export_name ${name})
  set_target_properties(${name} PROPERTIES DEFINE_SYMBOL "" LIBRARY_OUTPUT_DIRECTORY
                                           ${CMAKE_BINARY_DIR}/lib
                                           VERSION ${PROJECT_VERSION} SOVERSION ${RCM_SOVERSION}
                                           EXPORT_NAME ${export_name}
                                           INSTALL_RPATH "$ORIGIN")
  add_library(rcm::${export_name} ALIAS ${name})
  set_property(GLOBAL APPEND PROPERTY RCM_LIBRARY_TARGETS ${name})
  target_include_directories(${name} PUBLIC $<BUILD_INTERFACE:${PROJECT_SOURCE_DIR}/src>
                                            $<INSTALL_INTERFACE:${CMAKE_INSTALL_INCLUDEDIR}>)
  target_compile_options(${name} PRIVATE ${RCM_WARNINGS})
  if(NOT (RCM_SANITIZE OR RCM_FUZZ))  # the sanitizers' runtime is the executable's
    target_link_options(${name} PRIVATE -Wl,--no-undefined)
  endif()
endfunction()

rcm_add_library(rcm_config)
target_link_libraries(rcm_config PUBLIC rcm_util)

rcm_add_library(rcm_core)
target_link_libraries(rcm_core PUBLIC rcm_util rcm_config ${TORCH_LIBRARIES}
                               nlohmann_json::nlohmann_json Threads::Threads)

if(RCM_WITH_OPENCV)
  rcm_add_library(rcm_geometry)
  target_link_libraries(rcm_geometry PUBLIC rcm_util ${OpenCV_LIBS})
  target_include_directories(rcm_geometry SYSTEM PUBLIC $<BUILD_INTERFACE:${OpenCV_INCLUDE_DIRS}>)

  rcm_add_library(rcm_cv)
  target_link_libraries(rcm_cv PUBLIC rcm_config rcm_geometry ${OpenCV_LIBS}
                               nlohmann_json::nlohmann_json Threads::Threads)
  target_link_libraries(rcm_cv PRIVATE ${CMAKE_DL_LIBS})  # learned_matchers.cc: dlopen

  rcm_add_library(rcm_learned)  # opened by rcm_cv by its SONAME (matching/learned_matchers.cc)
  target_link_libraries(rcm_learned PUBLIC rcm_cv rcm_core)
endif()

add_subdirectory(util)
add_subdirectory(io)
add_subdirectory(model)
add_subdirectory(matching)
add_subdirectory(train)
if(RCM_WITH_OPENCV)
  add_subdirectory(geometry)
  add_subdirectory(eval)
  add_subdirectory(packs)  # training packs: rcm_learned, above io/ and train/
  add_subdirectory(sfm)  # rcm_sfm: above rcm_cv
  add_subdirectory(localization)  # rcm_localization: above rcm_sfm
  add_subdirectory(reconstruction)  # rcm_reconstruction: rcm_sfm + rcm_learned
  add_subdirectory(adapt)  # rcm_adapt: rcm_reconstruction + rcm_localization
  add_subdirectory(serve)  # rcm_serve: rcm_cv + cpp-httplib
endif()

# Installed: the libraries, the public headers under include/rcm/, and the CMake
# package rcm::<library> (cmake/rcmConfig.cmake.in; the top-level CMakeLists
# installs the rest). rcm::rcm is what a program that matches images links:
# rcm_cv (the Matcher interface and factory, the OpenCV matchers, match files),
# which opens rcm_learned for RCM and ALIKE at run time, so that a consumer
# compiles against neither LibTorch nor the trainer.
add_library(rcm_rcm INTERFACE)
set_target_properties(rcm_rcm PROPERTIES EXPORT_NAME rcm)
add_library(rcm::rcm ALIAS rcm_rcm)
get_property(RCM_LIBRARY_TARGETS GLOBAL PROPERTY RCM_LIBRARY_TARGETS)
if(TARGET rcm_cv)
  target_link_libraries(rcm_rcm INTERFACE rcm_cv)
else()
  target_link_libraries(rcm_rcm INTERFACE rcm_core)  # a LibTorch-only build: the network
endif()
install(TARGETS rcm_util rcm_rcm ${RCM_LIBRARY_TARGETS} EXPORT rcmTargets
        LIBRARY DESTINATION ${CMAKE_INSTALL_LIBDIR} COMPONENT runtime NAMELINK_COMPONENT runtime
        INCLUDES DESTINATION ${CMAKE_INSTALL_INCLUDEDIR})
install(DIRECTORY ${CMAKE_CURRENT_SOURCE_DIR}/ DESTINATION ${CMAKE_INSTALL_INCLUDEDIR}/rcm
        COMPONENT runtime FILES_MATCHING PATTERN "*.h"
        PATTERN "test_util.h" EXCLUDE PATTERN "*_test.h" EXCLUDE PATTERN "web" EXCLUDE)
