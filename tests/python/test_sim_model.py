"""Analytic Euler-Lagrange model (sim.model): structure, gravity, energy, kinematics."""

from __future__ import annotations

import math

import numpy as np
import pytest

from sim import model as M
from sim.model import ArmParams

RNG = np.random.default_rng(1234)
STATES = [(RNG.uniform(-math.pi, math.pi, 2), RNG.uniform(-5, 5, 2)) for _ in range(20)]


def test_table1_defaults() -> None:
    p = ArmParams()
    assert (p.m1_kg, p.m2_kg, p.l1_m, p.l2_m) == (8.0, 5.0, 0.5, 0.35)
    assert (p.I1_kgm2, p.I2_kgm2, p.lc1_m, p.lc2_m) == (0.02, 0.16, 0.19, 0.12)


def test_inertia_matrix_textbook_form() -> None:
    p = ArmParams()
    q = np.array([0.4, 1.1])
    c2 = math.cos(q[1])
    h11 = 8 * 0.19**2 + 0.02 + 5 * (0.5**2 + 0.12**2 + 2 * 0.5 * 0.12 * c2) + 0.16
    h12 = 5 * (0.12**2 + 0.5 * 0.12 * c2) + 0.16
    h22 = 5 * 0.12**2 + 0.16
    np.testing.assert_allclose(M.H(p, q), [[h11, h12], [h12, h22]], rtol=1e-14)


@pytest.mark.parametrize("q,qd", STATES)
def test_H_symmetric_positive_definite(q: np.ndarray, qd: np.ndarray) -> None:
    h = M.H(ArmParams(), q)
    assert np.allclose(h, h.T)
    assert np.all(np.linalg.eigvalsh(h) > 0)


@pytest.mark.parametrize("q,qd", STATES)
def test_christoffel_Hdot_minus_2C_skew(q: np.ndarray, qd: np.ndarray) -> None:
    p = ArmParams()
    eps = 1e-6
    hdot = (M.H(p, q + eps * qd) - M.H(p, q - eps * qd)) / (2 * eps)
    n = hdot - 2 * M.C(p, q, qd)
    np.testing.assert_allclose(n + n.T, 0.0, atol=1e-7)


@pytest.mark.parametrize("q,qd", STATES[:5])
def test_gravity_is_gradient_of_potential(q: np.ndarray, qd: np.ndarray) -> None:
    p = ArmParams(gravity=True, payload_kg=0.7)
    eps = 1e-6
    grad = [
        (M.potential_energy(p, q + eps * e) - M.potential_energy(p, q - eps * e)) / (2 * eps)
        for e in np.eye(2)
    ]
    np.testing.assert_allclose(M.g(p, q), grad, atol=1e-7)


def test_gravity_on_off() -> None:
    q = np.array([0.0, 0.0])  # arm horizontal: maximal gravity torque
    g_on = M.g(ArmParams(gravity=True), q)
    assert g_on[0] == pytest.approx((8 * 0.19 + 5 * 0.5 + 5 * 0.12) * 9.81)
    assert g_on[1] == pytest.approx(5 * 0.12 * 9.81)
    np.testing.assert_array_equal(M.g(ArmParams(gravity=False), q), [0.0, 0.0])
    # Hanging straight down is an equilibrium: no gravity torque.
    np.testing.assert_allclose(M.g(ArmParams(), [-math.pi / 2, 0.0]), 0.0, atol=1e-12)
    # At rest, horizontal, zero torque: the vertical arm falls (q1 decreases).
    assert M.forward_dynamics(ArmParams(gravity=True), q, [0, 0], [0, 0])[0] < 0
    np.testing.assert_array_equal(M.forward_dynamics(ArmParams(gravity=False), q, [0, 0], [0, 0]), [0, 0])


def test_payload_equals_point_mass_at_tip() -> None:
    mp = 1.5
    p0, p = ArmParams(), ArmParams(payload_kg=mp)
    q = np.array([0.3, 0.9])
    x = M.forward_kinematics(p0, q)
    jac = M.jacobian(p0, q)
    # H gains mp J^T J, g gains mp g J^T e_y.
    np.testing.assert_allclose(M.H(p, q), M.H(p0, q) + mp * jac.T @ jac, rtol=1e-12)
    np.testing.assert_allclose(M.g(p, q), M.g(p0, q) + mp * 9.81 * jac.T @ [0.0, 1.0], rtol=1e-12)
    assert M.potential_energy(p, q) == pytest.approx(M.potential_energy(p0, q) + mp * 9.81 * x[1])


