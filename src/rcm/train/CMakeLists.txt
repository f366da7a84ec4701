# train/: the paper's supervision (spec §9): ground truth from homographies or
# depth + pose, the coarse / fine / switch losses, and the training forward pass.
target_sources(rcm_core PRIVATE supervision.cc losses.cc forward.cc detector_labels.cc)
rcm_add_test(train supervision SOURCES supervision_test.cc LIBS rcm_core)
rcm_add_test(train loss_parity SOURCES loss_parity_test.cc LIBS rcm_core)
rcm_add_test(train detector_labels SOURCES detector_labels_test.cc LIBS rcm_core)

# --- Training pair sources and the packed training set (issue 4 items 1 and 5) ---
target_sources(rcm_core PRIVATE photo_pack.cc homography_pairs.cc depth_pairs.cc mixed_pairs.cc)
rcm_add_test(train photo_pack SOURCES photo_pack_test.cc LIBS rcm_core)
rcm_add_test(train homography_pairs SOURCES homography_pairs_test.cc LIBS rcm_core)
rcm_add_test(train depth_pairs SOURCES depth_pairs_test.cc LIBS rcm_core)
rcm_add_test(train mixed_pairs SOURCES mixed_pairs_test.cc LIBS rcm_core)
# --- end of pair sources ---

# --- Trainer (issue 4, training engineering): data loader, checkpoints,
# logs, the trainer itself. ---
target_sources(rcm_core PRIVATE data_loader.cc checkpoint.cc training_log.cc trainer.cc
                                weight_interpolation.cc)
rcm_add_test(train weight_interpolation SOURCES weight_interpolation_test.cc LIBS rcm_core)
rcm_add_test(train trainer SOURCES trainer_test.cc LIBS rcm_core)
rcm_add_test(train data_loader SOURCES data_loader_test.cc LIBS rcm_core)
rcm_add_test(train training_log SOURCES training_log_test.cc LIBS rcm_core)
# --- end trainer ---

# --- The ceiling ablation (issue 4 item 7): GT matches one-to-one vs
# many-to-one, with and without view switching. ---
target_sources(rcm_core PRIVATE ceiling.cc)
rcm_add_test(train ceiling SOURCES ceiling_test.cc LIBS rcm_core)
# --- end ceiling ---

# --- Descriptors first (issue 18): the descriptor stage's losses and trainer,
# the ALIKE teacher, and the matcher's start from the trained descriptors. ---
target_sources(rcm_core PRIVATE descriptor_losses.cc descriptor_trainer.cc alike_teacher.cc
                                matcher_init.cc)
rcm_add_test(train descriptor_losses SOURCES descriptor_losses_test.cc LIBS rcm_core)
rcm_add_test(train matcher_init SOURCES matcher_init_test.cc LIBS rcm_core)
rcm_add_test(train descriptor_trainer SOURCES descriptor_trainer_test.cc LIBS rcm_core)
# --- end descriptors first ---
