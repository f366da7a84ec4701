# io/: file formats.
#   rcm_core: safetensors + weight loading (LibTorch only); scripts/convert_checkpoint.py is
#             tested by convert_checkpoint_test.
#   rcm_cv:   images and match output (OpenCV layer), in the block below.
target_sources(rcm_core PRIVATE safetensors.cc)
rcm_add_test(io safetensors SOURCES safetensors_test.cc LIBS rcm_core)
rcm_add_test(io convert_checkpoint SOURCES convert_checkpoint_test.cc LIBS rcm_core)
