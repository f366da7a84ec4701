# Command-line tests of `rcm train` (included from tools/CMakeLists.txt, which
# defines rcm_cli_test and ${out}): bad inputs give one clear error line and
# change nothing.
set(train_out ${out}/train)
file(MAKE_DIRECTORY ${train_out})

rcm_cli_test(train_help 0 "--photos.*--output.*--freeze-extractor"
             COMMAND train --help)
rcm_cli_test(train_missing_pack 1 "rcm: error: .*photo pack .*no_such_pack\\.safetensors does not exist"
             COMMAND train --photos ${train_out}/no_such_pack.safetensors --output ${train_out}/run_a)
file(WRITE ${train_out}/corrupt_pack.safetensors "not a pack")
rcm_cli_test(train_corrupt_pack 1 "rcm: error: .*corrupt_pack\\.safetensors"
             COMMAND train --photos ${train_out}/corrupt_pack.safetensors --output ${train_out}/run_b)
rcm_cli_test(train_bad_variant 1 "rcm: error: .*--variant takes rcm or rcm-lite"
             COMMAND train --variant big --photos x --output ${train_out}/run_c)
rcm_cli_test(train_negative_loss_weight 1 "rcm: error: .*loss weights must be >= 0"
             COMMAND train --fine-weight -1 --photos x --output ${train_out}/run_d)
# (Run-folder safety, resume and --force are tested in src/rcm/train/trainer_test.cc.)

# `rcm import-base`: bad inputs are one clear error line, and nothing is
# overwritten (the conversion itself is tested in src/rcm/model/extractor_base_test.cc).
set(base_out ${out}/import_base)
file(MAKE_DIRECTORY ${base_out})
rcm_cli_test(import_base_missing 1 "rcm: error: .*base file .*no_such_base\\.safetensors does not exist"
             COMMAND import-base ${base_out}/no_such_base.safetensors --output ${base_out}/a.safetensors)
file(WRITE ${base_out}/corrupt_base.safetensors "not a safetensors file")
rcm_cli_test(import_base_corrupt 1 "rcm: error: .*corrupt_base\\.safetensors"
             COMMAND import-base ${base_out}/corrupt_base.safetensors --output ${base_out}/b.safetensors)
file(WRITE ${base_out}/existing.safetensors "an earlier conversion")
rcm_cli_test(import_base_existing_output 1 "rcm: error: .*existing\\.safetensors exists; pass --force"
             COMMAND import-base ${base_out}/corrupt_base.safetensors --output ${base_out}/existing.safetensors)
rcm_cli_test(import_base_output_is_input 1 "rcm: error: .*refusing to write --output over the input"
             COMMAND import-base ${base_out}/corrupt_base.safetensors --output ${base_out}/corrupt_base.safetensors)
rcm_cli_test(train_missing_base 1 "rcm: error: .*--init-extractor .*no_such_base\\.safetensors does not exist"
             COMMAND train --photos ${train_out}/corrupt_pack.safetensors --output ${train_out}/run_d
                     --init-extractor ${base_out}/no_such_base.safetensors)

# `rcm export`: bad inputs, nothing overwritten (the export itself is
# ExportWeights, tested in src/rcm/train/trainer_test.cc).
rcm_cli_test(export_missing 1 "rcm: error: .*weights file .*no_such_ckpt\\.safetensors does not exist"
             COMMAND export --weights ${base_out}/no_such_ckpt.safetensors --output ${base_out}/m.safetensors)
rcm_cli_test(export_existing_output 1 "rcm: error: .*existing\\.safetensors exists; pass --force"
             COMMAND export --weights ${base_out}/corrupt_base.safetensors --output ${base_out}/existing.safetensors)
rcm_cli_test(export_corrupt 1 "rcm: error: .*corrupt_base\\.safetensors"
             COMMAND export --weights ${base_out}/corrupt_base.safetensors --output ${base_out}/m2.safetensors)
rcm_cli_test(export_bad_threshold nonzero "--match-threshold"
             COMMAND export --weights ${base_out}/corrupt_base.safetensors --output ${base_out}/m3.safetensors
                     --match-threshold 1.5)
