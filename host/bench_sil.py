"""Speed of the lockstep SIL: ``build/venv/bin/python -m host.bench_sil [--scenario NAME] [--repeat N] [--json F]``.

Runs a scenario several times with the full stack (the pymunk plant, every frame a python-can
``Message`` through the lockstep's python-can bus, the firmware library, the trace writer) and prints:

- the speed ratio (simulated time / wall time), best and median of the runs (other load on the
  machine only ever adds time, so the best is the cost of the code and the median what to expect),
  and the same against the process's CPU time (less sensitive to a busy machine than the wall clock);
- the cost per 1 ms tick split into plant (arm + drive logic), bus (every python-can ``send`` /
  ``recv`` on both sides, the frames' time stamps), firmware (packing the drives' frames, the one
  ``nsm_sil_step`` call, the board's frames as ``can.Message``), the trace writer and the rest (loop,
  recording), from separately timed runs interleaved with the plain ones (the timers add about 1 us
  per tick);
- the ratio against the target (:data:`TARGET_RATIO`, 40x real time on one core): "PASS" or
  "below target"; the exit status stays 0 either way (a loaded machine is not a failure of the code);
- with ``--json``: all of it as JSON (``make bench-sil`` writes out/bench-sil/bench.json, which
  ``make results`` puts in docs/results.md).

``--instructions`` adds the instructions per tick counted by valgrind's callgrind (two runs of
different lengths, the difference over the extra ticks: start-up excluded), the one figure a busy
machine does not change (about a minute more; needs valgrind).

``--throughput``: instead, cells per minute of the sweep tool (:func:`host.sweep.sweep`, no cache) on 1
and on 2 local processes, interleaved ``--repeat`` times, and their ratio (target :data:`TARGET_SCALING`).
The machine record says whether the kernel schedules by session (autogroup): then, on a busy machine, the
two processes share one session's CPU share and the ratio measures the scheduler, not the code.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import re
import shutil
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

from host import cli_args as A
from host import scenario as S
from host import sweep as W
from host.lockstep import run_lockstep
from host.sil_lib import SilLib, SilLibraryError
from sim import native as N

#: Speed target of the lockstep SIL: simulated time over wall time, one core (issue #13, docs/sil.md).
TARGET_RATIO = 40.0
#: Throughput target: cells per minute on 2 local processes over those on 1.
TARGET_SCALING = 1.8

SPLIT = (
    ("plant_s", "plant (arm + drives)"),
    ("bus_s", "bus (python-can)"),
    ("firmware_s", "firmware (ctypes)"),
    ("trace_s", "trace writer"),
    ("other_s", "loop and recording"),
    ("wall_s", "total (timed run)"),
)


def target_line(ratios: list[float], target: float = TARGET_RATIO) -> str:
    """The verdict line: the best ratio (the code's cost) against ``target`` (PASS / below target), never a failure."""
    med, best = statistics.median(ratios), max(ratios)
    verdict = "PASS" if best >= target else "below target"
    if best >= target > med:
        verdict += f" (the median {med:.1f}x is below: other load on the machine?)"
    return f"  target {target:g}x real time: best {best:.1f}x = {best / target:.2f} of the target: {verdict}"


#: Linux's session-group scheduling switch (1: every session shares one fair share of the CPU)
AUTOGROUP = Path("/proc/sys/kernel/sched_autogroup_enabled")


def autogroup() -> bool | None:
    """True if the kernel schedules by session (autogroup): on a busy machine, 2 processes of one session get
    the CPU share of 1, so a 1- vs 2-process ratio measures the scheduler; ``None`` if unknown (not Linux)."""
    try:
        return AUTOGROUP.read_text(encoding="ascii").strip() == "1"
    except OSError:
        return None


def machine() -> dict[str, Any]:
    """The machine the figures come from (and its load now)."""
    return {
        "machine": platform.machine(),
        "cores": os.cpu_count(),
        "system": f"{platform.system()} {platform.release()}",
        "python": platform.python_version(),
        "load_average": round(os.getloadavg()[0], 2),
        "autogroup": autogroup(),
        "plant_kernels": N.describe(),
    }


def busy(m: dict[str, Any], load_after: float) -> bool:
    """True if other work shared the cores (load average above half the cores before or after)."""
    half = 0.5 * float(m["cores"] or 1)
    return max(float(m["load_average"]), load_after) > half


def _machine_line(m: dict[str, Any], load_after: float) -> str:
    line = (
        f"  machine: {m['machine']}, {m['cores']} cores, {m['system']}, Python {m['python']}; "
        f"load average {m['load_average']:.2f} before, {load_after:.2f} after; plant kernels: {m['plant_kernels']}"
    )
    if busy(m, load_after):
        line += (
            "\n  busy machine: other processes shared the cores, so wall-clock figures are inflated (the CPU-time"
            " ratio and --instructions are the ones to compare); rerun on a quiet machine for the real figure"
        )
    return line


#: "Collected : N" in callgrind's summary on stderr
_COLLECTED = re.compile(r"Collected : (\d+)")


def instructions_per_tick(scenario: str, variant: str, trace: bool, short_s: float = 1.5,
                          long_s: float = 2.5) -> float:
    """Instructions per 1 ms tick under callgrind: (run of ``long_s`` - run of ``short_s``) / the extra ticks."""
    vg = shutil.which("valgrind")
    if vg is None:
        raise SilLibraryError("--instructions needs valgrind (apt-get install valgrind)")
    counts = []
    for d in (short_s, long_s):
        cmd = [vg, "--tool=callgrind", "--callgrind-out-file=/dev/null", sys.executable, "-m", "host.bench_sil",
               "--scenario", scenario, "--variant", variant, "--duration", f"{d:g}", "--once",
               *([] if trace else ["--no-trace"])]
        r = subprocess.run(cmd, capture_output=True, text=True, check=False)
        m = _COLLECTED.search(r.stderr)
        if r.returncode != 0 or m is None:
            raise SilLibraryError(f"callgrind run failed (status {r.returncode}): {r.stderr.strip()[-300:]}")
        counts.append(int(m.group(1)))
    return (counts[1] - counts[0]) / round((long_s - short_s) * 1e3)


def run_once(scenario: str, variant: str, duration_s: float, trace: bool) -> None:
    """One lockstep run, nothing printed (what ``--instructions`` counts under callgrind)."""
    lib = SilLib(variant)
    scn = S.load(scenario, [f"run.duration_s={duration_s}"], firmware_names=lib.param_names())
    with tempfile.TemporaryDirectory(prefix="bench-sil-") as d:
        run_lockstep(scn, variant, trace_path=Path(d) / "trace.log" if trace else None, lib=lib)


def bench(scenario: str, variant: str, repeat: int, duration_s: float, trace: bool) -> dict[str, Any]:
    """Time ``repeat`` plain runs and ``repeat`` profiled ones, interleaved; the figures as a dict."""
    lib = SilLib(variant)
    scn = S.load(scenario, [f"run.duration_s={duration_s}"], firmware_names=lib.param_names())
    mach = machine()
    tmp = Path(tempfile.mkdtemp(prefix="bench-sil-"))
    path = tmp / "trace.log" if trace else None
    ratios, cpu_ratios, per_tick = [], [], []
    splits: list[dict[str, float]] = []
    try:
        for _ in range(repeat):
            c0 = time.process_time()
            r = run_lockstep(scn, variant, trace_path=path, lib=lib)
            cpu = time.process_time() - c0
            ratios.append(r.speed_ratio)
            cpu_ratios.append(r.duration_s / cpu if cpu > 0 else float("inf"))
            per_tick.append(r.wall_s / r.t_s.size * 1e6)
            rp = run_lockstep(scn, variant, trace_path=path, lib=lib, profile=True)
            n = rp.t_s.size
            splits.append({k: v / n * 1e6 for k, v in rp.timing_s.items() if k != "ticks"})
    finally:
        if path is not None and path.exists():
            path.unlink()
        tmp.rmdir()
    by_total = sorted(splits, key=lambda d: d["wall_s"])
    return {
        "scenario": scn.name,
        "variant": variant,
        "duration_s": duration_s,
        "repeat": repeat,
        "trace": trace,
        **mach,
        "load_average_after": round(os.getloadavg()[0], 2),
        "ratio_best": max(ratios),
        "ratio_median": statistics.median(ratios),
        "cpu_ratio_best": max(cpu_ratios),
        "cpu_ratio_median": statistics.median(cpu_ratios),
        "tick_us_best": min(per_tick),
        "tick_us_median": statistics.median(per_tick),
        "split_us_best": by_total[0],
        "split_us_median": by_total[len(by_total) // 2],
        "target_ratio": TARGET_RATIO,
    }


def print_bench(d: dict[str, Any]) -> None:
    print(
        f"lockstep SIL speed: {d['scenario']} ({d['variant']}), {d['duration_s']:g} s simulated x {d['repeat']} runs"
        f"{'' if d['trace'] else ' (no trace)'}"
    )
    print(_machine_line(d, d["load_average_after"]))
    print(
        f"  speed ratio (simulated / wall): best {d['ratio_best']:.1f}x, median {d['ratio_median']:.1f}x "
        f"(per tick: best {d['tick_us_best']:.1f} us, median {d['tick_us_median']:.1f} us)"
    )
    print(f"  speed ratio (simulated / CPU time): best {d['cpu_ratio_best']:.1f}x, median {d['cpu_ratio_median']:.1f}x")
    print(target_line([d["ratio_best"], d["ratio_median"]]))
    print(target_line([d["cpu_ratio_best"], d["cpu_ratio_median"]]).replace("target", "target (CPU time)", 1))
    if d.get("instructions_per_tick") is not None:
        print(f"  instructions per tick (callgrind, the same on a busy machine): {d['instructions_per_tick']:,.0f}")
    print("  cost per 1 ms tick [us]      best    median")
    for key, label in SPLIT:
        print(f"    {label:<24} {d['split_us_best'][key]:7.1f}  {d['split_us_median'][key]:7.1f}")


def throughput(scenario: str, cells: int, duration_s: float, repeat: int, jobs: tuple[int, ...]) -> dict[str, Any]:
    """Cells per minute of :func:`host.sweep.sweep` (fresh, no cache) on each of ``jobs`` processes, interleaved."""
    grid = [("arm.payload_kg", [f"{2.0 * i / max(cells - 1, 1):.4g}" for i in range(cells)])]
    cs = W.make_cells(scenario, grid, ["float"], base_sets=[f"run.duration_s={duration_s}"], last_s=duration_s / 2)
    mach = machine()
    per: dict[int, list[float]] = {j: [] for j in jobs}
    with tempfile.TemporaryDirectory(prefix="bench-sweep-") as d:
        for k in range(repeat):
            for j in jobs if k % 2 == 0 else tuple(reversed(jobs)):  # alternate the order: load drifts
                t0 = time.perf_counter()
                res = W.sweep(cs, Path(d) / f"{j}-{k}", ["arm.payload_kg"], jobs=j, use_cache=False, progress=False)
                wall = time.perf_counter() - t0
                if not res.complete or any(str(r.get("outcome", "")).startswith("error:") for r in res.rows):
                    raise W.SweepError("a throughput cell failed: see " + str(res.out_dir))
                per[j].append(len(cs) / wall * 60.0)
    out: dict[str, Any] = {
        "scenario": scenario, "cells": len(cs), "duration_s": duration_s, "repeat": repeat, **mach,
        "load_average_after": round(os.getloadavg()[0], 2), "target_scaling": TARGET_SCALING,
        "cells_per_min": {str(j): {"best": max(v), "median": statistics.median(v), "all": v} for j, v in per.items()},
    }
    if len(jobs) == 2:
        a, b = jobs
        out["scaling_best"] = max(per[b]) / max(per[a])
        out["scaling_median"] = statistics.median(per[b]) / statistics.median(per[a])
    return out


def print_throughput(d: dict[str, Any]) -> None:
    print(f"sweep throughput: {d['cells']} cells of {d['scenario']}, {d['duration_s']:g} s each, x {d['repeat']} "
          "interleaved repeats, no cache")
    print(_machine_line(d, d["load_average_after"]))
    for j, v in d["cells_per_min"].items():
        print(f"  {j} process{'es' if j != '1' else ''}: best {v['best']:.1f}, median {v['median']:.1f} cells/min "
              f"({', '.join(f'{x:.1f}' for x in v['all'])})")
    if "scaling_best" in d:
        verdict = "PASS" if d["scaling_best"] >= TARGET_SCALING else "below target"
        print(f"  scaling: best {d['scaling_best']:.2f}x, median {d['scaling_median']:.2f}x "
              f"(target {TARGET_SCALING:g}x: {verdict})")
        if d.get("autogroup") and busy(d, d["load_average_after"]):
            print("  autogroup scheduling (sched_autogroup_enabled = 1) on a busy machine: this session's processes"
                  " share one session's CPU share, so 2 processes get about the CPU of 1 and the ratio says"
                  " nothing about the code; rerun on a quiet machine")


def main(argv: list[str] | None = None) -> int:
    ap = A.Parser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--scenario", default="tuned-90-plus")
    ap.add_argument("--variant", choices=("float", "fixed"), default="float")
    ap.add_argument("--repeat", type=A.int_range(1, 1000), default=5)
    ap.add_argument("--duration", type=A.float_range(0.0, 3600.0, lo_open=True), default=4.0,
                    help="simulated seconds per run (default 4)")
    ap.add_argument("--no-trace", action="store_true", help="without the trace writer")
    ap.add_argument("--json", metavar="FILE", help="write the figures as JSON too")
    ap.add_argument("--throughput", action="store_true", help="sweep cells per minute on 1 and 2 processes instead")
    ap.add_argument("--cells", type=int, default=8, help="--throughput: cells per sweep (default 8)")
    ap.add_argument("--instructions", action="store_true",
                    help="also count the instructions per tick under callgrind (needs valgrind; about a minute)")
    ap.add_argument("--once", action="store_true", help=argparse.SUPPRESS)  # one quiet run (what callgrind counts)
    a = ap.parse_args(argv)
    if a.repeat < 1 or a.duration <= 0 or a.cells < 1:
        print("bench_sil: error: --repeat and --cells must be >= 1, --duration > 0", file=sys.stderr)
        return 2
    try:
        if a.throughput:
            d = throughput(a.scenario, a.cells, a.duration, a.repeat, (1, 2))
            print_throughput(d)
        elif a.once:
            run_once(a.scenario, a.variant, a.duration, not a.no_trace)
            return 0
        else:
            d = bench(a.scenario, a.variant, a.repeat, a.duration, not a.no_trace)
            if a.instructions:
                d["instructions_per_tick"] = instructions_per_tick(a.scenario, a.variant, not a.no_trace)
            print_bench(d)
    except (SilLibraryError, S.ScenarioError, W.SweepError) as e:
        print(f"bench_sil: error: {e}", file=sys.stderr)
        return 2
    if a.json:
        p = Path(a.json)
        p.parent.mkdir(parents=True, exist_ok=True)
        p.write_text(json.dumps(d, indent=2) + "\n", encoding="utf-8")
        print(f"  figures: {p}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
