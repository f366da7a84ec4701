# geometry/: robust estimation and errors (OpenCV only, no LibTorch).
target_sources(rcm_geometry PRIVATE ransac.cc homography.cc epipolar.cc pose_error.cc
                             absolute_pose.cc pose_refinement.cc)
rcm_add_test(geometry homography SOURCES homography_test.cc LIBS rcm_geometry)
rcm_add_test(geometry epipolar SOURCES epipolar_test.cc LIBS rcm_geometry)
rcm_add_test(geometry pose_error SOURCES pose_error_test.cc LIBS rcm_geometry)
rcm_add_test(geometry absolute_pose SOURCES absolute_pose_test.cc LIBS rcm_geometry)
rcm_add_test(geometry pose_refinement SOURCES pose_refinement_test.cc LIBS rcm_geometry)
