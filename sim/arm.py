"""pymunk rigid-body model of the 2-link planar arm.

Two dynamic bodies without shapes (so nothing collides):

- link 1: body origin at the shoulder (world origin), centre of gravity at
  ``(lc1, 0)`` in body coordinates, moment ``I1`` about it; pinned to the
  space's static body by a :class:`pymunk.PivotJoint` at the origin.
- link 2: body origin at the elbow, centre of gravity at ``(lc2, 0)``, moment
  ``I2``; pinned to link 1 at ``(l1, 0)`` of link 1.

A payload (point mass at the tip of link 2) is folded into link 2's mass,
centre of gravity and moment (:meth:`sim.model.ArmParams.link2_effective`).

Motor torques act as real motors do: motor 1 between the world and link 1,
motor 2 between link 1 and link 2 (``+tau2`` on link 2, ``-tau2`` on link 1).
Joint friction is applied the same way, as torques computed from the joint
velocities at the start of every pymunk step.

Joint angles: ``q1 = link1.angle``, ``q2 = link2.angle - link1.angle``.
"""

from __future__ import annotations

import ctypes
import functools
import math
import struct
from collections.abc import Sequence

import numpy as np
import numpy.typing as npt
import pymunk
from pymunk._chipmunk import ffi

from sim import native as N
from sim.model import TABLE1, ArmParams, FloatArray, H

_STATE4 = struct.Struct("<4d").unpack_from
_STATE_OFFSET = N.ArmIO.state.offset

#: Substeps per :meth:`Arm.step` and solver iterations chosen by the chirp
#: validation (``python -m sim.bench``, ``docs/plant.md``).
DEFAULT_SUBSTEPS: int = 5
DEFAULT_ITERATIONS: int = 10


