"""Emulated ODrive-like drives (sim.drive) on a python-can virtual bus.

The host side encodes and decodes with cantools (sim.protocol.axis_frame /
decode), independently of the drives' struct fast path.
"""

from __future__ import annotations

import math
import random
import struct

import can
import numpy as np
import pytest

from sim import protocol as P
from sim.drive import Drive, DriveConfig, DrivePair

DT = 1e-3
TORQUE_MODE = DriveConfig(default_control_mode=P.TORQUE_CONTROL)


class Rig:
    """A DrivePair stepped in simulated time, and the host bus talking to it."""

    def __init__(
        self, bus_pair: tuple[can.BusABC, can.BusABC], configs: tuple[DriveConfig, DriveConfig] | None = None
    ):
        self.dev, self.host = bus_pair
        self.pair = DrivePair(self.dev, configs)
        self.k = 0
        self.q = [0.0, 0.0]
        self.qd = [0.0, 0.0]

    @property
    def t(self) -> float:
        return self.k * DT

    def step(self, n: int = 1) -> None:
        for _ in range(n):
            self.pair.step(self.q, self.qd, self.t)
            self.k += 1

    def send(self, axis: int, name: str, **signals: float) -> None:
        self.host.send(P.axis_frame(axis, name, **signals))

    def send_raw(self, arbitration_id: int, data: bytes, **kw: object) -> None:
        self.host.send(can.Message(arbitration_id=arbitration_id, data=data, is_extended_id=False, **kw))  # type: ignore[arg-type]

    def enable(self, axis: int) -> None:
        self.send(
            axis, "Set_Controller_Mode", Control_Mode=P.TORQUE_CONTROL, Input_Mode=P.INPUT_MODE_PASSTHROUGH
        )
        self.send(axis, "Set_Axis_State", Axis_Requested_State=P.CLOSED_LOOP_CONTROL)

    def received(self) -> list[tuple[str, dict[str, float], float]]:
        out = []
        while (m := self.host.recv(0.0)) is not None:
            name, sig = P.decode(m)
            out.append((name, sig, m.timestamp))
        return out


@pytest.fixture
def rig(can_bus_pair: tuple[can.BusABC, can.BusABC]) -> Rig:
    return Rig(can_bus_pair)


def heartbeats(frames: list[tuple[str, dict[str, float], float]], axis: int) -> list[dict[str, float]]:
    return [s for n, s, _ in frames if n == f"Axis{axis}_Heartbeat"]


# --- state machine --------------------------------------------------------------


def test_boot_idle_no_torque(rig: Rig) -> None:
    rig.step()
    for d in rig.pair.drives:
        assert (d.axis_state, d.axis_error, d.torque_Nm) == (P.IDLE, 0, 0.0)
    hb = heartbeats(rig.received(), 1)
    assert hb and hb[0]["Axis_State"] == P.IDLE and hb[0]["Axis_Error"] == 0


def test_closed_loop_needs_torque_control_mode(rig: Rig) -> None:
    """ODrive boots in position control: closed loop without Set_Controller_Mode is refused."""
    rig.send(1, "Set_Axis_State", Axis_Requested_State=P.CLOSED_LOOP_CONTROL)
    rig.step()
    d = rig.pair[1]
    assert d.axis_state == P.IDLE
    assert d.axis_error == 0 and d.procedure_result == P.PROCEDURE_RESULT_INVALID_STATE  # ODrive 0.6 style
    assert heartbeats(rig.received(), 1)[-1]["Procedure_Result"] == P.PROCEDURE_RESULT_INVALID_STATE
    rig.enable(1)
    rig.step()
    assert d.axis_state == P.CLOSED_LOOP_CONTROL and d.axis_error == 0
    assert d.procedure_result == P.PROCEDURE_RESULT_SUCCESS
    assert rig.pair[2].axis_state == P.IDLE  # the other node is untouched


