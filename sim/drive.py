"""Emulated ODrive-like motor drives as CAN nodes on any python-can bus.

Each :class:`Drive` speaks the ODrive firmware 0.6.x "CAN Simple" subset in the
project's DBC (:mod:`sim.protocol`): it receives ``Set_Axis_State``,
``Set_Controller_Mode``, ``Set_Input_Torque``, ``Estop`` and ``Clear_Errors``
and sends ``Heartbeat`` (every ``heartbeat_ms``) and ``Get_Encoder_Estimates``
(every ``encoder_ms``; also on a remote-frame request, like ODrive).

Time is always passed in (``now_s``); nothing here reads a clock, so the same
code runs in simulated time (deterministic, the caller advances 1 ms at a time)
and in real time (:func:`sim.plant.run_realtime`). Sent frames carry
``timestamp = now_s + timestamp_offset_s``; a python-can ``virtual`` bus keeps
that timestamp only if the *sending* bus was opened with
``preserve_timestamps=True`` (otherwise it stamps wall-clock time).

State machine (see ``docs/plant.md`` for the full table):

- boot: ``IDLE``, no error, control mode ``default_control_mode``.
- ``Set_Axis_State(CLOSED_LOOP_CONTROL)``: enters closed loop only if there is
  no error and the control mode is ``TORQUE_CONTROL``. A request the
  emulation cannot carry out (closed loop in another control mode, any state
  but ``IDLE`` and ``CLOSED_LOOP_CONTROL``: calibration and the other
  procedures are not emulated) goes ``IDLE`` and reports
  ``Procedure_Result = INVALID_STATE`` (0.6 has INVALID_STATE as a procedure
  result; its ``Axis_Error`` bit 0x1 is INITIALIZING); no error bit is set.
- ``Set_Input_Torque``: stored; applied, clamped to ``torque_limit_Nm``, only
  in closed loop. It feeds the command watchdog.
- watchdog: in closed loop, more than ``watchdog_ms`` without a
  ``Set_Input_Torque`` sets ``WATCHDOG_TIMER_EXPIRED`` and goes ``IDLE``.
- ``Estop``: sets ``ESTOP_REQUESTED`` and goes ``IDLE``; ``Clear_Errors``
  clears all error bits (the state stays ``IDLE``).
- A joint state the encoder cannot represent (NaN/inf from a blown-up
  simulation, or so large that the count or the float32 estimate overflows)
  never raises: it is counted (``plant_fault``), sets ``MISSING_ESTIMATE``
  and goes ``IDLE``; the encoder estimates keep their last values and the PLL
  re-locks on the next usable sample.
- Every state change zeroes the stored input torque, so a drive never resumes
  on a torque commanded before it was last disarmed.

Bad frames never raise: each is counted in :attr:`Drive.counters` (or
:attr:`DrivePair.counters` for frames no drive owns) and dropped.

Encoder and velocity estimate: the joint angle is converted to turns and
quantised to ``cpr`` counts per turn (``floor``, as an incremental count).
The drive's position and velocity estimates come from ODrive's encoder PLL
(``encoder.cpp``), run at ``pll_rate_hz`` (ODrive: 8 kHz) on encoder samples
interpolated linearly between the 1 ms plant samples::

    pos += dt * vel                       # predict
    delta = count - floor(pos)            # discrete phase detector [counts]
    pos += dt * kp * delta                # kp = 2 * bandwidth
    vel += dt * ki * delta                # ki = kp**2 / 4 (critically damped)
    if |vel| < 0.5 * dt * ki: vel = 0     # ODrive's zero-velocity snap

``cpr=None`` gives an ideal encoder (no quantisation, continuous phase
detector, no snap); ``pll_bandwidth_rad_s=None`` reports the (quantised)
position and the plant's true velocity, bypassing the PLL.
"""

from __future__ import annotations

import ctypes
import functools
import math
import struct
from collections import Counter
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import Any

import can

from sim import native as N
from sim import protocol as P

TWO_PI = 2.0 * math.pi
_EPS_S = 1e-9  # tolerance on time comparisons (sums of 1 ms steps)
_CMD_BITS, _CMD_MASK, _CLOSED_LOOP = P.CMD_BITS, P.CMD_MASK, P.CLOSED_LOOP_CONTROL
_F32_MAX = 3.4028234663852886e38  # largest float32: an estimate beyond it cannot be sent