class Arm:
    """pymunk model of the arm; see the module docstring for the conventions.

    :param params: physical parameters (Table 1 defaults).
    :param substeps: pymunk steps per :meth:`step` call.
    :param iterations: constraint solver iterations per pymunk step.
    :param joint_limits_rad: optional ``((q1_min, q1_max), (q2_min, q2_max))``,
        enforced with :class:`pymunk.RotaryLimitJoint` (q2 relative to link 1).
    :param torque_limits_Nm: optional ``(tau1_max, tau2_max)``: commanded
        torques are clamped to ``[-max, max]`` before they are applied.
    :param q0_rad: initial joint angles, at rest.
    """

    def __init__(
        self,
        params: ArmParams = TABLE1,
        substeps: int = DEFAULT_SUBSTEPS,
        iterations: int = DEFAULT_ITERATIONS,
        joint_limits_rad: tuple[tuple[float, float], tuple[float, float]] | None = None,
        torque_limits_Nm: tuple[float, float] | None = None,
        q0_rad: Sequence[float] = (0.0, 0.0),
    ) -> None:
        if substeps < 1 or iterations < 1:
            raise ValueError("substeps and iterations must be >= 1")
        self.params = params
        self.substeps = int(substeps)
        self.joint_limits_rad = joint_limits_rad
        self.torque_limits_Nm = torque_limits_Nm
        self.t_s = 0.0
        self._tau_applied: tuple[float, float] = (0.0, 0.0)

        self.space = pymunk.Space()
        self.space.iterations = int(iterations)
        self.space.gravity = (0.0, -params.g_eff_m_s2)

        m2, lc2, i2 = params.link2_effective()
        self._lc = (params.lc1_m, lc2)
        self.link1 = pymunk.Body(params.m1_kg, params.I1_kgm2)
        self.link1.center_of_gravity = (params.lc1_m, 0.0)
        self.link2 = pymunk.Body(m2, i2)
        self.link2.center_of_gravity = (lc2, 0.0)
        self.space.add(self.link1, self.link2)
        # The hot path calls chipmunk through pymunk's own cffi binding (pymunk.cp): the same
        # cpBodySetTorque / cpSpaceStep calls as Body.torque and Space.step, without their Python
        # wrappers (Space.step's checks and deferred-change queues, unused by this space: it has no
        # shapes and no callbacks). The first step goes through Space.step (its one-off mass check).
        self._cp = pymunk.cp
        self._bodies = (self.link1._body, self.link2._body)
        self._cspace = self.space._space
        self._checked = False
        self._constraints: list[pymunk.Constraint] = []

        b1, b2 = params.viscous_Nm_s_rad
        fc1, fc2 = params.coulomb_Nm
        self._friction = (b1, b2, fc1, fc2, params.coulomb_eps_rad_s)
        self._has_friction = any(v != 0.0 for v in (b1, b2, fc1, fc2))
        check_friction_stiffness(params, 1e-3 / self.substeps)
        self.set_state(q0_rad, (0.0, 0.0))
        # the substeps in C when sim/native's library is loaded (the same calls, the same doubles)
        self._io: N.ArmIO | None = None
        self._io_buf: bytearray | None = None
        self._native_step: functools.partial[None] | None = None
        if N.LIB is not None:
            self._io_buf = bytearray(ctypes.sizeof(N.ArmIO))  # state_after_step unpacks the state from it
            self._io = _arm_io(self, self._io_buf)
            self._native_step = functools.partial(N.LIB.sim_arm_step, ctypes.addressof(self._io))

    # --- state ------------------------------------------------------------------

    def _make_constraints(self) -> None:
        """(Re)create the joints, dropping the solver's cached impulses."""
        if self._constraints:
            self.space.remove(*self._constraints)
        p = self.params
        static = self.space.static_body
        j1 = pymunk.PivotJoint(static, self.link1, (0.0, 0.0), (0.0, 0.0))
        j2 = pymunk.PivotJoint(self.link1, self.link2, (p.l1_m, 0.0), (0.0, 0.0))
        cons: list[pymunk.Constraint] = [j1, j2]
        if self.joint_limits_rad is not None:
            (a1, b1), (a2, b2) = self.joint_limits_rad
            cons.append(pymunk.RotaryLimitJoint(static, self.link1, a1, b1))
            cons.append(pymunk.RotaryLimitJoint(self.link1, self.link2, a2, b2))
        for c in cons:
            c.collide_bodies = False
        self.space.add(*cons)
        self._constraints = cons

    def set_state(self, q_rad: Sequence[float], qd_rad_s: Sequence[float]) -> None:
        """Place the arm at joint angles ``q_rad`` with joint velocities ``qd_rad_s``."""
        q1, q2 = float(q_rad[0]), float(q_rad[1])
        w1, w2 = float(qd_rad_s[0]), float(qd_rad_s[1])
        p = self.params
        lc1, lc2 = self._lc
        a2 = q1 + q2
        w2abs = w1 + w2
        # Angle first: pymunk rotates a body about its centre of gravity, and
        # setting the position then places the body origin (the joint).
        self.link1.angle = q1
        self.link1.position = (0.0, 0.0)
        self.link1.angular_velocity = w1
        c1x, c1y = lc1 * math.cos(q1), lc1 * math.sin(q1)
        self.link1.velocity = (-w1 * c1y, w1 * c1x)

        ex, ey = p.l1_m * math.cos(q1), p.l1_m * math.sin(q1)
        self.link2.angle = a2
        self.link2.position = (ex, ey)
        self.link2.angular_velocity = w2abs
        c2x, c2y = lc2 * math.cos(a2), lc2 * math.sin(a2)
        self.link2.velocity = (-w1 * ey - w2abs * c2y, w1 * ex + w2abs * c2x)
        self.link1.torque = 0.0
        self.link2.torque = 0.0
        self._make_constraints()

    @property
    def q(self) -> FloatArray:
        """Joint angles ``(q1, q2)`` [rad]; q2 relative to link 1."""
        a1 = self.link1.angle
        return np.array([a1, self.link2.angle - a1])

    @property
    def qd(self) -> FloatArray:
        """Joint velocities [rad/s]."""
        w1 = self.link1.angular_velocity
        return np.array([w1, self.link2.angular_velocity - w1])

    def state(self) -> tuple[float, float, float, float]:
        """``(q1, q2, qd1, qd2)`` as plain floats (cheaper than :attr:`q` + :attr:`qd`)."""
        cp = self._cp
        b1, b2 = self._bodies
        a1 = cp.cpBodyGetAngle(b1)
        w1 = cp.cpBodyGetAngularVelocity(b1)
        return a1, cp.cpBodyGetAngle(b2) - a1, w1, cp.cpBodyGetAngularVelocity(b2) - w1

    @property
    def tau_applied_Nm(self) -> FloatArray:
        """Torque applied during the last :meth:`step`, after clamping [N m]."""
        return np.array(self._tau_applied)

    def ee_position(self) -> FloatArray:
        """End-effector (tip of link 2) position in world coordinates [m]."""
        v = self.link2.local_to_world((self.params.l2_m, 0.0))
        return np.array([v.x, v.y])

    def joint_positions(self) -> FloatArray:
        """World positions of shoulder, elbow (pymunk's), tip: shape (3, 2) [m]."""
        e = self.link1.local_to_world((self.params.l1_m, 0.0))
        return np.array([[0.0, 0.0], [e.x, e.y], self.ee_position()])

    def energy(self) -> float:
        """Total mechanical energy from the pymunk bodies [J] (kinetic + potential)."""
        g = self.params.g_eff_m_s2
        e = 0.0
        for b in (self.link1, self.link2):
            v = b.velocity
            cog = b.local_to_world(b.center_of_gravity)
            e += 0.5 * b.mass * (v.x * v.x + v.y * v.y) + 0.5 * b.moment * b.angular_velocity**2
            e += b.mass * g * cog.y
        return e

    # --- stepping ---------------------------------------------------------------

    def clamp_torque(self, tau_Nm: Sequence[float] | FloatArray) -> tuple[float, float]:
        """Apply :attr:`torque_limits_Nm` (if any) to a torque command."""
        t1, t2 = float(tau_Nm[0]), float(tau_Nm[1])
        if self.torque_limits_Nm is not None:
            m1, m2 = self.torque_limits_Nm
            t1 = min(max(t1, -m1), m1)
            t2 = min(max(t2, -m2), m2)
        return t1, t2

    def step(self, tau_Nm: Sequence[float] | FloatArray, dt: float = 1e-3) -> None:
        """Advance exactly ``dt`` seconds with joint torques ``tau_Nm`` held constant.

        Runs :attr:`substeps` pymunk steps of ``dt / substeps``. pymunk resets
        body torques after each step, so they are set before every step.
        """
        t1, t2 = self.clamp_torque(tau_Nm)
        self._tau_applied = (t1, t2)
        h = dt / self.substeps
        n = self.substeps
        if not self._checked:  # the first step through Space.step (its mass check), then chipmunk
            f1, f2 = self._friction_torque(t1, t2) if self._has_friction else (t1 - t2, t2)
            self.link1.torque = f1
            self.link2.torque = f2
            self.space.step(h)
            self._checked = True
            n -= 1
        io = self._io
        if io is not None and self._native_step is not None:
            io.tau_Nm[0], io.tau_Nm[1] = t1, t2
            io.h_s, io.substeps = h, n
            self._native_step()
            self.t_s += dt
            return
        cp = self._cp
        set_torque, space_step = cp.cpBodySetTorque, cp.cpSpaceStep
        b1, b2 = self._bodies
        space = self._cspace
        if not self._has_friction:
            for _ in range(n):
                set_torque(b1, t1 - t2)
                set_torque(b2, t2)
                space_step(space, h)
        else:
            for _ in range(n):
                f1, f2 = self._friction_torque(t1, t2)
                set_torque(b1, f1)
                set_torque(b2, f2)
                space_step(space, h)
        self.t_s += dt

    @property
    def checked(self) -> bool:
        """True after the first :meth:`step` (pymunk's checks): the substeps may run natively from now on."""
        return self._checked

    @property
    def native_io(self) -> N.ArmIO | None:
        """The structure of the native substeps (``sim_arm_step``), or ``None`` without sim/native's library."""
        return self._io

    def state_after_step(self) -> tuple[float, float, float, float] | None:
        """:meth:`state` as the last :meth:`step` left it (sim_arm_step writes it there; cheaper than :meth:`state`),
        or ``None`` without the native substeps. Valid only while nothing else moved the bodies (:meth:`set_state`)."""
        buf = self._io_buf
        return None if buf is None else _STATE4(buf, _STATE_OFFSET)

    def stepped_natively(self, tau_Nm: tuple[float, float], dt: float) -> None:
        """Book a step of ``dt`` with the clamped torques ``tau_Nm`` made by ``sim_plant_step`` on :attr:`native_io`."""
        self._tau_applied = tau_Nm
        self.t_s += dt

    def _friction_torque(self, t1: float, t2: float) -> tuple[float, float]:
        """Body torques of links 1 and 2 for joint torques ``t1, t2`` plus joint friction now [N m]."""
        b1, b2, fc1, fc2, eps = self._friction
        cp = self._cp
        w1 = cp.cpBodyGetAngularVelocity(self._bodies[0])
        w2 = cp.cpBodyGetAngularVelocity(self._bodies[1]) - w1
        f1 = -b1 * w1 - fc1 * math.tanh(w1 / eps)
        f2 = -b2 * w2 - fc2 * math.tanh(w2 / eps)
        return t1 + f1 - t2 - f2, t2 + f2


