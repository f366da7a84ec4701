# python/: `import rcm` (issue 11), a pybind11 module over the OpenCV layer
# (rcm_cv) and rcm_sfm: the matchers, the benchmarks of `rcm eval`, rcm sfm. Sits above src/ as
# tools/ does. Built when pybind11 and Python's headers are found.
# The package rcm/ (build/python/rcm): the extension rcm._rcm and the Python
# files beside it (the Dask driver rcm.distributed, `python3 -m rcm`).
pybind11_add_module(rcm_python MODULE rcm_module.cc matcher_binding.cc localize_binding.cc
                    sfm_binding.cc adapt_binding.cc)
set_target_properties(rcm_python PROPERTIES OUTPUT_NAME _rcm
                      LIBRARY_OUTPUT_DIRECTORY "${CMAKE_CURRENT_BINARY_DIR}/rcm")
target_link_libraries(rcm_python PRIVATE rcm_localization rcm_adapt rcm_core)  # rcm_core: the kernel-cache setting
add_dependencies(rcm_python rcm_learned)  # opened by rcm_cv for RCM and ALIKE
target_include_directories(rcm_python PRIVATE ${PROJECT_SOURCE_DIR})  # python/binding_util.h
target_compile_definitions(rcm_python PRIVATE RCM_VERSION="${PROJECT_VERSION}")
target_compile_options(rcm_python PRIVATE ${RCM_WARNINGS})
set(RCM_PYTHON_FILES __init__.py __main__.py distributed.py)
foreach(f IN LISTS RCM_PYTHON_FILES)
  configure_file(rcm/${f} "${CMAKE_CURRENT_BINARY_DIR}/rcm/${f}" COPYONLY)
endforeach()

# Installed where Debian's python3 looks for packages of the prefix:
# P/lib/python3.X/dist-packages/rcm (/usr/local/lib/python3.11/dist-packages for
# /usr/local; component python), and, for the .deb (prefix /usr),
# lib/python3/dist-packages (component python_debian, which only CPack
# installs). Same depth below lib/, so one relative RPATH finds librcm_*.so.
if(EXISTS /usr/lib/python3/dist-packages)
  set(RCM_PYTHON_SITE_NAME dist-packages)  # Debian's python3
else()
  set(RCM_PYTHON_SITE_NAME site-packages)
endif()
set(RCM_PYTHON_INSTALL_SUBDIR
    "${CMAKE_INSTALL_LIBDIR}/python${Python_VERSION_MAJOR}.${Python_VERSION_MINOR}/${RCM_PYTHON_SITE_NAME}"
    CACHE STRING "Where `cmake --install` puts the rcm Python package, relative to the prefix")
set(RCM_PYTHON_DEBIAN_DIR "${CMAKE_INSTALL_LIBDIR}/python3/dist-packages")
file(RELATIVE_PATH RCM_LIBDIR_FROM_PYTHON ${CMAKE_INSTALL_FULL_LIBDIR}/python3/dist-packages/rcm
     ${CMAKE_INSTALL_FULL_LIBDIR})
set_target_properties(rcm_python PROPERTIES INSTALL_RPATH "$ORIGIN/${RCM_LIBDIR_FROM_PYTHON}")
list(TRANSFORM RCM_PYTHON_FILES PREPEND rcm/)
install(TARGETS rcm_python LIBRARY DESTINATION "${RCM_PYTHON_INSTALL_SUBDIR}/rcm" COMPONENT python)
install(FILES ${RCM_PYTHON_FILES} DESTINATION "${RCM_PYTHON_INSTALL_SUBDIR}/rcm" COMPONENT python)
install(TARGETS rcm_python LIBRARY DESTINATION "${RCM_PYTHON_DEBIAN_DIR}/rcm"
        COMPONENT python_debian EXCLUDE_FROM_ALL)
install(FILES ${RCM_PYTHON_FILES} DESTINATION "${RCM_PYTHON_DEBIAN_DIR}/rcm"
        COMPONENT python_debian EXCLUDE_FROM_ALL)
set(RCM_PYTHON_COMPONENTS ON PARENT_SCOPE)  # cmake/install.cmake: the .deb's components

if(RCM_BUILD_TESTS)
  execute_process(COMMAND "${Python_EXECUTABLE}" -c "import pytest, numpy"
                  RESULT_VARIABLE have_pytest OUTPUT_QUIET ERROR_QUIET)
  if(have_pytest EQUAL 0)
    add_test(NAME python/pytest
             COMMAND "${Python_EXECUTABLE}" -m pytest -q -p no:cacheprovider
                     --ignore=${CMAKE_CURRENT_SOURCE_DIR}/tests/test_distributed.py
                     ${CMAKE_CURRENT_SOURCE_DIR}/tests)
    set_tests_properties(python/pytest PROPERTIES
      ENVIRONMENT "PYTHONPATH=${CMAKE_CURRENT_BINARY_DIR};RCM_CLI=$<TARGET_FILE:rcm>;${RCM_TEST_MALLOC}"
      TIMEOUT 1800)  # 155 s on a quiet machine; 900+ s beside a training run
    # rcm sfm on a Dask cluster of this machine (issue 19): its own scheduler
    # and worker processes; skips without python3-distributed.
    add_test(NAME python/distributed
             COMMAND "${Python_EXECUTABLE}" -m pytest -q -p no:cacheprovider -rs
                     ${CMAKE_CURRENT_SOURCE_DIR}/tests/test_distributed.py)
    set_tests_properties(python/distributed PROPERTIES
      ENVIRONMENT "PYTHONPATH=${CMAKE_CURRENT_BINARY_DIR};RCM_CLI=$<TARGET_FILE:rcm>"
      TIMEOUT 1800)
  else()
    message(STATUS "python: pytest or numpy missing for ${Python_EXECUTABLE}; python/pytest not registered")
  endif()
endif()
