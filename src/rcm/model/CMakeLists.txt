# model/: the RCM network, one file per part of the spec.
target_sources(rcm_core PRIVATE config.cc layers.cc extractor.cc attention.cc assignment.cc fine.cc
                                rcm_model.cc)
rcm_add_test(model parity SOURCES parity_test.cc LIBS rcm_core)