def test_default_torque_mode_enters_closed_loop_directly(can_bus_pair: tuple[can.BusABC, can.BusABC]) -> None:
    rig = Rig(can_bus_pair, (TORQUE_MODE, TORQUE_MODE))
    rig.send(2, "Set_Axis_State", Axis_Requested_State=P.CLOSED_LOOP_CONTROL)
    rig.step()
    assert rig.pair[2].axis_state == P.CLOSED_LOOP_CONTROL
    assert heartbeats(rig.received(), 2)[-1]["Axis_State"] == P.CLOSED_LOOP_CONTROL


def test_torque_only_in_closed_loop(rig: Rig) -> None:
    d = rig.pair[1]
    rig.send(1, "Set_Input_Torque", Input_Torque=2.5)
    rig.step()
    assert d.torque_Nm == 0.0  # idle: stored, not applied
    rig.enable(1)
    rig.step()
    assert d.closed_loop and d.torque_Nm == 0.0  # entering closed loop drops stale input
    rig.send(1, "Set_Input_Torque", Input_Torque=2.5)
    rig.step()
    assert d.torque_Nm == 2.5
    assert rig.pair.torque_Nm == (2.5, 0.0)
    rig.send(1, "Set_Axis_State", Axis_Requested_State=P.IDLE)
    rig.step()
    assert d.axis_state == P.IDLE and d.torque_Nm == 0.0 and d.axis_error == 0


def test_torque_clamped_to_limit(can_bus_pair: tuple[can.BusABC, can.BusABC]) -> None:
    rig = Rig(can_bus_pair, (DriveConfig(torque_limit_Nm=3.0), DriveConfig(torque_limit_Nm=1.0)))
    rig.enable(1)
    rig.enable(2)
    rig.step()
    rig.send(1, "Set_Input_Torque", Input_Torque=-50.0)
    rig.send(2, "Set_Input_Torque", Input_Torque=0.75)
    rig.step()
    assert rig.pair.torque_Nm == (-3.0, 0.75)
    assert rig.pair[1].torque_saturated and not rig.pair[2].torque_saturated


def test_watchdog_expires_within_bound(rig: Rig) -> None:
    d = rig.pair[1]
    rig.enable(1)
    rig.step()
    for _ in range(50):  # fed every ms: never trips
        rig.send(1, "Set_Input_Torque", Input_Torque=1.0)
        rig.step()
    assert d.closed_loop and d.torque_Nm == 1.0
    t_last_cmd = rig.t - DT  # the last command was processed by the previous step
    trip_t = None
    for _ in range(30):
        rig.step()
        if not d.closed_loop:
            trip_t = rig.t - DT
            break
    assert trip_t is not None
    elapsed = trip_t - t_last_cmd
    assert 10e-3 < elapsed <= 10e-3 + DT + 1e-9  # > watchdog_ms, within one step of it
    assert d.axis_error == P.WATCHDOG_TIMER_EXPIRED
    assert d.axis_state == P.IDLE and d.torque_Nm == 0.0
    rig.step(10)
    hb = heartbeats(rig.received(), 1)[-1]
    assert hb["Axis_Error"] == P.WATCHDOG_TIMER_EXPIRED and hb["Axis_State"] == P.IDLE


def test_watchdog_armed_on_entering_closed_loop(rig: Rig) -> None:
    """Closed loop with no torque command at all also times out."""
    rig.enable(2)
    rig.step(12)
    assert rig.pair[2].axis_error == P.WATCHDOG_TIMER_EXPIRED


def test_watchdog_disabled(can_bus_pair: tuple[can.BusABC, can.BusABC]) -> None:
    cfg = DriveConfig(watchdog_ms=None)
    rig = Rig(can_bus_pair, (cfg, cfg))
    rig.enable(1)
    rig.step(100)
    assert rig.pair[1].closed_loop


def test_estop_and_clear_errors(rig: Rig) -> None:
    d = rig.pair[1]
    rig.enable(1)
    rig.step()
    rig.send(1, "Set_Input_Torque", Input_Torque=1.0)
    rig.send(1, "Estop")
    rig.step()
    assert d.axis_state == P.IDLE and d.axis_error == P.ESTOP_REQUESTED and d.torque_Nm == 0.0
    rig.send(1, "Set_Axis_State", Axis_Requested_State=P.CLOSED_LOOP_CONTROL)
    rig.step()
    assert d.axis_state == P.IDLE  # refused while an error is latched
    assert d.counters["closed_loop_refused_error"] == 1
    rig.send(1, "Clear_Errors", Identify=0)
    rig.step()
    assert d.axis_error == 0 and d.axis_state == P.IDLE
    rig.send(1, "Set_Axis_State", Axis_Requested_State=P.CLOSED_LOOP_CONTROL)
    rig.step()
    assert d.closed_loop