def _arm_io(arm: Arm, buf: bytearray) -> N.ArmIO:
    """``arm``'s :class:`sim.native.ArmIO` in ``buf``: chipmunk's functions and objects (pymunk's cffi), friction."""
    cp = arm._cp

    def addr(x: object) -> int:
        return int(ffi.cast("uintptr_t", x))

    io = N.ArmIO.from_buffer(buf)
    io.space_step = addr(ffi.addressof(cp, "cpSpaceStep"))
    io.set_torque = addr(ffi.addressof(cp, "cpBodySetTorque"))
    io.get_angle = addr(ffi.addressof(cp, "cpBodyGetAngle"))
    io.get_angular_velocity = addr(ffi.addressof(cp, "cpBodyGetAngularVelocity"))
    io.space = addr(arm._cspace)
    io.body1, io.body2 = addr(arm._bodies[0]), addr(arm._bodies[1])
    b1, b2, fc1, fc2, eps = arm._friction
    io.viscous_Nm_s_rad[0], io.viscous_Nm_s_rad[1] = b1, b2
    io.coulomb_Nm[0], io.coulomb_Nm[1] = fc1, fc2
    io.coulomb_eps_rad_s = eps
    io.friction = 1 if arm._has_friction else 0
    return io


def min_inertia_eigenvalue_kgm2(params: ArmParams, n: int = 72) -> float:
    """Smallest eigenvalue of H(q) over q2 (H does not depend on q1) [kg m^2]."""
    return min(float(np.linalg.eigvalsh(H(params, (0.0, q2)))[0]) for q2 in np.linspace(-math.pi, math.pi, n))


def check_friction_stiffness(params: ArmParams, h_s: float) -> None:
    """Raise ``ValueError`` if the smooth Coulomb law is too stiff for pymunk's step ``h_s``.

    Near zero velocity ``Fc tanh(qd / eps)`` acts as a damper of ``Fc / eps``.
    With the explicit velocity update, ``h * (Fc / eps) / lambda_min(H) < 1``
    keeps the velocity from overshooting through zero (no stick-slip chatter).
    """
    fc = max(params.coulomb_Nm)
    if fc <= 0.0:
        return
    rate = fc / params.coulomb_eps_rad_s / min_inertia_eigenvalue_kgm2(params)
    if h_s * rate >= 1.0:
        raise ValueError(
            f"Coulomb friction too stiff for a {h_s * 1e3:g} ms pymunk step "
            f"(h Fc / (eps lambda_min H) = {h_s * rate:.2f} >= 1): raise coulomb_eps_rad_s or substeps"
        )


def wrap_angle(a_rad: npt.ArrayLike) -> FloatArray:
    """Wrap angles to [-pi, pi)."""
    a = np.asarray(a_rad, dtype=float)
    return (a + np.pi) % (2.0 * np.pi) - np.pi
