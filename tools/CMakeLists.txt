add_executable(rcm rcm.cc)
target_link_libraries(rcm PRIVATE rcm_cv CLI11::CLI11)
target_compile_options(rcm PRIVATE ${RCM_WARNINGS})
