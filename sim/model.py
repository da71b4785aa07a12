"""Analytic Euler-Lagrange model of the 2-link planar arm (Table 1 of the paper).

Conventions (shared with :mod:`sim.arm`, the firmware and the host tools):

- The shoulder (joint 1) is at the origin. ``q1`` is the angle of link 1 from
  the +x axis, ``q2`` the angle of link 2 relative to link 1 (both rad,
  counter-clockwise positive).
- Each link's centre of mass lies on the link's axis, ``lc1`` / ``lc2`` from
  its proximal joint; ``I1`` / ``I2`` are inertias about those centres of mass.
- In the vertical plane gravity acts along -y; in the horizontal plane there is
  no gravity torque (:attr:`ArmParams.gravity`).
- Joint torques ``tau = (tau1, tau2)``: ``tau1`` acts between the world and
  link 1, ``tau2`` between link 1 and link 2 (equal and opposite).

The equations of motion are ``H(q) qdd + C(q, qd) qd + g(q) = tau + tau_f(qd)``
with ``C`` in Christoffel form (so ``Hdot - 2C`` is skew-symmetric) and
``tau_f`` the joint friction (viscous plus smooth Coulomb).

A point payload at the end effector is folded into link 2's mass, centre of
mass and inertia (:meth:`ArmParams.link2_effective`); this is exact for a point
mass rigidly attached at distance ``l2`` along link 2.
"""

from __future__ import annotations

import functools
import math
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
import numpy.typing as npt

FloatArray = npt.NDArray[np.float64]
#: A torque law ``tau_fn(t_s, q_rad, qd_rad_s) -> tau_Nm`` (open-loop laws ignore the state).
TorqueFn = Callable[[float, FloatArray, FloatArray], "tuple[float, float] | FloatArray"]


@dataclass(frozen=True)
class ArmParams:
    """Physical parameters of the arm; defaults are Table 1 of the paper.

    This dataclass is the single definition of Table 1 on the Python side.
    """

    m1_kg: float = 8.0
    m2_kg: float = 5.0
    l1_m: float = 0.5
    l2_m: float = 0.35
    I1_kgm2: float = 0.02
    I2_kgm2: float = 0.16
    lc1_m: float = 0.19
    lc2_m: float = 0.12
    #: Point mass at the end effector (tip of link 2).
    payload_kg: float = 0.0
    #: True: arm moves in a vertical plane, gravity along -y. False: horizontal plane.
    gravity: bool = True
    g_m_s2: float = 9.81
    #: Viscous joint friction coefficients (tau_f = -b * qd), per joint.
    viscous_Nm_s_rad: tuple[float, float] = (0.0, 0.0)
    #: Coulomb joint friction levels, per joint.
    coulomb_Nm: tuple[float, float] = (0.0, 0.0)
    #: Velocity scale of the smooth Coulomb law tau_c = -Fc * tanh(qd / eps).
    coulomb_eps_rad_s: float = 0.01

    def link2_effective(self) -> tuple[float, float, float]:
        """Link 2 with the payload folded in: ``(mass_kg, lc_m, I_about_com_kgm2)``."""
        m2, mp = self.m2_kg, self.payload_kg
        if mp <= 0.0:
            return m2, self.lc2_m, self.I2_kgm2
        m = m2 + mp
        lc = (m2 * self.lc2_m + mp * self.l2_m) / m
        inertia = self.I2_kgm2 + m2 * (self.lc2_m - lc) ** 2 + mp * (self.l2_m - lc) ** 2
        return m, lc, inertia

    @property
    def g_eff_m_s2(self) -> float:
        """Gravitational acceleration acting in the arm's plane (0 if horizontal)."""
        return self.g_m_s2 if self.gravity else 0.0


#: Table 1 with the default options (vertical plane, no friction, no payload).
TABLE1 = ArmParams()


@dataclass(frozen=True)
class _Consts:
    """Lumped constants of the dynamics (computed once per parameter set)."""

    p1: float  # m1 lc1^2 + I1 + m2 (l1^2 + lc2^2) + I2
    p2: float  # m2 l1 lc2
    p3: float  # m2 lc2^2 + I2
    g1: float  # (m1 lc1 + m2 l1) g
    g2: float  # m2 lc2 g
    b1: float
    b2: float
    fc1: float
    fc2: float
    eps: float