def test_errors_accumulate_as_bits(rig: Rig) -> None:
    rig.enable(1)
    rig.step(15)  # watchdog
    rig.send(1, "Estop")
    rig.step()
    assert rig.pair[1].axis_error == P.WATCHDOG_TIMER_EXPIRED | P.ESTOP_REQUESTED
    rig.step(10)
    assert heartbeats(rig.received(), 1)[-1]["Axis_Error"] == 0x3000000  # ODrive 0.6 flag values


@pytest.mark.parametrize("state", [0, 3, 4, 7, 11, 200])
def test_unsupported_requested_state(rig: Rig, state: int) -> None:
    rig.send(1, "Set_Axis_State", Axis_Requested_State=state)
    rig.step()
    assert rig.pair[1].axis_state == P.IDLE
    assert rig.pair[1].axis_error == 0
    assert rig.pair[1].procedure_result == P.PROCEDURE_RESULT_INVALID_STATE
    assert rig.pair[1].counters["unsupported_state"] == 1


def test_leaving_torque_mode_in_closed_loop(rig: Rig) -> None:
    rig.enable(1)
    rig.step()
    rig.send(1, "Set_Controller_Mode", Control_Mode=P.POSITION_CONTROL, Input_Mode=1)
    rig.step()
    d = rig.pair[1]
    assert d.axis_state == P.IDLE and d.axis_error == 0
    assert d.procedure_result == P.PROCEDURE_RESULT_INVALID_STATE and d.counters["closed_loop_left_mode"] == 1


@pytest.mark.parametrize(
    "bad",
    [(math.nan, 0.0), (0.0, math.nan), (math.inf, 0.0), (-math.inf, 1.0), (0.0, math.inf), (1e300, 0.0)],
)
def test_unrepresentable_joint_state_is_a_plant_fault_not_a_crash(rig: Rig, bad: tuple[float, float]) -> None:
    """A blown-up plant (NaN/inf, or a count that overflows) disarms the drive with an error, never raises."""
    d = rig.pair[1]
    rig.enable(1)
    rig.q = [0.3, 0.0]
    rig.step()
    rig.send(1, "Set_Input_Torque", Input_Torque=1.0)
    rig.step()
    assert d.closed_loop and d.torque_Nm == 1.0
    held = d.pos_estimate_turns
    rig.q, rig.qd = [bad[0], 0.0], [bad[1], 0.0]
    rig.step()  # must not raise
    assert d.counters["plant_fault"] == 1
    assert d.axis_error == P.MISSING_ESTIMATE and d.axis_state == P.IDLE and d.torque_Nm == 0.0
    assert rig.pair[2].counters["plant_fault"] == 0 and rig.pair[2].axis_error == 0
    rig.step(10)  # keeps reporting, one count per bad sample, frames stay finite and sendable
    assert d.counters["plant_fault"] == 11 and d.counters["tx_error"] == 0
    frames = rig.received()
    enc = [s for n, s, _ in frames if n == "Axis1_Get_Encoder_Estimates"]
    assert enc and all(math.isfinite(e["Pos_Estimate"]) and math.isfinite(e["Vel_Estimate"]) for e in enc)
    assert enc[-1]["Pos_Estimate"] == pytest.approx(held, abs=1e-6)
    assert heartbeats(frames, 1)[-1]["Axis_Error"] == P.MISSING_ESTIMATE
    # Back to a finite state: the PLL re-locks; Clear_Errors and closed loop work again.
    rig.q, rig.qd = [0.5, 0.0], [0.0, 0.0]
    rig.step()
    rig.send(1, "Clear_Errors", Identify=0)
    rig.step()
    assert d.axis_error == 0
    assert d.pos_estimate_turns == pytest.approx(0.5 / (2 * math.pi), abs=2.0 / 2**16)
    rig.enable(1)
    rig.step()
    assert d.closed_loop and d.counters["plant_fault"] == 11


