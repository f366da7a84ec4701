# io/: file formats.
#   rcm_core:    safetensors + weight loading (LibTorch only); scripts/convert_checkpoint.py is
#                tested by convert_checkpoint_test.
#   rcm_cv:      images, match output and photo folders (OpenCV, no LibTorch).
#   rcm_learned: the training packs written from photo folders and depth pairs (both).
target_sources(rcm_core PRIVATE safetensors.cc)
rcm_add_test(io safetensors SOURCES safetensors_test.cc LIBS rcm_core)
rcm_add_test(io convert_checkpoint SOURCES convert_checkpoint_test.cc LIBS rcm_core)

# Images, match files and match pictures (OpenCV layer; rcm match / rcm eval).
if(RCM_WITH_OPENCV)
  target_sources(rcm_cv PRIVATE image.cc match_io.cc draw_matches.cc)
  rcm_add_test(io image SOURCES image_test.cc LIBS rcm_cv)
  rcm_add_test(io match_io SOURCES match_io_test.cc LIBS rcm_cv)
  rcm_add_test(io draw_matches SOURCES draw_matches_test.cc LIBS rcm_cv)
endif()

# Photo folders (rcm sfm's image lists); photo folders → photo pack and depth
# pair index → depth pack (rcm pack).
if(RCM_WITH_OPENCV)
  target_sources(rcm_cv PRIVATE photo_folder.cc)
  target_sources(rcm_learned PRIVATE photo_folder_pack.cc depth_pairs_reader.cc)
  rcm_add_test(io photo_folder SOURCES photo_folder_test.cc LIBS rcm_learned)
  rcm_add_test(io depth_pairs_reader SOURCES depth_pairs_reader_test.cc LIBS rcm_learned)
endif()
