# localization/: query photos located in an rcm sfm map (rcm localize) and
# their evaluation against ground-truth cameras (rcm eval localize). Above
# rcm_sfm (COLMAP models, cameras, pairs files, the run log) and, through
# it, rcm_cv's matchers and rcm_geometry's pose solver.
rcm_add_library(rcm_localization)
target_sources(rcm_localization PRIVATE query_list.cc localization_map.cc retrieval.cc
                                        query_localizer.cc localizer.cc localization_results.cc
                                        localization_evaluation.cc
                                        retrieval_evaluation.cc)
target_link_libraries(rcm_localization PUBLIC rcm_sfm)

rcm_add_test(localization query_list SOURCES query_list_test.cc LIBS rcm_localization)
rcm_add_test(localization localizer SOURCES localizer_test.cc LIBS rcm_localization)
rcm_add_test(localization localization_results SOURCES localization_results_test.cc
             LIBS rcm_localization)
rcm_add_test(localization retrieval SOURCES retrieval_test.cc LIBS rcm_localization)
rcm_add_test(localization localize_scene SOURCES localize_scene_test.cc LIBS rcm_localization)