# --- malformed frames -------------------------------------------------------------


def _snapshot(pair: DrivePair) -> list[tuple[int, int, int, float]]:
    return [(d.axis_state, d.axis_error, d.control_mode, d.input_torque_Nm) for d in pair.drives]


def test_malformed_frames_counted_and_ignored(rig: Rig) -> None:
    rig.enable(1)
    rig.step()
    rig.send(1, "Set_Input_Torque", Input_Torque=1.5)
    rig.step()
    before = _snapshot(rig.pair)
    tid = P.msg_id(1, "Set_Input_Torque")
    rig.send_raw(tid, struct.pack("<f", 9.0))  # DLC 4 (before 0.6's DBC), expected 8: a short frame is dropped
    rig.send_raw(tid, b"\x00\x00\x80")  # DLC 3
    rig.send_raw(P.msg_id(1, "Set_Axis_State"), struct.pack("<I", P.IDLE))  # DLC 4, expected 8
    rig.send_raw(P.msg_id(1, "Estop"), b"\x01")  # DLC 1, expected 0
    rig.send_raw(tid, struct.pack("<f4x", math.nan))
    rig.send_raw(tid, struct.pack("<f4x", math.inf))
    rig.send_raw(tid, struct.pack("<f4x", -math.inf))
    rig.send_raw(1 << 5 | 0x1F, b"\x00" * 8)  # cmd not in the DBC
    rig.send_raw(1 << 5 | 0x00, b"")  # cmd 0 (not in the DBC)
    rig.send_raw(P.msg_id(1, "Heartbeat"), b"\x00" * 8)  # a drive-sent frame, from someone else
    rig.send_raw(P.msg_id(1, "Set_Input_Torque"), b"", is_remote_frame=True)  # RTR of a command
    rig.send_raw(0x3E0 | P.cmd_ids()["Estop"], b"")  # node 31
    rig.send_raw(P.BOARD_STATUS_ID, b"\x00" * 8)  # board frame, no drive's business
    rig.host.send(can.Message(arbitration_id=tid, data=struct.pack("<f", 9.0), is_extended_id=True))
    rig.host.send(can.Message(arbitration_id=0, is_error_frame=True, is_extended_id=False))
    rig.step()
    assert _snapshot(rig.pair) == before
    assert rig.pair[1].torque_Nm == 1.5
    c1, c = rig.pair[1].counters, rig.pair.counters
    assert c1["wrong_dlc"] == 4
    assert c1["nonfinite_torque"] == 3
    assert c1["unknown_cmd"] == 2
    assert c1["not_a_command"] == 1
    assert c1["unsupported_rtr"] == 1
    assert c["foreign_id"] == 2
    assert c["extended_id"] == 1
    assert c["error_frame"] == 1
    # NaN/inf did not feed the watchdog either.
    rig.step(11)
    assert rig.pair[1].axis_error == P.WATCHDOG_TIMER_EXPIRED


def test_random_frames_never_raise(rig: Rig) -> None:
    rnd = random.Random(7)
    for i in range(3000):
        dlc = rnd.randint(0, 8)
        rig.send_raw(
            rnd.choice([rnd.randrange(0x800), 0x20 | rnd.randrange(32), 0x40 | rnd.randrange(32)]),
            bytes(rnd.randrange(256) for _ in range(dlc)),
        )
        if i % 10 == 0:
            rig.step()
    rig.step()
    for d in rig.pair.drives:
        assert d.axis_state in (P.IDLE, P.CLOSED_LOOP_CONTROL)
        assert math.isfinite(d.torque_Nm) and abs(d.torque_Nm) <= d.config.torque_limit_Nm


