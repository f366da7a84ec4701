# train/: the paper's supervision (spec §9): ground truth from homographies or
# depth + pose, the coarse / fine / switch losses, and the training forward pass.
target_sources(rcm_core PRIVATE supervision.cc losses.cc forward.cc)
rcm_add_test(train supervision SOURCES supervision_test.cc LIBS rcm_core)
rcm_add_test(train loss_parity SOURCES loss_parity_test.cc LIBS rcm_core)
