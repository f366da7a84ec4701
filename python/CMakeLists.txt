# python/: `import rcm` (issue 11), a pybind11 module over the OpenCV layer
# (rcm_cv) and rcm_sfm: the matchers, the benchmarks of `rcm eval`, rcm sfm. Sits above src/ as
# tools/ does. Built when pybind11 and Python's headers are found.
pybind11_add_module(rcm_python MODULE rcm_module.cc)
set_target_properties(rcm_python PROPERTIES OUTPUT_NAME rcm)
target_link_libraries(rcm_python PRIVATE rcm_sfm)
target_compile_definitions(rcm_python PRIVATE RCM_VERSION="${PROJECT_VERSION}")
target_compile_options(rcm_python PRIVATE ${RCM_WARNINGS})

# `cmake --install build` puts the module where this Python finds it.
set(RCM_PYTHON_INSTALL_DIR "${Python_SITEARCH}" CACHE PATH "Where the rcm Python module is installed")
install(TARGETS rcm_python LIBRARY DESTINATION "${RCM_PYTHON_INSTALL_DIR}")

if(RCM_BUILD_TESTS)
  execute_process(COMMAND "${Python_EXECUTABLE}" -c "import pytest, numpy"
                  RESULT_VARIABLE have_pytest OUTPUT_QUIET ERROR_QUIET)
  if(have_pytest EQUAL 0)
    add_test(NAME python/pytest
             COMMAND "${Python_EXECUTABLE}" -m pytest -q -p no:cacheprovider
                     ${CMAKE_CURRENT_SOURCE_DIR}/tests)
    set_tests_properties(python/pytest PROPERTIES
      ENVIRONMENT "PYTHONPATH=$<TARGET_FILE_DIR:rcm_python>;RCM_CLI=$<TARGET_FILE:rcm>;${RCM_TEST_MALLOC}"
      TIMEOUT 1800)  # 155 s on a quiet machine; 900+ s beside a training run
  else()
    message(STATUS "python: pytest or numpy missing for ${Python_EXECUTABLE}; python/pytest not registered")
  endif()
endif()