def test_standalone_drive_on_its_own_bus(can_bus_pair: tuple[can.BusABC, can.BusABC]) -> None:
    dev, host = can_bus_pair
    drive = Drive(2, dev, TORQUE_MODE)
    host.send(P.axis_frame(2, "Set_Axis_State", Axis_Requested_State=P.CLOSED_LOOP_CONTROL))
    host.send(P.axis_frame(1, "Estop"))  # for node 1: not ours
    drive.step(0.0, 0.0, 0.0)
    host.send(P.axis_frame(2, "Set_Input_Torque", Input_Torque=-0.5))
    assert drive.step(0.0, 0.0, DT) == -0.5
    assert drive.counters["foreign_id"] == 1 and drive.axis_error == 0


# --- periodic frames, encoder -----------------------------------------------------


def test_heartbeat_and_encoder_periods_in_simulated_time(rig: Rig) -> None:
    rig.step(101)  # t = 0 .. 100 ms
    frames = rig.received()
    for axis in (1, 2):
        hb_t = [t for n, _, t in frames if n == f"Axis{axis}_Heartbeat"]
        enc_t = [t for n, _, t in frames if n == f"Axis{axis}_Get_Encoder_Estimates"]
        np.testing.assert_allclose(np.diff(hb_t), 10e-3, atol=1e-12)
        np.testing.assert_allclose(np.diff(enc_t), 1e-3, atol=1e-12)
        assert len(hb_t) == 11 and len(enc_t) == 101
        assert hb_t[0] == 0.0  # timestamps are simulated time


def test_rtr_request_answered(rig: Rig) -> None:
    rig.q = [2 * math.pi * 0.25, 0.0]
    rig.step()
    rig.received()
    rig.send_raw(P.msg_id(1, "Get_Encoder_Estimates"), b"", is_remote_frame=True, dlc=8)
    rig.step()
    enc = [s for n, s, _ in rig.received() if n == "Axis1_Get_Encoder_Estimates"]
    assert len(enc) == 2  # the periodic one and the answer
    assert enc[0]["Pos_Estimate"] == pytest.approx(0.25, abs=1 / 2**16)


def _encoder_positions(rig: Rig, axis: int) -> np.ndarray:
    return np.array(
        [s["Pos_Estimate"] for n, s, _ in rig.received() if n == f"Axis{axis}_Get_Encoder_Estimates"]
    )


@pytest.mark.parametrize("cpr", [1024, 2**16])
def test_encoder_quantisation_step(can_bus_pair: tuple[can.BusABC, can.BusABC], cpr: int) -> None:
    cfg = DriveConfig(cpr=cpr, pll_bandwidth_rad_s=None)  # position = quantised measurement
    rig = Rig(can_bus_pair, (cfg, cfg))
    turns = np.linspace(0.1, 0.1 + 40.5 / cpr, 400)  # slow ramp over ~40 counts
    for x in turns:
        rig.q = [2 * math.pi * x, -2 * math.pi * x]
        rig.step()
    pos = _encoder_positions(rig, 1)
    steps = np.diff(pos)
    nz = steps[steps != 0]
    np.testing.assert_allclose(nz, 1.0 / cpr, rtol=1e-3)  # float32 on the wire
    assert len(nz) in (40, 41)
    np.testing.assert_allclose(pos * cpr, np.round(pos * cpr), atol=2e-3 * cpr / 1024)  # on the count grid
    assert np.all(pos <= turns + 1e-7) and np.all(pos > turns - 1.0 / cpr - 1e-7)  # floor


def test_ideal_encoder_reports_exact_position(can_bus_pair: tuple[can.BusABC, can.BusABC]) -> None:
    cfg = DriveConfig(cpr=None, pll_bandwidth_rad_s=None)
    rig = Rig(can_bus_pair, (cfg, cfg))
    rig.q, rig.qd = [1.234, -0.5], [2.0, -1.0]
    rig.step()
    enc = {n: s for n, s, _ in rig.received()}
    assert enc["Axis1_Get_Encoder_Estimates"]["Pos_Estimate"] == pytest.approx(
        1.234 / (2 * math.pi), rel=1e-7
    )
    assert enc["Axis2_Get_Encoder_Estimates"]["Vel_Estimate"] == pytest.approx(-1.0 / (2 * math.pi), rel=1e-7)


