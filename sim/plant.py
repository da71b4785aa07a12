"""The plant: the pymunk arm coupled to the two emulated drives on a CAN bus.

One :meth:`Plant.step_1ms` at simulated time ``t``:

1. the drives process every frame received since the last step (commands
   take effect at ``t``), run their watchdogs, sample the encoders at the
   arm's state ``q(t)`` and send the frames due at ``t``;
2. the arm advances from ``t`` to ``t + 1 ms`` with the drives' torques held.

So a controller that answers the encoder frame of ``t`` before the next step
has its torque applied over ``[t + 1 ms, t + 2 ms)``: one sample of transport
delay, as on the real bus with a 1 kHz controller.

Simulated time: call :meth:`Plant.step_1ms` in a loop (lockstep with the
controller; deterministic). Real time: :func:`run_realtime`.
"""

from __future__ import annotations

import ctypes
import functools
import gc
import math
import statistics
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from typing import Any

import can

from sim import native as N
from sim.arm import Arm
from sim.drive import DriveConfig, DrivePair
from sim.model import TABLE1, ArmParams
from sim.stall_probe import StallProbe

_PLANT_IN = N.PLANT_IN.pack_into


class Plant:
    """Arm + :class:`~sim.drive.DrivePair` on ``bus``.

    :param bus: python-can bus the drives use (for simulated timestamps on a
        ``virtual`` bus, open it with ``preserve_timestamps=True``).
    :param params: arm parameters (Table 1 defaults).
    :param q0_rad: initial joint angles (at rest).
    :param drive_configs: per-axis drive configuration.
    :param arm: an existing :class:`~sim.arm.Arm` to use instead of a new one.
    :param dt_s: plant step (1 ms).
    """

    def __init__(
        self,
        bus: can.BusABC,
        params: ArmParams = TABLE1,
        q0_rad: Sequence[float] = (0.0, 0.0),
        drive_configs: Sequence[DriveConfig] | None = None,
        arm: Arm | None = None,
        dt_s: float = 1e-3,
    ) -> None:
        self.arm = arm if arm is not None else Arm(params, q0_rad=q0_rad)
        self.drives = DrivePair(bus, drive_configs)
        self.dt_s = dt_s
        self.steps = 0
        self.tau_Nm: tuple[float, float] = (0.0, 0.0)
        #: steps made in one native call (sim_plant_step: both drives' encoders and the arm)
        self.native_steps = 0
        # the native step (sim.native): both drives' encoders and the arm's substeps in one C call
        self._native: functools.partial[int] | None = None
        self._h_s = dt_s / self.arm.substeps  # the arm's substep (Arm.step's h for dt_s)
        pio, arm_io = self.drives.native_io, self.arm.native_io
        if N.LIB is not None and pio is not None and arm_io is not None:
            pio.arm = ctypes.addressof(arm_io)
            self._native = functools.partial(N.LIB.sim_plant_step, ctypes.addressof(pio))

    @property
    def t_s(self) -> float:
        """Simulated time [s] (step count times dt, no accumulated rounding)."""
        return self.steps * self.dt_s

    def step_1ms(self, state: tuple[float, float, float, float] | None = None) -> None:
        """Drives at t (commands in, encoders out), then the arm from t to t + dt.

        :param state: the arm's :meth:`~sim.arm.Arm.state` now, if the caller has just read it.
        """
        q1, q2, w1, w2 = self.arm.state() if state is None else state
        now = self.t_s
        native, buf = self._native, self.drives.native_buf
        arm = self.arm
        if native is None or buf is None or not arm.checked:
            self.tau_Nm = self.drives.step((q1, q2), (w1, w2), now)
            arm.step(self.tau_Nm, self.dt_s)
            self.steps += 1
            return
        # native: DrivePair.step and Arm.step with the encoders' update and the substeps in one C call;
        # a drive whose update the C code declines (or whose watchdog expires) runs Drive.update
        drives = self.drives
        d1, d2 = drives.drives
        drives.poll(now)
        declined = 3
        tau = (d1.torque_Nm, d2.torque_Nm)  # Drive.update changes them only when it declines or faults
        if not (d1.watchdog_expires(now) or d2.watchdog_expires(now)):
            t1, t2 = arm.clamp_torque(tau)
            _PLANT_IN(buf, 0, q1, q2, w1, w2, now, t1, t2, self._h_s, 1, arm.substeps)
            declined = native()
        if declined & 1:
            d1.update(q1, w1, now)
        if declined & 2:
            d2.update(q2, w2, now)
        d1.emit(now)
        d2.emit(now)
        if declined:
            self.tau_Nm = (d1.torque_Nm, d2.torque_Nm)
            arm.step(self.tau_Nm, self.dt_s)
        else:
            self.tau_Nm = tau
            arm.stepped_natively((t1, t2), self.dt_s)
            self.native_steps += 1
        self.steps += 1

    def run(self, duration_s: float, on_step: Callable[[Plant], None] | None = None) -> None:
        """Simulated time: ``duration_s / dt_s`` steps, ``on_step(plant)`` after each."""
        for _ in range(round(duration_s / self.dt_s)):
            self.step_1ms()
            if on_step is not None:
                on_step(self)


