#!/usr/bin/env bash
# Builds the libFuzzer targets (fuzz/) with clang, ASan and UBSan in
# build-asan/ and runs each for SECONDS (default 30) from seed corpora made
# from real files, keeping the corpora in build-asan/corpus/. Prints each
# target's executions, coverage and crashes; exits non-zero when one crashes
# (its input is left in build-asan/crashes/).
#   bash scripts/fuzz.sh [SECONDS] [TARGET...]
# RCM_FUZZ_RUNS=N also stops a target after N executions (docs/robustness.md:
# RCM_FUZZ_RUNS=1000000 bash scripts/fuzz.sh 600).
set -euo pipefail
cd "$(dirname "$0")/.."
seconds="${1:-30}"
shift || true
targets=("$@")
[ ${#targets[@]} -gt 0 ] || targets=(safetensors checkpoint pose_pairs homography_file match_file cameras_txt query_list)
shared="${RCM_SHARED_DIR:-../shared}"
build=build-asan
bash scripts/build_asan.sh $(printf 'fuzz_%s ' "${targets[@]}")
python3 fuzz/make_seeds.py "$build/seeds" "$shared"
mkdir -p "$build/crashes"
export ASAN_OPTIONS="detect_leaks=0:allocator_may_return_null=1"
export UBSAN_OPTIONS="halt_on_error=1:print_stacktrace=1"
failed=0
printf '%-16s %10s %8s %8s %s\n' target executions cov features result
for t in "${targets[@]}"; do
  corpus="$build/corpus/$t"
  mkdir -p "$corpus"
  dict=()
  case "$t" in safetensors|checkpoint) dict=(-dict=fuzz/safetensors.dict) ;; esac
  log="$build/fuzz_$t.log"
  set +e
  runs=()
  [ -n "${RCM_FUZZ_RUNS:-}" ] && runs=(-runs="$RCM_FUZZ_RUNS")
  start=$(date +%s)
  "$build/fuzz/fuzz_$t" "$corpus" "$build/seeds/$t" "${dict[@]}" "${runs[@]}" -max_total_time="$seconds" \
    -max_len=65536 -rss_limit_mb=4096 -artifact_prefix="$build/crashes/${t}_" -print_final_stats=1 \
    > "$log" 2>&1
  rc=$?
  set -e
  execs=$(grep -oE 'stat::number_of_executed_units: *[0-9]+' "$log" | grep -oE '[0-9]+$' || echo "?")
  last=$(grep -E '^#[0-9]+' "$log" | tail -1)
  cov=$(echo "$last" | grep -oE 'cov: [0-9]+' | grep -oE '[0-9]+' || echo "?")
  ft=$(echo "$last" | grep -oE 'ft: [0-9]+' | grep -oE '[0-9]+' || echo "?")
  result="ok in $(( $(date +%s) - start )) s"
  if [ $rc -ne 0 ]; then result="CRASH (see $log)"; failed=1; fi
  printf '%-16s %10s %8s %8s %s\n' "$t" "$execs" "$cov" "$ft" "$result"
done
exit $failed
