"""Two-process real-time SIL: the Linux firmware executable and the plant, over a real transport.

``nsm_linux`` (firmware/ports/linux, ``make ports-host``) runs the unmodified
firmware application on a 1 kHz POSIX timer and talks CAN through

- ``slcan-pty``: it poses as a Lawicel SLCAN USB-CAN adapter on a new
  pseudo-terminal and prints ``SLCAN_PTY=/dev/pts/N``; the plant's drives use
  python-can's ``slcan`` interface on that path (works on this kernel);
- ``vcan``: a raw SocketCAN socket on ``vcan0``; the drives use python-can's
  ``socketcan`` interface (needs a kernel with CAN: ``modprobe vcan``).

The plant (:class:`sim.plant.Plant`) runs in real time at 1 kHz
(:func:`sim.plant.run_realtime`) in this process. Both sides keep their own
clocks, so, unlike the lockstep SIL, a run is not reproducible: it shows the
system under wall-clock timing (jitter, late ticks). After the run the
executable is stopped with SIGINT (it estops the drives and exits), and its
``--stats-json`` gives the tick wake-up latency (p99.9) and missed ticks.

The tracking error: the firmware's tracking start is known only from its
Board_Status frames (every 10 ms), so the start of the desired path is fitted
to the controller's own Delta X (Board_Telemetry): ``X_d = X_true - Delta X``
has the circle's phase ``omega (t - t0)``; ``t0`` is the circular mean.

Outputs: ``trace.log`` (wall-clock timestamps), ``metrics.json``, ``nsm_linux-stats.json`` and the
PNG plots of a lockstep run (:func:`host.plots.plot_run`, from the plant's samples and the
trace's Board_Telemetry).
"""

from __future__ import annotations

import json
import math
import select
import socket
import subprocess
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import can
import numpy as np

from host import metrics as M
from host.bus import NonBlockingSlcanBus, TapBus
from host.decode import decode_frames
from host.lockstep import OUT_ROOT, REPO_ROOT, LockstepResult
from host.plant_config import arm_params, drive_configs, elbow_sign, start_pose
from host.procs import realtime_process, stop_process
from host.scenario import Scenario
from host.trace_io import TRACE_CHANNEL, TraceError, TraceWriter
from host.vocab import (
    BOARD_STATUS_ID,
    BOARD_TELEMETRY_ID,
    FAULT_NAMES,
    STATE_FAULT,
    STATE_NAMES,
    STATE_TRACKING,
)
from sim.plant import Plant, RealtimeStats
from sim.plant import run_realtime as plant_run_realtime
from sim.stall_probe import StallProbe

TRANSPORTS = ("slcan-pty", "slcan-tcp", "vcan")
#: What draws a run's plots: ``(result, out_dir) -> files`` (:func:`host.plots.plot_run`).
PlotFn = Callable[[LockstepResult, Path], list[Path]]
__all__ = [
    "TIMING_FAULTS", "TRANSPORTS", "PlotFn", "RealtimeError", "RealtimeReport", "TraceTap", "executable",
    "fit_tracking_start", "format_report", "plot_result", "realtime_process", "run_checks", "run_realtime",
    "stop_process",
    "vcan_available",
]
#: Faults that come from wall-clock timing (a loaded machine), not from the control loop.
TIMING_FAULTS = ("TICK_OVERRUN", "FEEDBACK_TIMEOUT")


class RealtimeError(RuntimeError):
    """The executable is missing, did not start, or the transport is unavailable."""


def vcan_available(iface: str = "vcan0") -> tuple[bool, str]:
    """(True, "") if SocketCAN works and ``iface`` exists, else (False, reason)."""
    af_can = getattr(socket, "AF_CAN", None)
    if af_can is None:
        return False, "Python has no socket.AF_CAN"
    try:
        s = socket.socket(af_can, socket.SOCK_RAW, socket.CAN_RAW)
        s.close()
    except OSError as e:
        return False, f"kernel without SocketCAN (AF_CAN): {e.strerror or e}"
    if not Path(f"/sys/class/net/{iface}").exists():
        return False, (
            f"{iface} does not exist (sudo modprobe vcan && sudo ip link add dev {iface} type vcan "
            f"&& sudo ip link set up {iface})"
        )
    return True, ""


