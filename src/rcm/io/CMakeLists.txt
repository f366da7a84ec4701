# io/: file formats.
#   rcm_core:    safetensors + weight loading (LibTorch only); scripts/convert_checkpoint.py is
#                tested by convert_checkpoint_test.
#   rcm_cv:      images and photo folders (OpenCV, no LibTorch).
# (Match files and pictures are matching/'s, the training packs packs/'s: both
# build on types of layers above this one.)
target_sources(rcm_core PRIVATE safetensors.cc)
rcm_add_test(io safetensors SOURCES safetensors_test.cc LIBS rcm_core)
rcm_add_test(io convert_checkpoint SOURCES convert_checkpoint_test.cc LIBS rcm_core)

# Images (OpenCV layer) and photo folders (rcm sfm's image lists).
if(RCM_WITH_OPENCV)
  target_sources(rcm_cv PRIVATE image.cc photo_folder.cc)
  rcm_add_test(io image SOURCES image_test.cc LIBS rcm_cv)
endif()
