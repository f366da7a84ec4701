# Command-line tests of `rcm pack` (included from tools/CMakeLists.txt, which
# defines rcm_cli_test, ${out} and ${RCM_SAMPLES}). Small inputs are made in the
# build tree.
set(pack_out ${out}/pack)
file(MAKE_DIRECTORY ${pack_out}/empty ${pack_out}/broken)
file(WRITE ${pack_out}/empty/readme.txt "no photos here")
file(WRITE ${pack_out}/broken/1.jpg "not a jpeg")
file(WRITE ${pack_out}/exists.safetensors "an older file")

rcm_cli_test(pack_help 0 "--max-side.*--val-fraction.*--depth-pairs" COMMAND pack --help)
rcm_cli_test(pack_missing_folder 1 "rcm: error: .*photo folder .*no_such_folder does not exist"
             COMMAND pack ${pack_out}/no_such_folder --output ${pack_out}/x.safetensors)
rcm_cli_test(pack_empty_folder 1 "rcm: error: .*photo folder .*empty holds no photo"
             COMMAND pack ${pack_out}/empty --output ${pack_out}/x.safetensors)
rcm_cli_test(pack_unreadable_folder 1 "rcm: error: .*broken has no readable photo"
             COMMAND pack ${pack_out}/broken --output ${pack_out}/x.safetensors)
rcm_cli_test(pack_no_input 1 "give at least one photo folder"
             COMMAND pack --output ${pack_out}/x.safetensors)
rcm_cli_test(pack_bad_index 1 "cannot open depth pairs index"
             COMMAND pack --depth-pairs ${pack_out}/no_such_index.txt --output ${pack_out}/d.safetensors)
if(EXISTS ${RCM_SAMPLES}/graf1.png AND EXISTS ${RCM_SAMPLES}/graf3.png)
  configure_file(${RCM_SAMPLES}/graf1.png ${pack_out}/photos/a/graf1.png COPYONLY)
  configure_file(${RCM_SAMPLES}/graf3.png ${pack_out}/photos/b/graf3.png COPYONLY)
  file(WRITE ${pack_out}/photos/b/corrupt.png "not a png")
  rcm_cli_test(pack_photos 0 "packed 2 photos .*2 shrunk to long side 200.*skipped 1 unreadable"
               FILES ${pack_out}/photos.safetensors
               COMMAND pack ${pack_out}/photos --output ${pack_out}/photos.safetensors --max-side 200)
  rcm_cli_test(pack_output_exists 1 "exists; pass --force"
               COMMAND pack ${pack_out}/photos --output ${pack_out}/exists.safetensors)
  rcm_cli_test(pack_output_is_input 1 "refusing to write the pack over input photo"
               COMMAND pack ${pack_out}/photos --force --output ${pack_out}/photos/a/graf1.png)
  # rcm synth-pairs on that pack: a scale set in the HPatches layout, then the
  # same folder refused without --force.
  rcm_cli_test(synth_pairs 0 "wrote 2 scale pairs \\(160x128, seed 3\\) from 2 train photos"
               FILES ${pack_out}/synth/s_synth_001/H_1_2 ${pack_out}/synth/s_synth_001/2.png
                     ${pack_out}/synth/set.json
               COMMAND synth-pairs --photos ${pack_out}/photos.safetensors --split train
                       --kind scale --count 2 --size 160x128 --seed 3 --min-photo-side 0 --force
                       --output ${pack_out}/synth)
  set_tests_properties(tools/rcm_synth_pairs PROPERTIES DEPENDS tools/rcm_pack_photos)
  rcm_cli_test(synth_pairs_exists 1 "already holds a synthetic set; pass --force"
               COMMAND synth-pairs --photos ${pack_out}/photos.safetensors --split train
                       --kind scale --count 1 --size 160x128 --min-photo-side 0
                       --output ${pack_out}/synth)
  set_tests_properties(tools/rcm_synth_pairs_exists PROPERTIES DEPENDS tools/rcm_synth_pairs)
endif()
rcm_cli_test(synth_pairs_missing_pack 1
             "rcm: error: .*photo pack .*no_such_pack\\.safetensors does not exist"
             COMMAND synth-pairs --photos ${pack_out}/no_such_pack.safetensors --kind scale
                     --output ${pack_out}/s)
rcm_cli_test(synth_pairs_bad_kind 1 "unknown pair kind 'zoom'"
             COMMAND synth-pairs --photos ${pack_out}/exists.safetensors --kind zoom
                     --output ${pack_out}/s)

# rcm pack --colmap-model: errors, and pack → train end to end on a tiny
# model written by the test (reconstruction_cli_test.cmake).
file(MAKE_DIRECTORY ${pack_out}/no_model)
rcm_cli_test(pack_colmap_missing_model 1 "rcm: error: .*no_model has no cameras\\.txt"
             COMMAND pack --colmap-model ${pack_out}/no_model --images ${pack_out}
                     --output ${pack_out}/r.safetensors)
rcm_cli_test(pack_colmap_needs_images 1 "rcm: error: .*--colmap-model needs --images"
             COMMAND pack --colmap-model ${pack_out}/no_model --output ${pack_out}/r.safetensors)
rcm_cli_test(pack_colmap_bad_depth 1 "rcm: error: .*depth mode takes sparse or dense"
             COMMAND pack --colmap-model ${pack_out}/no_model --images ${pack_out} --depth thick
                     --output ${pack_out}/r.safetensors)
if(EXISTS ${RCM_SAMPLES}/graf1.png)
  add_test(NAME tools/rcm_pack_colmap_train_end_to_end
           COMMAND ${CMAKE_COMMAND} -DRCM=$<TARGET_FILE:rcm> -DWORK=${pack_out}/colmap_e2e
                   -DPHOTO=${RCM_SAMPLES}/graf1.png
                   -P ${CMAKE_CURRENT_SOURCE_DIR}/reconstruction_cli_test.cmake)
endif()