_ENC = struct.Struct(P.FAST_CODECS["Get_Encoder_Estimates"].fmt)
_HB = struct.Struct(P.FAST_CODECS["Heartbeat"].fmt)
_TORQUE = struct.Struct(P.FAST_CODECS["Set_Input_Torque"].fmt)
_STATE = struct.Struct(P.FAST_CODECS["Set_Axis_State"].fmt)
_MODE = struct.Struct(P.FAST_CODECS["Set_Controller_Mode"].fmt)

_VALID_CONTROL_MODES = (P.VOLTAGE_CONTROL, P.TORQUE_CONTROL, P.VELOCITY_CONTROL, P.POSITION_CONTROL)


@dataclass(frozen=True)
class DriveConfig:
    """Configuration of one emulated drive.

    :param torque_limit_Nm: output clamp; not from the paper (a guess that
        holds the arm in the vertical plane with margin).
    :param watchdog_ms: command watchdog; ``None`` disables it.
    :param heartbeat_ms: Heartbeat period.
    :param encoder_ms: Get_Encoder_Estimates period.
    :param cpr: encoder counts per turn; ``None`` is an ideal encoder.
    :param pll_bandwidth_rad_s: encoder PLL bandwidth (ODrive default 1000);
        ``None`` bypasses the PLL (position = measurement, velocity = true).
    :param pll_rate_hz: rate of the PLL inside the drive (ODrive: 8 kHz).
    :param default_control_mode: control mode at boot. ODrive boots in
        ``POSITION_CONTROL``, so the controller must send
        ``Set_Controller_Mode(TORQUE_CONTROL)`` before closed loop; pass
        ``TORQUE_CONTROL`` to model a drive configured that way.
    :param ignore_idle: the first ``ignore_idle`` ``Set_Axis_State(IDLE)``
        requests after power-on are ignored (counted as ``idle_ignored``): a
        drive that missed them; the board must re-send until the heartbeat
        says IDLE (the fault matrix's ``ignore_idle`` sets it at run time,
        :meth:`Drive.ignore_idle_requests`).
    """

    torque_limit_Nm: float = 60.0
    watchdog_ms: float | None = 10.0
    heartbeat_ms: float = 10.0
    encoder_ms: float = 1.0
    cpr: int | None = 2**16
    pll_bandwidth_rad_s: float | None = 1000.0
    pll_rate_hz: float = 8000.0
    default_control_mode: int = P.POSITION_CONTROL
    ignore_idle: int = 0

    def __post_init__(self) -> None:
        if self.torque_limit_Nm < 0.0:
            raise ValueError("torque_limit_Nm must be >= 0")
        if self.cpr is not None and self.cpr < 1:
            raise ValueError("cpr must be >= 1 or None")
        if self.heartbeat_ms <= 0.0 or self.encoder_ms <= 0.0:
            raise ValueError("periods must be > 0")
        if self.ignore_idle < 0:
            raise ValueError("ignore_idle must be >= 0")
        if self.pll_bandwidth_rad_s is not None:
            kp_dt = 2.0 * self.pll_bandwidth_rad_s / self.pll_rate_hz
            # Discrete PLL poles: z^2 - (2 - kp dt - ki dt^2) z + (1 - kp dt) = 0
            # (continuous detector). Require both inside the unit circle.
            ki_dt2 = 0.25 * kp_dt * kp_dt
            if not (0.0 < kp_dt < 2.0 and 0.0 < ki_dt2 < 4.0 - 2.0 * kp_dt):
                raise ValueError("PLL unstable: lower pll_bandwidth_rad_s or raise pll_rate_hz")