def executable(variant: str, exe: str | None = None) -> Path:
    """Path of ``nsm_linux`` for ``variant``; raises :class:`RealtimeError` if missing."""
    p = Path(exe) if exe else REPO_ROOT / "build" / f"linux-{variant}" / "nsm_linux"
    if not p.exists():
        raise RealtimeError(f"{p} not found: build it with `make ports-host`")
    return p


class TraceTap:
    """The hook that records the plant side of the bus into the trace (board frames with plant time)."""

    def __init__(self, writer: TraceWriter, clock: Callable[[], float]) -> None:
        self.writer = writer
        self.clock = clock  # () -> simulated time of the plant [s]
        self.board_frames: list[tuple[float, can.Message]] = []

    def __call__(self, msg: can.Message, sent: bool) -> None:
        if sent:  # a drive's frame: a copy, marked as transmitted
            msg = can.Message(
                timestamp=msg.timestamp,
                arbitration_id=msg.arbitration_id,
                is_extended_id=False,
                dlc=msg.dlc,
                data=msg.data,
                is_rx=False,
                is_remote_frame=msg.is_remote_frame,
            )
        else:
            self.board_frames.append((self.clock(), msg))
        msg.channel = TRACE_CHANNEL
        self.writer.add(msg)


@dataclass
class RealtimeReport:
    """Outcome of :func:`run_realtime`."""

    scenario: Scenario
    variant: str
    transport: str
    duration_s: float
    exit_code: int | None
    stats: dict[str, Any]
    plant_stats: RealtimeStats
    metrics: dict[str, Any]
    checks: list[dict[str, Any]]
    out_dir: Path
    files: list[Path] = field(default_factory=list)
    stderr: str = ""
    #: the plant's samples (:func:`_metrics`: ``t_s``, ``q_rad``, ``tracking`` mask, ``xd_m``, ...)
    series: dict[str, np.ndarray] = field(default_factory=dict)

    @property
    def passed(self) -> bool:
        return all(c["ok"] for c in self.checks)


def _start(cmd: list[str], key: str, timeout_s: float = 5.0) -> tuple[subprocess.Popen[str], str]:
    proc = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    assert proc.stdout is not None
    if not key:
        return proc, ""
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        r, _, _ = select.select([proc.stdout], [], [], 0.1)
        if r:
            line = proc.stdout.readline().strip()
            if line.startswith(key):
                return proc, line[len(key) :]
            if not line and proc.poll() is not None:
                break
        elif proc.poll() is not None:
            break
    proc.kill()
    _, err = proc.communicate(timeout=5)
    raise RealtimeError(f"{cmd[0]} did not announce {key}... (exit {proc.returncode}): {err.strip()}")


def fit_tracking_start(
    t_s: np.ndarray,
    x_true_m: np.ndarray,
    err_m: np.ndarray,
    t_first: float,
    path: M.CirclePath = M.PAPER_CIRCLE,
) -> float:
    """Start time of the desired circle from the controller's Delta X: circular mean of ``t - phase/omega``.

    ``t_s``, ``x_true_m`` (n, 2), ``err_m`` (n, 2): telemetry samples in the tracking phase; the result
    is the candidate nearest to ``t_first`` (the first Board_Status in TRACKING).
    """
    xd = x_true_m - err_m
    ph = np.arctan2(xd[:, 1] - path.centre_m[1], xd[:, 0] - path.centre_m[0]) - path.phase0_rad
    w = 2.0 * math.pi / path.period_s
    t0 = t_s - ph / w  # each modulo the period
    ang = 2.0 * math.pi * t0 / path.period_s
    mean = math.atan2(float(np.mean(np.sin(ang))), float(np.mean(np.cos(ang))))
    base = mean / (2.0 * math.pi) * path.period_s
    k = round((t_first - base) / path.period_s)
    return base + k * path.period_s


