# reconstruction/: depth + pose training pairs from a COLMAP reconstruction
# (rcm pack --colmap-model): above rcm_sfm (the text model reader) and
# rcm_learned (OpenCV and LibTorch: the depth pack).
rcm_add_library(rcm_reconstruction)
target_sources(rcm_reconstruction PRIVATE reconstruction_pairs.cc)
target_link_libraries(rcm_reconstruction PUBLIC rcm_sfm rcm_learned)

rcm_add_test(reconstruction reconstruction_pairs SOURCES reconstruction_pairs_test.cc
             LIBS rcm_reconstruction)

# The depth-mode experiment of docs/training_data.md (not a test; built on request).
add_executable(rcm_depth_mode_experiment EXCLUDE_FROM_ALL depth_mode_experiment.cc)
target_link_libraries(rcm_depth_mode_experiment PRIVATE rcm_reconstruction)