@functools.lru_cache(maxsize=64)
def _consts(p: ArmParams) -> _Consts:
    m2, lc2, i2 = p.link2_effective()
    g = p.g_eff_m_s2
    return _Consts(
        p1=p.m1_kg * p.lc1_m**2 + p.I1_kgm2 + m2 * (p.l1_m**2 + lc2**2) + i2,
        p2=m2 * p.l1_m * lc2,
        p3=m2 * lc2**2 + i2,
        g1=(p.m1_kg * p.lc1_m + m2 * p.l1_m) * g,
        g2=m2 * lc2 * g,
        b1=p.viscous_Nm_s_rad[0],
        b2=p.viscous_Nm_s_rad[1],
        fc1=p.coulomb_Nm[0],
        fc2=p.coulomb_Nm[1],
        eps=p.coulomb_eps_rad_s,
    )


def H(p: ArmParams, q_rad: npt.ArrayLike) -> FloatArray:
    """Inertia matrix H(q) [kg m^2]."""
    k = _consts(p)
    c2 = math.cos(float(np.asarray(q_rad)[1]))
    h11 = k.p1 + 2.0 * k.p2 * c2
    h12 = k.p3 + k.p2 * c2
    return np.array([[h11, h12], [h12, k.p3]])


def C(p: ArmParams, q_rad: npt.ArrayLike, qd_rad_s: npt.ArrayLike) -> FloatArray:
    """Coriolis/centrifugal matrix C(q, qd) in Christoffel form [kg m^2 / s]."""
    k = _consts(p)
    q = np.asarray(q_rad, dtype=float)
    qd = np.asarray(qd_rad_s, dtype=float)
    h = -k.p2 * math.sin(q[1])
    return np.array([[h * qd[1], h * (qd[0] + qd[1])], [-h * qd[0], 0.0]])


def g(p: ArmParams, q_rad: npt.ArrayLike) -> FloatArray:
    """Gravity torque vector g(q) [N m] (zero in the horizontal plane)."""
    k = _consts(p)
    q = np.asarray(q_rad, dtype=float)
    c1 = math.cos(q[0])
    c12 = math.cos(q[0] + q[1])
    return np.array([k.g1 * c1 + k.g2 * c12, k.g2 * c12])


def friction_torque(p: ArmParams, qd_rad_s: npt.ArrayLike) -> FloatArray:
    """Joint friction torque [N m]: ``-b qd - Fc tanh(qd / eps)`` per joint.

    The Coulomb part is smooth (no stiction state), so it is safe for explicit
    integrators as long as ``eps`` is not so small that ``Fc / eps`` makes the
    joint stiff at the integration step (see ``docs/plant.md``).
    """
    k = _consts(p)
    qd = np.asarray(qd_rad_s, dtype=float)
    return np.array(
        [
            -k.b1 * qd[0] - k.fc1 * math.tanh(qd[0] / k.eps),
            -k.b2 * qd[1] - k.fc2 * math.tanh(qd[1] / k.eps),
        ]
    )


def _qdd(k: _Consts, q1: float, q2: float, w1: float, w2: float, t1: float, t2: float) -> tuple[float, float]:
    """Scalar forward dynamics (hot path of the RK4 integrator)."""
    s2 = math.sin(q2)
    c2 = math.cos(q2)
    h11 = k.p1 + 2.0 * k.p2 * c2
    h12 = k.p3 + k.p2 * c2
    h22 = k.p3
    ps = k.p2 * s2
    # C(q, qd) qd
    cq1 = -ps * (2.0 * w1 * w2 + w2 * w2)
    cq2 = ps * w1 * w1
    if k.g1 != 0.0 or k.g2 != 0.0:
        c12 = math.cos(q1 + q2)
        gq1 = k.g1 * math.cos(q1) + k.g2 * c12
        gq2 = k.g2 * c12
    else:
        gq1 = gq2 = 0.0
    f1 = -k.b1 * w1
    f2 = -k.b2 * w2
    if k.fc1 != 0.0:
        f1 -= k.fc1 * math.tanh(w1 / k.eps)
    if k.fc2 != 0.0:
        f2 -= k.fc2 * math.tanh(w2 / k.eps)
    r1 = t1 + f1 - cq1 - gq1
    r2 = t2 + f2 - cq2 - gq2
    det = h11 * h22 - h12 * h12
    return (h22 * r1 - h12 * r2) / det, (h11 * r2 - h12 * r1) / det