def run_realtime(
    scn: Scenario,
    variant: str = "float",
    transport: str = "slcan-pty",
    duration_s: float = 10.0,
    out_dir: Path | None = None,
    exe: str | None = None,
    trace: bool = True,
    rms_limit_mm: float = 5.0,
    allow_timing_faults: bool = False,
    rt_prio: int = 40,
    plot: PlotFn | None = None,
    min_tracked_s: float | None = None,
    overruns_tolerated: int = 0,
    io_prio: int = 30,
) -> RealtimeReport:
    """Run ``scn`` in real time for ``duration_s`` (plant time) against ``nsm_linux``.

    Checks (generous: wall-clock timing on a shared machine): TRACKING reached, no fault before the
    stop, tracking held for the whole run (``tracked_s``: from the first to the last Board_Status in
    TRACKING, against the run after TRACKING was reached, within :data:`TRACKED_SLACK_S`; or at least
    ``min_tracked_s`` if given), true RMS error over the window <= ``rms_limit_mm``, clean exit of the
    executable. With ``allow_timing_faults`` a fault of :data:`TIMING_FAULTS` (the machine was too
    loaded to keep 1 kHz) after TRACKING was reached passes the fault check; the error is then taken
    until the fault, and the tracked time says how long that was (a fault at 17 s of a 60 s run still
    fails the tracking check unless ``min_tracked_s`` asks for less).
    ``rt_prio``: SCHED_FIFO priority asked for this process while the plant runs (below nsm_linux's
    80; 0 = do not ask; refused silently without the privilege, see ``metrics['plant_sched_fifo']``).
    ``overruns_tolerated``: passed to ``nsm_linux --overruns-tolerated`` (missed ticks counted in its
    statistics but not reported to the firmware; 0, the default, for every real-time check but a soak that
    says so).
    ``io_prio``: ``nsm_linux --io-prio`` (slcan-pty): SCHED_FIFO priority of its I/O thread, below this
    process's ``rt_prio`` and the tick's 80 (0: SCHED_OTHER, where normal processes that load the machine can
    hold the drives' frames back for tens of ms: FEEDBACK_TIMEOUT).
    ``plot``: writes the PNGs of a lockstep run (errors, path, torques, S_x) into ``out_dir``
    (``nsm-sil realtime`` passes :func:`host.plots.plot_run`; ``None``: no plots).
    """
    if transport not in TRANSPORTS:
        raise RealtimeError(f"unknown transport {transport!r} ({', '.join(TRANSPORTS)})")
    exe_path = executable(variant, exe)
    if transport == "vcan":
        ok, why = vcan_available()
        if not ok:
            raise RealtimeError(f"vcan0 not available: {why}")
    if out_dir is None:
        out_dir = OUT_ROOT / f"{scn.name}-realtime{'' if variant == 'float' else '-' + variant}"
    out_dir.mkdir(parents=True, exist_ok=True)
    stats_path = out_dir / "nsm_linux-stats.json"
    if stats_path.exists():
        stats_path.unlink()
    cmd = [
        str(exe_path),
        "--can",
        {"slcan-pty": "slcan-pty", "slcan-tcp": "slcan-tcp:127.0.0.1:0"}.get(transport, "socketcan:vcan0"),
        "--stats-json",
        str(stats_path),
        "--quiet",
        "--duration",
        f"{duration_s * 1.1 + 30.0:g}",  # beyond the plant's run and the ticks its resyncs skip (stopped after it)
    ]
    if overruns_tolerated > 0:
        cmd += ["--overruns-tolerated", str(overruns_tolerated)]
    if io_prio > 0 and transport.startswith("slcan"):
        cmd += ["--io-prio", str(io_prio)]
    for k, v in scn.firmware_params():
        cmd += ["--param", f"{k}={v!r}"]
    key = {"slcan-pty": "SLCAN_PTY=", "slcan-tcp": "SLCAN_TCP="}.get(transport, "")
    proc, channel = _start(cmd, key)
    bus: can.BusABC | None = None
    sbus: NonBlockingSlcanBus | None = None
    writer = TraceWriter(out_dir / "trace.log" if trace else None, chunk=10**9)
    try:
        if transport.startswith("slcan"):
            # reads and writes that never wait for the kernel's tty worker or a full peer (NonBlockingSlcanBus:
            # a blocked pty call held single plant steps from 50 ms to seconds on a loaded machine, issue #15)
            sbus = NonBlockingSlcanBus(channel=channel, bitrate=1_000_000, sleep_after_open=0, timeout=0)
            bus = sbus
        else:
            bus = can.Bus(interface="socketcan", channel="vcan0", receive_own_messages=False)
        params = arm_params(scn)
        plant_box: list[Plant] = []
        rec = TraceTap(writer, lambda: plant_box[0].t_s)
        tap = TapBus(bus, [rec])
        plant = Plant(tap, params, q0_rad=start_pose(scn, params), drive_configs=drive_configs(scn))  # type: ignore[arg-type]
        plant_box.append(plant)
        rows: list[tuple[float, float, float, float, float, float, float]] = []
        tau = plant.drives.torque_Nm

        def on_tick(p: Plant) -> None:
            # state after the step (time t_s) and the torque applied during it
            q1, q2, w1, w2 = p.arm.state()
            rows.append((p.t_s, q1, q2, w1, w2, p.tau_Nm[0], p.tau_Nm[1]))

        q1, q2, w1, w2 = plant.arm.state()
        rows.append((0.0, q1, q2, w1, w2, tau[0], tau[1]))
        with realtime_process(rt_prio) as got_prio:
            # the bus failing (nsm_linux exited: its pty is gone) ends the run with what it recorded
            pstats = plant_run_realtime(plant, duration_s, on_tick=on_tick, stop_on=(can.CanError, OSError),
                                        probe=StallProbe())
    finally:
        code, err = stop_process(proc)
        if bus is not None:
            try:
                bus.shutdown()
            except (can.CanError, OSError):
                pass  # the pty vanished with the executable
        writer.close()
    stats = json.loads(stats_path.read_text()) if stats_path.exists() else {}
    m, series = _metrics(scn, rows, rec.board_frames, duration_s)
    m["plant_sched_fifo"] = got_prio
    m["plant_late_ticks"] = pstats.late_ticks
    m["plant_resyncs"] = pstats.resyncs
    m["plant_skipped_ticks"] = pstats.skipped_ticks
    m["plant_p99_lateness_us"] = pstats.p99_lateness_s * 1e6
    lat = stats.get("latency_us", {})
    m["fw_jitter_p50_us"] = lat.get("p50")
    m["fw_jitter_p99_us"] = lat.get("p99")
    m["fw_jitter_p999_us"] = lat.get("p99_9")
    m["fw_jitter_max_us"] = lat.get("max")
    m["fw_missed_ticks"] = stats.get("missed_ticks")
    m["fw_overruns"] = stats.get("app", {}).get("overruns")
    m["fw_rx_dropped"] = stats.get("transport_stats", {}).get("rx_dropped")
    m["fw_exit_code"] = code
    m["fw_overruns_tolerated"] = overruns_tolerated
    m["plant_stopped_by"] = pstats.stopped_by
    # the plant's SLCAN output: frames dropped for a full buffer (counted, never silent), its high-water mark
    m["plant_io"] = sbus.io_stats() if sbus is not None else None
    checks = run_checks(m, duration_s, rms_limit_mm, allow_timing_faults, min_tracked_s)
    if pstats.stopped_by is not None:
        checks.append({"name": "plant_ran_to_the_end", "value": f"stopped at {plant.t_s:.3f} s: {pstats.stopped_by}",
                       "limit": f"{duration_s:g} s", "ok": False})
    rep = RealtimeReport(
        scenario=scn,
        variant=variant,
        transport=transport,
        duration_s=duration_s,
        exit_code=code,
        stats=stats,
        plant_stats=pstats,
        metrics=m,
        checks=checks,
        out_dir=out_dir,
        stderr=err,
        series=series,
    )
    doc = {
        "scenario": scn.as_dict(),
        "variant": variant,
        "transport": transport,
        "duration_s": duration_s,
        "metrics": m,
        "checks": checks,
        "passed": rep.passed,
        "nsm_linux_stats": stats,
        "command": cmd,
    }
    (out_dir / "metrics.json").write_text(json.dumps(doc, indent=2, default=str) + "\n")
    rep.files = [out_dir / "metrics.json", stats_path] + ([out_dir / "trace.log"] if trace else [])
    if plot is not None:
        res = plot_result(scn, variant, series, m, out_dir / "trace.log" if trace else None)
        rep.files.extend(plot(res, out_dir))
    return rep


