# matching/: the Matcher interface and factory (OpenCV layer) and the RCM pipeline.
if(RCM_WITH_OPENCV)
  target_sources(rcm_cv PRIVATE rcm_matcher.cc)
endif()
