rcm_add_library(rcm_adapt)
target_sources(rcm_adapt PRIVATE map_split.cc localization_rule.cc adapt.cc)
target_link_libraries(rcm_adapt PUBLIC rcm_reconstruction rcm_localization)

rcm_add_test(adapt map_split SOURCES map_split_test.cc LIBS rcm_adapt)
rcm_add_test(adapt localization_rule SOURCES localization_rule_test.cc LIBS rcm_adapt)
