"""The SIL metric definitions (host/metrics.py) on synthetic arrays, and the inverse-dynamics reference."""

from __future__ import annotations

import math

import numpy as np
import pytest

from host import metrics as M
from sim import model
from sim.model import TABLE1, ArmParams

HORIZONTAL = ArmParams(gravity=False)


def test_frame_bits_worst_case_stuffing_formula() -> None:
    # 47 + 8n + floor((34 + 8n - 1) / 4)
    assert M.frame_bits(0) == 55
    assert M.frame_bits(4) == 95
    assert M.frame_bits(8) == 135
    assert list(M.frame_bits(np.array([1, 2]))) == [47 + 8 + 10, 47 + 16 + 12]


def test_bus_load_sums_frame_bits_per_second_over_bitrate() -> None:
    assert M.bus_load([8] * 1000, 1.0) == pytest.approx(0.135)
    assert M.bus_load([8] * 1000 + [4] * 2000, 2.0) == pytest.approx((135_000 + 190_000) / 2 / 1e6)
    assert M.bus_load([], 1.0) == 0.0


def test_settle_time_is_when_error_stays_below_threshold() -> None:
    t = np.arange(0, 2, 1e-3)
    e = 0.05 * np.exp(-t / 0.1)  # 50 mm decaying: below 1 mm after 0.1 ln 50 = 0.391 s
    s = M.settle_time_s(t, e)
    assert s == pytest.approx(0.1 * math.log(50), abs=1.5e-3)
    e2 = e.copy()
    e2[1500] = 2e-3  # one excursion later: settles only after it
    assert M.settle_time_s(t, e2) == pytest.approx(t[1501])
    e3 = e.copy()
    e3[-1] = 1e-3  # not below at the end: never settled
    assert M.settle_time_s(t, e3) is None
    assert M.settle_time_s(t, np.zeros_like(t)) == 0.0


def test_total_variation_per_second_of_a_sine() -> None:
    # TV of A sin(2 pi f t) over whole periods is 4 A per period
    t = np.arange(0, 2.0 + 1e-9, 1e-4)
    tau = np.column_stack((3.0 * np.sin(2 * np.pi * 5 * t), np.zeros_like(t)))
    tv = M.total_variation_per_s(t, tau)
    assert tv[0] == pytest.approx(4 * 3.0 * 5, rel=1e-3)
    assert tv[1] == 0.0


def test_inverse_kinematics_round_trip_both_elbows() -> None:
    pos = M.PAPER_CIRCLE.eval(np.linspace(0, 2.5, 50))[0]
    for elbow in (1, -1):
        q = M.inverse_kinematics(pos, TABLE1, elbow)
        assert np.all(np.sign(q[:, 1]) == elbow)
        assert np.allclose(M.ee_position(q, TABLE1), pos, atol=1e-12)
    with pytest.raises(ValueError):
        M.inverse_kinematics([[0.9, 0.0]], TABLE1)


def test_circle_matches_the_firmware_definition() -> None:
    c = M.PAPER_CIRCLE
    assert c.start_m == pytest.approx((0.6, 0.0))
    p, v, a = c.eval([0.0, 0.625, 2.5])
    assert p[1] == pytest.approx([0.5, 0.1])  # a quarter lap, counter-clockwise
    assert p[2] == pytest.approx(p[0])
    assert np.hypot(*v[0]) == pytest.approx(0.1 * 2 * np.pi / 2.5)
    assert np.hypot(*a[0]) == pytest.approx(0.1 * (2 * np.pi / 2.5) ** 2)


@pytest.mark.parametrize(
    "params", [HORIZONTAL, TABLE1, ArmParams(gravity=False, payload_kg=1.0, viscous_Nm_s_rad=(0.5, 0.2))]
)
def test_perfect_tracker_torque_makes_the_model_follow_the_circle(params: ArmParams) -> None:
    """Feed the inverse-dynamics torque open loop into the analytic model: it stays on the circle."""
    c = M.PAPER_CIRCLE
    q0 = M.inverse_kinematics([c.start_m], params, 1)[0]
    qd0 = np.linalg.solve(model.jacobian(params, q0), c.eval(0.0)[1][0])

    def tau(t_s: float, q: object, qd: object) -> np.ndarray:
        return M.perfect_tracker_torque(c, [t_s + 5e-5], params, 1)[0]  # mid-hold sample

    t, qs, _ = model.simulate(params, q0, qd0, tau, 0.5, dt_hold_s=1e-4, dt_int_s=1e-4)
    err = M.error_norm_m(M.ee_position(qs, params), c.eval(t)[0])
    assert err.max() < 2e-5


