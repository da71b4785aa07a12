"""The plant's native kernels (sim/native/sim_plant.c through sim/native.py) give the Python loops' bits.

The C code replaces two hot loops of the plant (the drives' encoder PLL, the arm's chipmunk substeps);
the Python code stays the reference. Here: the library is built and loaded (a CI run must not fall
back silently), the PLL of both encoder kinds against the Python loop on random and edge inputs, and
whole lockstep runs (with friction, gravity and a payload too) native against Python, trace bytes and
arrays.
"""

from __future__ import annotations

import math
import os
import random
from pathlib import Path

import can
import numpy as np
import pytest

import sim.native as N
from host import lockstep as L
from host import scenario as S
from host.bus import LockstepBus
from sim import protocol as P
from sim.drive import Drive, DriveConfig
from sim.model import ArmParams
from sim.plant import Plant

SHORT = ("run.duration_s=1.2", "path.approach_s=0.3", "path.hold_s=0.1")

pytestmark = pytest.mark.skipif(os.environ.get("NSM_SIM_NATIVE") == "0", reason="NSM_SIM_NATIVE=0: Python only")


def test_the_native_library_is_built_and_used() -> None:
    assert N.LIB is not None, f"{N.LIBRARY_PATH} not loaded: build it with `make sim-native`"
    assert N.describe().startswith("native (")
    d = Drive(1, None, DriveConfig())
    assert d._pll_c is not None


def _python_drive(monkeypatch: pytest.MonkeyPatch, cfg: DriveConfig) -> Drive:
    with monkeypatch.context() as m:
        m.setattr(N, "LIB", None)
        d = Drive(1, None, cfg)
    assert d._pll_c is None
    return d


@pytest.mark.parametrize("cpr", [2**16, 2**20, None])
def test_native_pll_gives_the_bits_of_the_python_loop(monkeypatch: pytest.MonkeyPatch, cpr: int | None) -> None:
    cfg = DriveConfig(cpr=cpr)
    fast, slow = Drive(1, None, cfg), _python_drive(monkeypatch, cfg)
    assert fast._pll_c is not None
    rng = random.Random(13)
    scale = float(cpr or 1)
    for k in range(3000):
        pos = rng.choice((0.0, -0.0, rng.uniform(-1e6, 1e6), float(rng.randint(-10**6, 10**6)), 2.0**60, -2.0**53))
        vel = rng.choice((0.0, rng.uniform(-3e5, 3e5), 1e-12))
        t0 = rng.uniform(-20.0, 20.0) if k % 3 else pos / scale
        t1 = t0 + rng.uniform(-0.3, 0.3) * rng.choice((1.0, 1e-3, 0.0))
        span = rng.choice((1e-3, 0.0010000000000000009, 0.0009999999999999998, 2e-3, 3.3e-4))
        for d in (fast, slow):
            d._pll_pos, d._pll_vel = pos, vel
            d._run_pll(t0, t1, span)
        got, want = (fast._pll_pos, fast._pll_vel), (slow._pll_pos, slow._pll_vel)
        assert got == want and [math.copysign(1.0, x) for x in got] == [math.copysign(1.0, x) for x in want], k
    if cpr is not None:  # a state that is not finite: both raise (update() makes it MISSING_ESTIMATE)
        for d in (fast, slow):
            d._pll_pos = math.inf
            with pytest.raises(OverflowError):
                d._run_pll(0.0, 0.1, 1e-3)


