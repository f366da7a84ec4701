# Benchmarks: programs that print figures (never timed tests).
if(RCM_WITH_OPENCV)
  add_executable(rcm_match_benchmark match_benchmark.cc)
  target_link_libraries(rcm_match_benchmark PRIVATE rcm_cv CLI11::CLI11)
  target_compile_options(rcm_match_benchmark PRIVATE ${RCM_WARNINGS})
  add_executable(rcm_sfm_benchmark sfm_benchmark.cc)
  target_link_libraries(rcm_sfm_benchmark PRIVATE rcm_sfm CLI11::CLI11)
  target_compile_options(rcm_sfm_benchmark PRIVATE ${RCM_WARNINGS})
endif()

add_executable(rcm_stage_benchmark stage_benchmark.cc)
target_link_libraries(rcm_stage_benchmark PRIVATE rcm_core CLI11::CLI11)
target_compile_options(rcm_stage_benchmark PRIVATE ${RCM_WARNINGS})

add_executable(rcm_train_benchmark train_benchmark.cc)
target_link_libraries(rcm_train_benchmark PRIVATE rcm_core CLI11::CLI11)
target_compile_options(rcm_train_benchmark PRIVATE ${RCM_WARNINGS})
