"""Deterministic lockstep software-in-the-loop: firmware library + plant, frames over python-can.

One simulated millisecond ``i`` (``t_i = i * 1 ms``):

1. ``plant.step_1ms()``: the drives act on the board's frames of tick
   ``i - 1``, sample the encoders at ``q(t_i)`` and send Heartbeat /
   Get_Encoder_Estimates on the plant-side bus; the arm advances to ``t_{i+1}``
   with the drives' torques held;
2. the harness takes every frame that reached the firmware-side bus (a second
   python-can ``virtual`` bus object on the same, per-run unique channel) and
   pushes it into the library (``nsm_sil_rx_push``);
3. ``nsm_sil_set_time_us(t_i)``, ``nsm_sil_tick()``: the firmware tick
   (drain, supervise, control, send);
4. every frame the firmware queued (``nsm_sil_tx_pop``) goes out on the
   firmware-side bus; the drives read it at step ``i + 1``.

So all torque and encoder data crosses the bus as frames, with the one-sample
transport delay of a real 1 kHz controller. Nothing reads a clock: the run is
a pure function of the scenario (two runs give byte-identical traces).
See docs/sil.md.

The public API: :func:`run_lockstep` (one run) -> :class:`LockstepResult` (named arrays, its
:meth:`~LockstepResult.metrics`), and the :class:`FrameInjector` hook the fault injector
(:mod:`host.fault_inject`) implements. Writing a run's files is :mod:`host.runs`; the
scenario-to-plant mapping :mod:`host.plant_config` (re-exported here for the scripts that import
it from this module).
"""

from __future__ import annotations

import ctypes
import gc
import math
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import can
import numpy as np
import numpy.typing as npt

from host import metrics as M
from host.bus import LockstepBus
from host.plant_config import arm_params, configure_library, drive_configs, elbow_sign, path_model, start_pose
from host.scenario import Scenario
from host.sil_lib import (
    STEP_FRAME,
    STEP_FRAME_HEAD,
    STEP_FRAMES,
    STEP_IN,
    STEP_OUT,
    STEP_OUT_OFFSET,
    STEP_RX_OFFSET,
    STEP_TX_OFFSET,
    SilLib,
)
from host.trace_io import TRACE_CHANNEL, TraceWriter
from host.vocab import FAULT_NAMES, STATE_NAMES, STATE_TRACKING, TICK_US
from sim.plant import Plant

__all__ = [
    "OUT_ROOT",
    "REPO_ROOT",
    "TICK_US",
    "FrameInjector",
    "LockstepResult",
    "LoopData",
    "ProgressFn",
    "arm_params",
    "configure_library",
    "drive_configs",
    "elbow_sign",
    "run_lockstep",
    "start_pose",
]

FloatArray = npt.NDArray[np.float64]
REPO_ROOT = Path(__file__).resolve().parent.parent
OUT_ROOT = REPO_ROOT / "out"


# --------------------------------------------------------------------------- result


@dataclass
class LockstepResult:
    """Arrays of one lockstep run, one row per tick ``i`` (time ``t_i``)."""

    scenario: Scenario
    variant: str
    t_s: FloatArray  # (n,)
    q_rad: FloatArray  # (n, 2) true joint angles at t_i (before the step)
    qd_rad_s: FloatArray  # (n, 2)
    tau_Nm: FloatArray  # (n, 2) torque the drives applied over [t_i, t_i+1)
    state: npt.NDArray[np.int64]  # (n,) firmware state after tick i
    tracking: npt.NDArray[np.bool_]  # (n,) tick i's control step used the tracking reference
    xd_m: FloatArray  # (n, 2) desired position (NaN outside tracking)
    fw_dx_m: FloatArray  # (n, 2) controller's Delta X after tick i (from the status)
    final_state: str
    final_fault: str
    overruns: int
    frame_dlcs: list[int]
    trace_path: Path | None
    wall_s: float
    firmware_params: list[tuple[str, float]]
    library: str = ""
    drive_counters: list[dict[str, int]] = field(default_factory=list)
    timing_s: dict[str, float] = field(default_factory=dict)

    @property
    def duration_s(self) -> float:
        return float(self.t_s.size) * TICK_US * 1e-6

    @property
    def speed_ratio(self) -> float:
        """Simulated time over wall time."""
        return self.duration_s / self.wall_s if self.wall_s > 0 else math.inf

    def metrics(self) -> dict[str, Any]:
        """:func:`host.metrics.tracking_metrics` of this run (true end-effector position)."""
        scn = self.scenario
        m = M.tracking_metrics(
            self.t_s,
            self.q_rad,
            self.tau_Nm,
            self.xd_m,
            self.tracking,
            params=arm_params(scn),
            window_s=scn.values["run"]["window_s"],
            elbow=elbow_sign(scn),
            overruns=self.overruns,
            frame_dlcs=self.frame_dlcs,
            bus_duration_s=self.duration_s,
        )
        # the firmware's own view (nominal kinematics from the encoder data), for comparison
        idx = np.nonzero(self.tracking)[0]
        if idx.size:
            m["fw_rms_window_mm"] = M.fw_rms_window_mm(
                self.t_s[idx], self.fw_dx_m[idx], self.t_s[idx[0]], scn.values["run"]["window_s"]
            )
        m.update(M.run_outcome(self.final_state, self.final_fault, self.tracking))
        return m