def forward_dynamics(
    p: ArmParams, q_rad: npt.ArrayLike, qd_rad_s: npt.ArrayLike, tau_Nm: npt.ArrayLike
) -> FloatArray:
    """Joint accelerations qdd [rad/s^2] for joint torques ``tau_Nm`` (friction included)."""
    q = np.asarray(q_rad, dtype=float)
    qd = np.asarray(qd_rad_s, dtype=float)
    tau = np.asarray(tau_Nm, dtype=float)
    return np.array(_qdd(_consts(p), q[0], q[1], qd[0], qd[1], tau[0], tau[1]))


def rk4_step(
    p: ArmParams,
    q_rad: npt.ArrayLike,
    qd_rad_s: npt.ArrayLike,
    tau_Nm: npt.ArrayLike,
    dt_s: float,
    substeps: int = 1,
) -> tuple[FloatArray, FloatArray]:
    """Advance ``(q, qd)`` by ``dt_s`` with constant ``tau_Nm``, in ``substeps`` RK4 steps."""
    k = _consts(p)
    q1, q2 = (float(v) for v in np.asarray(q_rad, dtype=float))
    w1, w2 = (float(v) for v in np.asarray(qd_rad_s, dtype=float))
    t1, t2 = (float(v) for v in np.asarray(tau_Nm, dtype=float))
    h = dt_s / substeps
    for _ in range(substeps):
        a1, a2 = _qdd(k, q1, q2, w1, w2, t1, t2)
        b1, b2 = _qdd(k, q1 + 0.5 * h * w1, q2 + 0.5 * h * w2, w1 + 0.5 * h * a1, w2 + 0.5 * h * a2, t1, t2)
        wb1, wb2 = w1 + 0.5 * h * a1, w2 + 0.5 * h * a2
        c1, c2 = _qdd(k, q1 + 0.5 * h * wb1, q2 + 0.5 * h * wb2, w1 + 0.5 * h * b1, w2 + 0.5 * h * b2, t1, t2)
        wc1, wc2 = w1 + 0.5 * h * b1, w2 + 0.5 * h * b2
        d1, d2 = _qdd(k, q1 + h * wc1, q2 + h * wc2, w1 + h * c1, w2 + h * c2, t1, t2)
        wd1, wd2 = w1 + h * c1, w2 + h * c2
        q1 += h / 6.0 * (w1 + 2.0 * wb1 + 2.0 * wc1 + wd1)
        q2 += h / 6.0 * (w2 + 2.0 * wb2 + 2.0 * wc2 + wd2)
        w1 += h / 6.0 * (a1 + 2.0 * b1 + 2.0 * c1 + d1)
        w2 += h / 6.0 * (a2 + 2.0 * b2 + 2.0 * c2 + d2)
    return np.array([q1, q2]), np.array([w1, w2])


def simulate(
    p: ArmParams,
    q0_rad: npt.ArrayLike,
    qd0_rad_s: npt.ArrayLike,
    tau_fn: TorqueFn,
    t_end_s: float,
    dt_hold_s: float = 1e-3,
    dt_int_s: float = 1e-4,
) -> tuple[FloatArray, FloatArray, FloatArray]:
    """Integrate with RK4; the torque is sampled and held (ZOH) every ``dt_hold_s``.

    ``tau_fn(t_s, q_rad, qd_rad_s)`` is evaluated at the start of each hold
    interval on the model's own state, as a digital controller sampling every
    ``dt_hold_s`` (and :meth:`sim.arm.Arm.step`) would apply it.
    Returns ``(t_s, q_rad, qd_rad_s)`` at every hold instant, shapes ``(n+1,)``,
    ``(n+1, 2)``, ``(n+1, 2)``.
    """
    n = round(t_end_s / dt_hold_s)
    sub = max(1, round(dt_hold_s / dt_int_s))
    t: FloatArray = np.arange(n + 1, dtype=np.float64) * dt_hold_s
    qs = np.empty((n + 1, 2))
    qds = np.empty((n + 1, 2))
    q = np.asarray(q0_rad, dtype=float).copy()
    qd = np.asarray(qd0_rad_s, dtype=float).copy()
    qs[0], qds[0] = q, qd
    for i in range(n):
        q, qd = rk4_step(p, q, qd, tau_fn(float(t[i]), q, qd), dt_hold_s, sub)
        qs[i + 1], qds[i + 1] = q, qd
    return t, qs, qds


