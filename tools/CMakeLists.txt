# tools: the `rcm` command line. One file per subcommand (see commands.h).
# The LibTorch commands (pack, import-base, export, train, train-descriptors,
# ceiling, adapt) are a module beside the executable, which `rcm` loads only when one
# of them runs, so that `rcm` itself does not link LibTorch (commands.h says
# why). Without OpenCV (e.g. against a CUDA LibTorch on a GPU machine) `rcm`
# has those commands only, linked in, and no pack.
set(RCM_TORCH_COMMAND_SOURCES torch_commands.cc train_command.cc train_descriptors_command.cc
                              import_base_command.cc export_command.cc ceiling_command.cc)
if(RCM_WITH_OPENCV)
  add_executable(rcm rcm.cc match_command.cc eval_command.cc sfm_command.cc localize_command.cc
                     serve_command.cc)
  target_link_libraries(rcm PRIVATE rcm_localization rcm_serve CLI11::CLI11 ${CMAKE_DL_LIBS})

  add_library(rcm_torch_commands MODULE ${RCM_TORCH_COMMAND_SOURCES} pack_command.cc
                                     synth_pairs_command.cc adapt_command.cc)
  set_target_properties(rcm_torch_commands PROPERTIES DEFINE_SYMBOL ""
                        LIBRARY_OUTPUT_DIRECTORY ${CMAKE_CURRENT_BINARY_DIR})
  target_link_libraries(rcm_torch_commands PRIVATE rcm_learned CLI11::CLI11)
  target_link_libraries(rcm_torch_commands PRIVATE rcm_reconstruction)  # rcm pack --colmap-model
  target_link_libraries(rcm_torch_commands PRIVATE rcm_adapt)
  if(NOT (RCM_SANITIZE OR RCM_FUZZ))
    target_link_options(rcm_torch_commands PRIVATE -Wl,--no-undefined)
  endif()
  # Building `rcm` builds what it loads.
  add_dependencies(rcm rcm_torch_commands rcm_learned)
  set(RCM_TOOL_TARGETS rcm rcm_torch_commands)
else()
  add_executable(rcm rcm.cc ${RCM_TORCH_COMMAND_SOURCES})
  target_link_libraries(rcm PRIVATE rcm_core CLI11::CLI11)
  set(RCM_TOOL_TARGETS rcm)
endif()
# Installed: bin/rcm, and its LibTorch commands in lib/rcm/ (rcm.cc looks beside
# itself first, as in the build tree, then there). Both find the libraries in
# lib/ through a relative RPATH, so the prefix may be moved whole.
file(RELATIVE_PATH RCM_TORCH_COMMANDS_FROM_BINDIR ${CMAKE_INSTALL_FULL_BINDIR}
     ${CMAKE_INSTALL_FULL_LIBDIR}/rcm)
file(RELATIVE_PATH RCM_LIBDIR_FROM_BINDIR ${CMAKE_INSTALL_FULL_BINDIR} ${CMAKE_INSTALL_FULL_LIBDIR})
set_target_properties(rcm PROPERTIES INSTALL_RPATH "$ORIGIN/${RCM_LIBDIR_FROM_BINDIR}")
target_compile_definitions(rcm PRIVATE
                           RCM_TORCH_COMMANDS_FROM_BINDIR="${RCM_TORCH_COMMANDS_FROM_BINDIR}")
install(TARGETS rcm RUNTIME DESTINATION ${CMAKE_INSTALL_BINDIR} COMPONENT runtime)
if(TARGET rcm_torch_commands)
  set_target_properties(rcm_torch_commands PROPERTIES INSTALL_RPATH "$ORIGIN/..")
  install(TARGETS rcm_torch_commands LIBRARY DESTINATION ${CMAKE_INSTALL_LIBDIR}/rcm
          COMPONENT runtime)
endif()
foreach(t IN LISTS RCM_TOOL_TARGETS)
  target_include_directories(${t} PRIVATE ${PROJECT_SOURCE_DIR})
  target_compile_definitions(${t} PRIVATE RCM_VERSION="${PROJECT_VERSION}")
  target_compile_options(${t} PRIVATE ${RCM_WARNINGS})
  if(RCM_WITH_OPENCV)
    target_compile_definitions(${t} PRIVATE RCM_WITH_OPENCV=1)
  endif()
endforeach()

