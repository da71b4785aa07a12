#!/usr/bin/env bash
# Run libFuzzer harnesses and print the executions of each.
#   tests/fuzz/run_fuzz.sh <fuzz dir> <libFuzzer options...> -- <harness binaries...>
# Binary <dir>/bin/<harness>_<variant> (variant float or fixed; a harness that
# does not depend on the variant, e.g. fuzz_slcan, is just <dir>/bin/<harness>)
# reads the committed seeds from tests/fuzz/corpus/<harness>/ and writes new
# corpus entries to <fuzz dir>/corpus/<binary>/, crash files to
# <fuzz dir>/artifacts/<binary>/ and its log to <fuzz dir>/logs/.
# FUZZ_JOBS=n runs n harnesses at a time (default 1). Exit status 1 if any
# harness crashed, leaked, timed out or violated an invariant.
set -u
dir=$1; shift
opts=()
while [ $# -gt 0 ] && [ "$1" != "--" ]; do opts+=("$1"); shift; done
shift || true
jobs=${FUZZ_JOBS:-1}
declare -A max_len=([fuzz_proto]=64 [fuzz_app]=256 [fuzz_slcan]=512)

run_one() { # bin -> writes <dir>/logs/<name>.{log,rc,secs}
  local bin=$1 name harness corpus art log t0 t1
  name=$(basename "$bin"); harness=${name%_float}; harness=${harness%_fixed}
  corpus="$dir/corpus/$name"; art="$dir/artifacts/$name/"; log="$dir/logs/$name.log"
  mkdir -p "$corpus" "$art" "$dir/logs"
  t0=$(date +%s.%N)
  "$bin" "${opts[@]}" -max_len="${max_len[$harness]:-4096}" -timeout=10 -print_final_stats=1 \
    -artifact_prefix="$art" "$corpus" "tests/fuzz/corpus/$harness" > "$log" 2>&1
  echo $? > "$dir/logs/$name.rc"
  t1=$(date +%s.%N)
  awk -v a="$t0" -v b="$t1" 'BEGIN { printf "%.1f\n", b - a }' > "$dir/logs/$name.secs"
}

running=0
for bin in "$@"; do
  run_one "$bin" &
  running=$((running + 1))
  if [ "$running" -ge "$jobs" ]; then wait -n; running=$((running - 1)); fi
done
wait

rc=0
printf '%-18s %12s %8s %10s  %s\n' harness executions seconds exec/s result
for bin in "$@"; do
  name=$(basename "$bin"); log="$dir/logs/$name.log"; art="$dir/artifacts/$name/"
  st=$(cat "$dir/logs/$name.rc"); secs=$(cat "$dir/logs/$name.secs")
  execs=$(grep -oE 'stat::number_of_executed_units: [0-9]+' "$log" | tail -n 1 | grep -oE '[0-9]+$')
  rate=$(awk -v n="${execs:-0}" -v s="$secs" 'BEGIN { printf "%.0f", (s > 0 ? n / s : 0) }')
  if [ "$st" -eq 0 ]; then res=ok; else res="FAILED (exit $st)"; rc=1; fi
  printf '%-18s %12s %8s %10s  %s\n' "$name" "${execs:-?}" "$secs" "$rate" "$res"
  if [ "$st" -ne 0 ]; then
    grep -E 'invariant violated|runtime error|ERROR: |SUMMARY: ' "$log" | head -n 8 | sed 's/^/    /'
    ls "$art" 2>/dev/null | sed "s|^|    artifact: $art|"
    echo "    log: $log   (reproduce: $bin <artifact>)"
  fi
done
exit $rc
