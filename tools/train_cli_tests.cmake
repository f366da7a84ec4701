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
# (Run-folder safety, resume and --force are tested in src/rcm/train/trainer_test.cc.)