@pytest.mark.parametrize("cpr", [2**16, None])
def test_pll_velocity_estimate_tracks_ramp(
    can_bus_pair: tuple[can.BusABC, can.BusABC], cpr: int | None
) -> None:
    cfg = DriveConfig(cpr=cpr)
    rig = Rig(can_bus_pair, (cfg, cfg))
    w = 1.5  # rad/s
    for k in range(60):
        rig.q = [0.2 + w * k * DT, 0.0]
        rig.step()
    d = rig.pair[1]
    assert d.vel_estimate_turns_s * 2 * math.pi == pytest.approx(w, rel=0.02)
    # Position estimate stays within a count (plus float error) of the truth after settling.
    true_turns = (0.2 + w * 59 * DT) / (2 * math.pi)
    assert abs(d.pos_estimate_turns - true_turns) < 2.0 / 2**16
    # At rest the quantised PLL snaps its velocity to exactly zero (ODrive behaviour).
    for _ in range(60):
        rig.step()
    if cpr is not None:
        assert d.vel_estimate_turns_s == 0.0
    else:
        assert abs(d.vel_estimate_turns_s) < 1e-6


def test_pll_lag_matches_bandwidth(can_bus_pair: tuple[can.BusABC, can.BusABC]) -> None:
    """A velocity step seen through the ideal-encoder PLL settles on the ~1/bandwidth scale."""
    fast = DriveConfig(cpr=None, pll_bandwidth_rad_s=1000.0)
    slow = DriveConfig(cpr=None, pll_bandwidth_rad_s=100.0)
    rig = Rig(can_bus_pair, (fast, slow))
    for k in range(10):
        rig.q = [0.5 * k * DT, 0.5 * k * DT]
        rig.step()
    v1 = rig.pair[1].vel_estimate_turns_s * 2 * math.pi
    v2 = rig.pair[2].vel_estimate_turns_s * 2 * math.pi
    assert v1 == pytest.approx(0.5, rel=0.01)
    assert v2 < 0.45  # ten times slower: still far from settled after 10 ms


def test_unstable_pll_config_rejected() -> None:
    with pytest.raises(ValueError, match="PLL unstable"):
        DriveConfig(pll_bandwidth_rad_s=10000.0, pll_rate_hz=1000.0)


def test_deterministic(can_bus_pair: tuple[can.BusABC, can.BusABC]) -> None:
    def run(r: Rig) -> list[tuple[str, tuple[tuple[str, float], ...], float]]:
        r.enable(1)
        out = []
        for k in range(50):
            r.q = [math.sin(k * 0.05), math.cos(k * 0.03)]
            if k % 2 == 0:
                r.send(1, "Set_Input_Torque", Input_Torque=0.1 * k)
            r.step()
            out += [(n, tuple(sorted(s.items())), t) for n, s, t in r.received()]
        return out

    a = run(Rig(can_bus_pair))
    dev, host = can_bus_pair
    b = run(Rig((dev, host)))
    assert a == b and len(a) > 100


@pytest.mark.parametrize("lockstep", [False, True], ids=["virtual", "lockstep"])
def test_poll_reads_at_most_max_rx_per_step_frames_and_counts_the_backlog(
    can_bus_pair: tuple[can.BusABC, can.BusABC], lockstep: bool
) -> None:
    """recv(0.0) one by one (python-can's virtual bus) and recv_all(limit) (host.bus.LockstepBus) read alike."""
    from host.bus import LockstepBus

    pair = LockstepBus.pair("poll-test") if lockstep else can_bus_pair
    rig = Rig(pair, (TORQUE_MODE, TORQUE_MODE))
    rig.pair.max_rx_per_step = 5
    for k in range(7):
        rig.send(1, "Set_Input_Torque", Input_Torque=float(k))
    assert rig.pair.poll(0.0) == 5 and rig.pair.counters["rx_backlog"] == 1
    assert rig.pair[1].input_torque_Nm == 4.0 and rig.pair[1].counters["rx_ok"] == 5
    assert rig.pair.poll(0.0) == 2 and rig.pair.counters["rx_backlog"] == 1
    assert rig.pair[1].input_torque_Nm == 6.0 and rig.pair.poll(0.0) == 0
    if lockstep:
        for b in pair:
            b.shutdown()