class Drive:
    """One emulated ODrive axis (CAN node ``axis_id``).

    Use it alone with its own ``bus`` (:meth:`step` drains the bus), or through
    :class:`DrivePair`, which drains one bus and calls :meth:`handle_frame`,
    :meth:`update` and :meth:`emit` of both drives.
    """

    def __init__(self, axis_id: int, bus: can.BusABC | None, config: DriveConfig = DriveConfig()) -> None:
        if axis_id not in P.AXES:
            raise ValueError(f"axis_id must be one of {P.AXES}")
        self.axis_id = axis_id
        self.bus = bus
        self.config = config
        #: Added to now_s in the timestamps of sent frames.
        self.timestamp_offset_s = 0.0
        #: Per-reason counters of dropped frames and of events (see docs/plant.md).
        self.counters: Counter[str] = Counter()

        cmds = P.cmd_ids()
        base = axis_id << P.CMD_BITS
        self.id_heartbeat = base | cmds["Heartbeat"]
        self.id_encoder = base | cmds["Get_Encoder_Estimates"]
        self._lengths = {cmd: P.axis_message(axis_id, name).length for name, cmd in cmds.items()}
        self._handlers: dict[int, Callable[[bytes, float], None]] = {
            cmds["Set_Axis_State"]: self._on_set_axis_state,
            cmds["Set_Controller_Mode"]: self._on_set_controller_mode,
            cmds["Set_Input_Torque"]: self._on_set_input_torque,
            cmds["Estop"]: self._on_estop,
            cmds["Clear_Errors"]: self._on_clear_errors,
        }
        self._rtr = {cmds["Heartbeat"]: self._heartbeat_msg, cmds["Get_Encoder_Estimates"]: self._encoder_msg}

        self._wd_s = None if config.watchdog_ms is None else config.watchdog_ms * 1e-3
        self._hb_period_s = config.heartbeat_ms * 1e-3
        self._enc_period_s = config.encoder_ms * 1e-3
        self._cpr = config.cpr
        self._pll_on = config.pll_bandwidth_rad_s is not None
        self._scale = 1.0 / config.cpr if config.cpr is not None else 1.0  # PLL units -> turns
        self._torque_limit = config.torque_limit_Nm
        self._len_torque = self._lengths[cmds["Set_Input_Torque"]]
        self._cmd_torque = cmds["Set_Input_Torque"]
        if config.pll_bandwidth_rad_s is not None:
            self._kp = 2.0 * config.pll_bandwidth_rad_s
            self._ki = 0.25 * self._kp * self._kp
        #: PLL constants per span between samples [s]: (substeps, dt, kp dt, ki dt)
        self._pll_consts: dict[float, tuple[int, float, float, float]] = {}
        # the PLL loop in C when sim/native's library is loaded (the same doubles; sim.native)
        self._pll_io = N.PllIO() if N.LIB is not None else None
        self._pll_io_k: tuple[int, float, float, float] | None = None
        self._pll_c = (
            functools.partial(N.LIB.sim_pll_run, ctypes.addressof(self._pll_io))
            if N.LIB is not None and self._pll_io is not None else None
        )
        self.reset()

    # --- lifecycle --------------------------------------------------------------

    def reset(self) -> None:
        """Power-on state: IDLE, no error, default control mode, encoder unknown."""
        self.axis_state = P.IDLE
        self.axis_error = P.AXIS_ERROR_NONE
        #: Heartbeat.Procedure_Result: SUCCESS, or INVALID_STATE after a refused state request.
        self.procedure_result = P.PROCEDURE_RESULT_SUCCESS
        self.control_mode = self.config.default_control_mode
        self.input_mode = P.INPUT_MODE_PASSTHROUGH
        self.input_torque_Nm = 0.0
        self.last_torque_cmd_s = -math.inf
        #: Set_Axis_State(IDLE) requests still to ignore (DriveConfig.ignore_idle).
        self.ignore_idle_left = self.config.ignore_idle
        #: True when the last applied command exceeded the torque limit.
        self.torque_saturated = False
        #: Raw encoder count (None before the first update).
        self.count: int | None = None
        self.pos_estimate_turns = 0.0
        self.vel_estimate_turns_s = 0.0
        self._pll_pos = 0.0  # [counts] (or turns when cpr is None)
        self._pll_vel = 0.0
        self._last_turns: float | None = None
        self._last_update_s: float | None = None
        self._next_hb_s: float | None = None
        self._next_enc_s: float | None = None
        self.counters.clear()

    # --- outputs ----------------------------------------------------------------

    @property
    def closed_loop(self) -> bool:
        """True in CLOSED_LOOP_CONTROL."""
        return self.axis_state == P.CLOSED_LOOP_CONTROL

    @property
    def torque_Nm(self) -> float:
        """Torque the motor applies to the plant: 0 unless in closed loop."""
        if self.axis_state != _CLOSED_LOOP:
            return 0.0
        lim = self._torque_limit
        t = self.input_torque_Nm
        return min(max(t, -lim), lim)

    # --- emulation options at run time (fault injection) -------------------------

    def ignore_idle_requests(self, n: int) -> None:
        """Ignore the next ``n`` ``Set_Axis_State(IDLE)`` requests (counted as ``idle_ignored``)."""
        if n < 0:
            raise ValueError("n must be >= 0")
        self.ignore_idle_left = n

    def set_watchdog_ms(self, ms: float | None) -> None:
        """Command watchdog from now on: ``None`` off (ODrive's default ``enable_watchdog = False``)."""
        self._wd_s = None if ms is None else ms * 1e-3

    # --- state machine ----------------------------------------------------------

    def _set_state(self, state: int) -> None:
        if state != self.axis_state:
            self.input_torque_Nm = 0.0
            self.torque_saturated = False
            self.axis_state = state

    def _fault(self, error_bits: int) -> None:
        self.axis_error |= error_bits
        self._set_state(P.IDLE)

    def _refuse(self) -> None:
        """A request the emulation cannot carry out: IDLE, Procedure_Result INVALID_STATE, no error bit."""
        self.procedure_result = P.PROCEDURE_RESULT_INVALID_STATE
        self._set_state(P.IDLE)

    def _on_set_axis_state(self, data: bytes, now_s: float) -> None:
        (requested,) = _STATE.unpack(data)
        if requested == P.IDLE and self.ignore_idle_left > 0:
            self.ignore_idle_left -= 1
            self.counters["idle_ignored"] += 1
            return
        if requested == P.IDLE:
            self.procedure_result = P.PROCEDURE_RESULT_SUCCESS
            self._set_state(P.IDLE)
        elif requested == P.CLOSED_LOOP_CONTROL:
            if self.axis_state == P.CLOSED_LOOP_CONTROL:
                return
            if self.axis_error:
                self.counters["closed_loop_refused_error"] += 1
            elif self.control_mode != P.TORQUE_CONTROL:
                self.counters["closed_loop_refused_mode"] += 1
                self._refuse()
            else:
                self.procedure_result = P.PROCEDURE_RESULT_SUCCESS
                self._set_state(P.CLOSED_LOOP_CONTROL)
                self.last_torque_cmd_s = now_s  # entering closed loop feeds the watchdog
        else:
            self.counters["unsupported_state"] += 1
            self._refuse()

    def _on_set_controller_mode(self, data: bytes, now_s: float) -> None:
        control_mode, input_mode = _MODE.unpack(data)
        if control_mode not in _VALID_CONTROL_MODES:
            self.counters["bad_control_mode"] += 1
            return
        self.control_mode = control_mode
        self.input_mode = input_mode
        if self.axis_state == P.CLOSED_LOOP_CONTROL and control_mode != P.TORQUE_CONTROL:
            # Only torque control is emulated: leave closed loop visibly.
            self.counters["closed_loop_left_mode"] += 1
            self._refuse()

    def _on_set_input_torque(self, data: bytes, now_s: float) -> None:
        (t,) = _TORQUE.unpack(data)
        if not math.isfinite(t):
            self.counters["nonfinite_torque"] += 1
            return
        self.input_torque_Nm = t
        self.last_torque_cmd_s = now_s
        self.torque_saturated = abs(t) > self.config.torque_limit_Nm

    def _on_estop(self, data: bytes, now_s: float) -> None:
        self._fault(P.ESTOP_REQUESTED)

    def _on_clear_errors(self, data: bytes, now_s: float) -> None:
        self.axis_error = P.AXIS_ERROR_NONE

    def handle_frame(self, msg: can.Message, now_s: float) -> None:
        """Process one frame addressed to this node (id ``axis_id << 5 | cmd``)."""
        cmd = msg.arbitration_id & _CMD_MASK
        if cmd == self._cmd_torque and not msg.is_remote_frame:  # the frame of every tick, in short
            if len(msg.data) != self._len_torque or msg.dlc != self._len_torque:
                self.counters["wrong_dlc"] += 1
                return
            self.counters["rx_ok"] += 1
            (t,) = _TORQUE.unpack(msg.data)
            if not math.isfinite(t):
                self.counters["nonfinite_torque"] += 1
                return
            self.input_torque_Nm = t
            self.last_torque_cmd_s = now_s
            self.torque_saturated = abs(t) > self._torque_limit
            return
        if msg.is_remote_frame:
            make = self._rtr.get(cmd)
            if make is None:
                self.counters["unsupported_rtr"] += 1
            else:
                self._send(make(now_s))
            return
        handler = self._handlers.get(cmd)
        if handler is None:
            self.counters["unknown_cmd" if cmd not in self._lengths else "not_a_command"] += 1
            return
        data = bytes(msg.data)
        if len(data) != self._lengths[cmd] or msg.dlc != self._lengths[cmd]:
            self.counters["wrong_dlc"] += 1
            return
        self.counters["rx_ok"] += 1
        handler(data, now_s)

    # --- periodic update ----------------------------------------------------------

    def watchdog_expires(self, now_s: float) -> bool:
        """True if the command watchdog expires at ``now_s`` (:meth:`update` then faults the drive)."""
        wd = self._wd_s
        return wd is not None and self.axis_state == _CLOSED_LOOP and now_s - self.last_torque_cmd_s > wd + _EPS_S

    def update(self, q_rad: float, qd_rad_s: float, now_s: float) -> None:
        """Run the watchdog and the encoder/PLL for the joint state at ``now_s``."""
        if self.watchdog_expires(now_s):
            self.counters["watchdog_expired"] += 1
            self._fault(P.WATCHDOG_TIMER_EXPIRED)
        held = (self.pos_estimate_turns, self.vel_estimate_turns_s, self.count)
        try:
            ok = math.isfinite(q_rad) and math.isfinite(qd_rad_s)
            if ok:
                self._update_encoder(q_rad / TWO_PI, qd_rad_s / TWO_PI, now_s)
                ok = abs(self.pos_estimate_turns) <= _F32_MAX and abs(self.vel_estimate_turns_s) <= _F32_MAX
        except (OverflowError, ValueError):  # a count or PLL state too large for an int / a float
            ok = False
        if not ok:
            # A blown-up plant must not crash the node: report it as a drive reports a lost
            # estimate (MISSING_ESTIMATE), disarm, keep the last estimates (the frames stay
            # packable), and re-lock the PLL on the next usable sample.
            self.counters["plant_fault"] += 1
            self._fault(P.MISSING_ESTIMATE)
            self.pos_estimate_turns, self.vel_estimate_turns_s, self.count = held
            self._last_turns = self._last_update_s = None

    def _update_encoder(self, turns: float, vel_turns_s: float, now_s: float) -> None:
        cpr = self._cpr
        count = 0
        if cpr is not None:
            count = math.floor(turns * cpr)
            self.count = count
            meas = count / cpr
        else:
            meas = turns
        last_turns, last_s = self._last_turns, self._last_update_s
        self._last_turns, self._last_update_s = turns, now_s
        if not self._pll_on:
            self.pos_estimate_turns = meas
            self.vel_estimate_turns_s = vel_turns_s
            return
        if last_turns is None or last_s is None:
            # First sample: lock the PLL onto it at rest.
            self._pll_pos = float(count) if cpr is not None else meas
            self._pll_vel = 0.0
        else:
            self._run_pll(last_turns, turns, now_s - last_s)
        scale = self._scale
        self.pos_estimate_turns = self._pll_pos * scale
        self.vel_estimate_turns_s = self._pll_vel * scale

    def _run_pll(self, t0_turns: float, t1_turns: float, span_s: float) -> None:
        """Advance the PLL over ``span_s`` on samples interpolated from t0 to t1."""
        k = self._pll_consts.get(span_s)
        if k is None:
            n = max(1, round(span_s * self.config.pll_rate_hz))
            dt = span_s / n
            k = self._pll_consts[span_s] = (n, dt, self._kp * dt, self._ki * dt)
            if len(self._pll_consts) > 64:  # real time: spans of every length; keep the cache small
                self._pll_consts.clear()
        n, dt, kp_dt, ki_dt = k
        pos, vel = self._pll_pos, self._pll_vel
        cpr = self._cpr
        io = self._pll_io
        if io is not None and self._pll_c is not None:  # the same loop in C (sim/native/sim_plant.c)
            if k is not self._pll_io_k:
                io.n, io.dt, io.kp_dt, io.ki_dt = n, dt, kp_dt, ki_dt
                io.snap, io.quantised = 0.5 * ki_dt, 1.0 if cpr is not None else 0.0
                self._pll_io_k = k
            io.pos, io.vel = pos, vel
            if cpr is not None:
                io.c0, io.dc = t0_turns * cpr, (t1_turns - t0_turns) * cpr / n
            else:
                io.c0, io.dc = t0_turns, (t1_turns - t0_turns) / n
            bad = self._pll_c()
            if bad and cpr is not None:  # as math.floor would have raised
                raise OverflowError("encoder PLL state not finite")
            self._pll_pos, self._pll_vel = io.pos, io.vel
            return
        if cpr is not None:  # ODrive: in counts, floor phase detector, zero snap
            snap = 0.5 * ki_dt
            c0, dc = t0_turns * cpr, (t1_turns - t0_turns) * cpr / n
            # x // 1.0 is floor(x) as a float: float(floor(a) - floor(b)) to the last bit (both
            # floors are integers a double holds, and the subtraction rounds once either way),
            # without an int object per sample
            for i in range(1, n + 1):
                pos += dt * vel
                delta = (c0 + i * dc) // 1.0 - pos // 1.0
                pos += kp_dt * delta
                vel += ki_dt * delta
                if -snap < vel < snap:
                    vel = 0.0
            if not (math.isfinite(pos) and math.isfinite(vel)):  # as math.floor would have raised
                raise OverflowError("encoder PLL state not finite")
        else:  # ideal encoder: continuous phase detector, in turns
            d = (t1_turns - t0_turns) / n
            for i in range(1, n + 1):
                pos += dt * vel
                delta = t0_turns + i * d - pos
                pos += kp_dt * delta
                vel += ki_dt * delta
        self._pll_pos, self._pll_vel = pos, vel

    # --- transmit ---------------------------------------------------------------

    # can.Message's arguments by position (cheaper than by name): timestamp, arbitration_id,
    # is_extended_id, is_remote_frame, is_error_frame, channel, dlc (None: len(data)), data
    def _encoder_msg(self, now_s: float) -> can.Message:
        data = _ENC.pack(self.pos_estimate_turns, self.vel_estimate_turns_s)
        return can.Message(now_s + self.timestamp_offset_s, self.id_encoder, False, False, False, None, None, data)

    def _heartbeat_msg(self, now_s: float) -> can.Message:
        data = _HB.pack(self.axis_error & 0xFFFFFFFF, self.axis_state, self.procedure_result, 0)
        return can.Message(now_s + self.timestamp_offset_s, self.id_heartbeat, False, False, False, None, None, data)

    def _send(self, msg: can.Message) -> None:
        if self.bus is None:
            return
        try:
            self.bus.send(msg)
            self.counters["tx"] += 1
        except (can.CanError, OSError, ValueError):
            self.counters["tx_error"] += 1

    def emit(self, now_s: float) -> None:
        """Send the periodic frames due at ``now_s`` (heartbeat first)."""
        next_hb, next_enc = self._next_hb_s, self._next_enc_s
        if next_hb is None or next_enc is None:
            next_hb = next_enc = self._next_hb_s = self._next_enc_s = now_s
        late = now_s + _EPS_S
        if late >= next_hb:
            self._send(self._heartbeat_msg(now_s))
            self._next_hb_s = _advance(next_hb, self._hb_period_s, now_s)
        if late >= next_enc:
            self._send(self._encoder_msg(now_s))
            self._next_enc_s = _advance(next_enc, self._enc_period_s, now_s)

    def step(self, q_rad: float, qd_rad_s: float, now_s: float, max_rx: int = 256) -> float:
        """Standalone use: drain own bus, update, emit; returns :attr:`torque_Nm`."""
        if self.bus is not None:
            for _ in range(max_rx):
                msg = self.bus.recv(0.0)
                if msg is None:
                    break
                if (
                    _is_plain_std_frame(msg, self.counters)
                    and msg.arbitration_id >> _CMD_BITS == self.axis_id
                ):
                    self.handle_frame(msg, now_s)
                elif not msg.is_error_frame:
                    self.counters["foreign_id"] += 1
        self.update(q_rad, qd_rad_s, now_s)
        self.emit(now_s)
        return self.torque_Nm