def run_checks(
    m: dict[str, Any],
    duration_s: float,
    rms_limit_mm: float,
    allow_timing_faults: bool = False,
    min_tracked_s: float | None = None,
) -> list[dict[str, Any]]:
    """The pass checks of a real-time run from its metrics (:func:`run_realtime` documents them); sets
    ``m['tracked_needed_s']``."""
    code = m.get("fw_exit_code")
    track_need = _tracked_needed(m, duration_s, min_tracked_s)
    m["tracked_needed_s"] = track_need
    if track_need is None:
        track_limit = "TRACKING reached"
    else:
        track_limit = f">= {track_need:.2f} s (" + ("asked" if min_tracked_s is not None else "the whole run") + ")"
    return [
        {
            "name": "reached_tracking",
            "value": m["reached_tracking"],
            "limit": True,
            "ok": m["reached_tracking"],
        },
        {
            "name": "no_fault_before_stop",
            "value": m["fault_before_stop"],
            "limit": "NONE" + (" (or a timing fault)" if allow_timing_faults else ""),
            "ok": m["fault_before_stop"] == "NONE"
            or (allow_timing_faults and m["fault_before_stop"] in TIMING_FAULTS and m["reached_tracking"]),
        },
        {
            "name": "tracked_s",
            "value": m.get("tracked_s"),
            "limit": track_limit,
            "ok": track_need is not None and m.get("tracked_s") is not None and m["tracked_s"] >= track_need,
        },
        {
            "name": "rms_window_mm",
            "value": m.get("rms_window_mm"),
            "limit": rms_limit_mm,
            "ok": m.get("rms_window_mm") is not None and m["rms_window_mm"] <= rms_limit_mm,
        },
        {"name": "fw_exit_code", "value": code, "limit": 0, "ok": code == 0},
    ]