def kinetic_energy(p: ArmParams, q_rad: npt.ArrayLike, qd_rad_s: npt.ArrayLike) -> float:
    """Kinetic energy 0.5 qd^T H(q) qd [J]."""
    qd = np.asarray(qd_rad_s, dtype=float)
    return 0.5 * float(qd @ H(p, q_rad) @ qd)


def potential_energy(p: ArmParams, q_rad: npt.ArrayLike) -> float:
    """Gravitational potential energy [J], zero at y = 0 (zero in the horizontal plane)."""
    k = _consts(p)
    q = np.asarray(q_rad, dtype=float)
    # g1 = (m1 lc1 + m2 l1) g, g2 = m2 lc2 g: V = g1 sin q1 + g2 sin(q1 + q2).
    return k.g1 * math.sin(q[0]) + k.g2 * math.sin(q[0] + q[1])


def energy(p: ArmParams, q_rad: npt.ArrayLike, qd_rad_s: npt.ArrayLike) -> float:
    """Total mechanical energy [J]."""
    return kinetic_energy(p, q_rad, qd_rad_s) + potential_energy(p, q_rad)


def forward_kinematics(p: ArmParams, q_rad: npt.ArrayLike) -> FloatArray:
    """End-effector position (x, y) [m]."""
    q = np.asarray(q_rad, dtype=float)
    return np.array(
        [
            p.l1_m * math.cos(q[0]) + p.l2_m * math.cos(q[0] + q[1]),
            p.l1_m * math.sin(q[0]) + p.l2_m * math.sin(q[0] + q[1]),
        ]
    )


def jacobian(p: ArmParams, q_rad: npt.ArrayLike) -> FloatArray:
    """End-effector Jacobian dX/dq [m/rad]."""
    q = np.asarray(q_rad, dtype=float)
    s1, c1 = math.sin(q[0]), math.cos(q[0])
    s12, c12 = math.sin(q[0] + q[1]), math.cos(q[0] + q[1])
    return np.array(
        [
            [-p.l1_m * s1 - p.l2_m * s12, -p.l2_m * s12],
            [p.l1_m * c1 + p.l2_m * c12, p.l2_m * c12],
        ]
    )


def chirp_torque(
    amplitude_Nm: tuple[float, float] = (4.0, 2.0),
    f0_Hz: float = 0.2,
    f1_Hz: float = 5.0,
    duration_s: float = 2.5,
) -> TorqueFn:
    """Linear chirp torque profile, ``A_i sin(2 pi (f0 t + (f1 - f0) t^2 / (2 T)))``.

    Joint 2 gets a cosine so that the two joints are not in phase.
    Used by the pymunk-vs-analytic validation (tests and :mod:`sim.bench`).
    """
    a1, a2 = amplitude_Nm
    rate = (f1_Hz - f0_Hz) / duration_s

    def tau(t_s: float, q_rad: object = None, qd_rad_s: object = None) -> tuple[float, float]:
        phase = 2.0 * math.pi * (f0_Hz * t_s + 0.5 * rate * t_s * t_s)
        return a1 * math.sin(phase), a2 * math.cos(phase)

    return tau


def gravity_pd_chirp_torque(
    p: ArmParams,
    q_ref_rad: tuple[float, float] = (0.3, 1.2),
    kp_Nm_rad: tuple[float, float] = (60.0, 20.0),
    kd_Nm_s_rad: tuple[float, float] = (6.0, 2.0),
    chirp: TorqueFn | None = None,
) -> TorqueFn:
    """Gravity compensation + joint PD about ``q_ref_rad`` + a chirp: the vertical-plane test input.

    In the vertical plane an open-loop chirp of a few N m lets the arm fall
    and swing as a (chaotic) double pendulum, where any two integrators part
    ways exponentially. Closing a stiff-enough loop on each model's own state
    keeps the comparison meaningful while still exercising g(q).
    """
    chirp_fn = chirp if chirp is not None else chirp_torque()

    def tau(t_s: float, q_rad: FloatArray, qd_rad_s: FloatArray) -> FloatArray:
        q = np.asarray(q_rad, dtype=float)
        qd = np.asarray(qd_rad_s, dtype=float)
        fb = np.asarray(kp_Nm_rad) * (np.asarray(q_ref_rad) - q) - np.asarray(kd_Nm_s_rad) * qd
        return g(p, q) + fb + np.asarray(chirp_fn(t_s, q, qd))

    return tau