def test_tracking_metrics_of_a_perfect_run_and_a_shifted_one() -> None:
    c = M.PAPER_CIRCLE
    t = np.arange(0, 4.0, 1e-3)
    mask = t >= 0.5
    xd = np.full((t.size, 2), np.nan)
    xd[mask] = c.eval(t[mask] - 0.5)[0]
    q = np.zeros((t.size, 2))
    q[:] = M.inverse_kinematics([c.start_m], HORIZONTAL, 1)[0]
    q[mask] = M.inverse_kinematics(xd[mask], HORIZONTAL, 1)
    tau = np.zeros((t.size, 2))
    tau[mask] = M.perfect_tracker_torque(c, t[mask] - 0.5, HORIZONTAL, 1)
    m = M.tracking_metrics(t, q, tau, xd, mask, params=HORIZONTAL, frame_dlcs=[8] * 4000, bus_duration_s=4.0)
    assert m["tracking_start_s"] == pytest.approx(0.5)
    assert m["rms_track_mm"] < 1e-9 and m["max_window_mm"] < 1e-9
    assert m["settle_1mm_s"] == 0.0
    assert m["tv_ratio"] == pytest.approx([1.0, 1.0], rel=1e-6)
    assert m["bus_load"] == pytest.approx(0.135)
    # 2 mm radial offset everywhere: RMS = max = 2 mm, never settles under 1 mm
    q2 = q.copy()
    q2[mask] = M.inverse_kinematics(xd[mask] + 0.002 * (xd[mask] - c.centre_m) / c.radius_m, HORIZONTAL, 1)
    m2 = M.tracking_metrics(t, q2, tau, xd, mask, params=HORIZONTAL)
    assert m2["rms_window_mm"] == pytest.approx(2.0, rel=1e-6)
    assert m2["max_window_mm"] == pytest.approx(2.0, rel=1e-6)
    assert m2["settle_1mm_s"] is None
    assert "bus_load" not in m2


def test_tracking_metrics_without_tracking_phase() -> None:
    t = np.arange(0, 1, 1e-3)
    m = M.tracking_metrics(
        t, np.zeros((t.size, 2)), np.zeros((t.size, 2)), np.zeros((t.size, 2)), np.zeros(t.size, dtype=bool)
    )
    assert m["rms_window_mm"] is None and m["tracking_s"] == 0.0


def test_realtime_fit_recovers_the_tracking_start() -> None:
    from host.realtime import fit_tracking_start

    c = M.PAPER_CIRCLE
    t0 = 1.2345
    t = np.arange(1.25, 3.0, 2e-3)
    xd = c.eval(t - t0)[0]
    rng = np.random.default_rng(1)
    err = rng.normal(0, 2e-4, size=xd.shape)
    x_true = xd + err
    assert fit_tracking_start(t, x_true, err, t_first=1.24) == pytest.approx(t0, abs=1e-6)
    assert fit_tracking_start(t, x_true, np.zeros_like(err), t_first=1.24) == pytest.approx(t0, abs=2e-3)


def test_plots_break_the_line_between_tracking_segments() -> None:
    """host.plots.with_breaks: a NaN row where the tracked ticks jump (the gap of a fault and its
    recovery is a break in the plots, not a line drawn across it); none inside a segment."""
    from host.plots import with_breaks

    idx = np.array([3, 4, 5, 9, 10])
    t, xy = with_breaks(idx, idx * 1e-3, np.stack([idx, -idx], axis=1).astype(float))
    assert np.isnan(t[3]) and np.isnan(xy[3]).all()
    assert np.array_equal(t[~np.isnan(t)], idx * 1e-3) and xy.shape == (6, 2)
    (same,) = with_breaks(np.arange(4), np.arange(4.0))
    assert not np.isnan(same).any()