def test_friction_opposes_motion() -> None:
    p = ArmParams(viscous_Nm_s_rad=(0.5, 0.2), coulomb_Nm=(1.0, 0.4), coulomb_eps_rad_s=0.01)
    f = M.friction_torque(p, [2.0, -3.0])
    assert f[0] < 0 < f[1]
    assert f[0] == pytest.approx(-0.5 * 2.0 - 1.0 * math.tanh(200.0))
    np.testing.assert_array_equal(M.friction_torque(p, [0.0, 0.0]), [0.0, 0.0])


def test_forward_kinematics_and_jacobian() -> None:
    p = ArmParams()
    np.testing.assert_allclose(M.forward_kinematics(p, [0, 0]), [0.85, 0.0])
    np.testing.assert_allclose(M.forward_kinematics(p, [math.pi / 2, -math.pi / 2]), [0.35, 0.5], atol=1e-15)
    q = np.array([0.3, 1.2])
    eps = 1e-7
    num = np.column_stack(
        [
            (M.forward_kinematics(p, q + eps * e) - M.forward_kinematics(p, q - eps * e)) / (2 * eps)
            for e in np.eye(2)
        ]
    )
    np.testing.assert_allclose(M.jacobian(p, q), num, atol=1e-8)


@pytest.mark.parametrize("gravity", [False, True])
def test_rk4_energy_conserved_without_friction(gravity: bool) -> None:
    p = ArmParams(gravity=gravity)
    def zero(t: float, q: object, qd: object) -> tuple[float, float]:
        return (0.0, 0.0)

    _, qs, qds = M.simulate(p, (0.3, 1.2), (2.0, -3.0), zero, 5.0, 1e-3, 1e-4)
    e = np.array([M.energy(p, q, qd) for q, qd in zip(qs, qds, strict=True)])
    # Measured ~1e-13 relative; the bound leaves room for platform differences.
    assert np.abs(e - e[0]).max() / abs(e[0]) < 1e-9


def test_rk4_power_balance_with_torque_and_friction() -> None:
    """dE/dt = (tau + tau_f) . qd: energy change equals work done by the inputs."""
    p = ArmParams(gravity=True, viscous_Nm_s_rad=(0.3, 0.1), coulomb_Nm=(0.2, 0.1), coulomb_eps_rad_s=0.05)
    tau = np.array([3.0, -1.0])
    q, qd = np.array([0.3, 1.2]), np.array([1.0, 0.5])
    e0 = M.energy(p, q, qd)
    work = 0.0
    h = 1e-4
    for _ in range(2000):
        p_in0 = float((tau + M.friction_torque(p, qd)) @ qd)
        q1, qd1 = M.rk4_step(p, q, qd, tau, h)
        p_in1 = float((tau + M.friction_torque(p, qd1)) @ qd1)
        work += 0.5 * h * (p_in0 + p_in1)
        q, qd = q1, qd1
    assert M.energy(p, q, qd) - e0 == pytest.approx(work, rel=1e-5, abs=1e-6)


def test_rk4_converges_fourth_order() -> None:
    p = ArmParams(gravity=True)
    law = M.chirp_torque()
    _, q_a, _ = M.simulate(p, (0.3, 1.2), (0, 0), law, 0.5, 1e-3, 1e-3)
    _, q_b, _ = M.simulate(p, (0.3, 1.2), (0, 0), law, 0.5, 1e-3, 5e-4)
    _, q_c, _ = M.simulate(p, (0.3, 1.2), (0, 0), law, 0.5, 1e-3, 2.5e-4)
    ratio = np.abs(q_a - q_b).max() / np.abs(q_b - q_c).max()
    assert 12.0 < ratio < 20.0  # 2^4 = 16


def test_positive_torque_signs_analytic() -> None:
    p = ArmParams(gravity=False)
    q, qd = [0.3, 1.2], [0.0, 0.0]
    a1 = M.forward_dynamics(p, q, qd, [1.0, 0.0])
    a2 = M.forward_dynamics(p, q, qd, [0.0, 1.0])
    assert a1[0] > 0
    assert a2[1] > 0 and a2[0] < 0  # tau2 reacts on link 1
