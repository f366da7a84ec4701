# model/: the RCM network, one file per part of the spec.
# config.cc: the option enums and their names, which rcm_cv needs too without LibTorch.
target_sources(rcm_config PRIVATE config.cc)
target_sources(rcm_core PRIVATE layers.cc extractor.cc attention.cc assignment.cc fine.cc
                                rcm_model.cc model_metadata.cc extractor_base.cc kernel_cache.cc
                                alike.cc bfloat16.cc exp_rows.cc cpu_matmul.cc)
target_link_libraries(rcm_core PRIVATE ${CMAKE_DL_LIBS})  # kernel_cache.cc: dlsym
rcm_add_test(model parity SOURCES parity_test.cc LIBS rcm_core)
rcm_add_test(model extractor_base SOURCES extractor_base_test.cc LIBS rcm_core)
rcm_add_test(model layers SOURCES layers_test.cc LIBS rcm_core)
rcm_add_test(model exp_rows SOURCES exp_rows_test.cc LIBS rcm_core)
rcm_add_test(model cpu_matmul SOURCES cpu_matmul_test.cc LIBS rcm_core)
rcm_add_test(model kernel_cache SOURCES kernel_cache_test.cc LIBS rcm_core)
rcm_add_test(model rcm_model SOURCES rcm_model_test.cc LIBS rcm_core)
rcm_add_test(model alike SOURCES alike_test.cc LIBS rcm_core)
rcm_add_test(model model_metadata SOURCES model_metadata_test.cc LIBS rcm_core)
# layers.cc spreads attention blocks over LibTorch's threads with at::parallel_for,
# which is only parallel in a translation unit compiled with OpenMP.
if(OpenMP_CXX_FOUND)
  set_source_files_properties(layers.cc TARGET_DIRECTORY rcm_core PROPERTIES COMPILE_OPTIONS
                              "${OpenMP_CXX_FLAGS}")
  target_link_libraries(rcm_core PRIVATE ${OpenMP_CXX_LIBRARIES})
else()
  message(WARNING "OpenMP not found: attention blocks will run on one thread")
endif()
# cpu_matmul.cc calls oneDNN directly where its headers are installed
# (Debian's libdnnl-dev: the oneDNN that LibTorch itself runs on); otherwise
# the attention's products go through torch::mm_out.
find_path(RCM_DNNL_INCLUDE_DIR oneapi/dnnl/dnnl.hpp)
find_library(RCM_DNNL_LIBRARY NAMES dnnl)
if(RCM_DNNL_INCLUDE_DIR AND RCM_DNNL_LIBRARY)
  set_property(SOURCE cpu_matmul.cc TARGET_DIRECTORY rcm_core APPEND PROPERTY COMPILE_DEFINITIONS
               RCM_WITH_DNNL)
  target_include_directories(rcm_core PRIVATE ${RCM_DNNL_INCLUDE_DIR})
  target_link_libraries(rcm_core PRIVATE ${RCM_DNNL_LIBRARY})
  message(STATUS "oneDNN for the attention's CPU products: ${RCM_DNNL_LIBRARY}")
else()
  message(STATUS "oneDNN headers not found (libdnnl-dev): attention products via torch::mm")
endif()
