#!/usr/bin/env bash
# Flake check: run the pytest part of CI N times in a row, in a fresh clone of HEAD, beside a CPU load
# generator of LOAD busy processes (2 on this 2-core kind of machine = a fully loaded VM). Every run must be
# green; a heavier LOAD must still give a clear, attributable result (failures are listed with their tests).
#   usage: tests/flake/flake_check.sh [N=10] [LOAD=2] [WORK=build/flake]
#   make test-flake N=10 LOAD=2 [FLAKE_TESTS="tests/python/test_hil_bench.py ..."]
# FLAKE_TESTS (environment): run only these pytest files / node ids each time (default: the whole suite,
# `make test-python`); e.g. the tests that touch a wall clock (FLAKE_TESTS=realtime picks them).
# Prints one line per run and a summary "flake: K of N runs green under LOAD busy processes".
set -uo pipefail
N=${1:-10}
LOAD=${2:-2}
WORK=${3:-build/flake}
case "$N$LOAD" in *[!0-9]*) echo "flake_check: N and LOAD must be counts (got N=$N LOAD=$LOAD)" >&2; exit 2;; esac
repo=$(git rev-parse --show-toplevel)
head=$(git -C "$repo" rev-parse --short HEAD)
mkdir -p "$WORK"
WORK=$(cd "$WORK" && pwd)
clone="$WORK/clone-$head"
if [ ! -d "$clone" ]; then
  git clone -q --no-hardlinks "$repo" "$clone" || exit 2
fi
cd "$clone" || exit 2
echo "flake_check: $N runs of ${FLAKE_TESTS:-the pytest suite} on $head in $clone, beside $LOAD busy processes"
# set-up and builds once (not timed against the load): the venv, Unity, the host ports the tests use
make -s setup >"$WORK/setup.log" 2>&1 || { echo "flake_check: make setup failed (see $WORK/setup.log)"; exit 2; }
pids=()
stop_load() { for p in "${pids[@]}"; do kill "$p" 2>/dev/null; done; wait 2>/dev/null; }
trap stop_load EXIT
for _ in $(seq 1 "$LOAD"); do
  ( while :; do :; done ) &
  pids+=($!)
done
green=0
for i in $(seq 1 "$N"); do
  log="$WORK/run-$head-$i.log"
  t0=$(date +%s)
  if [ -z "${FLAKE_TESTS:-}" ]; then
    make test-python >"$log" 2>&1
  else
    sel=$FLAKE_TESTS
    [ "$sel" = realtime ] && sel="tests/python/test_hil_bench.py tests/python/test_sil_realtime.py \
      tests/python/test_hil_plant_in_loop.py tests/python/test_hil_monitor.py tests/python/test_trace_monitor.py \
      tests/python/test_stm32_spsc.py tests/python/test_stm32_qemu.py"
    # shellcheck disable=SC2086  (a list of test paths)
    make -s ports-host >/dev/null 2>&1; build/venv/bin/python -m pytest $sel -q -p no:cacheprovider >"$log" 2>&1
  fi
  rc=$?
  t1=$(date +%s)
  summary=$(grep -E '^[0-9]+ (passed|failed)|[0-9]+ passed' "$log" | tail -n 1)
  load=$(cut -d' ' -f1-3 /proc/loadavg)
  if [ "$rc" -eq 0 ]; then green=$((green + 1)); verdict=green; else verdict=RED; fi
  echo "run $i/$N: $verdict in $((t1 - t0)) s, load average $load: $summary"
  if [ "$rc" -ne 0 ]; then grep -E '^(FAILED|ERROR) ' "$log" | sed 's/^/    /'; fi
  grep -ohE '\[real time\][^"]*' "$log" | sort -u | head -n 4 | sed 's/^/    /'
done
echo "flake: $green of $N runs green under $LOAD busy processes (HEAD $head; logs in $WORK)"
[ "$green" -eq "$N" ]
