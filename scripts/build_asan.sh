#!/usr/bin/env bash
# Configures build-asan/ (clang, AddressSanitizer + UndefinedBehaviorSanitizer,
# libFuzzer instrumentation) and builds the given targets in it; shared by
# scripts/fuzz.sh and scripts/sanitize_tests.sh.
#   bash scripts/build_asan.sh TARGET...       (RCM_BUILD_JOBS=1: one compile at a time)
set -euo pipefail
cd "$(dirname "$0")/.."
build=build-asan
mkdir -p "$build"
# OpenMP off: clang's libomp beside LibTorch's libgomp is two OpenMP runtimes
# in one process (attention then runs on one thread in this build).
cmake -S . -B "$build" -DCMAKE_BUILD_TYPE=RelWithDebInfo -DCMAKE_CXX_COMPILER=clang++ \
  -DRCM_SANITIZE=ON -DRCM_FUZZ=ON -DRCM_BUILD_BENCHMARKS=OFF -DRCM_WITH_PYTHON=OFF \
  -DCMAKE_DISABLE_FIND_PACKAGE_OpenMP=ON > "$build/configure.log" 2>&1 || { tail -20 "$build/configure.log"; exit 1; }
cmake --build "$build" -j"${RCM_BUILD_JOBS:-2}" --target "$@" > "$build/build.log" 2>&1 ||
  { grep -E "error" "$build/build.log" | head -20; echo "build_asan: see $build/build.log" >&2; exit 1; }
