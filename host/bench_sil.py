"""Speed of the lockstep SIL: ``build/venv/bin/python -m host.bench_sil [--scenario NAME] [--repeat N]``.

Runs a scenario several times with the full stack (plant, both python-can
``virtual`` buses, the firmware library, the trace writer) and prints:

- the speed ratio (simulated time / wall time), best and median of the runs
  (other load on the machine only ever adds time, so the best is the cost of
  the code and the median what to expect);
- the cost per 1 ms tick split into plant (arm + drive logic), bus (every
  python-can ``send``/``recv`` on both sides), firmware (ctypes calls into
  the library: rx_push, tick, tx_pop, status, and the frame objects of the
  board's frames), the trace writer (python-can's CanutilsLogWriter) and the
  rest (loop, recording), from separately timed runs (the timers add about
  1 us per tick);
- the median ratio against the target (:data:`TARGET_RATIO`, 10x real time: "PASS" or "below
  target"); the exit status stays 0 either way (a loaded machine is not a failure of the code).
"""

from __future__ import annotations

import argparse
import os
import platform
import statistics
import sys
import tempfile
from pathlib import Path

from host import scenario as S
from host.lockstep import run_lockstep
from host.sil_lib import SilLib, SilLibraryError

#: Speed target of the lockstep SIL: simulated time over wall time (docs/sil.md).
TARGET_RATIO = 10.0


def target_line(ratios: list[float], target: float = TARGET_RATIO) -> str:
    """The verdict line: the median ratio against ``target`` (PASS / below target), never a failure."""
    med, best = statistics.median(ratios), max(ratios)
    if med >= target:
        verdict = "PASS"
    elif best >= target:
        verdict = f"below target (the best run reached {best:.1f}x: other load on the machine?)"
    else:
        verdict = "below target"
    return f"  target {target:g}x real time: median {med:.1f}x = {med / target:.2f} of the target: {verdict}"


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--scenario", default="tuned-90-plus")
    ap.add_argument("--variant", choices=("float", "fixed"), default="float")
    ap.add_argument("--repeat", type=int, default=5)
    ap.add_argument("--duration", type=float, default=4.0, help="simulated seconds per run (default 4)")
    ap.add_argument("--no-trace", action="store_true", help="without the trace writer")
    a = ap.parse_args(argv)
    try:
        lib = SilLib(a.variant)
        scn = S.load(a.scenario, [f"run.duration_s={a.duration}"], firmware_names=lib.param_names())
    except (SilLibraryError, S.ScenarioError) as e:
        print(f"bench_sil: error: {e}", file=sys.stderr)
        return 2
    tmp = Path(tempfile.mkdtemp(prefix="bench-sil-"))
    trace = None if a.no_trace else tmp / "trace.log"
    ratios, per_tick = [], []
    splits: list[dict[str, float]] = []
    for _ in range(a.repeat):
        r = run_lockstep(scn, a.variant, trace_path=trace, lib=lib)
        ratios.append(r.speed_ratio)
        per_tick.append(r.wall_s / r.t_s.size * 1e6)
        rp = run_lockstep(scn, a.variant, trace_path=trace, lib=lib, profile=True)
        n = rp.t_s.size
        splits.append({k: v / n * 1e6 for k, v in rp.timing_s.items() if k != "ticks"})
    if trace is not None and trace.exists():
        trace.unlink()
    tmp.rmdir()
    best = min(splits, key=lambda d: d["wall_s"])
    med = sorted(splits, key=lambda d: d["wall_s"])[len(splits) // 2]
    print(
        f"lockstep SIL speed: {scn.name} ({r.variant}), {a.duration:g} s simulated x {a.repeat} runs"
        f"{' (no trace)' if a.no_trace else ''}"
    )
    print(
        f"  machine: {platform.machine()}, {os.cpu_count()} cores, {platform.system()} {platform.release()}, "
        f"Python {platform.python_version()}; load average {os.getloadavg()[0]:.2f}"
    )
    print(
        f"  speed ratio (simulated / wall): best {max(ratios):.1f}x, median {statistics.median(ratios):.1f}x "
        f"(per tick: best {min(per_tick):.1f} us, median {statistics.median(per_tick):.1f} us)"
    )
    print(target_line(ratios))
    print("  cost per 1 ms tick [us]      best    median")
    for key, label in (
        ("plant_s", "plant (arm + drives)"),
        ("bus_s", "bus (python-can)"),
        ("firmware_s", "firmware (ctypes)"),
        ("trace_s", "trace writer"),
        ("other_s", "loop and recording"),
        ("wall_s", "total (timed run)"),
    ):
        print(f"    {label:<24} {best[key]:7.1f}  {med[key]:7.1f}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
