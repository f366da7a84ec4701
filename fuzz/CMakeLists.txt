# fuzz/: libFuzzer targets for the readers of files users get from elsewhere
# (issue 12). Built only with -DRCM_FUZZ=ON and clang, in their own build
# folder (scripts/fuzz.sh), with ASan and UBSan; the library code they reach
# is instrumented for coverage (-fsanitize=fuzzer-no-link, set at the top).
set(RCM_FUZZ_TARGETS
  safetensors:rcm_core
  checkpoint:rcm_core
  pose_pairs:rcm_cv
  homography_file:rcm_cv
  match_file:rcm_cv
  cameras_txt:rcm_sfm
  query_list:rcm_localization)
foreach(entry IN LISTS RCM_FUZZ_TARGETS)
  string(REPLACE ":" ";" parts ${entry})
  list(GET parts 0 name)
  list(GET parts 1 lib)
  add_executable(fuzz_${name} fuzz_${name}.cc)
  target_link_libraries(fuzz_${name} PRIVATE ${lib})
  target_include_directories(fuzz_${name} PRIVATE ${CMAKE_CURRENT_SOURCE_DIR})
  target_link_options(fuzz_${name} PRIVATE -fsanitize=fuzzer)
  target_compile_options(fuzz_${name} PRIVATE -fsanitize=fuzzer)
endforeach()
