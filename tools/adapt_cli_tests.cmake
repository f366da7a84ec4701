# Command-line tests of `rcm adapt` (included from tools/CMakeLists.txt): bad
# inputs are one clear error line, a map too thin to judge is left as it is
# with a report that says why. (A whole run trains for minutes on real photos:
# docs/localization.md has its figures, not the tests.)
set(ad ${out}/adapt)
file(REMOVE_RECURSE ${ad})
file(MAKE_DIRECTORY ${ad}/empty ${ad}/photos ${ad}/thin/sparse ${ad}/used/sparse/ ${ad}/used/adapt)
# Six images at one camera, no 3-D points in common: no judging pair.
set(thin_images "")
foreach(i RANGE 1 6)
  string(APPEND thin_images "${i} 1 0 0 0 ${i} 0 0 1 v${i}.png\n1 1 -1\n")
  file(WRITE ${ad}/photos/v${i}.png "")  # only their names are checked before training
endforeach()
foreach(map thin used)
  file(WRITE ${ad}/${map}/sparse/cameras.txt "1 PINHOLE 640 480 500 500 320 240\n")
  file(WRITE ${ad}/${map}/sparse/images.txt "${thin_images}")
  file(WRITE ${ad}/${map}/sparse/points3D.txt "")
endforeach()
rcm_cli_test(adapt_help 0 "--minutes.*--photos.*--held-share.*--force" COMMAND adapt --help)
rcm_cli_test(adapt_no_model 1 "rcm: error: .*empty holds no COLMAP text model"
             COMMAND adapt ${ad}/empty --map-images ${ad}/photos)
rcm_cli_test(adapt_map_images_needed 1
             "rcm: error: .*no map image folder given: .*thin holds no image_folder\\.json"
             COMMAND adapt ${ad}/thin)
rcm_cli_test(adapt_bad_minutes 1 "rcm: error: .*--minutes must be > 0, got 0"
             COMMAND adapt ${ad}/thin --map-images ${ad}/photos --minutes 0)
rcm_cli_test(adapt_missing_photo 1 "rcm: error: .*map image v1\\.png is not in .*empty"
             COMMAND adapt ${ad}/thin --map-images ${ad}/empty)
rcm_cli_test(adapt_earlier_run 1 "rcm: error: .*used/adapt exists \\(an earlier rcm adapt run\\); pass --force"
             COMMAND adapt ${ad}/used --map-images ${ad}/photos)
rcm_cli_test(adapt_wrong_variant 1 "rcm: error: .*holds? rcm weights, not rcm-lite"
             COMMAND adapt ${ad}/thin --map-images ${ad}/photos --method rcm-lite --force
                     --weights ${PROJECT_SOURCE_DIR}/models/rcm.safetensors)
rcm_cli_test(adapt_bad_rule nonzero "--rule: votes not in"
             COMMAND adapt ${ad}/thin --map-images ${ad}/photos --rule votes)
# Six images hold two aside, fewer than the rule localises: nothing is
# trained, the shipped weights stay, and the report says so (--force: ctest
# may run it again).
rcm_cli_test(adapt_too_few_held_images 0
             "not adapted: 2 held-aside images, the rule needs 5.*report: .*thin/adapt/report\\.json"
             FILES ${ad}/thin/adapt/report.json
             COMMAND adapt ${ad}/thin --map-images ${ad}/photos --force)
# The pairs rule: no pair shares a point with a held-aside image.
rcm_cli_test(adapt_too_few_judging_pairs 0
             "not adapted: 0 judging pairs, the rule needs 10.*report: .*thin/adapt/report\\.json"
             FILES ${ad}/thin/adapt/report.json
             COMMAND adapt ${ad}/thin --map-images ${ad}/photos --rule pairs --force)
# rcm localize MAP takes the weights rcm adapt kept there, and says so, before
# anything else (here the query list's error stops it: nothing is matched).
file(MAKE_DIRECTORY ${ad}/kept/sparse)
file(WRITE ${ad}/kept/sparse/cameras.txt "1 PINHOLE 640 480 500 500 320 240\n")
file(WRITE ${ad}/kept/sparse/images.txt "1 1 0 0 0 0 0 0 1 v1.png\n10.5 20.5 1\n")
file(WRITE ${ad}/kept/sparse/points3D.txt "1 1 2 3 0 0 0 0.5 1 0\n")
file(CREATE_LINK ${PROJECT_SOURCE_DIR}/models/rcm.safetensors
     ${ad}/kept/adapted_rcm.safetensors SYMBOLIC)
file(WRITE ${ad}/bad_queries.txt "v1.png PINHOLE 640 480 500 500 320 900\n")
rcm_cli_test(localize_uses_adapted_weights 1
             "weights: .*kept/adapted_rcm\\.safetensors \\(rcm adapt's, kept by its rule for this map; --weights overrides\\).*principal point"
             COMMAND localize ${ad}/kept --map-images ${ad}/photos --queries ${ad}/bad_queries.txt
                     --query-images ${ad}/photos --output ${ad}/r.txt)