@pytest.mark.parametrize(
    "sets",
    [
        (),
        ("arm.viscous_Nm_s_rad=[0.3, 0.1]", "arm.coulomb_Nm=[0.5, 0.2]", "arm.gravity=true", "arm.payload_kg=1.5"),
    ],
    ids=["tuned-90-plus", "friction-gravity-payload"],
)
def test_a_lockstep_run_is_bit_identical_native_and_python(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch, sets: tuple[str, ...]
) -> None:
    scn = S.load("tuned-90-plus", [*SHORT, *sets])
    fast = L.run_lockstep(scn, "float", trace_path=tmp_path / "native.log")
    with monkeypatch.context() as m:
        m.setattr(N, "LIB", None)
        slow = L.run_lockstep(scn, "float", trace_path=tmp_path / "python.log")
    assert (tmp_path / "native.log").read_bytes() == (tmp_path / "python.log").read_bytes()
    for name in ("q_rad", "qd_rad_s", "tau_Nm", "state", "fw_dx_m"):
        np.testing.assert_array_equal(getattr(fast, name), getattr(slow, name), err_msg=name)
    assert (fast.final_state, fast.final_fault) == (slow.final_state, slow.final_fault)
    assert fast.drive_counters == slow.drive_counters
    assert np.ptp(fast.q_rad[:, 0]) > 0.03  # the arm moved: the comparison saw real dynamics


def _scripted_plant_run(cfgs: tuple[DriveConfig, DriveConfig]) -> tuple[list[tuple[object, ...]], Plant]:
    """A plant driven by scripted frames through each path its native step declines: the first step, a
    watchdog that expires, a joint state that is not finite; a re-enable, a remote frame; every frame and state."""
    dev, host = LockstepBus.pair("native-test")
    plant = Plant(dev, ArmParams(gravity=True, viscous_Nm_s_rad=(0.2, 0.1)), q0_rad=(0.3, 1.2), drive_configs=cfgs)
    log: list[tuple[object, ...]] = []

    def enable() -> None:
        for a in P.AXES:
            host.send(P.axis_frame(a, "Clear_Errors", Identify=0))
            host.send(P.axis_frame(a, "Set_Controller_Mode", Control_Mode=P.TORQUE_CONTROL, Input_Mode=1))
            host.send(P.axis_frame(a, "Set_Axis_State", Axis_Requested_State=P.CLOSED_LOOP_CONTROL))

    enable()
    for k in range(400):
        if k == 140:
            enable()  # after the watchdogs' faults
        if k == 380:
            plant.arm.link1.angular_velocity = math.nan  # both drives: MISSING_ESTIMATE (for good)
        if not 100 <= k < 130:  # 30 ms without a torque command: the watchdogs expire
            for a, t in zip(P.AXES, (3.0 * math.sin(k * 0.01), -1.5), strict=True):
                host.send(P.axis_frame(a, "Set_Input_Torque", Input_Torque=t))
        if k == 300:
            host.send(can.Message(arbitration_id=(1 << 5) | 9, is_extended_id=False, is_remote_frame=True, dlc=8))
        plant.step_1ms()
        frames = host.recv_all()
        sent = [(m.timestamp, m.arbitration_id, bytes(m.data)) for m in frames]
        states = [(d.axis_state, d.axis_error, d.count, d.pos_estimate_turns, d.vel_estimate_turns_s)
                  for d in plant.drives.drives]
        log.append((k, plant.tau_Nm, plant.arm.state(), sent, states))
    log.append(tuple(dict(d.counters) for d in plant.drives.drives))
    dev.shutdown()
    host.shutdown()
    return log, plant


@pytest.mark.parametrize("cpr", [2**16, None])
def test_the_native_plant_step_gives_the_python_plant_through_every_declined_step(
    monkeypatch: pytest.MonkeyPatch, cpr: int | None
) -> None:
    cfgs = (DriveConfig(torque_limit_Nm=60.0, cpr=cpr), DriveConfig(torque_limit_Nm=1.0, cpr=cpr))
    fast, plant = _scripted_plant_run(cfgs)
    assert plant._native is not None and 300 < plant.native_steps < 390  # the fast path ran, and declined some
    with monkeypatch.context() as m:
        m.setattr(N, "LIB", None)
        slow, splant = _scripted_plant_run(cfgs)
    assert splant._native is None and splant.native_steps == 0
    for a, b in zip(fast, slow, strict=True):  # repr: the same bits (NaN too: the state is NaN for a while)
        assert repr(a) == repr(b)
    counters = fast[-1]
    assert all(c["watchdog_expired"] == 1 and c["plant_fault"] >= 1 for c in counters), counters  # type: ignore[index]