#: Tracking that ends this close to the end of the run (s) counts as the whole run (Board_Status comes every
#: 10 ms and the plant reads it at its own pace).
TRACKED_SLACK_S = 0.1


def _tracked_needed(m: dict[str, Any], duration_s: float, min_tracked_s: float | None) -> float | None:
    """The tracked time a run needs to pass: ``min_tracked_s`` if given, else the run after TRACKING was
    reached less :data:`TRACKED_SLACK_S`; None if TRACKING was never reached."""
    t_first = m.get("tracking_start_status_s")
    if t_first is None:
        return None
    if min_tracked_s is not None:
        return min_tracked_s
    if m.get("fault_before_stop") == "NONE" and m.get("final_status_state") in ("HOLD", "STOPPED"):
        return float(m.get("tracked_s") or 0.0)  # the path ended as planned (laps > 0): that is the whole run
    return max(0.0, duration_s - float(t_first) - TRACKED_SLACK_S)


def plot_result(
    scn: Scenario, variant: str, series: dict[str, np.ndarray], m: dict[str, Any], trace_path: Path | None
) -> LockstepResult:
    """The plant's samples of a real-time run as a :class:`host.lockstep.LockstepResult`, the input of
    :func:`host.plots.plot_run` (time: the plant's, from its start; the trace's starts with its first
    frame, within a tick of it)."""
    t = series["t_s"]
    return LockstepResult(
        scenario=scn,
        variant=f"{variant}, real time",
        t_s=t,
        q_rad=series["q_rad"],
        qd_rad_s=series["qd_rad_s"],
        tau_Nm=series["tau_Nm"],
        state=np.zeros(t.size, dtype=np.int64),
        tracking=series["tracking"],
        xd_m=series["xd_m"],
        fw_dx_m=series["fw_dx_m"],
        final_state="TRACKING" if m.get("reached_tracking") else "-",
        final_fault=str(m.get("fault_before_stop", "NONE")),
        overruns=int(m.get("fw_overruns") or 0),
        frame_dlcs=[],
        trace_path=trace_path if trace_path is not None and trace_path.exists() else None,
        wall_s=float(t[-1]) if t.size else 0.0,
        firmware_params=scn.firmware_params(),
    )