# --------------------------------------------------------------------------- fault-injection hook


class FrameInjector:
    """Hook between the firmware and the drives; this base class does nothing.

    ``run_lockstep(..., injector=...)`` calls, once: ``start(lib, plant)`` before the
    first tick and ``finish()`` after the last; per tick ``i``: ``before_plant(i)``
    (before the plant step), ``to_board(i, frames)`` (the drives' frames read from the
    bus, in order; returns those the firmware receives), ``before_tick(i)`` (just before
    ``nsm_sil_tick``), ``to_drives(i, frames)`` (the firmware's frames; returns those
    that go on the bus). The trace records what the firmware received and what it sent
    (before ``to_drives``). The implementation is :class:`host.fault_inject.Injector`
    (docs/sil.md).
    """

    def start(self, lib: SilLib, plant: Plant) -> None:
        pass

    def before_plant(self, i: int) -> None:
        pass

    def to_board(self, i: int, frames: list[can.Message]) -> list[can.Message]:
        return frames

    def before_tick(self, i: int) -> None:
        pass

    def to_drives(self, i: int, frames: list[can.Message]) -> list[can.Message]:
        return frames

    def finish(self) -> None:
        pass


# --------------------------------------------------------------------------- the loop


ProgressFn = Callable[[float, float], None]  # (simulated s done, total s)


@dataclass
class LoopData:
    """What the tick loop recorded, one row per tick (the raw material of :class:`LockstepResult`)."""

    t_s: FloatArray
    q_rad: FloatArray
    qd_rad_s: FloatArray
    tau_Nm: FloatArray
    state: npt.NDArray[np.int64]
    fw_dx_m: FloatArray
    frame_dlcs: list[int]
    wall_s: float
    timing_s: dict[str, float]


def run_lockstep(
    scn: Scenario,
    variant: str = "float",
    trace_path: Path | None = None,
    lib: SilLib | None = None,
    progress: ProgressFn | None = None,
    profile: bool = False,
    injector: FrameInjector | None = None,
) -> LockstepResult:
    """Run ``scn`` in lockstep with the firmware library ``variant``; optionally write the trace.

    :param profile: time the plant, bus and firmware parts of every tick
        (``result.timing_s``; adds a little overhead).
    :param injector: fault-injection hook (:class:`FrameInjector`; ``None``: none).
    """
    lib = lib or SilLib(variant)
    fw_params = configure_library(lib, scn)
    params = arm_params(scn)
    fw_bus, plant_bus = LockstepBus.pair("nsm-sil")
    writer = TraceWriter(trace_path)
    try:
        plant = Plant(plant_bus, params, q0_rad=start_pose(scn, params), drive_configs=drive_configs(scn))
        n = round(scn.values["run"]["duration_s"] * 1e6 / TICK_US)
        delay_s = scn.values["run"]["transport_delay_ms"] * 1e-3
        if injector is not None:
            injector.start(lib, plant)
        # the collector off during the ticks: they make no reference cycles (reference counting frees
        # everything), and its passes over the trace's pending frames cost about 4 % of a tick
        gc_was_on = gc.isenabled()
        gc.disable()
        try:
            res = _loop(lib, plant, fw_bus, plant_bus, writer, n, progress, profile, delay_s, injector)
        finally:
            if gc_was_on:
                gc.enable()
        if injector is not None:
            injector.finish()
    finally:
        writer.close()
        fw_bus.shutdown()
        plant_bus.shutdown()
    t_s, state = res.t_s, res.state
    st = lib.status()
    # tick i's control step used the state it had after tick i - 1
    pre = np.concatenate(([0], state[:-1]))
    tracking = pre == STATE_TRACKING
    xd = np.full((t_s.size, 2), np.nan)
    idx = np.nonzero(tracking)[0]
    if idx.size:
        xd[idx] = path_model(scn).eval(t_s[idx] - t_s[idx[0]])[0]
    return LockstepResult(
        scenario=scn,
        variant=lib.variant,
        t_s=t_s,
        q_rad=res.q_rad,
        qd_rad_s=res.qd_rad_s,
        tau_Nm=res.tau_Nm,
        state=state,
        tracking=tracking,
        xd_m=xd,
        fw_dx_m=res.fw_dx_m,
        final_state=STATE_NAMES.get(int(st.state), str(st.state)),
        final_fault=FAULT_NAMES.get(int(st.fault), str(st.fault)),
        overruns=int(st.overruns),
        frame_dlcs=res.frame_dlcs,
        trace_path=trace_path,
        wall_s=res.wall_s,
        firmware_params=fw_params,
        library=str(lib.path),
        drive_counters=[dict(d.counters) for d in plant.drives.drives],
        timing_s=res.timing_s,
    )