rcm_cli_test(export_bad_max_fine_std nonzero "--max-fine-std"
             COMMAND export --weights ${base_out}/corrupt_base.safetensors --output ${base_out}/m4.safetensors
                     --max-fine-std -0.5)
if(EXISTS ${PROJECT_SOURCE_DIR}/models/rcm.safetensors)
  # The calibrated threshold and fine bound travel in the metadata (read back
  # in rcm_matcher_test).
  rcm_cli_test(export_threshold 0 "rcm export: rcm weights \\(step [0-9?]+, match threshold 0\\.1[,)]"
               FILES ${base_out}/calibrated.safetensors
               COMMAND export --weights ${PROJECT_SOURCE_DIR}/models/rcm.safetensors
                       --output ${base_out}/calibrated.safetensors --match-threshold 0.1 --force)
  rcm_cli_test(export_max_fine_std 0
               "rcm export: rcm weights \\(step [0-9?]+, match threshold 0\\.15, max fine std 0\\.7[,)]"
               FILES ${base_out}/calibrated_std.safetensors
               COMMAND export --weights ${PROJECT_SOURCE_DIR}/models/rcm.safetensors
                       --output ${base_out}/calibrated_std.safetensors --match-threshold 0.15
                       --max-fine-std 0.7 --force)
  # The overlap zoom travels the same way; a re-export keeps the step.
  rcm_cli_test(export_zoom_gap 0
               "rcm export: rcm weights \\(step [0-9]+, match threshold 0\\.2, max fine std 0\\.65, zoom gap 2\\.5[,)]"
               FILES ${base_out}/zoomed.safetensors
               COMMAND export --weights ${PROJECT_SOURCE_DIR}/models/rcm.safetensors
                       --output ${base_out}/zoomed.safetensors --zoom-gap 2.5 --force)
  rcm_cli_test(export_bad_zoom_gap 1
               "rcm: error: .*metadata \"zoom_gap\" must be 0 \\(off\\) or a finite number > 1, got \"0\\.5\""
               COMMAND export --weights ${PROJECT_SOURCE_DIR}/models/rcm.safetensors
                       --output ${base_out}/never_zoomed.safetensors --zoom-gap 0.5)
  # And the source offset (EVEN,ODD px).
  rcm_cli_test(export_source_offset 0
               "rcm export: rcm weights \\(step [0-9]+, .*source offset 0\\.25,-0\\.375[,)]"
               FILES ${base_out}/offset.safetensors
               COMMAND export --weights ${PROJECT_SOURCE_DIR}/models/rcm.safetensors
                       --output ${base_out}/offset.safetensors --source-offset 0.25,-0.375 --force)
  # And the epipolar-guided pass's band (network px).
  rcm_cli_test(export_epipolar_band 0
               "rcm export: rcm weights \\(step [0-9]+, .*epipolar band 12[,)]"
               FILES ${base_out}/banded.safetensors
               COMMAND export --weights ${PROJECT_SOURCE_DIR}/models/rcm.safetensors
                       --output ${base_out}/banded.safetensors --epipolar-band 12 --force)
  # And the assignment's ratio test, in (0, 1].
  rcm_cli_test(export_peak_ratio 0
               "rcm export: rcm weights \\(step [0-9]+, .*epipolar band 8, peak ratio 0\\.5[,)]"
               FILES ${base_out}/ratio.safetensors
               COMMAND export --weights ${PROJECT_SOURCE_DIR}/models/rcm.safetensors
                       --output ${base_out}/ratio.safetensors --peak-ratio 0.5 --force)
  rcm_cli_test(export_bad_peak_ratio 1
               "rcm: error: .*metadata \"peak_ratio\" must be a number in \\(0, 1\\] \\(1: off\\), got \"0\""
               COMMAND export --weights ${PROJECT_SOURCE_DIR}/models/rcm.safetensors
                       --output ${base_out}/never_ratio.safetensors --peak-ratio 0)
  # And the rotation search's gate (epipolar inliers; the shipped weights carry 50).
  rcm_cli_test(export_rotation_search 0
               "rcm export: rcm weights \\(step [0-9]+, .*rotation search below 30\\)"
               FILES ${base_out}/turning.safetensors
               COMMAND export --weights ${PROJECT_SOURCE_DIR}/models/rcm.safetensors
                       --output ${base_out}/turning.safetensors --rotation-search-below 30 --force)
  rcm_cli_test(export_bad_source_offset 1
               "rcm: error: .*--source-offset takes EVEN,ODD \\(two numbers in \\[-1, 1\\], pixels\\), got '0\\.25'"
               COMMAND export --weights ${PROJECT_SOURCE_DIR}/models/rcm.safetensors
                       --output ${base_out}/never_offset.safetensors --source-offset 0.25)
  # WiSE-FT interpolation: of the same variant only, alpha in [0, 1].
  rcm_cli_test(export_interpolate 0
               "rcm export: rcm weights \\(step [0-9?]+, 0\\.25 of it and the rest of rcm\\.safetensors, match threshold 0\\.2"
               FILES ${base_out}/interpolated.safetensors
               COMMAND export --weights ${PROJECT_SOURCE_DIR}/models/rcm.safetensors
                       --interpolate-from ${PROJECT_SOURCE_DIR}/models/rcm.safetensors --alpha 0.25
                       --output ${base_out}/interpolated.safetensors --force)
  if(EXISTS ${PROJECT_SOURCE_DIR}/models/rcm_lite.safetensors)
    rcm_cli_test(export_interpolate_variant 1
                 "rcm: error: .*rcm_lite\\.safetensors holds rcm-lite weights but --weights .*rcm\\.safetensors holds rcm"
                 COMMAND export --weights ${PROJECT_SOURCE_DIR}/models/rcm.safetensors
                         --interpolate-from ${PROJECT_SOURCE_DIR}/models/rcm_lite.safetensors
                         --output ${base_out}/never.safetensors)
  endif()