def _metrics(
    scn: Scenario,
    rows: Sequence[tuple[float, ...]],
    board: list[tuple[float, can.Message]],
    duration_s: float,
) -> tuple[dict[str, Any], dict[str, np.ndarray]]:
    """The metrics of a real-time run, and the series to plot (plant time ``t_s``, ``q_rad``,
    ``qd_rad_s``, ``tau_Nm`` applied from ``t_s``, the ``tracking`` mask, ``xd_m`` and the
    controller's ``fw_dx_m`` from Board_Telemetry, NaN outside tracking; ``tm_t_s`` / ``tm_err_m``: every
    Board_Telemetry frame as received, in order, with the controller's Delta X)."""
    params = arm_params(scn)
    arr = np.array(rows, dtype=float)
    t, q, tau = arr[:, 0], arr[:, 1:3], arr[:, 5:7]
    # the torque in row k was applied during the step that ended at t_k: shift to "applied from t_k"
    tau_from = np.vstack((tau[1:], tau[-1:]))
    series: dict[str, np.ndarray] = {
        "t_s": t,
        "q_rad": q,
        "qd_rad_s": arr[:, 3:5],
        "tau_Nm": tau_from,
        "tracking": np.zeros(t.size, dtype=bool),
        "xd_m": np.full((t.size, 2), np.nan),
        "fw_dx_m": np.full((t.size, 2), np.nan),
    }
    out: dict[str, Any] = {}
    try:
        td = decode_frames((m for _, m in board), source="board frames")
    except TraceError as e:  # nothing (of the protocol) came from the board
        out.update(
            states_seen=[],
            fault_before_stop="NONE",
            reached_tracking=False,
            board_status_frames=0,
            telemetry_frames=0,
            rms_window_mm=None,
            max_window_mm=None,
            board_frames_error=str(e),
        )
        return out, series
    # simulated time at which the drives read each board frame
    t_st = np.array([ts for ts, m in board if m.arbitration_id == BOARD_STATUS_ID and m.dlc == 8])
    t_tm = np.array([ts for ts, m in board if m.arbitration_id == BOARD_TELEMETRY_ID and m.dlc == 8])
    states = td.status_state
    tracking_idx = np.nonzero(states == STATE_TRACKING)[0]
    fault_idx = np.nonzero(states == STATE_FAULT)[0]
    out["states_seen"] = sorted({STATE_NAMES.get(int(s), str(s)) for s in states})
    out["fault_before_stop"] = (
        FAULT_NAMES.get(int(td.status_fault[fault_idx[0]]), "?") if fault_idx.size else "NONE"
    )
    out["reached_tracking"] = bool(tracking_idx.size)
    out["final_status_state"] = STATE_NAMES.get(int(states[-1]), str(int(states[-1]))) if states.size else None
    out["board_status_frames"] = int(states.size)
    out["telemetry_frames"] = int(td.telem_t_s.size)
    if not tracking_idx.size or t_tm.size == 0:
        out.update(rms_window_mm=None, max_window_mm=None)
        return out, series
    t_first = float(t_st[tracking_idx[0]])
    last_tr = float(t_st[tracking_idx[-1]])
    # how long the arm tracked: from the first to the last Board_Status in TRACKING (plant time)
    out["tracking_start_status_s"] = t_first
    out["tracked_until_s"] = last_tr
    out["tracked_s"] = last_tr - t_first
    sel = (t_tm >= t_first) & (t_tm <= last_tr)
    if not sel.any():
        out.update(rms_window_mm=None, max_window_mm=None)
        return out, series
    x_true = M.ee_position(np.column_stack([np.interp(t_tm[sel], t, q[:, j]) for j in range(2)]), params)
    t0 = fit_tracking_start(t_tm[sel], x_true, td.err_m[sel], t_first)
    out["tracking_start_fit_s"] = t0
    mask = (t >= t0) & (t <= last_tr)
    xd = np.full((t.size, 2), np.nan)
    xd[mask] = M.PAPER_CIRCLE.eval(t[mask] - t0)[0]
    m = M.tracking_metrics(
        t,
        q,
        tau_from,
        xd,
        mask,
        params=params,
        window_s=scn.values["run"]["window_s"],
        elbow=elbow_sign(scn),
        frame_dlcs=td.all_dlc,
        bus_duration_s=duration_s,
    )
    out.update(m)
    out["fw_rms_window_mm"] = M.fw_rms_window_mm(t_tm[sel], td.err_m[sel], t0, scn.values["run"]["window_s"])
    fw_dx = np.full((t.size, 2), np.nan)
    for j in range(2):
        fw_dx[mask, j] = np.interp(t[mask], t_tm[sel], td.err_m[sel][:, j])
    # every Board_Telemetry frame as received (plant time, the controller's Delta X): the board's clock is
    # their count (one per telemetry_period_ticks of its ticks), see host.soak_realtime.board_clock
    series.update(tracking=mask, xd_m=xd, fw_dx_m=fw_dx, tm_t_s=t_tm, tm_err_m=td.err_m)
    return out, series