class _IOField:
    """An attribute of :class:`NativeDrive` kept in the field ``name`` of its :class:`sim.native.DriveIO`.

    ``flag``: the field that says the value is set (unset reads ``None``, ``None`` unsets it); ``frame``:
    setting it makes the encoder frame's packed data stale (``enc_valid = 0``).
    """

    def __init__(self, name: str, flag: str | None = None, frame: bool = False) -> None:
        self.name, self.flag, self.frame = name, flag, frame

    def __get__(self, obj: NativeDrive | None, owner: type | None = None) -> Any:
        if obj is None:
            return self
        io = obj._nio
        if self.flag is not None and not getattr(io, self.flag):
            return None
        return getattr(io, self.name)

    def __set__(self, obj: NativeDrive, value: Any) -> None:
        io = obj._nio
        if self.frame:
            io.enc_valid = 0
        if self.flag is not None:
            setattr(io, self.flag, 0 if value is None else 1)
            if value is None:
                return
        setattr(io, self.name, value)


class NativeDrive(Drive):
    """A :class:`Drive` whose encoder state is a :class:`sim.native.DriveIO` of its pair's native buffer.

    :meth:`sim.plant.Plant.step_1ms` updates both drives' encoders and steps the arm in one C call
    (``sim_plant_step``) on that buffer; every step the C code declines (a first step of the arm, a
    watchdog that expires, a joint state it cannot represent...) runs :meth:`Drive.update`, which reads
    and writes the same state through the attributes below. The Get_Encoder_Estimates data is the packed
    copy the C code made while it is current (the same bytes as :meth:`Drive._encoder_msg` packs).

    :param io: the structure (one of :attr:`DrivePair.native_io`'s drives).
    :param buf: the buffer it lives in; ``frame_offset``: where its ``enc_data`` is in ``buf``.
    """

    count = _IOField("count", "has_count")
    pos_estimate_turns = _IOField("pos_est_turns", frame=True)
    vel_estimate_turns_s = _IOField("vel_est_turns_s", frame=True)
    _pll_pos = _IOField("pll_pos")
    _pll_vel = _IOField("pll_vel")
    _last_turns = _IOField("last_turns", "has_last_turns")
    _last_update_s = _IOField("last_s", "has_last_s")

    def __init__(
        self, axis_id: int, bus: can.BusABC | None, config: DriveConfig, io: N.DriveIO, buf: bytearray,
        frame_offset: int,
    ) -> None:
        self._nio = io
        self._frame_buf, self._frame_at = buf, frame_offset
        super().__init__(axis_id, bus, config)
        io.cpr = float(config.cpr) if config.cpr is not None else 0.0  # 0: the ideal encoder (cpr >= 1 otherwise)
        io.scale = self._scale
        io.pll_rate_hz = config.pll_rate_hz
        io.enabled = 1 if self._pll_on else 0  # the PLL bypass stays in Python
        if self._pll_on:
            io.kp_1_s, io.ki_1_s2 = self._kp, self._ki

    def _encoder_msg(self, now_s: float) -> can.Message:
        if not self._nio.enc_valid:
            return super()._encoder_msg(now_s)
        at = self._frame_at
        data = self._frame_buf[at:at + 8]  # a new bytearray: the Message keeps it as is
        return can.Message(now_s + self.timestamp_offset_s, self.id_encoder, False, False, False, None, None, data)


