"""Real-time soak: ``build/venv/bin/python -m host.soak_realtime --duration 600 --load 2`` (``make soak-realtime``).

One long two-process real-time run (:func:`host.realtime.run_realtime`: ``nsm_linux`` on its 1 kHz timer,
SCHED_FIFO, and the Python plant over slcan-pty) of ``--scenario`` (``realtime-soak``: the feedback, heartbeat
and drive watchdog timeouts of a shared VM whose vCPUs stall for up to ~100 ms) beside a load generator of
``--load`` busy processes at nice 19 (the load is niced, the run is not). Not a CI test: a run of minutes
whose figures go on the results page (``host/results.py`` reads ``out/soak-realtime/soak.json``).

It reports the firmware's tick wake-up jitter (p50, p99, p99.9, max), its missed ticks, the plant's lateness,
and the true Cartesian tracking error over time: RMS and max per ``--window`` seconds of plant time against
the board's path at the board's own clock (:func:`error_windows`, :func:`board_clock`: the plant's resyncs
and the board's missed ticks move the two clocks apart, never the error), with the share of each window
spent in TRACKING, how far the board's clock fell behind the plant's and the telemetry frames lost. PASS:
the checks of the real-time run (TRACKING reached, no fault, tracking for the whole run unless
``--min-tracked`` asks for less, clean exit), every complete window tracked with an RMS within the limit
(the error does not grow), and the lost frames within what the board says it did not send.

``--overruns-tolerated N`` (default 0) passes ``--overruns-tolerated N`` to nsm_linux: the first N missed ticks
are counted but not reported to the firmware. It is recorded in the JSON and on the results page; with 0 every
missed tick latches TICK_OVERRUN, as on the board. Exit status 0 PASS, 1 FAIL, 2 bad arguments.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import platform
import subprocess
import sys
import time
from collections.abc import Iterator, Sequence
from contextlib import contextmanager
from pathlib import Path
from typing import Any

import numpy as np

from host import cli_args as A
from host import metrics as M
from host import realtime as RT
from host import scenario as S
from host.lockstep import OUT_ROOT
from host.plant_config import arm_params

PROG = "soak_realtime"
#: Where ``make soak-realtime`` writes, and where ``host/results.py`` looks.
DEFAULT_OUT = OUT_ROOT / "soak-realtime"


def _running_median(x: np.ndarray, n: int) -> np.ndarray:
    """Median of the ``n`` (odd) samples centred on each one (near the ends: of those there are)."""
    h = n // 2
    if x.size == 0:
        return x.copy()
    pad = np.concatenate((np.full(h, np.nan), x, np.full(h, np.nan)))
    return np.nanmedian(np.lib.stride_tricks.sliding_window_view(pad, n), axis=1)


def board_clock(
    tm_err_m: np.ndarray,
    x_true_m: np.ndarray,
    tracked: np.ndarray,
    frame_s: float,
    path: M.CirclePath = M.PAPER_CIRCLE,
    median_n: int = 101,
    ref_n: int = 501,
) -> tuple[np.ndarray, np.ndarray]:
    """The board's clock at each received Board_Telemetry frame (s from the first one), and the frames lost.

    The board sends one Board_Telemetry every ``frame_s`` of its own ticks (telemetry_period_ticks x tick),
    and its path runs on the same ticks, so frame ``i`` left at board time ``i frame_s`` plus ``frame_s`` for
    every earlier frame it did not send or the transport dropped (tx_deferred, tx_dropped). Neither the
    board's missed ticks nor the plant's resyncs move this clock: they are what it is measured against.
    The lost frames are found from the path: the board's desired point (``x_true_m - tm_err_m``) gives its path
    time within the lap at each tracked frame; its offset from ``i frame_s`` (against the first ``ref_n``
    tracked frames), median-filtered over ``median_n`` frames (a stale measurement after a stall lasts a few
    frames) and rounded to whole frames, is the time of the lost frames. Rounding keeps the check
    independent: a board whose measurement is off along the path by less than half a frame of path (1.25 mm
    at 10 ms on the paper's circle) cannot shift it.
    Returns ``(board_s, lost_frames)``, per frame (``lost_frames`` 0 at the first tracked frame)."""
    n = tm_err_m.shape[0]
    board = np.arange(n, dtype=float) * frame_s
    lost = np.zeros(n)
    idx = np.nonzero(tracked)[0]
    if idx.size < 2:
        return board, lost
    xd = x_true_m[idx] - tm_err_m[idx]
    ph = np.arctan2(xd[:, 1] - path.centre_m[1], xd[:, 0] - path.centre_m[0]) - path.phase0_rad
    p_s = ph / (2.0 * math.pi / path.period_s) - board[idx]
    # offset against the first ref_n tracked frames (their circular mean, then their median: the first frames
    # of tracking, still on the reaching transient, do not set it), wrapped to half a lap either side
    def wrap(x: np.ndarray) -> np.ndarray:
        return np.mod(x + 0.5 * path.period_s, path.period_s) - 0.5 * path.period_s

    head = p_s[:ref_n]
    ref = math.atan2(float(np.mean(np.sin(2 * math.pi * head / path.period_s))),
                     float(np.mean(np.cos(2 * math.pi * head / path.period_s)))) / (2 * math.pi) * path.period_s
    ref += float(np.median(wrap(head - ref)))
    d = wrap(p_s - ref)
    k = np.rint(_running_median(d, median_n) / frame_s)
    # between tracked frames the count holds its last value (frames before tracking: none lost)
    lost = k[np.clip(np.searchsorted(idx, np.arange(n), side="right") - 1, 0, None)]
    lost[: idx[0]] = 0.0
    return board + lost * frame_s, lost


def error_windows(
    t_s: np.ndarray,
    x_true_m: np.ndarray,
    tracking: np.ndarray,
    tm_t_s: np.ndarray,
    tm_err_m: np.ndarray,
    frame_s: float,
    window_s: float,
    duration_s: float,
    path: M.CirclePath = M.PAPER_CIRCLE,
) -> tuple[list[dict[str, Any]], dict[str, Any]]:
    """The tracking error over time, per window ``[k w, (k + 1) w)`` of plant time (the last one may be shorter).

    Two clocks run here: the plant's (``t_s``; it slips behind wall time at each resync) and the board's (its
    ticks; it slips behind at each missed tick). The board's desired point at a Board_Telemetry frame is its
    path at the board's time (:func:`board_clock`: the frames' count), with one start fitted for the whole
    run (:func:`host.realtime.fit_tracking_start` on board time); the true error is the plant's end point
    ``x_true_m`` (interpolated at the frame's arrival ``tm_t_s``) against it. So a clock slip of either side
    never shows as error, and an error that the controller's own Delta X (``tm_err_m``) does not see does.
    Per window: ``tracked`` (share of its plant samples in ``tracking``), ``rms_mm`` / ``max_mm`` of the true
    error norm and ``fw_rms_mm`` of the controller's Delta X over its tracked frames, ``clock_lag_ms`` (how far
    the board's clock is behind the plant's at the window's end, against the first tracked frame: missed ticks
    minus the plant's skipped ticks) and ``lost_frames`` (telemetry frames lost up to the window's end).
    None where the window has no tracked frame. Returns ``(windows, summary)``: the run's clock lag and lost
    frames at its end and the true and controller RMS over all tracked frames."""
    tr_tm = (np.interp(tm_t_s, t_s, tracking.astype(float)) > 0.5) & np.all(np.isfinite(tm_err_m), axis=1) \
        if tm_t_s.size else np.zeros(0, dtype=bool)
    x_tm = np.column_stack([np.interp(tm_t_s, t_s, x_true_m[:, j]) for j in range(2)]) if tm_t_s.size \
        else np.zeros((0, 2))
    board_s, lost = board_clock(tm_err_m, x_tm, tr_tm, frame_s, path)
    e = np.full(tm_t_s.size, np.nan)
    lag = np.full(tm_t_s.size, np.nan)
    if tr_tm.sum() >= 2:
        i0 = int(np.nonzero(tr_tm)[0][0])
        b0 = RT.fit_tracking_start(board_s[tr_tm], x_tm[tr_tm], tm_err_m[tr_tm], float(board_s[i0]), path)
        # then the median of the frames' offsets from it: the frames of a stall (arriving at one plant
        # instant) do not pull the start as they pull a mean
        xd = x_tm[tr_tm] - tm_err_m[tr_tm]
        ph = np.arctan2(xd[:, 1] - path.centre_m[1], xd[:, 0] - path.centre_m[0]) - path.phase0_rad
        r = board_s[tr_tm] - ph / (2.0 * math.pi / path.period_s) - b0
        b0 += float(np.median(np.mod(r + 0.5 * path.period_s, path.period_s) - 0.5 * path.period_s))
        e[tr_tm] = np.hypot(*(x_tm[tr_tm] - path.eval(board_s[tr_tm] - b0)[0]).T)
        lag = (tm_t_s - tm_t_s[i0]) - (board_s - board_s[i0])
    fw = np.hypot(*np.nan_to_num(tm_err_m).T) if tm_t_s.size else np.zeros(0)
    out: list[dict[str, Any]] = []
    n = max(1, math.ceil(duration_s / window_s - 1e-9))
    for k in range(n):
        a, b = k * window_s, min((k + 1) * window_s, duration_s)
        sel = (t_s >= a) & (t_s < b)
        wtm = (tm_t_s >= a) & (tm_t_s < b) & tr_tm
        row: dict[str, Any] = {"t0_s": a, "t1_s": b, "tracked": float(tracking[sel].mean()) if sel.any() else 0.0,
                               "rms_mm": None, "max_mm": None, "fw_rms_mm": None, "clock_lag_ms": None,
                               "lost_frames": None}
        if wtm.any():
            last = int(np.nonzero(wtm)[0][-1])
            row.update(rms_mm=float(np.sqrt(np.mean(e[wtm] ** 2)) * 1e3), max_mm=float(np.max(e[wtm]) * 1e3),
                       fw_rms_mm=float(np.sqrt(np.mean(fw[wtm] ** 2)) * 1e3),
                       clock_lag_ms=float(lag[last] * 1e3), lost_frames=int(lost[last]))
        out.append(row)
    summary: dict[str, Any] = {"telemetry_frames": int(tm_t_s.size), "tracked_frames": int(tr_tm.sum()),
                               "frame_ms": frame_s * 1e3, "clock_lag_ms": None, "lost_frames": None,
                               "lost_frames_min": None,
                               "rms_mm": None, "fw_rms_mm": None}
    if tr_tm.sum() >= 2:
        last = int(np.nonzero(tr_tm)[0][-1])
        summary.update(clock_lag_ms=float(lag[last] * 1e3), lost_frames=int(lost[last]),
                       lost_frames_min=int(lost[tr_tm].min()),
                       rms_mm=float(np.sqrt(np.mean(e[tr_tm] ** 2)) * 1e3),
                       fw_rms_mm=float(np.sqrt(np.mean(fw[tr_tm] ** 2)) * 1e3))
    return out, summary


def window_check(windows: list[dict[str, Any]], rms_limit_mm: float, first_s: float) -> dict[str, Any]:
    """Every complete window after ``first_s`` (tracking start plus the scenario's settling window) fully
    tracked, with an RMS within ``rms_limit_mm``; the worst window is the check's value."""
    judged = [w for w in windows if w["t0_s"] >= first_s and w["t1_s"] - w["t0_s"] > 0.5]
    bad = [w for w in judged if w["rms_mm"] is None or w["tracked"] < 0.999 or w["rms_mm"] > rms_limit_mm]
    worst = max((w["rms_mm"] for w in judged if w["rms_mm"] is not None), default=None)
    return {
        "name": "every_window_tracked_rms_mm",
        "value": worst,
        "limit": f"<= {rms_limit_mm:g}, all {len(judged)} windows from {first_s:.1f} s tracked",
        "ok": bool(judged) and not bad,
    }


def lost_frames_check(lost: int | None, fw_stats: dict[str, Any], lost_min: int | None = 0) -> dict[str, Any]:
    """The telemetry frames :func:`board_clock` found lost, between 0 (at every frame: ``lost_min``) and what
    the board says it did not send (its transport's tx_dropped plus the app's tx_deferred, nsm_linux's
    statistics). More, or fewer than 0, means the path rounding took an error of the board's measurement for
    lost frames: the true error is void."""
    most = int(fw_stats.get("transport_stats", {}).get("tx_dropped", 0)) + int(
        fw_stats.get("app", {}).get("tx_deferred", 0))
    return {"name": "lost_telemetry_frames", "value": lost,
            "limit": f"0 .. {most} (board tx dropped + deferred), never below 0 (lowest {lost_min})",
            "ok": lost is not None and lost_min is not None and lost_min >= 0 and 0 <= lost <= most}


@contextmanager
def load_generator(n: int) -> Iterator[list[int]]:
    """``n`` busy-loop processes at nice 19 while the block runs (their pids); each is stopped by its pid."""
    procs = [
        subprocess.Popen(["nice", "-n", "19", sys.executable, "-c", "while True: pass"],
                         stdin=subprocess.DEVNULL, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
        for _ in range(n)
    ]
    try:
        yield [p.pid for p in procs]
    finally:
        for p in procs:
            p.kill()
        for p in procs:
            p.wait(timeout=10)


def soak(
    scenario: str = "realtime-soak",
    duration_s: float = 600.0,
    load: int = 2,
    window_s: float = 30.0,
    variant: str = "float",
    overruns_tolerated: int = 0,
    min_tracked_s: float | None = None,
    rms_limit_mm: float | None = None,
    out_dir: Path = DEFAULT_OUT,
    exe: str | None = None,
    transport: str = "slcan-pty",
) -> dict[str, Any]:
    """Run the soak and write ``out_dir/soak.json``; returns its document."""
    scn = S.load(scenario)
    limit = float(rms_limit_mm if rms_limit_mm is not None else scn.values["thresholds"]["rms_window_mm"])
    out_dir.mkdir(parents=True, exist_ok=True)
    t_wall = time.monotonic()
    load0 = os.getloadavg()[0] if hasattr(os, "getloadavg") else None
    with load_generator(load):
        rep = RT.run_realtime(scn, variant=variant, duration_s=duration_s, out_dir=out_dir, exe=exe, trace=False,
                              rms_limit_mm=limit, min_tracked_s=min_tracked_s,
                              overruns_tolerated=overruns_tolerated, transport=transport)
    wall_s = time.monotonic() - t_wall
    load1 = os.getloadavg() if hasattr(os, "getloadavg") else None
    m, st = rep.metrics, rep.stats
    ser = rep.series
    t = ser["t_s"]
    x_true = M.ee_position(ser["q_rad"], arm_params(scn))
    frame_s = float(scn.firmware.get("telemetry_period_ticks", 10)) * float(st.get("tick_us", 1000)) * 1e-6
    windows, clock = error_windows(t, x_true, ser["tracking"], ser.get("tm_t_s", np.zeros(0)),
                                   ser.get("tm_err_m", np.zeros((0, 2))), frame_s, window_s, duration_s)
    settle = float(m.get("tracking_start_status_s") or 0.0) + float(scn.values["run"]["window_s"])
    # the run's one-fit RMS drifts with the board's path time (see error_windows): the windows replace it
    checks = [*(c for c in rep.checks if c["name"] != "rms_window_mm"),
              window_check(windows, limit, math.ceil(settle / window_s) * window_s),
              lost_frames_check(clock["lost_frames"], st, clock["lost_frames_min"])]
    lat = st.get("latency_us", {})
    late = np.asarray(rep.plant_stats.lateness_s, dtype=float)
    doc: dict[str, Any] = {
        "program": PROG,
        "command": [PROG, *sys.argv[1:]] if __name__ == "__main__" else None,
        "date_utc": time.strftime("%Y-%m-%d %H:%M UTC", time.gmtime()),
        "machine": f"{platform.machine()}, {platform.system()} {platform.release()}, {os.cpu_count()} CPUs",
        "scenario": scenario,
        "variant": variant,
        "transport": rep.transport,
        "duration_s": duration_s,
        "wall_s": wall_s,
        "load_processes": load,
        # the machine's 1-minute load average at the start and the end, and its 15-minute one at the end (the run)
        "loadavg": {"start_1min": load0, "end_1min": load1[0] if load1 else None,
                    "end_15min": load1[2] if load1 else None},
        "window_s": window_s,
        "overruns_tolerated": overruns_tolerated,
        "min_tracked_s": min_tracked_s,
        "rms_limit_mm": limit,
        "passed": all(c["ok"] for c in checks),
        "checks": checks,
        "fw": {
            "sched_fifo": st.get("sched_fifo"),
            "prio": st.get("prio"),
            "wakeups": st.get("wakeups"),
            "missed_ticks": st.get("missed_ticks"),
            "overruns_reported": st.get("app", {}).get("overruns"),
            "jitter_us": {k: lat.get(k) for k in ("mean", "p50", "p99", "p99_9", "max")},
            "work_max_us": st.get("work_max_us"),
            "poll_max_us": st.get("poll_max_us"),
            "tick_time_max_us": st.get("tick_time_max_us"),
            "fault": st.get("app", {}).get("fault"),
        },
        "plant": {
            "sched_fifo": m.get("plant_sched_fifo"),
            "late_ticks": m.get("plant_late_ticks"),
            "resyncs": m.get("plant_resyncs"),
            "p99_lateness_us": float(np.percentile(late, 99) * 1e6) if late.size else None,
            "max_lateness_us": float(late.max() * 1e6) if late.size else None,
            "skipped_ticks": m.get("plant_skipped_ticks"),
            "stopped_by": rep.plant_stats.stopped_by,
            "gc_off": rep.plant_stats.gc_off,
            "gc_cycles_freed": rep.plant_stats.gc_cycles_freed,
            # steps longer than 20 ms split into cpu / runq / blocked, with their stacks (sim.stall_probe)
            "stalls": rep.plant_stats.stalls,
            # the plant's SLCAN output (host.bus.NonBlockingSlcanBus): frames dropped, backlog high-water mark
            "io": m.get("plant_io"),
            "resync_log": [{"t_s": a, "late_ms": b * 1e3, "step_before_ms": c * 1e3}
                           for a, b, c in rep.plant_stats.resync_log],
        },
        # the board's clock against the plant's (error_windows): lag = fw missed ticks - plant skipped ticks
        "clock": {**clock, "fw_tx_dropped": st.get("transport_stats", {}).get("tx_dropped"),
                  "fw_tx_deferred": st.get("app", {}).get("tx_deferred")},
        "tracking": {k: m.get(k) for k in ("fault_before_stop", "tracking_start_status_s", "tracked_until_s",
                                            "tracked_s", "tracked_needed_s", "rms_window_mm", "max_window_mm")},
        "windows": windows,
    }
    A.write_text_atomic(out_dir / "soak.json", json.dumps(doc, indent=2, default=str) + "\n")
    return doc


def format_soak(doc: dict[str, Any]) -> str:
    """A few lines for the terminal."""
    fw, pl, tr, ck = doc["fw"], doc["plant"], doc["tracking"], doc["clock"]
    st, io, la = pl.get("stalls") or {}, pl.get("io") or {}, doc.get("loadavg") or {}
    j = fw["jitter_us"]

    def f(v: Any, nd: int = 1) -> str:
        return "-" if v is None else f"{v:.{nd}f}" if isinstance(v, float) else str(v)

    lines = [
        f"real-time soak: {doc['scenario']} ({doc['variant']}) over {doc['transport']}, {doc['duration_s']:g} s "
        f"beside {doc['load_processes']} busy processes (nice 19), {doc['machine']}, load average "
        f"{f(la.get('start_1min'), 2)} -> {f(la.get('end_1min'), 2)} (15 min: {f(la.get('end_15min'), 2)})",
        f"  nsm_linux: wake-up jitter us p50 {f(j['p50'])} p99 {f(j['p99'])} p99.9 {f(j['p99_9'])} max {f(j['max'])}; "
        f"missed ticks {fw['missed_ticks']} of {fw['wakeups']} (tolerated {doc['overruns_tolerated']}, reported "
        f"{fw['overruns_reported']}); loop work max {f(fw['work_max_us'])} us; fault {fw['fault']}",
        f"  plant: late ticks {pl['late_ticks']}, lateness p99 {f(pl['p99_lateness_us'], 0)} us max "
        f"{f(pl['max_lateness_us'], 0)} us, resyncs {pl['resyncs']}; steps over {f(st.get('threshold_ms'), 0)} ms "
        f"{st.get('stalls', '-')} (worst {f(st.get('worst_ms'), 1)} ms); on a CPU {f(st.get('loop_cpu_share'), 3)} "
        f"of the loop; SLCAN output dropped {io.get('tx_overflow', '-')} frames",
        f"  tracked {f(tr['tracked_s'], 2)} s (from {f(tr['tracking_start_status_s'], 2)} s to "
        f"{f(tr['tracked_until_s'], 2)} s); fault before stop {tr['fault_before_stop']}",
        f"  board clock behind the plant's by {f(ck['clock_lag_ms'], 0)} ms at the end (plant skipped "
        f"{pl['skipped_ticks']} ticks); telemetry frames lost {ck['lost_frames']} (board tx dropped "
        f"{ck['fw_tx_dropped']}, deferred {ck['fw_tx_deferred']}); true RMS {f(ck['rms_mm'], 3)} mm, "
        f"controller's {f(ck['fw_rms_mm'], 3)} mm",
        f"  error per {doc['window_s']:g} s (RMS / max mm, clock lag ms): "
        + ", ".join(f"{w['t0_s']:g}s {f(w['rms_mm'], 3)}/{f(w['max_mm'], 2)} {f(w['clock_lag_ms'], 0)}"
                    for w in doc["windows"]),
    ]
    for c in doc["checks"]:
        lines.append(f"  {'ok  ' if c['ok'] else 'FAIL'} {c['name']}: {f(c['value'], 3)} (limit {c['limit']})")
    lines.append("PASS" if doc["passed"] else "FAIL")
    return "\n".join(lines)


def main(argv: Sequence[str] | None = None) -> int:
    ap = A.Parser(prog=PROG, description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--scenario", default="realtime-soak",
                    help="scenario (default realtime-soak: the timeouts of a shared VM)")
    ap.add_argument("--duration", type=A.float_range(1.0, 86400.0), default=600.0,
                    help="plant run time, s (1 .. 86400, default 600)")
    ap.add_argument("--load", type=A.int_range(0, 64), default=2,
                    help="busy processes at nice 19 beside the run (0 .. 64, default 2)")
    ap.add_argument("--window", type=A.float_range(1.0, 86400.0), default=30.0,
                    help="error window, s (1 s .. --duration, default 30)")
    ap.add_argument("--variant", choices=("float", "fixed"), default="float")
    ap.add_argument("--transport", choices=("slcan-pty", "slcan-tcp"), default="slcan-pty",
                    help="the plant's link to nsm_linux (default slcan-pty)")
    ap.add_argument("--overruns-tolerated", type=A.int_range(0, 10**9), default=0, metavar="N",
                    help="missed ticks nsm_linux counts but does not report to the firmware (0 .. 10^9, default 0)")
    ap.add_argument("--min-tracked", type=A.nonneg_float, default=None, metavar="S",
                    help="pass with S s in TRACKING (default: the whole run)")
    ap.add_argument("--rms-limit", type=A.positive_float, default=None,
                    help="mm (default: the scenario's rms_window_mm)")
    ap.add_argument("--out", type=A.out_dir, default=str(DEFAULT_OUT), help=f"output folder (default {DEFAULT_OUT})")
    ap.add_argument("--exe", type=A.executable, help="nsm_linux executable (default build/linux-<variant>/nsm_linux)")
    a = ap.parse_args(argv)
    if a.window > a.duration:
        ap.fail(f"--window {a.window:g} s is longer than --duration {a.duration:g} s")
    if a.min_tracked is not None and a.min_tracked > a.duration:
        ap.fail(f"--min-tracked {a.min_tracked:g} s is longer than --duration {a.duration:g} s")
    try:
        S.load(a.scenario)
        doc = soak(a.scenario, a.duration, a.load, a.window, a.variant, a.overruns_tolerated, a.min_tracked,
                   a.rms_limit, a.out, str(a.exe) if a.exe else None, a.transport)
    except (RT.RealtimeError, S.ScenarioError) as e:
        return A.usage_error(PROG, str(e))
    print(format_soak(doc))
    print(f"wrote {a.out / 'soak.json'}")
    return 0 if doc["passed"] else 1


if __name__ == "__main__":
    sys.exit(main())
