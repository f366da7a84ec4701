cmake_minimum_required(VERSION 3.20)
project(rcm VERSION 0.2.0 LANGUAGES CXX
        DESCRIPTION "RCM semi-sparse local feature matching (Lu & Du, ECCV 2024) in C++")

# rcm: a C++ implementation of RCM (Lu & Du, ECCV 2024).
# Layers, bottom to top:
#   rcm_util                      (no dependencies)
#   rcm_core   = io + model + train                   (LibTorch only; builds against CUDA LibTorch)
#   rcm_cv     = image io, OpenCV matchers, geometry, eval, viz (OpenCV, no LibTorch)
#   rcm_sfm    = COLMAP reconstruction (rcm_cv + SQLite)
#   rcm_learned = RCM and ALIKE matchers (rcm_cv + rcm_core; loaded by rcm_cv when asked for)
#   tools/     = the `rcm` command line

#   (docs/install.md: what `cmake --install` puts where, the CMake package rcm::*)

# The one version: `rcm --version`, rcm.__version__, the CMake package, the .deb
# and the libraries' SONAME (major.minor before 1.0) all read PROJECT_VERSION.
set(RCM_SOVERSION ${PROJECT_VERSION_MAJOR}.${PROJECT_VERSION_MINOR})
include(GNUInstallDirs)

set(CMAKE_CXX_STANDARD 17)
set(CMAKE_CXX_STANDARD_REQUIRED ON)
set(CMAKE_POSITION_INDEPENDENT_CODE ON)
if(NOT CMAKE_BUILD_TYPE)
  set(CMAKE_BUILD_TYPE Release CACHE STRING "Build type" FORCE)
endif()

option(RCM_WITH_OPENCV "Build the OpenCV layer (image io, geometry, eval) and the CLI" ON)
option(RCM_BUILD_TESTS "Build the GoogleTest suites" ON)
option(RCM_BUILD_BENCHMARKS "Build the Google Benchmark programs" ON)
option(RCM_WITH_PYTHON "Build the Python module (python/; needs pybind11-dev and python3-dev)" ON)

# Sanitizers and fuzzing (issue 12), each in its own build folder:
#   cmake -S . -B build-asan -DCMAKE_CXX_COMPILER=clang++ -DRCM_SANITIZE=ON -DRCM_FUZZ=ON
option(RCM_SANITIZE "Build everything with AddressSanitizer and UndefinedBehaviorSanitizer" OFF)
option(RCM_FUZZ "Build the libFuzzer targets of fuzz/ (clang; implies RCM_SANITIZE)" OFF)
if(RCM_SANITIZE OR RCM_FUZZ)
  # vptr checks misfire across LibTorch's uninstrumented shared libraries.
  add_compile_options(-fsanitize=address,undefined -fno-sanitize=vptr -fno-omit-frame-pointer -g)
  add_link_options(-fsanitize=address,undefined -fno-sanitize=vptr)
endif()
if(RCM_FUZZ)
  if(NOT CMAKE_CXX_COMPILER_ID MATCHES "Clang")
    message(FATAL_ERROR "RCM_FUZZ needs clang (libFuzzer): -DCMAKE_CXX_COMPILER=clang++")
  endif()
  add_compile_options(-fsanitize=fuzzer-no-link)
endif()

find_program(CCACHE_PROGRAM ccache)
if(CCACHE_PROGRAM)
  set(CMAKE_CXX_COMPILER_LAUNCHER "${CCACHE_PROGRAM}")
endif()

find_package(Torch REQUIRED)
if(RCM_WITH_OPENCV)
  find_package(OpenCV REQUIRED COMPONENTS core imgproc imgcodecs features2d calib3d video)
endif()
find_package(CLI11 REQUIRED)  # header-only; the tools and benchmarks
find_package(nlohmann_json REQUIRED)
find_package(Threads REQUIRED)
# OpenMP: at::parallel_for is inline and runs serially unless the calling
# translation unit is built with OpenMP (LibTorch here uses the OpenMP
# backend). Without it everything works, attention just runs on one thread.
find_package(OpenMP COMPONENTS CXX)