def _advance(due_s: float, period_s: float, now_s: float) -> float:
    """Next due time: keep the grid, but re-anchor after a gap longer than a period."""
    nxt = due_s + period_s
    if nxt + _EPS_S <= now_s:
        nxt = now_s + period_s
    return nxt


def _is_plain_std_frame(msg: can.Message, counters: Counter[str]) -> bool:
    """True for a classic 11-bit frame; counts (and rejects) the other kinds."""
    if msg.is_error_frame:
        counters["error_frame"] += 1
        return False
    if msg.is_extended_id:
        counters["extended_id"] += 1
        return False
    if msg.is_fd:
        counters["fd_frame"] += 1
        return False
    return True


class DrivePair:
    """Both drives (nodes 1 and 2) on one python-can bus object.

    Cheaper than two :class:`Drive` objects with a bus each: every received
    frame is read once and dispatched by node id.

    :param bus: any python-can bus (tests: ``virtual``).
    :param configs: per-axis :class:`DriveConfig`; default torque limits
        (60, 20) N m.
    """

    def __init__(
        self,
        bus: can.BusABC,
        configs: Sequence[DriveConfig] | None = None,
    ) -> None:
        if configs is None:
            configs = (DriveConfig(torque_limit_Nm=60.0), DriveConfig(torque_limit_Nm=20.0))
        if len(configs) != 2:
            raise ValueError("need two DriveConfig")
        self.bus = bus
        #: with sim/native's library: both drives' encoder state and one plant step's inputs, for
        #: ``sim_plant_step`` (:meth:`sim.plant.Plant.step_1ms`); the drives are :class:`NativeDrive`
        self.native_buf: bytearray | None = None
        self.native_io: N.PlantIO | None = None
        if N.LIB is not None:
            buf = self.native_buf = bytearray(ctypes.sizeof(N.PlantIO))
            io = self.native_io = N.PlantIO.from_buffer(buf)
            at = [N.PlantIO.drive.offset + j * ctypes.sizeof(N.DriveIO) + N.DriveIO.enc_data.offset for j in (0, 1)]
            self.drives: tuple[Drive, Drive] = (
                NativeDrive(1, bus, configs[0], io.drive[0], buf, at[0]),
                NativeDrive(2, bus, configs[1], io.drive[1], buf, at[1]),
            )
        else:
            self.drives = (Drive(1, bus, configs[0]), Drive(2, bus, configs[1]))
        #: Frames no drive owns, by reason (foreign_id, extended_id, error_frame, fd_frame).
        self.counters: Counter[str] = Counter()
        self.max_rx_per_step = 256

    def __getitem__(self, axis_id: int) -> Drive:
        """Drive by axis id (1 or 2)."""
        return self.drives[axis_id - 1]

    @property
    def timestamp_offset_s(self) -> float:
        """Offset added to now_s in sent frames' timestamps."""
        return self.drives[0].timestamp_offset_s

    @timestamp_offset_s.setter
    def timestamp_offset_s(self, v: float) -> None:
        for d in self.drives:
            d.timestamp_offset_s = v

    @property
    def torque_Nm(self) -> tuple[float, float]:
        """Torques both motors apply now."""
        return self.drives[0].torque_Nm, self.drives[1].torque_Nm

    def reset(self) -> None:
        """Power-cycle both drives."""
        for d in self.drives:
            d.reset()
        self.counters.clear()

    def poll(self, now_s: float) -> int:
        """Drain the bus and dispatch frames; returns the number of frames read."""
        d1, d2 = self.drives
        counters = self.counters
        limit = self.max_rx_per_step
        recv_all: Callable[[int], list[can.Message]] | None = getattr(self.bus, "recv_all", None)
        if recv_all is not None:  # host.bus.LockstepBus: what recv(0.0) would give, in one call
            frames = recv_all(limit)
        else:
            frames = []
            recv = self.bus.recv
            for _ in range(limit):
                msg = recv(0.0)
                if msg is None:
                    break
                frames.append(msg)
        for msg in frames:
            if (msg.is_error_frame or msg.is_extended_id or msg.is_fd) and not _is_plain_std_frame(msg, counters):
                continue
            node = msg.arbitration_id >> _CMD_BITS
            if node == 1:
                d1.handle_frame(msg, now_s)
            elif node == 2:
                d2.handle_frame(msg, now_s)
            else:
                counters["foreign_id"] += 1
        n = len(frames)
        if n == limit:  # maybe more queued: the next poll reads them
            counters["rx_backlog"] += 1
        return n

    def step(self, q_rad: Sequence[float], qd_rad_s: Sequence[float], now_s: float) -> tuple[float, float]:
        """Process received frames, run watchdogs and encoders, emit due frames.

        :returns: the motor torques ``(tau1_Nm, tau2_Nm)`` to apply from now_s.
        """
        self.poll(now_s)
        d1, d2 = self.drives
        d1.update(q_rad[0], qd_rad_s[0], now_s)
        d2.update(q_rad[1], qd_rad_s[1], now_s)
        d1.emit(now_s)
        d2.emit(now_s)
        return d1.torque_Nm, d2.torque_Nm