def format_report(rep: RealtimeReport) -> str:
    """A few lines for the terminal."""
    m = rep.metrics

    def f(v: Any, nd: int = 3) -> str:
        if v is None:
            return "-"
        if isinstance(v, list):
            return "/".join(f(x, nd) for x in v)
        return f"{v:.{nd}f}" if isinstance(v, float) else str(v)

    lines = [
        f"{rep.scenario.name} real time over {rep.transport} ({rep.variant}), {rep.duration_s:g} s:",
        f"  states {', '.join(m.get('states_seen', []))}; fault before stop {m.get('fault_before_stop')}",
        (
            f"  tracked {f(m.get('tracked_s'), 2)} s of the {rep.duration_s:g} s run (TRACKING from "
            f"{f(m.get('tracking_start_status_s'), 2)} s to {f(m.get('tracked_until_s'), 2)} s)"
        ),
        (
            f"  true error RMS t>={rep.scenario.values['run']['window_s']:g}s {f(m.get('rms_window_mm'))} mm, "
            f"max {f(m.get('max_window_mm'))} mm "
            f"(controller's own: {f(m.get('fw_rms_window_mm'))} mm); TV/s {f(m.get('tv_per_s_Nm_s'), 0)} N m/s"
        ),
        (
            f"  nsm_linux: tick wake-up jitter p99.9 {f(m.get('fw_jitter_p999_us'), 1)} us, max "
            f"{f(m.get('fw_jitter_max_us'), 1)} us, missed ticks {m.get('fw_missed_ticks')} (tolerated "
            f"{m.get('fw_overruns_tolerated')}), overruns reported to the firmware {m.get('fw_overruns')}, "
            f"exit {rep.exit_code}"
        ),
        (
            f"  plant: late ticks (> 0.5 ms) {m.get('plant_late_ticks')}, p99 lateness "
            f"{f(m.get('plant_p99_lateness_us'), 0)} us, resyncs {m.get('plant_resyncs')}, "
            f"SCHED_FIFO {m.get('plant_sched_fifo')}"
        ),
    ]
    for c in rep.checks:
        lines.append(f"  {'ok  ' if c['ok'] else 'FAIL'} {c['name']}: {f(c['value'])} (limit {c['limit']})")
    lines.append(f"outputs in {rep.out_dir}/: " + ", ".join(p.name for p in rep.files))
    lines.append("PASS" if rep.passed else "FAIL")
    return "\n".join(lines)
