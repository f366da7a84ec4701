# eval/: the benchmarks behind `rcm eval` (homography, relative pose), their
# runs, tables and plots. Part of rcm_cv (matchers, image io, geometry).
target_sources(rcm_cv PRIVATE homography_benchmark.cc pose_benchmark.cc runner.cc plot.cc
                              report.cc evaluation.cc)
# Validation of training checkpoints on real pairs (rcm train): RCM's own model.
target_sources(rcm_learned PRIVATE training_validation.cc)
# Synthetic homography validation sets written in the HPatches layout (rcm synth-pairs).
target_sources(rcm_learned PRIVATE synthetic_homography_set.cc)
rcm_add_test(eval homography_benchmark SOURCES homography_benchmark_test.cc LIBS rcm_cv)
rcm_add_test(eval pose_benchmark SOURCES pose_benchmark_test.cc LIBS rcm_cv)
rcm_add_test(eval report SOURCES report_test.cc LIBS rcm_cv)
rcm_add_test(eval shared_data SOURCES shared_data_test.cc LIBS rcm_cv)
rcm_add_test(eval training_validation SOURCES training_validation_test.cc LIBS rcm_learned)
rcm_add_test(eval synthetic_homography_set SOURCES synthetic_homography_set_test.cc LIBS rcm_learned)