class _BusTimer:
    """Wraps ``bus.send`` / ``bus.recv`` to add up the time spent in them, until :meth:`stop`."""

    def __init__(self, bus: can.BusABC) -> None:
        self.bus = bus
        self.total_s = 0.0
        self._send, self._recv = bus.send, bus.recv
        pc = time.perf_counter

        def timed_send(msg: can.Message, timeout: float | None = None) -> None:
            a = pc()
            self._send(msg, timeout)
            self.total_s += pc() - a

        def timed_recv(timeout: float | None = None) -> can.Message | None:
            a = pc()
            m = self._recv(timeout)
            self.total_s += pc() - a
            return m

        bus.send = timed_send  # type: ignore[method-assign]
        bus.recv = timed_recv  # type: ignore[method-assign]

    def stop(self) -> float:
        """Put the bus's own methods back; returns the time spent in them [s]."""
        self.bus.send, self.bus.recv = self._send, self._recv  # type: ignore[method-assign]
        return self.total_s


def _loop(
    lib: SilLib,
    plant: Plant,
    fw_bus: LockstepBus,
    plant_bus: can.BusABC,
    writer: TraceWriter,
    n: int,
    progress: ProgressFn | None,
    profile: bool,
    delay_s: float = 1e-3,
    injector: FrameInjector | None = None,
) -> LoopData:
    arm_state = plant.arm.state
    after_step = plant.arm.state_after_step
    step = plant.step_1ms
    split = delay_s < 1e-3 - 1e-12
    drives, arm = plant.drives, plant.arm
    recv_all = fw_bus.recv_all
    send = fw_bus.send
    rx_push = lib.rx_push
    set_time = lib.set_time_us
    tx_pop = lib.tx_pop
    # one ctypes call per tick (nsm_sil_step): the RX frames in, the tick, the TX frames and the
    # state / Delta X out, through the library's step buffer
    fw_step = lib.step
    io = lib.step_io
    pack_in = STEP_IN.pack_into
    pack_frame = STEP_FRAME.pack_into
    unpack_out = STEP_OUT.unpack_from
    unpack_head = STEP_FRAME_HEAD.unpack_from
    data_at = STEP_FRAME_HEAD.size + 3  # STEP_FRAME: id, dlc, 3 pad bytes, the data
    fsize = STEP_FRAME.size
    fid, fdlc, fbuf = ctypes.c_uint32(), ctypes.c_uint8(), (ctypes.c_uint8 * 8)()
    # pointers (not byref): the PIL target (host.pil_target) fills them from Python too
    fid_ref, fdlc_ref = ctypes.pointer(fid), ctypes.pointer(fdlc)
    pending = writer.pending
    buf_add = pending.extend
    chunk = writer.chunk
    flush = writer.flush
    Message = can.Message
    chan = TRACE_CHANNEL

    states: list[int] = []
    qs: list[tuple[float, float, float, float]] = []
    taus: list[tuple[float, float]] = []
    dxs: list[tuple[float, float]] = []
    dlcs: list[int] = []
    state_add = states.append
    q_add, tau_add, dx_add, dlc_add = qs.append, taus.append, dxs.append, dlcs.extend
    pc = time.perf_counter
    t_plant = t_bus = t_fw = t_trace = 0.0
    a = b = c = e = 0.0
    # profile: time the python-can calls made by the drives separately from the plant's own work
    bus_timer = _BusTimer(plant_bus) if profile else None
    progress_every = 500
    wall0 = pc()
    for i in range(n):
        t = i * 1e-3
        if profile:
            a = pc()
        if injector is not None:
            injector.before_plant(i)
            st = arm_state()
        else:  # nothing but the plant's step moves the arm: the state it left (cheaper to read), if native
            st = after_step() or arm_state() if i else arm_state()
        q_add(st)
        if split:
            # diagnostic: drives at t (encoders out), arm to t + delay on the old torque; the new
            # torque is taken after the firmware tick (below)
            tau_old = drives.step((st[0], st[1]), (st[2], st[3]), t)
            if delay_s > 0.0:
                arm.step(tau_old, delay_s)
        else:
            step(st)
            tau_add(plant.tau_Nm)
        if profile:
            b = pc()
            t_plant += b - a
        rx: list[can.Message] = recv_all()
        if injector is not None:
            rx = injector.to_board(i, rx)
        if profile:
            c = pc()
            t_bus += c - b
        n_rx = len(rx)
        if injector is not None or n_rx > STEP_FRAMES:
            # the frames one by one, then the injector's actions just before the tick
            for msg in rx:
                rx_push(msg.arbitration_id, msg.dlc, bytes(msg.data))
            n_rx = 0
            set_time(i * TICK_US)
            if injector is not None:
                injector.before_tick(i)
        else:
            off = STEP_RX_OFFSET
            for msg in rx:
                pack_frame(io, off, msg.arbitration_id, msg.dlc, msg.data)
                off += fsize
        pack_in(io, 0, i * TICK_US, n_rx)
        fw_step()
        n_tx, state, _fault, _refused, dx0, dx1 = unpack_out(io, STEP_OUT_OFFSET)
        state_add(state)
        dx_add((dx0, dx1))
        out: list[can.Message] = []
        off = STEP_TX_OFFSET
        for _ in range(n_tx):
            fi, d = unpack_head(io, off)
            # positional (cheaper): timestamp, id, extended, remote, error, channel, dlc, data, fd, rx; the
            # data a new bytearray sliced from the step buffer (the Message keeps it without a copy)
            out.append(Message(t, fi, False, False, False, chan, d, io[off + data_at:off + data_at + d], False, False))
            off += fsize
        if n_tx == STEP_FRAMES:  # more than the step buffer holds: the rest one by one
            while tx_pop(fid_ref, fdlc_ref, fbuf) == 1:
                d = fdlc.value
                out.append(
                    Message(
                        timestamp=t, arbitration_id=fid.value, is_extended_id=False, dlc=d,
                        data=bytes(fbuf[:d]), is_rx=False, channel=chan,
                    )
                )
        if profile:
            e = pc()
            t_fw += e - c
        for msg in rx:
            msg.timestamp = t
            msg.channel = chan
        buf_add(rx)
        buf_add(out)
        if injector is not None:
            out = injector.to_drives(i, out)
        for msg in out:
            send(msg)
        if profile:
            t_bus += pc() - e
        if split:
            drives.poll(t + delay_s)
            tau_new = drives.torque_Nm
            arm.step(tau_new, 1e-3 - delay_s)
            plant.tau_Nm = tau_new
            plant.steps += 1
            tau_add(tau_new)
        if len(pending) >= chunk:
            if profile:
                f0 = pc()
                dlc_add([m.dlc for m in pending])
                flush()
                t_trace += pc() - f0
            else:
                dlc_add([m.dlc for m in pending])
                flush()
        if progress is not None and i % progress_every == 0:
            progress(t, n * 1e-3)
    f0 = pc()
    dlc_add([m.dlc for m in pending])
    flush()
    t_trace += pc() - f0
    wall = pc() - wall0
    if progress is not None:
        progress(n * 1e-3, n * 1e-3)
    timing: dict[str, float] = {}
    if bus_timer is not None:
        tb = bus_timer.stop()
        timing = {
            "plant_s": t_plant - tb,
            "bus_s": t_bus + tb,
            "firmware_s": t_fw,
            "trace_s": t_trace,
            "other_s": wall - t_plant - t_bus - t_fw - t_trace,
            "wall_s": wall,
            "ticks": float(n),
        }
    arr = np.array(qs, dtype=float).reshape(-1, 4)
    t_s = np.arange(n, dtype=float) * 1e-3
    return LoopData(
        t_s=t_s,
        q_rad=arr[:, 0:2].copy(),
        qd_rad_s=arr[:, 2:4].copy(),
        tau_Nm=np.array(taus, dtype=float).reshape(-1, 2),
        state=np.array(states, dtype=np.int64),
        fw_dx_m=np.array(dxs, dtype=float).reshape(-1, 2),
        frame_dlcs=dlcs,
        wall_s=wall,
        timing_s=timing,
    )
