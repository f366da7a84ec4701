# matching/: the Matcher interface and factory (rcm_cv, no LibTorch) and the
# learned matchers (rcm_learned), which the factory loads when asked for one
# (learned_matchers.h).
if(RCM_WITH_OPENCV)
  target_sources(rcm_learned PRIVATE rcm_matcher.cc learned_matchers_entry.cc)
  rcm_add_test(matching rcm_matcher SOURCES rcm_matcher_test.cc LIBS rcm_learned)
endif()

# The factory and the classical baselines (SIFT, ORB, AKAZE + ratio test).
if(RCM_WITH_OPENCV)
  target_sources(rcm_cv PRIVATE matcher.cc feature_matcher.cc image_set_matcher.cc learned_matchers.cc
                                scale_search.cc overlap_zoom.cc rotation_search.cc multi_pass.cc
                                match_refinement.cc)
  # Where DefaultWeightsPath looks for models/rcm.safetensors: installed, the
  # models folder relative to the folder of librcm_cv (lib/ -> share/rcm/models);
  # in the build tree (librcm_cv in build/lib), the source tree's models/.
  file(RELATIVE_PATH RCM_MODELS_FROM_LIBDIR ${CMAKE_INSTALL_FULL_LIBDIR}
       ${CMAKE_INSTALL_FULL_DATADIR}/rcm/models)
  set_source_files_properties(
    matcher.cc TARGET_DIRECTORY rcm_cv PROPERTIES COMPILE_DEFINITIONS
    "RCM_MODELS_DIR=\"${PROJECT_SOURCE_DIR}/models\";RCM_BUILD_LIBRARY_DIR=\"${CMAKE_BINARY_DIR}/lib\";RCM_INSTALLED_MODELS_DIR=\"${RCM_MODELS_FROM_LIBDIR}\"")
  # rcm_cv opens rcm_learned by its SONAME (a runtime file, not the -dev namelink).
  set_source_files_properties(
    learned_matchers.cc TARGET_DIRECTORY rcm_cv PROPERTIES COMPILE_DEFINITIONS
    "RCM_LEARNED_LIBRARY_FILE=\"librcm_learned.so.${RCM_SOVERSION}\"")
  rcm_add_test(matching matcher SOURCES matcher_test.cc LIBS rcm_cv)
  rcm_add_test(matching feature_matcher SOURCES feature_matcher_test.cc LIBS rcm_cv)
  rcm_add_test(matching scale_search SOURCES scale_search_test.cc LIBS rcm_cv)
  rcm_add_test(matching overlap_zoom SOURCES overlap_zoom_test.cc LIBS rcm_cv)
  rcm_add_test(matching rotation_search SOURCES rotation_search_test.cc LIBS rcm_cv)
  rcm_add_test(matching match_refinement SOURCES match_refinement_test.cc LIBS rcm_cv)
endif()
if(RCM_WITH_OPENCV)
  rcm_add_test(matching image_set_matcher SOURCES image_set_matcher_test.cc LIBS rcm_cv)
endif()

# Match files (rcm match --output, rcm sfm's matches/) and match pictures.
if(RCM_WITH_OPENCV)
  target_sources(rcm_cv PRIVATE match_io.cc draw_matches.cc match_geometry.cc)
  rcm_add_test(matching match_io SOURCES match_io_test.cc LIBS rcm_cv)
  rcm_add_test(matching match_geometry SOURCES match_geometry_test.cc LIBS rcm_cv)
  rcm_add_test(matching draw_matches SOURCES draw_matches_test.cc LIBS rcm_cv)
endif()

# ALIKE keypoints and descriptors (model/alike) + mutual nearest neighbours.
if(RCM_WITH_OPENCV)
  target_sources(rcm_learned PRIVATE alike_matcher.cc)
  rcm_add_test(matching alike_matcher SOURCES alike_matcher_test.cc LIBS rcm_learned)
endif()
