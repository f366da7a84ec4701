# sfm/: photos to a COLMAP reconstruction (rcm sfm) and its evaluation against
# ground-truth cameras (rcm eval sfm). The top layer: above rcm_cv (matchers,
# image io, eval's progress), with SQLite for COLMAP's database and COLMAP's
# command line at run time.
find_package(SQLite3 REQUIRED)
rcm_add_library(rcm_sfm)
target_sources(rcm_sfm PRIVATE image_pairs.cc tracks.cc colmap_database.cc colmap_model.cc
                    colmap_runner.cc exif.cc sfm_evaluation.cc pair_matching.cc
                    sfm_shards.cc colmap_stages.cc reconstruction.cc hloc_export.cc image_folder.cc)
target_link_libraries(rcm_sfm PUBLIC rcm_cv SQLite::SQLite3)
# hloc's features.h5 / matches.h5 (rcm match --pairs --hloc): Debian's libhdf5-dev.
# pkg-config, not FindHDF5: that one needs the C language enabled.
find_package(PkgConfig REQUIRED)
pkg_check_modules(RCM_HDF5 IMPORTED_TARGET hdf5)
if(RCM_HDF5_FOUND)
  target_link_libraries(rcm_sfm PRIVATE PkgConfig::RCM_HDF5)
  set_source_files_properties(hloc_export.cc PROPERTIES COMPILE_DEFINITIONS RCM_WITH_HDF5=1)
else()
  message(STATUS "sfm: HDF5 not found; rcm match --pairs --hloc will say so (apt install libhdf5-dev)")
endif()

rcm_add_test(sfm image_pairs SOURCES image_pairs_test.cc LIBS rcm_sfm)
rcm_add_test(sfm image_folder SOURCES image_folder_test.cc LIBS rcm_sfm)
rcm_add_test(sfm tracks SOURCES tracks_test.cc LIBS rcm_sfm)
rcm_add_test(sfm colmap_database SOURCES colmap_database_test.cc LIBS rcm_sfm)
rcm_add_test(sfm sfm_evaluation SOURCES sfm_evaluation_test.cc LIBS rcm_sfm)
rcm_add_test(sfm pair_matching SOURCES pair_matching_test.cc LIBS rcm_sfm)
rcm_add_test(sfm sfm_shards SOURCES sfm_shards_test.cc LIBS rcm_sfm)
rcm_add_test(sfm reconstruction SOURCES reconstruction_test.cc LIBS rcm_sfm)