@dataclass
class RealtimeStats:
    """Timing of a :func:`run_realtime` run. Lateness = wall time past a tick's deadline."""

    ticks: int = 0
    late_ticks: int = 0  # ticks started more than late_threshold_s after their deadline
    resyncs: int = 0  # times the loop fell more than max_lag_s behind and skipped ahead
    skipped_ticks: int = 0
    max_lateness_s: float = 0.0
    mean_lateness_s: float = 0.0
    p99_lateness_s: float = 0.0
    max_step_cost_s: float = 0.0
    mean_step_cost_s: float = 0.0
    lateness_s: list[float] = field(default_factory=list, repr=False)
    #: per resync: (simulated time s, lateness s, cost of the step before it s): a long step means the loop
    #: itself was slow (or blocked in a write), a short one that it woke up late
    resync_log: list[tuple[float, float, float]] = field(default_factory=list, repr=False)
    stopped_by: str | None = None  # what ended the loop before its last tick (``stop_on``), None: it ran them all
    gc_off: bool = False  # Python's cyclic garbage collector was off during the loop
    gc_cycles_freed: int = 0  # unreachable objects its collection found after the loop (what the pause kept)
    #: the steps longer than the probe's threshold, split into cpu / runq / blocked (StallProbe.summary); None: no probe
    stalls: dict[str, Any] | None = None


def run_realtime(
    plant: Plant,
    duration_s: float,
    on_tick: Callable[[Plant], None] | None = None,
    late_threshold_s: float = 0.5e-3,
    max_lag_s: float = 20e-3,
    stamp_wall_clock: bool = True,
    gc_off: bool = True,
    stop_on: tuple[type[BaseException], ...] = (),
    probe: StallProbe | None = None,
) -> RealtimeStats:
    """Step ``plant`` at 1/dt_s wall clock (``time.monotonic``, sleeping between ticks).

    Tick ``k`` is due at ``start + k dt``. When the loop is late it runs the
    missed ticks back to back (simulated time keeps up with wall time); when it
    is more than ``max_lag_s`` behind it skips ahead (a *resync*; simulated time
    then lags wall time by the skipped ticks, counted in ``skipped_ticks``).
    With ``stamp_wall_clock`` the drives' frames carry ``time.time()``-based
    timestamps (epoch at simulated t = 0 plus simulated time).

    ``on_tick(plant)`` runs after every step (e.g. to record).

    ``gc_off``: Python's cyclic garbage collector is off during the loop and runs once after it (the count
    of unreachable objects it then frees is in ``gc_cycles_freed``). A full collection walks every live
    object: with 400,000 recorded frames one pause took 0.5 - 0.65 s on this project's loaded 2-core VM,
    far past ``max_lag_s`` (a resync, and a stall that the board sees as the arm stopping).
    Reference counting still frees everything that is not a cycle.

    ``stop_on``: exceptions (e.g. the bus failing: the other process exited) that end the loop early instead
    of propagating; the ticks done are kept and the exception's text is in ``stopped_by``.

    ``probe``: a :class:`sim.stall_probe.StallProbe` that splits every long step into cpu / runq / blocked
    time and records where it was (``stalls``).
    """
    dt = plant.dt_s
    n = round(duration_s / dt)
    if stamp_wall_clock:
        plant.drives.timestamp_offset_s = time.time() - plant.t_s
    stats = RealtimeStats()
    lat: list[float] = []
    costs: list[float] = []
    gc_was_on = gc.isenabled()
    if gc_off:
        gc.disable()
    if probe is not None:
        probe.start()
    try:
        _loop(plant, n, dt, on_tick, late_threshold_s, max_lag_s, stamp_wall_clock, stats, lat, costs, probe)
    except stop_on as e:
        stats.stopped_by = f"{type(e).__name__}: {e}" + (f" ({e.__cause__})" if e.__cause__ else "")
    finally:
        if probe is not None:
            probe.stop()
            stats.stalls = probe.summary()
        if gc_off and gc_was_on:
            gc.enable()
    if gc_off:
        stats.gc_off = True
        stats.gc_cycles_freed = gc.collect()
    stats.ticks = len(lat)
    if lat:
        stats.lateness_s = lat
        stats.max_lateness_s = max(lat)
        stats.mean_lateness_s = statistics.fmean(lat)
        srt = sorted(lat)
        stats.p99_lateness_s = srt[min(len(srt) - 1, math.ceil(0.99 * len(srt)) - 1)]
        stats.max_step_cost_s = max(costs)
        stats.mean_step_cost_s = statistics.fmean(costs)
    return stats


def _loop(
    plant: Plant,
    n: int,
    dt: float,
    on_tick: Callable[[Plant], None] | None,
    late_threshold_s: float,
    max_lag_s: float,
    stamp_wall_clock: bool,
    stats: RealtimeStats,
    lat: list[float],
    costs: list[float],
    probe: StallProbe | None = None,
) -> None:
    """The ticks of :func:`run_realtime` (lateness into ``lat``, step cost into ``costs``)."""
    start = time.monotonic()
    k = 0
    while k < n:
        deadline = start + k * dt
        now = time.monotonic()
        if now < deadline:
            time.sleep(deadline - now)
            now = time.monotonic()
        late = now - deadline
        if late > max_lag_s:
            skip = int(late / dt)
            start += skip * dt  # shift the schedule: simulated time slips
            stats.resyncs += 1
            stats.resync_log.append((plant.t_s, late, costs[-1] if costs else 0.0))
            stats.skipped_ticks += skip
            if stamp_wall_clock:
                plant.drives.timestamp_offset_s += skip * dt
            late -= skip * dt
        lat.append(late)
        if late > late_threshold_s:
            stats.late_ticks += 1
        if probe is not None:
            probe.begin(plant.t_s)
        plant.step_1ms()
        if on_tick is not None:
            on_tick(plant)
        if probe is not None:
            probe.end()
        costs.append(time.monotonic() - now)
        k += 1