# Command-line tests: tools/rcm_<name>, run through expect_run.cmake, which
# checks the exit status, the output and the files written.
if(RCM_BUILD_TESTS AND RCM_WITH_OPENCV)
  set(RCM_EXPECT_RUN ${CMAKE_CURRENT_SOURCE_DIR}/expect_run.cmake)
  set(out ${CMAKE_CURRENT_BINARY_DIR}/cli_test)
  file(MAKE_DIRECTORY ${out})
  # rcm_cli_test(name rc regex [FILES f...] COMMAND args...)
  function(rcm_cli_test name rc regex)
    cmake_parse_arguments(ARG "" "" "FILES;COMMAND" ${ARGN})
    add_test(NAME tools/rcm_${name}
             COMMAND ${CMAKE_COMMAND} -DEXPECT_RC=${rc} "-DEXPECT_OUTPUT=${regex}"
                     "-DEXPECT_FILES=${ARG_FILES}" -P ${RCM_EXPECT_RUN} $<TARGET_FILE:rcm>
                     ${ARG_COMMAND})
  endfunction()

  rcm_cli_test(help 0 "match" COMMAND --help)
  add_test(NAME tools/rcm_startup_without_libtorch
           COMMAND ${CMAKE_COMMAND} -DRCM=$<TARGET_FILE:rcm> -DWORK=${out}/moved_rcm
                   -P ${CMAKE_CURRENT_SOURCE_DIR}/startup_test.cmake)
  rcm_cli_test(match_help 0 "--method.*--viz" COMMAND match --help)
  rcm_cli_test(missing_image 1 "rcm: error: .*no_such_image\\.png does not exist"
               COMMAND match --method sift ${out}/no_such_image.png ${out}/no_such_image.png)
  rcm_cli_test(bad_method nonzero "--method" COMMAND match --method surf a.png b.png)
  file(WRITE ${out}/corrupt.png "not an image")
  rcm_cli_test(corrupt_image 1 "rcm: error: .*corrupt\\.png is corrupt"
               COMMAND match --method sift ${out}/corrupt.png ${out}/corrupt.png)
  rcm_cli_test(bad_resize 1 "--resize takes" COMMAND match --method sift --resize big a.png b.png)
  rcm_cli_test(bad_max_fine_std nonzero "--max-fine-std"
               COMMAND match --max-fine-std -1 a.png b.png)
  rcm_cli_test(bad_scale_search 1 "rcm: error: .*--scale-search takes 'none' or factors > 1.*got '1,4'"
               COMMAND match --method sift --scale-search 1,4 a.png b.png)
  rcm_cli_test(bad_scale_search_below nonzero "--scale-search-below"
               COMMAND match --method sift --scale-search 2 --scale-search-below -5 a.png b.png)
  rcm_cli_test(scale_search_below_without_search 1 "rcm: error: .*--scale-search-below 100.*gates the scale search, which is off"
               COMMAND match --method sift --scale-search-below 100 a.png b.png)
  rcm_cli_test(scale_search_with_pairs 1 "rcm: error: .*--scale-search matches two images"
               COMMAND match --method sift --scale-search 2 --pairs p.txt --images . --output-dir x)
  rcm_cli_test(bad_zoom_gap 1 "rcm: error: .*zoom_gap \\(--zoom-gap\\) must be 0 \\(off\\) or > 1, got 0\\.5"
               COMMAND match --method sift --zoom-gap 0.5 a.png b.png)
  rcm_cli_test(bad_peak_ratio 1 "rcm: error: .*peak_ratio \\(--peak-ratio\\) must be in \\(0, 1\\] \\(1: off\\), got 0"
               COMMAND match --method sift --peak-ratio 0 a.png b.png)
  rcm_cli_test(bad_source_offset nonzero "--source-offset takes EVEN,ODD \\(two numbers in \\[-1, 1\\], pixels\\) or 'none', got '2,0'"
               COMMAND match --method sift --source-offset 2,0 a.png b.png)
  rcm_cli_test(bad_rotation_search nonzero "--rotation-search-below: Value -2 not in range"
               COMMAND match --method sift --rotation-search-below -2 a.png b.png)
  rcm_cli_test(rotation_search_with_pairs 1 "rcm: error: .*--rotation-search-below matches two images"
               COMMAND match --method sift --rotation-search-below 50 --pairs p.txt --images . --output-dir x)
  rcm_cli_test(zoom_gap_with_pairs 1 "rcm: error: .*--zoom-gap with --pairs runs with rcm and rcm-lite only, not sift"
               COMMAND match --method sift --zoom-gap 2 --pairs p.txt --images . --output-dir x)

  set(RCM_SAMPLES /usr/share/doc/opencv-doc/examples/data)
  if(EXISTS ${RCM_SAMPLES}/graf1.png AND EXISTS ${RCM_SAMPLES}/graf3.png)
    rcm_cli_test(match_sift 0 "sift: [0-9]+ matches, [0-9]+ source keypoints.*switched: no"
                 FILES ${out}/graf_sift.txt ${out}/graf_sift.png
                 COMMAND match --method sift ${RCM_SAMPLES}/graf1.png ${RCM_SAMPLES}/graf3.png
                         --output ${out}/graf_sift.txt --viz ${out}/graf_sift.png)
    rcm_cli_test(match_scale_search 0 "sift: [1-9][0-9]* matches"
                 COMMAND match --method sift --scale-search 2 ${RCM_SAMPLES}/graf1.png
                         ${RCM_SAMPLES}/graf3.png)
    # The search runs for every method (a gate above any pass's inliers);
    # SIFT (rotation invariant) needs no turn: the plain pass stays.
    rcm_cli_test(match_rotation_search 0 "sift: [1-9][0-9]* matches, [0-9]+ source keypoints, [0-9.]+ s, switched: no"
                 COMMAND match --method sift --rotation-search-below 100000
                         ${RCM_SAMPLES}/graf1.png ${RCM_SAMPLES}/graf3.png)
    rcm_cli_test(match_orb_json 0 "orb: [0-9]+ matches" FILES ${out}/graf_orb.json
                 COMMAND match --method orb --threads 1 --resize 640 ${RCM_SAMPLES}/graf1.png
                         ${RCM_SAMPLES}/graf3.png --output ${out}/graf_orb.json)
    # Refuses to write over an input image (a copy, so a bug cannot harm the original).
    configure_file(${RCM_SAMPLES}/graf1.png ${out}/input_copy.png COPYONLY)
    rcm_cli_test(output_is_input 1 "refusing to write --output .*input_copy\\.png"
                 COMMAND match --method sift ${out}/input_copy.png ${RCM_SAMPLES}/graf3.png
                         --output ${out}/../cli_test/input_copy.png)
    rcm_cli_test(viz_folder_missing 1 "folder .*no_such_folder does not exist"
                 COMMAND match --method sift ${RCM_SAMPLES}/graf1.png ${RCM_SAMPLES}/graf3.png
                         --viz ${out}/no_such_folder/x.png)
    # A list of pairs: the good pair is matched, the bad one named, exit 1.
    file(WRITE ${out}/pairs.txt "graf1.png graf3.png\ngraf1.png no_such.png\n")
    rcm_cli_test(match_pairs 1
                 "2 pairs: 1 matched.*1 failed.*line 2: graf1\\.png no_such\\.png.*failed\\.txt"
                 FILES ${out}/pairs_out/graf1.png__graf3.png.txt ${out}/pairs_out/failed.txt
                 COMMAND match --method orb --threads 1 --pairs ${out}/pairs.txt
                         --images ${RCM_SAMPLES} --output-dir ${out}/pairs_out --overwrite)
    rcm_cli_test(match_pairs_and_images 1 "give either two images or --pairs"
                 COMMAND match --method orb ${RCM_SAMPLES}/graf1.png ${RCM_SAMPLES}/graf3.png
                         --pairs ${out}/pairs.txt --images ${RCM_SAMPLES} --output-dir ${out}/x)
    rcm_cli_test(match_no_images 1 "give two images .* or a pairs list" COMMAND match --method orb)
    if(EXISTS ${PROJECT_SOURCE_DIR}/models/rcm.safetensors)
      # The README's first command: no flags, the shipped model.
      rcm_cli_test(match_default_model 0 "rcm: [1-9][0-9]* matches"
                   FILES ${out}/graf_rcm.txt ${out}/graf_rcm.png
                   COMMAND match ${RCM_SAMPLES}/graf1.png ${RCM_SAMPLES}/graf3.png
                           --output ${out}/graf_rcm.txt --viz ${out}/graf_rcm.png)
    endif()
    if(EXISTS ${PROJECT_SOURCE_DIR}/models/rcm_lite.safetensors)
      # The fast choice, shipped too: --method rcm-lite finds its model alone.
      rcm_cli_test(match_default_lite_model 0 "rcm-lite: [1-9][0-9]* matches"
                   FILES ${out}/graf_rcm_lite.txt
                   COMMAND match --method rcm-lite ${RCM_SAMPLES}/graf1.png
                           ${RCM_SAMPLES}/graf3.png --output ${out}/graf_rcm_lite.txt)
    endif()
  endif()
  include(eval_cli_tests.cmake)  # rcm eval
  include(pack_cli_tests.cmake)  # rcm pack
  include(train_cli_tests.cmake)  # rcm train
  include(sfm_cli_tests.cmake)  # rcm sfm, rcm eval sfm
  include(localize_cli_tests.cmake)  # rcm localize, rcm eval localize
  include(adapt_cli_tests.cmake)  # rcm adapt
  include(serve_cli_tests.cmake)  # rcm serve: flags, the page in Chromium, load
  # rcm ceiling: a missing pack is one clear error line.
  rcm_cli_test(ceiling_missing_pack 1
               "rcm: error: .*photo pack .*no_such_pack\\.safetensors does not exist"
               COMMAND ceiling --photos ${out}/no_such_pack.safetensors --pairs 2)
endif()