endif()
rcm_cli_test(export_alpha_range nonzero "--alpha"
             COMMAND export --weights ${base_out}/corrupt_base.safetensors --output ${base_out}/m5.safetensors
                     --interpolate-from ${base_out}/corrupt_base.safetensors --alpha 1.5)
rcm_cli_test(export_over_interpolate_from 1
             "rcm: error: .*refusing to write --output over the input .*existing\\.safetensors"
             COMMAND export --weights ${base_out}/corrupt_base.safetensors
                     --interpolate-from ${base_out}/existing.safetensors
                     --output ${base_out}/existing.safetensors --force)
rcm_cli_test(export_alpha_alone nonzero "--alpha.*requires.*--interpolate-from"
             COMMAND export --weights ${base_out}/corrupt_base.safetensors --output ${base_out}/m6.safetensors
                     --alpha 0.5)

# scripts/transplant_to_lite.py: an RCM-Lite start from a trained RCM model,
# checked on the parity models and loaded by rcm match (skips without ../shared).
add_test(NAME tools/transplant_to_lite
         COMMAND /usr/bin/python3 ${PROJECT_SOURCE_DIR}/tests/train/transplant_to_lite_test.py
                 --rcm $<TARGET_FILE:rcm> --work ${train_out}/transplant)
set_tests_properties(tools/transplant_to_lite PROPERTIES SKIP_RETURN_CODE 77 TIMEOUT 300)

# The GPU burst's recipe (scripts/gpu_recipe.sh) as scripts/gpu_train.sh runs
# it, on the CPU with this rcm: gpu_prepare.sh packs six training photos and
# cuts the pack into parts, gpu_train.sh joins them and trains two steps of two
# pairs from models/rcm.safetensors; the command, the run, its validation, the
# checkpoint and the F16 export with its parts are checked
# (scripts/check_gpu_recipe.sh; skips without RCM_SHARED_DIR).
add_test(NAME tools/rcm_gpu_recipe_cpu_steps
         COMMAND /bin/bash ${PROJECT_SOURCE_DIR}/scripts/check_gpu_recipe.sh $<TARGET_FILE:rcm>
                 ${train_out}/gpu_recipe)
set_tests_properties(tools/rcm_gpu_recipe_cpu_steps PROPERTIES SKIP_RETURN_CODE 77 TIMEOUT 300)
