# Command-line tests of `rcm localize` and `rcm eval localize` (included from
# tools/CMakeLists.txt): bad inputs are one clear error line naming what is
# wrong, and nothing is written. (The pipeline runs on entry-P10 in
# src/rcm/localization/localize_scene_test.cc.)
set(loc ${out}/localize)
file(REMOVE_RECURSE ${loc})
file(MAKE_DIRECTORY ${loc}/empty_map ${loc}/map/sparse ${loc}/nopoints/sparse ${loc}/photos)
# A model of one image with one triangulated keypoint, and one without points.
file(WRITE ${loc}/map/sparse/cameras.txt "1 PINHOLE 640 480 500 500 320 240\n")
file(WRITE ${loc}/map/sparse/images.txt "1 1 0 0 0 0 0 0 1 a.png\n10.5 20.5 1\n")
file(WRITE ${loc}/map/sparse/points3D.txt "1 1 2 3 0 0 0 0.5 1 0\n")
file(WRITE ${loc}/nopoints/sparse/cameras.txt "1 PINHOLE 640 480 500 500 320 240\n")
file(WRITE ${loc}/nopoints/sparse/images.txt "1 1 0 0 0 0 0 0 1 a.png\n10.5 20.5 -1\n")
file(WRITE ${loc}/nopoints/sparse/points3D.txt "")
file(WRITE ${loc}/photos/a.png "")  # only its name is checked before the errors below
file(WRITE ${loc}/queries.txt "a.png PINHOLE 640 480 500 500 320 240\n")
file(WRITE ${loc}/queries_bad.txt "# one query\na.png PINHOLE 640 480 500 500 320 900\n")
file(WRITE ${loc}/pairs_bad.txt "a.png zz.png\n")
file(WRITE ${loc}/results_bad.txt "a.png 1 0 0 0 1 2\n")
set(loc_args --map-images ${loc}/photos --query-images ${loc}/photos --method sift)
rcm_cli_test(localize_help 0 "--map-images.*--queries.*--pairs.*--retrieval.*--resume"
             COMMAND localize --help)
rcm_cli_test(localize_no_model 1 "rcm: error: .*empty_map holds no COLMAP text model"
             COMMAND localize ${loc}/empty_map ${loc_args} --queries ${loc}/queries.txt
                     --output ${loc}/r1.txt)
rcm_cli_test(localize_no_points 1 "rcm: error: .*nopoints/sparse has no 3-D points"
             COMMAND localize ${loc}/nopoints ${loc_args} --queries ${loc}/queries.txt
                     --output ${loc}/r2.txt)
rcm_cli_test(localize_bad_intrinsics 1
             "rcm: error: .*queries_bad\\.txt line 2: principal point \\(320, 900\\) is outside the 640x480 image"
             COMMAND localize ${loc}/map ${loc_args} --queries ${loc}/queries_bad.txt
                     --output ${loc}/r3.txt)
rcm_cli_test(localize_pairs_unknown_image 1
             "rcm: error: .*pairs_bad\\.txt line 1: map image zz\\.png is not in the map"
             COMMAND localize ${loc}/map ${loc_args} --queries ${loc}/queries.txt
                     --pairs ${loc}/pairs_bad.txt --output ${loc}/r4.txt)
rcm_cli_test(localize_missing_map_images 1 "rcm: error: .*map image folder .*no_photos does not exist"
             COMMAND localize ${loc}/map --map-images ${loc}/no_photos --queries ${loc}/queries.txt
                     --output ${loc}/r5.txt)
# A COLMAP model that rcm sfm did not write records no image folder: the flag is needed.
rcm_cli_test(localize_map_images_needed 1
             "rcm: error: .*no map image folder given: .*map holds no image_folder\\.json .*pass --map-images DIR"
             COMMAND localize ${loc}/map --queries ${loc}/queries.txt --query-images ${loc}/photos
                     --method sift --output ${loc}/r6.txt)
rcm_cli_test(localize_keypoints_need_rcm 1
             "rcm: error: .*correspondences 'keypoints' \\(given source keypoints\\) needs method rcm or rcm-lite, not sift"
             COMMAND localize ${loc}/map ${loc_args} --queries ${loc}/queries.txt
                     --correspondences keypoints --output ${loc}/r6.txt)
rcm_cli_test(localize_zoom_needs_rcm 1
             "rcm: error: .*overlap zoom \\(zoom_gap, --zoom-gap\\) over a set of images runs with rcm and rcm-lite only, not sift"
             COMMAND localize ${loc}/map ${loc_args} --queries ${loc}/queries.txt
                     --zoom-gap 2 --output ${loc}/r6z.txt)
rcm_cli_test(localize_bad_correspondences nonzero "--correspondences"
             COMMAND localize ${loc}/map ${loc_args} --queries ${loc}/queries.txt
                     --correspondences nearest --output ${loc}/r7.txt)
rcm_cli_test(localize_bad_pose_refinement nonzero "--pose-refinement"
             COMMAND localize ${loc}/map ${loc_args} --queries ${loc}/queries.txt
                     --pose-refinement bundle --output ${loc}/r8.txt)
rcm_cli_test(localize_bad_refinement_max_error 1 "rcm: error: .*max_error must be > 0, got -1"
             COMMAND localize ${loc}/map ${loc_args} --queries ${loc}/queries.txt
                     --refinement-max-error -1 --output ${loc}/r9.txt)
rcm_cli_test(eval_localize_missing 1 "rcm: error: .*results file .*no_results\\.txt does not exist"
             COMMAND eval localize ${loc}/no_results.txt ${loc}/queries.txt)
rcm_cli_test(eval_localize_bad_line 1
             "rcm: error: .*results_bad\\.txt line 1: expected NAME QW QX QY QZ TX TY TZ, got 7 fields"
             COMMAND eval localize ${loc}/results_bad.txt ${loc}/queries.txt)