if(RCM_BUILD_TESTS)
  enable_testing()
  find_package(GTest REQUIRED)
  include(GoogleTest)
endif()

set(RCM_WARNINGS -Wall -Wextra)
# Tests run with the allocator setting of the executables (see
# src/rcm/util/malloc_tuning.h): freed tensors are reused instead of refaulted.
set(RCM_TEST_MALLOC "GLIBC_TUNABLES=glibc.malloc.mmap_max=0:glibc.malloc.trim_threshold=1073741824")

# rcm_add_test(module name SOURCES... LIBS...): a GoogleTest executable named
# module_name_test; its tests are registered as module/name_test.<Suite>.<Test>.
function(rcm_add_test module name)
  cmake_parse_arguments(ARG "" "" "SOURCES;LIBS" ${ARGN})
  if(NOT RCM_BUILD_TESTS)
    return()
  endif()
  set(target ${module}_${name}_test)
  add_executable(${target} ${ARG_SOURCES})
  target_link_libraries(${target} PRIVATE ${ARG_LIBS} GTest::gtest GTest::gtest_main)
  target_compile_options(${target} PRIVATE ${RCM_WARNINGS})
  # rcm_cv opens rcm_learned at run time for RCM and ALIKE (matching/learned_matchers.h).
  if(TARGET rcm_learned)
    add_dependencies(${target} rcm_learned)
  endif()
  gtest_discover_tests(${target} TEST_PREFIX "${module}/${name}_test." DISCOVERY_TIMEOUT 120
                       PROPERTIES ENVIRONMENT "RCM_SOURCE_DIR=${PROJECT_SOURCE_DIR};${RCM_TEST_MALLOC}")
endfunction()

add_subdirectory(src/rcm)
add_subdirectory(tools)  # without OpenCV: `rcm train` and `rcm ceiling` only
if(RCM_WITH_PYTHON AND RCM_WITH_OPENCV)
  # Debian's interpreter (with python3-numpy and python3-pytest) unless told
  # otherwise: a pyenv python3 first on PATH has neither.
  if(NOT DEFINED Python_EXECUTABLE AND EXISTS /usr/bin/python3)
    set(Python_EXECUTABLE /usr/bin/python3)
  endif()
  set(PYBIND11_FINDPYTHON ON)
  find_package(Python COMPONENTS Interpreter Development.Module)
  find_package(pybind11 CONFIG QUIET)
  if(Python_FOUND AND pybind11_FOUND)
    add_subdirectory(python)
  else()
    message(STATUS "python: pybind11 or Python's headers not found; no `import rcm` (apt install pybind11-dev python3-dev)")
  endif()
endif()
if(RCM_FUZZ)
  add_subdirectory(fuzz)
endif()
include(cmake/install.cmake)  # models, the CMake package, pkg-config, CPack's .deb
if(RCM_BUILD_BENCHMARKS)
  find_package(benchmark QUIET)
  if(benchmark_FOUND)
    add_subdirectory(bench)
  endif()
endif()
# rcm installed, moved, used by examples/cpp, and packaged as a .deb
# (scripts/check_install.sh; issue 49).
if(RCM_BUILD_TESTS AND RCM_WITH_OPENCV AND TARGET rcm_python AND NOT (RCM_SANITIZE OR RCM_FUZZ)
   AND EXISTS ${PROJECT_SOURCE_DIR}/models/rcm.safetensors)
  add_test(NAME install/check_install
           COMMAND bash ${PROJECT_SOURCE_DIR}/scripts/check_install.sh ${CMAKE_BINARY_DIR}
                   ${CMAKE_BINARY_DIR}/install_check)
  set_tests_properties(install/check_install PROPERTIES TIMEOUT 1200)
endif()
