# sfm/: photos to a COLMAP reconstruction (rcm sfm) and its evaluation against
# ground-truth cameras (rcm eval sfm). The top layer: above rcm_cv (matchers,
# image io, eval's progress), with SQLite for COLMAP's database and COLMAP's
# command line at run time.
find_package(SQLite3 REQUIRED)
rcm_add_library(rcm_sfm)
target_sources(rcm_sfm PRIVATE image_pairs.cc tracks.cc colmap_database.cc colmap_model.cc
                    colmap_runner.cc exif.cc sfm_evaluation.cc pair_matching.cc
                    sfm_shards.cc reconstruction.cc)
target_link_libraries(rcm_sfm PUBLIC rcm_cv SQLite::SQLite3)

rcm_add_test(sfm image_pairs SOURCES image_pairs_test.cc LIBS rcm_sfm)
rcm_add_test(sfm tracks SOURCES tracks_test.cc LIBS rcm_sfm)
rcm_add_test(sfm colmap_database SOURCES colmap_database_test.cc LIBS rcm_sfm)
rcm_add_test(sfm sfm_evaluation SOURCES sfm_evaluation_test.cc LIBS rcm_sfm)
rcm_add_test(sfm pair_matching SOURCES pair_matching_test.cc LIBS rcm_sfm)
rcm_add_test(sfm sfm_shards SOURCES sfm_shards_test.cc LIBS rcm_sfm)
rcm_add_test(sfm reconstruction SOURCES reconstruction_test.cc LIBS rcm_sfm)
