#!/usr/bin/env bash
# The tests under AddressSanitizer and UndefinedBehaviorSanitizer (issue 12),
# in build-asan/ (clang): by default the I/O, training pack, geometry, matching, sfm and
# serve (HTTP) suites, which CI runs next to the normal build within its
# time budget; pass
# a ctest regex for others ("." for all, "^(model|train|eval|tools)/" for the
# rest; docs/robustness.md reports both).
#   bash scripts/sanitize_tests.sh [CTEST_REGEX]
set -euo pipefail
cd "$(dirname "$0")/.."
regex="${1:-^(io|packs|geometry|matching|sfm|serve)/}"
exclude='^$'  # nothing, unless the default set (below)
targets=$(grep -ohE 'rcm_add_test\((io|packs|geometry|matching|sfm|serve|model|train|eval) [a-z_]+' src/rcm/*/CMakeLists.txt |
  awk '{sub(/rcm_add_test\(/, "", $1); print $1 "_" $2 "_test"}')
if [ "$regex" = "^(io|packs|geometry|matching|sfm|serve)/" ]; then
  targets=$(echo "$targets" | grep -E "^(io|packs|geometry|matching|sfm|serve)_")
  # These two start the rcm command line, which the default set does not
  # build (an ASan build of it costs CI minutes); the full set runs them.
  exclude='^serve/(browser_page|load_8_clients_60s)$'
else
  targets="$targets rcm"  # the tools/ tests run the rcm command line
fi
bash scripts/build_asan.sh $targets
# Leak checking is off: LibTorch keeps allocations for the process's lifetime.
export ASAN_OPTIONS="detect_leaks=0:allocator_may_return_null=1"
export UBSAN_OPTIONS="halt_on_error=1:print_stacktrace=1"
ctest --test-dir build-asan -R "$regex" -E "$exclude" --output-on-failure -j2 --timeout 1500
