"""Plant = pymunk arm + drives on a virtual CAN bus (sim.plant), end to end."""

from __future__ import annotations

import math
import time

import can
import numpy as np
import pytest

from sim import model as M
from sim import protocol as P
from sim.bench import plant_cost_us_per_ms
from sim.model import ArmParams
from sim.plant import Plant, run_realtime

TWO_PI = 2 * math.pi


class PdController:
    """Host-side joint PD with gravity compensation, speaking CAN via cantools."""

    def __init__(self, bus: can.BusABC, params: ArmParams, q_ref: tuple[float, float]) -> None:
        self.bus, self.params, self.q_ref = bus, params, np.array(q_ref)
        self.q = np.full(2, np.nan)
        self.qd = np.zeros(2)
        self.heartbeat: dict[int, dict[str, float]] = {}
        self.enabled = False

    def enable(self) -> None:
        for a in P.AXES:
            self.bus.send(P.axis_frame(a, "Set_Controller_Mode", Control_Mode=P.TORQUE_CONTROL, Input_Mode=1))
            self.bus.send(P.axis_frame(a, "Set_Axis_State", Axis_Requested_State=P.CLOSED_LOOP_CONTROL))
        self.enabled = True

    def read(self) -> None:
        while (m := self.bus.recv(0.0)) is not None:
            name, sig = P.decode(m)
            axis = int(name[4])
            if name.endswith("Get_Encoder_Estimates"):
                self.q[axis - 1] = sig["Pos_Estimate"] * TWO_PI
                self.qd[axis - 1] = sig["Vel_Estimate"] * TWO_PI
            elif name.endswith("Heartbeat"):
                self.heartbeat[axis] = sig

    def tick(self, send: bool = True) -> None:
        self.read()
        if not send or np.isnan(self.q).any():
            return
        tau = (
            M.g(self.params, self.q)
            + np.array([80.0, 30.0]) * (self.q_ref - self.q)
            - np.array([8.0, 3.0]) * self.qd
        )
        for a, t in zip(P.AXES, tau):
            self.bus.send(P.axis_frame(a, "Set_Input_Torque", Input_Torque=float(t)))


def test_pd_over_can_holds_setpoint_in_vertical_plane(can_bus_pair: tuple[can.BusABC, can.BusABC]) -> None:
    dev, host = can_bus_pair
    p = ArmParams(gravity=True)
    plant = Plant(dev, p, q0_rad=(0.3, 1.2))
    ctl = PdController(host, p, q_ref=(0.6, 0.8))
    ctl.enable()
    for _ in range(1500):
        plant.step_1ms()
        ctl.tick()
    np.testing.assert_allclose(plant.arm.q, (0.6, 0.8), atol=2e-3)
    # The controller's view (encoder turns * 2 pi) is the arm's joint angle.
    np.testing.assert_allclose(ctl.q, plant.arm.q, atol=5e-4)
    assert ctl.heartbeat[1]["Axis_State"] == P.CLOSED_LOOP_CONTROL
    assert plant.t_s == pytest.approx(1.5)


def test_without_commands_vertical_arm_falls_and_drives_idle(
    can_bus_pair: tuple[can.BusABC, can.BusABC],
) -> None:
    dev, host = can_bus_pair
    p = ArmParams(gravity=True)
    plant = Plant(dev, p, q0_rad=(0.3, 1.2))
    ctl = PdController(host, p, q_ref=(0.3, 1.2))
    ctl.enable()
    for _ in range(300):
        plant.step_1ms()
        ctl.tick()
    held = plant.arm.q.copy()
    k_stop = plant.steps
    for _ in range(300):  # controller goes silent
        plant.step_1ms()
        ctl.tick(send=False)
        if plant.drives[1].axis_state == P.IDLE:
            break
    assert plant.steps - k_stop <= 12
    assert plant.drives[1].axis_error & P.WATCHDOG_TIMER_EXPIRED
    for _ in range(200):
        plant.step_1ms()
    assert plant.tau_Nm == (0.0, 0.0)
    assert plant.arm.q[0] < held[0] - 0.1  # nothing holds it up any more


def test_one_sample_transport_delay(can_bus_pair: tuple[can.BusABC, can.BusABC]) -> None:
    dev, host = can_bus_pair
    plant = Plant(dev, ArmParams(gravity=False))
    for a in P.AXES:
        host.send(P.axis_frame(a, "Set_Controller_Mode", Control_Mode=P.TORQUE_CONTROL, Input_Mode=1))
        host.send(P.axis_frame(a, "Set_Axis_State", Axis_Requested_State=P.CLOSED_LOOP_CONTROL))
    plant.step_1ms()
    host.send(P.axis_frame(1, "Set_Input_Torque", Input_Torque=1.0))
    assert plant.tau_Nm == (0.0, 0.0)
    q_before = plant.arm.q.copy()
    plant.step_1ms()  # the command sent after step k is applied during step k + 1
    assert plant.tau_Nm == (1.0, 0.0)
    np.testing.assert_array_equal(plant.arm.tau_applied_Nm, (1.0, 0.0))
    assert plant.arm.q[0] > q_before[0]


def test_run_realtime_keeps_pace(can_bus_pair: tuple[can.BusABC, can.BusABC]) -> None:
    dev, host = can_bus_pair
    plant = Plant(dev, ArmParams(gravity=False))
    seen: list[float] = []
    t0_wall = time.time()
    t0 = time.monotonic()
    stats = run_realtime(plant, 0.2, on_tick=lambda pl: seen.append(pl.t_s))
    wall = time.monotonic() - t0
    assert stats.ticks == 200 and plant.steps == 200
    assert wall >= 0.199 - 1e-3
    assert stats.max_lateness_s >= 0.0 and stats.mean_lateness_s < 5e-3
    # Frames carry wall-clock-based timestamps in real time.
    frames = []
    while (m := host.recv(0.0)) is not None:
        frames.append(m)
    assert len(frames) >= 400
    assert abs(frames[0].timestamp - t0_wall) < 0.05


def test_plant_cost_is_far_below_real_time() -> None:
    """Loose guard against a slow regression (measured ~40 us plant-side per ms)."""
    plant_us, _total_us, counters = plant_cost_us_per_ms(n_ms=1000)
    assert plant_us < 300.0
    assert counters["rx_ok"] >= 1000
