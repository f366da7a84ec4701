# Command-line tests of `rcm sfm` and `rcm eval sfm` (included from
# tools/CMakeLists.txt): bad inputs are one clear error line, and an output
# folder in use is not overwritten. (The pipeline itself runs in
# src/rcm/sfm/reconstruction_test.cc.)
set(sfm_out ${out}/sfm)
file(MAKE_DIRECTORY ${sfm_out})
rcm_cli_test(sfm_help 0 "--method.*--pairs.*--tracks.*--overwrite" COMMAND sfm --help)
rcm_cli_test(sfm_missing_folder 1 "rcm: error: .*image folder .*no_such_folder does not exist"
             COMMAND sfm ${sfm_out}/no_such_folder --output ${sfm_out}/out_a --method sift)
rcm_cli_test(sfm_bad_method nonzero "unknown method 'surf'"
             COMMAND sfm ${sfm_out} --output ${sfm_out}/out_b --method surf)
rcm_cli_test(sfm_zoom_needs_rcm 1
             "rcm: error: .*overlap zoom \\(zoom_gap, --zoom-gap\\) over a set of images runs with rcm and rcm-lite only, not sift"
             COMMAND sfm ${sfm_out} --output ${sfm_out}/out_z --method sift --zoom-gap 2)
if(EXISTS ${RCM_SAMPLES}/graf1.png AND EXISTS ${RCM_SAMPLES}/graf3.png)
  set(imgs ${sfm_out}/images)
  configure_file(${RCM_SAMPLES}/graf1.png ${imgs}/graf1.png COPYONLY)
  configure_file(${RCM_SAMPLES}/graf3.png ${imgs}/graf3.png COPYONLY)
  file(WRITE ${imgs}/broken.png "not a png")
  file(WRITE ${sfm_out}/pairs_missing.txt "graf1.png graf9.png\n")
  rcm_cli_test(sfm_pairs_missing_image 1
               "skipping unreadable image broken\\.png.*rcm: error: .*pairs_missing\\.txt line 1: image 'graf9\\.png' is not among the images"
               COMMAND sfm ${imgs} --output ${sfm_out}/out_c --method sift
                       --pairs ${sfm_out}/pairs_missing.txt)
  file(WRITE ${sfm_out}/in_use/keep.txt "the user's file")
  rcm_cli_test(sfm_output_in_use 1
               "rcm: error: .*in_use exists and is not empty; pass --overwrite"
               COMMAND sfm ${imgs} --output ${sfm_out}/in_use --method sift)
endif()
rcm_cli_test(eval_sfm_missing 1 "rcm: error: .*no_such_gt\\.txt does not exist"
             COMMAND eval sfm ${sfm_out} ${sfm_out}/no_such_gt.txt)

# hloc's features.h5 / matches.h5 from `rcm match --pairs --hloc`, read back
# with h5py the way hloc reads them (names with '/', pair keys, one-to-one).
add_test(NAME tools/rcm_match_pairs_hloc
         COMMAND /usr/bin/python3 ${PROJECT_SOURCE_DIR}/tests/hloc/read_hloc_files.py
                 --rcm $<TARGET_FILE:rcm> --work ${out}/hloc --method sift)
set_tests_properties(tools/rcm_match_pairs_hloc PROPERTIES SKIP_RETURN_CODE 77 TIMEOUT 300)
