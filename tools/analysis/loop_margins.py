#!/usr/bin/env python3
"""Discrete-time linearisation of the sampled NSMC loop: modes, gain and phase margins per k.

The model (docs/envelope-analysis.md, "The model"): the coupled 2x2 loop linearised
about a point of the paper's circle, sampled at T = 1 ms:

  plant     H(q0) dq'' = dtau - dC(q0, qd0) (Jacobian of sim.model's forward dynamics at
            the point, Table 1, horizontal plane unless --gravity), ZOH over 1 ms
  delay     the torque computed from the encoder sample of t_k is applied over
            [t_{k+1}, t_{k+2}) (one tick of transport delay, host/lockstep.py)
  drive     the ODrive PLL of sim/drive.py at 8 kHz (kp = 2 bw, ki = kp^2 / 4 = bw^2), fed with
            the 1 ms samples interpolated linearly; the firmware
            uses its position AND velocity estimate; quantisation as white noise
            (LSB^2 / 12) at the encoder
  law       nsm_ctrl.c, NSM_LAW_NSMC, linearised with Jh = k J (the link lengths scaled by k):
              qr    = -(1/k) (M_a dq + M_i zeta),  zeta = J^-1 sigma,  zeta' = lambda (dv + M_a dq)
              S_q   = dv - qr
              qdd_c = -(1/k) (M_a dv + lambda M_i (dv + M_a dq))
              tau   = -K_d S_q + W_q dq + W_v dv + W_r qr + W_a qdd_c + tau_L
              tau_L' = -g_L S_q      (the ADALINE's learning as a slow integral loop,
                                      g_L = Gamma <|x|^2 / (1 + mu |x|^2)>)
            M_a = J^-1 diag(alpha) J, M_i = J^-1 diag(K_i) J, tanh(lambda S_e) ~ lambda S_e
            (boundary layer), the frozen weights W (learned values, from a SIL probe or given).

Margins are loop-at-a-time at the plant's torque input (the other joint's loop closed):
gain margin (dB) at the -180 deg crossings, phase margin (deg) at the 0 dB crossings, the
worst over the crossings; the closed loop's poles give the modes (frequency, damping).

Examples (repo root)::

    build/venv/bin/python tools/analysis/loop_margins.py                        # the table, W = 0 and learned W
    build/venv/bin/python tools/analysis/loop_margins.py --json out/analysis/margins.json
    build/venv/bin/python tools/analysis/loop_margins.py --preset tuned --k 0.1 --weights sil --modes --noise
    build/venv/bin/python tools/analysis/loop_margins.py --preset tuned --khat converged   # candidate R1
    build/venv/bin/python tools/analysis/loop_margins.py --preset tuned --k 0.1 --critical # stable W_a ranges
"""

from __future__ import annotations

import argparse
import json
import math
import sys
from dataclasses import dataclass, field, replace
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[2]
sys.path.insert(0, str(ROOT))

from sim import model as SM  # noqa: E402

T_S = 1e-3
KS = (0.1, 0.25, 0.5, 1.0, 1.5, 1.9)


# --------------------------------------------------------------------------- gains (nsm_ctrl.c presets)


@dataclass(frozen=True)
class Gains:
    name: str
    kd: tuple[float, float]
    alpha: tuple[float, float]
    ki: tuple[float, float]
    kappa: float
    gamma: float
    mu: float  # gamma_norm
    lam: float  # lambda (100 in preset_common, used by the paper presets' sgn only through Xdd_cont)
    smooth: bool = True
    #: first-order low-pass (Hz) on the velocity the law uses (0: none) -- a candidate change
    vel_lp_hz: float = 0.0
    #: first-order low-pass (Hz) on qdd_cont as an ADALINE input (0: none) -- a candidate change
    qdd_lp_hz: float = 0.0
    #: ADALINE acceleration input without its feedback part (qdd from the reference only) -- candidate
    qdd_ref_only: bool = False
    #: the firmware's vel_lpf (rad/s, 0: none): critically damped second-order tracking filter on the law's
    #: velocity (nsm_ctrl.c filter_velocity: type 2, no lag on a constant acceleration)
    vel_tf_rad_s: float = 0.0


# firmware/core/nsm_ctrl.c, nsm_ctrl_preset (commit of this analysis)
PRESETS = {
    "paper-a": Gains("paper-a", (11.0, 2.2), (6.5, 2.0), (0.01, 0.01), 10.0, 75.0, 0.0, 100.0, smooth=False),
    "paper-b": Gains("paper-b", (15.0, 1.5), (5.0, 5.0), (0.01, 0.01), 20.0, 100.0, 0.0, 100.0, smooth=False),
    "tuned": Gains("tuned", (18.4, 1.82), (51.2, 51.2), (0.92, 0.92), 5.1, 2.5, 0.18, 34.4),
    "robust": Gains("robust", (26.3, 2.18), (57.5, 57.5), (0.67, 0.67), 3.96, 2.05, 0.14, 46.7),
    # the envelope preset's gains with a coarse encoder (enc_cpr <= coarse_cpr): alpha, lambda x 0.5, vel_lpf 60
    "coarse": Gains("coarse", (18.4, 1.82), (25.6, 25.6), (0.92, 0.92), 5.1, 2.5, 0.18, 17.2, vel_tf_rad_s=60.0),
}


# --------------------------------------------------------------------------- numerics


def expm(a: np.ndarray) -> np.ndarray:
    """Matrix exponential (scaling and squaring, Taylor order 16); numpy only."""
    n = np.linalg.norm(a, 1)
    s = max(0, int(math.ceil(math.log2(n))) + 1) if n > 0.5 else 0
    b = a / (2.0**s)
    e = np.eye(a.shape[0])
    term = np.eye(a.shape[0])
    for i in range(1, 17):
        term = term @ b / i
        e = e + term
    for _ in range(s):
        e = e @ e
    return e


def dlyap(a: np.ndarray, q: np.ndarray, iters: int = 60) -> np.ndarray:
    """P = A P A^T + Q by doubling (A stable)."""
    p, ak = q.copy(), a.copy()
    for _ in range(iters):
        p = p + ak @ p @ ak.T
        ak = ak @ ak
        if np.max(np.abs(ak)) < 1e-30:
            break
    return p


# --------------------------------------------------------------------------- the operating point


def circle_point(theta: float, arm: SM.ArmParams, elbow: int = 1) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Joint angle, velocity and acceleration of the paper's circle at phase theta (rad)."""
    w = 2 * math.pi / 2.5
    r = 0.1
    x = np.array([0.5 + r * math.cos(theta), r * math.sin(theta)])
    xd = np.array([-r * w * math.sin(theta), r * w * math.cos(theta)])
    xdd = np.array([-r * w * w * math.cos(theta), -r * w * w * math.sin(theta)])
    l1, l2 = arm.l1_m, arm.l2_m
    c2 = (x @ x - l1 * l1 - l2 * l2) / (2 * l1 * l2)
    q2 = elbow * math.acos(max(-1.0, min(1.0, c2)))
    q1 = math.atan2(x[1], x[0]) - math.atan2(l2 * math.sin(q2), l1 + l2 * math.cos(q2))
    q = np.array([q1, q2])
    J = SM.jacobian(arm, q)
    qd = np.linalg.solve(J, xd)
    # Xdd = J qdd + Jdot qd
    eps = 1e-6
    Jd = (SM.jacobian(arm, q + eps * qd) - SM.jacobian(arm, q - eps * qd)) / (2 * eps)
    qdd = np.linalg.solve(J, xdd - Jd @ qd)
    return q, qd, qdd


def plant_linear(arm: SM.ArmParams, q: np.ndarray, qd: np.ndarray, qdd: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Continuous (A, B) of the arm linearised at (q, qd) with the torque that gives qdd."""
    tau0 = SM.H(arm, q) @ qdd + SM.C(arm, q, qd) @ qd + SM.g(arm, q) - SM.friction_torque(arm, qd)
    f = lambda qq, vv, tt: SM.forward_dynamics(arm, qq, vv, tt)  # noqa: E731
    eps = 1e-6
    Aq = np.zeros((2, 2))
    Av = np.zeros((2, 2))
    Bt = np.zeros((2, 2))
    for j in range(2):
        e = np.zeros(2)
        e[j] = eps
        Aq[:, j] = (f(q + e, qd, tau0) - f(q - e, qd, tau0)) / (2 * eps)
        Av[:, j] = (f(q, qd + e, tau0) - f(q, qd - e, tau0)) / (2 * eps)
        Bt[:, j] = (f(q, qd, tau0 + e) - f(q, qd, tau0 - e)) / (2 * eps)
    A = np.block([[np.zeros((2, 2)), np.eye(2)], [Aq, Av]])
    B = np.vstack([np.zeros((2, 2)), Bt])
    return A, B


def c2d(A: np.ndarray, B: np.ndarray, T: float = T_S) -> tuple[np.ndarray, np.ndarray]:
    n, m = B.shape
    M = np.zeros((n + m, n + m))
    M[:n, :n], M[:n, n:] = A, B
    E = expm(M * T)
    return E[:n, :n], E[:n, n:]


def pll_map(bw: float, rate_hz: float = 8000.0, T: float = T_S) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """One 1 ms step of sim/drive.py's PLL (continuous detector): s' = P s + g0 q_{k-1} + g1 q_k.

    s = (pos, vel). Inside: n = T rate substeps, input q_{k-1} + i/n (q_k - q_{k-1}).
    bw = 0: no PLL (the drive reports the sample and the TRUE velocity; handled by the caller).
    """
    n = max(1, round(T * rate_hz))
    dt = T / n
    kp = 2.0 * bw
    ki = 0.25 * kp * kp
    P = np.eye(2)
    g0 = np.zeros(2)
    g1 = np.zeros(2)
    for i in range(1, n + 1):
        # pos += dt vel ; delta = meas - pos ; pos += kp dt delta ; vel += ki dt delta
        pred = np.array([[1.0, dt], [0.0, 1.0]])
        P, g0, g1 = pred @ P, pred @ g0, pred @ g1
        a0, a1 = 1.0 - i / n, i / n  # meas = a0 q_{k-1} + a1 q_k
        dP = -P[0, :]
        d0 = a0 - g0[0]
        d1 = a1 - g1[0]
        gain = np.array([kp * dt, ki * dt])
        P = P + np.outer(gain, dP)
        g0 = g0 + gain * d0
        g1 = g1 + gain * d1
    return P, g0, g1


# --------------------------------------------------------------------------- the closed loop


@dataclass
class Loop:
    """Discrete closed loop x+ = A x + Bd d + Bn n; the controller's torque u = Cu x + Du d + Dn n."""

    A: np.ndarray
    Bd: np.ndarray  # torque disturbance / loop-break input at the plant (2)
    Bn: np.ndarray  # encoder noise (2)
    Cu: np.ndarray  # controller torque output (2)
    Du: np.ndarray
    Dn: np.ndarray
    names: list[str] = field(default_factory=list)


def build_loop(
    g: Gains,
    k: float,
    theta: float = 0.0,
    W: np.ndarray | None = None,
    gL: tuple[float, float] = (0.0, 0.0),
    pll_bw: float = 1000.0,
    delay_ticks: int = 1,
    arm: SM.ArmParams | None = None,
    break_joint: int | None = None,
) -> Loop:
    """The linearised loop. W: (2, 4) frozen weights [q, qd, qr_dot, qdd_cont] per joint.

    break_joint j: the plant's torque input j is d_j (loop open there), the controller's u_j is the
    output; otherwise d adds to the applied torque (a disturbance input).
    """
    arm = arm or SM.ArmParams(gravity=False)
    W = np.zeros((2, 4)) if W is None else np.asarray(W, float)
    q0, qd0, qdd0 = circle_point(theta, arm)
    Ac, Bc = plant_linear(arm, q0, qd0, qdd0)
    Ap, Bp = c2d(Ac, Bc)
    J = SM.jacobian(arm, q0)
    Ji = np.linalg.inv(J)
    Ma = Ji @ np.diag(g.alpha) @ J
    Mi = Ji @ np.diag(g.ki) @ J
    lam = g.lam
    kd = np.diag(g.kd)
    # state: [q(2), v(2) | qprev(2) | pll pos(2), pll vel(2) | zeta(2) | tauL(2) | u_delay(2*delay) | vlp(2) | alp(2)]
    nd = max(0, delay_ticks)
    idx = {}
    o = 0
    for name, size in (("q", 2), ("v", 2), ("qp", 2), ("pp", 2), ("pv", 2), ("z", 2), ("tl", 2), ("ud", 2 * nd),
                       ("vl", 2), ("al", 2), ("af", 2)):
        idx[name] = slice(o, o + size)
        o += size
    N = o
    I2 = np.eye(2)
    # --- measurement at tick k as a linear function of (x_k, noise_k): PLL update with q_{k-1}, q_k
    # Mq, Mv: (2, N) rows giving measured q, v; Nq, Nv: (2, 2) noise gains
    P, g0, g1 = pll_map(pll_bw) if pll_bw > 0 else (None, None, None)
    Mq = np.zeros((2, N))
    Mv = np.zeros((2, N))
    Nq = np.zeros((2, 2))
    Nv = np.zeros((2, 2))
    # next PLL state rows (same as the measurement)
    for j in range(2):
        if P is None:
            Mq[j, idx["q"].start + j] = 1.0
            Nq[j, j] = 1.0
            Mv[j, idx["v"].start + j] = 1.0
        else:
            # s_k = P s_{k-1} + g0 (q_{k-1} + n_{k-1}) + g1 (q_k + n_k); noise of q_{k-1} folded in as white
            for r, (Mrow, Nrow) in enumerate(((Mq, Nq), (Mv, Nv))):
                Mrow[j, idx["pp"].start + j] += P[r, 0]
                Mrow[j, idx["pv"].start + j] += P[r, 1]
                Mrow[j, idx["qp"].start + j] += g0[r]
                Mrow[j, idx["q"].start + j] += g1[r]
                Nrow[j, j] += g1[r]
    # optional first-order low-pass on the law's velocity (candidate): vf_k = a vl_{k-1} + (1-a) v_k
    if g.vel_lp_hz > 0:
        av = math.exp(-2 * math.pi * g.vel_lp_hz * T_S)
        Mvf = av * _sel(idx["vl"], N) + (1 - av) * Mv
        Nvf = (1 - av) * Nv
    elif g.vel_tf_rad_s > 0:
        # pred = vf_{k-1} + dt af_{k-1}; vf_k = pred + a (v_k - pred); af_k = af_{k-1} + b (v_k - pred)
        a_t, b_t = 2 * g.vel_tf_rad_s * T_S, g.vel_tf_rad_s**2 * T_S
        pred = _sel(idx["vl"], N) + T_S * _sel(idx["af"], N)
        Mvf = (1 - a_t) * pred + a_t * Mv
        Nvf = a_t * Nv
    else:
        av = 0.0
        Mvf, Nvf = Mv, Nv
    inv_k = 1.0 / k
    # law, linear in (x_k, n_k): rows for each signal
    Z = _sel(idx["z"], N)
    qr = -inv_k * (Ma @ Mq + Mi @ Z)
    qr_n = -inv_k * (Ma @ Nq)
    sq = Mvf - qr
    sq_n = Nvf - qr_n
    qdd = -inv_k * (Ma @ Mvf + lam * Mi @ (Mvf + Ma @ Mq))
    qdd_n = -inv_k * (Ma @ Nvf + lam * Mi @ (Nvf + Ma @ Nq))
    if g.qdd_ref_only:
        qdd, qdd_n = np.zeros_like(qdd), np.zeros_like(qdd_n)
    if g.qdd_lp_hz > 0:
        aa = math.exp(-2 * math.pi * g.qdd_lp_hz * T_S)
        qdd_in = aa * _sel(idx["al"], N) + (1 - aa) * qdd
        qdd_in_n = (1 - aa) * qdd_n
    else:
        aa = 0.0
        qdd_in, qdd_in_n = qdd, qdd_n
    Wq, Wv, Wr, Wa = (np.diag(W[:, c]) for c in range(4))
    TL = _sel(idx["tl"], N)
    u = -kd @ sq + Wq @ Mq + Wv @ Mvf + Wr @ qr + Wa @ qdd_in + TL
    u_n = -kd @ sq_n + Wq @ Nq + Wv @ Nvf + Wr @ qr_n + Wa @ qdd_in_n
    # --- state update
    A = np.zeros((N, N))
    Bd = np.zeros((N, 2))
    Bn = np.zeros((N, 2))
    # The loop is broken at the controller's output u_j (before the transport delay): the delay
    # line (or, without delay, the plant) takes d_j instead of u_j. Without a break d adds to u.
    uin, uin_n = u.copy(), u_n.copy()
    Bin = np.eye(2)
    if break_joint is not None:
        uin[break_joint, :] = 0.0
        uin_n[break_joint, :] = 0.0
        Bin = np.zeros((2, 2))
        Bin[break_joint, break_joint] = 1.0
    xp = slice(0, 4)
    A[xp, xp] += Ap
    if nd > 0:
        Uapp = _sel(slice(idx["ud"].start + 2 * (nd - 1), idx["ud"].start + 2 * nd), N)
        A[xp, :] += Bp @ Uapp
    else:
        A[xp, :] += Bp @ uin
        Bn[xp, :] += Bp @ uin_n
        Bd[xp, :] += Bp @ Bin
    A[idx["qp"], :] = _sel(idx["q"], N)
    Bn[idx["qp"], :] = np.eye(2)  # the PLL interpolates from the quantised q_{k-1}
    if P is not None:
        A[idx["pp"], :] = Mq
        Bn[idx["pp"], :] = Nq
        A[idx["pv"], :] = Mv
        Bn[idx["pv"], :] = Nv
    A[idx["z"], :] = Z + T_S * lam * (Mvf + Ma @ Mq)
    Bn[idx["z"], :] = T_S * lam * (Nvf + Ma @ Nq)
    A[idx["tl"], :] = TL - T_S * np.diag(gL) @ sq
    Bn[idx["tl"], :] = -T_S * np.diag(gL) @ sq_n
    if nd > 0:
        s0 = idx["ud"].start
        A[s0 : s0 + 2, :] = uin
        Bn[s0 : s0 + 2, :] = uin_n
        Bd[s0 : s0 + 2, :] = Bin
        for d in range(1, nd):
            A[s0 + 2 * d : s0 + 2 * d + 2, :] = _sel(slice(s0 + 2 * (d - 1), s0 + 2 * d), N)
    filt = g.vel_lp_hz > 0 or g.vel_tf_rad_s > 0
    A[idx["vl"], :] = Mvf if filt else 0.0
    Bn[idx["vl"], :] = Nvf if filt else 0.0
    if g.vel_tf_rad_s > 0:
        A[idx["af"], :] = _sel(idx["af"], N) + b_t * (Mv - pred)
        Bn[idx["af"], :] = b_t * Nv
    A[idx["al"], :] = qdd_in if g.qdd_lp_hz > 0 else 0.0
    Bn[idx["al"], :] = qdd_in_n if g.qdd_lp_hz > 0 else 0.0
    Du = np.zeros((2, 2))
    return Loop(A=A, Bd=Bd, Bn=Bn, Cu=u, Du=Du, Dn=u_n, names=list(idx))


def _sel(s: slice, N: int) -> np.ndarray:
    m = np.zeros((s.stop - s.start, N))
    for i in range(s.stop - s.start):
        m[i, s.start + i] = 1.0
    return m


# --------------------------------------------------------------------------- analysis


def modes(lp: Loop, fmin: float = 1.0) -> list[dict]:
    """Closed-loop poles as (f Hz, zeta, |z|), oscillatory ones above fmin, least damped first."""
    ev = np.linalg.eigvals(lp.A)
    out = []
    for z in ev:
        if abs(z) < 1e-9:
            continue
        s = np.log(z) / T_S
        f = abs(s.imag) / (2 * math.pi)
        if s.imag < 0 or f < fmin:
            continue
        wn = abs(s)
        out.append({"f_Hz": f, "zeta": -s.real / wn, "abs_z": abs(z), "sigma_1_s": s.real})
    out.sort(key=lambda m: m["zeta"])
    return out


def spectral_radius(lp: Loop) -> float:
    return float(np.max(np.abs(np.linalg.eigvals(lp.A))))


def loop_tf(lp: Loop, j: int, w: np.ndarray) -> np.ndarray:
    """L_j(e^{jwT}) = -u_j / d_j with the loop broken at the torque input of joint j."""
    z = np.exp(1j * w * T_S)
    N = lp.A.shape[0]
    out = np.empty(w.size, complex)
    b = lp.Bd[:, j]
    c = lp.Cu[j, :]
    eye = np.eye(N)
    for i, zi in enumerate(z):
        x = np.linalg.solve(zi * eye - lp.A, b)
        out[i] = -(c @ x)
    return out


def margins_from(L: np.ndarray, w: np.ndarray) -> dict:
    """Margins of one loop from its frequency response.

    gm_dB: the upward gain margin, the smallest -20 log|L| over the -180 deg crossings with |L| < 1
    (the gain may rise by that much); gm_down_dB: the downward one, the smallest 20 log|L| over the
    crossings with |L| > 1 (the loop is conditionally stable: type 3 at low frequency, a PI on position
    through a double integrator; the gain may fall by that much, e.g. in saturation);
    pm_deg: the smallest phase margin over the 0 dB crossings; delay_margin_ms: PM / crossover.
    """
    mag = np.abs(L)
    ph = np.unwrap(np.angle(L))
    ups, downs, pms = [], [], []
    for i in range(w.size - 1):
        a, b = ph[i], ph[i + 1]
        na = math.floor((a + math.pi) / (2 * math.pi))
        nb = math.floor((b + math.pi) / (2 * math.pi))
        if na != nb:
            tgt = -math.pi + 2 * math.pi * max(na, nb)
            t = (tgt - a) / (b - a) if b != a else 0.0
            m = mag[i] * (mag[i + 1] / mag[i]) ** t
            f = float(w[i] + t * (w[i + 1] - w[i]))
            (ups if m < 1 else downs).append((-20 * math.log10(m), f))
        if (mag[i] - 1) * (mag[i + 1] - 1) < 0:
            t = math.log(mag[i]) / (math.log(mag[i]) - math.log(mag[i + 1]))
            p = a + t * (b - a)
            pm = (math.degrees(p) + 180.0) % 360.0
            if pm > 180:
                pm -= 360
            pms.append((pm, float(w[i] + t * (w[i + 1] - w[i]))))
    res: dict = {}
    if ups:
        gm = min(ups, key=lambda x: x[0])
        res["gm_dB"], res["gm_f_Hz"] = gm[0], gm[1] / (2 * math.pi)
    else:
        res["gm_dB"], res["gm_f_Hz"] = math.inf, None
    if downs:
        gd = min(downs, key=lambda x: -x[0])
        res["gm_down_dB"], res["gm_down_f_Hz"] = -gd[0], gd[1] / (2 * math.pi)
    else:
        res["gm_down_dB"], res["gm_down_f_Hz"] = math.inf, None
    if pms:
        pm = min(pms, key=lambda x: x[0])
        res["pm_deg"], res["pm_f_Hz"] = pm[0], pm[1] / (2 * math.pi)
        res["delay_margin_ms"] = math.radians(pm[0]) / pm[1] * 1e3 if pm[0] > 0 else 0.0
    else:
        res["pm_deg"], res["pm_f_Hz"], res["delay_margin_ms"] = math.inf, None, math.inf
    return res


W_GRID = 2 * math.pi * np.concatenate([np.logspace(-2, 2.3, 1400), np.linspace(200, 499.5, 600)])


def analyse(g: Gains, k: float, W=None, gL=(0.0, 0.0), pll_bw=1000.0, thetas=(0.0, math.pi / 2, math.pi, 1.5 * math.pi),
            delay_ticks=1, arm=None) -> dict:
    """Worst margins over the circle points; modes of the least-damped point."""
    worst: dict = {"k": k}
    per = []
    for th in thetas:
        cl = build_loop(g, k, th, W, gL, pll_bw, delay_ticks, arm)
        rho = spectral_radius(cl)
        md = [m for m in modes(cl) if m["f_Hz"] > 0.3]
        entry = {"theta": th, "rho": rho, "mode": md[0] if md else None}
        for j in range(2):
            lp = build_loop(g, k, th, W, gL, pll_bw, delay_ticks, arm, break_joint=j)
            entry[f"j{j + 1}"] = margins_from(loop_tf(lp, j, W_GRID), W_GRID)
        per.append(entry)
    worst["stable"] = all(e["rho"] < 1.0 for e in per)
    worst["rho_max"] = max(e["rho"] for e in per)
    for j in (1, 2):
        gm = min(per, key=lambda e: e[f"j{j}"]["gm_dB"])
        gd = min(per, key=lambda e: e[f"j{j}"]["gm_down_dB"])
        pm = min(per, key=lambda e: e[f"j{j}"]["pm_deg"])
        worst[f"j{j}"] = {
            "gm_dB": gm[f"j{j}"]["gm_dB"],
            "gm_f_Hz": gm[f"j{j}"]["gm_f_Hz"],
            "gm_down_dB": gd[f"j{j}"]["gm_down_dB"],
            "gm_down_f_Hz": gd[f"j{j}"]["gm_down_f_Hz"],
            "pm_deg": pm[f"j{j}"]["pm_deg"],
            "pm_f_Hz": pm[f"j{j}"]["pm_f_Hz"],
            "delay_margin_ms": pm[f"j{j}"]["delay_margin_ms"],
        }
    ms = [e["mode"] for e in per if e["mode"]]
    worst["mode"] = min(ms, key=lambda m: m["zeta"]) if ms else None
    return worst


def noise_gain(g: Gains, k: float, W=None, cpr: int = 2**20, pll_bw: float = 1000.0, theta: float = 0.0,
               gL: tuple[float, float] | None = None) -> dict:
    """Torque RMS and total variation per second from encoder quantisation (white, LSB^2/12)."""
    gL = learning_gain(g, path_x2(k)) if gL is None else gL
    cl = build_loop(g, k, theta, W, gL, pll_bw)
    if spectral_radius(cl) >= 1:
        return {"tau_rms_Nm": [math.inf] * 2, "tv_Nm_s": [math.inf] * 2}
    lsb = 2 * math.pi / cpr
    Qn = np.eye(2) * lsb * lsb / 12.0
    P = dlyap(cl.A, cl.Bn @ Qn @ cl.Bn.T)
    U = cl.Cu @ P @ cl.Cu.T + cl.Dn @ Qn @ cl.Dn.T
    # du = u_{k+1} - u_k = Cu (A - I) x + Cu Bn n_k + Dn n_{k+1} - Dn n_k
    Cd = cl.Cu @ (cl.A - np.eye(cl.A.shape[0]))
    Dd = cl.Cu @ cl.Bn - cl.Dn
    dU = Cd @ P @ Cd.T + Dd @ Qn @ Dd.T + cl.Dn @ Qn @ cl.Dn.T
    sd = np.sqrt(np.diag(dU))
    return {"tau_rms_Nm": np.sqrt(np.diag(U)).tolist(), "tv_Nm_s": (sd * math.sqrt(2 / math.pi) * 1e3).tolist()}


def learning_gain(g: Gains, x2: tuple[float, float]) -> tuple[float, float]:
    """g_L = Gamma <|x|^2> / (1 + mu <|x|^2>) per joint (the normalised LMS as an integral loop on S_q)."""
    return tuple(g.gamma * v / (1.0 + g.mu * v) for v in x2)  # type: ignore[return-value]


def path_x2(k: float) -> tuple[float, float]:
    """<|x_i|^2> along the tracked circle (q, qd, qr_dot = qd, qdd_cont = qdd), noise-free."""
    arm = SM.ArmParams(gravity=False)
    acc = np.zeros(2)
    ths = np.linspace(0, 2 * math.pi, 73)[:-1]
    for th in ths:
        q, qd, qdd = circle_point(th, arm)
        acc += q * q + 2 * qd * qd + qdd * qdd
    return tuple(acc / ths.size)  # type: ignore[return-value]


def stable_interval(g: Gains, k: float, W=None, j: int = 1, pll_bw: float = 1000.0, hi: float = 4.0,
                    thetas=(0.0, math.pi / 2, math.pi, 1.5 * math.pi), gL=None) -> tuple[float, float]:
    """Interval of W_a (the qdd_cont weight) of joint j, the other weights as W, for which the linear loop is
    stable at every circle point: (lo, hi); (nan, nan) if none on [0, hi]. The ADALINE's inertia weight is
    part of the loop: too little and the slow (5-15 Hz) mode is unstable, too much and the ~72 Hz one."""
    W0 = np.zeros((2, 4)) if W is None else np.array(W, float)

    def stable(wa: float) -> bool:
        Wt = W0.copy()
        Wt[j, 3] = wa
        return all(spectral_radius(build_loop(g, k, th, Wt, gl, pll_bw)) < 1.0 for th in thetas)

    gl = learning_gain(g, path_x2(k)) if gL is None else gL

    grid = np.linspace(0.0, hi, 81)
    ok = [stable(x) for x in grid]
    if not any(ok):
        return (float("nan"), float("nan"))
    i0 = ok.index(True)
    i1 = i0
    while i1 + 1 < len(ok) and ok[i1 + 1]:
        i1 += 1

    def edge(a: float, b: float) -> float:  # stable(a) != stable(b)
        sa = stable(a)
        for _ in range(14):
            m = 0.5 * (a + b)
            if stable(m) == sa:
                a = m
            else:
                b = m
        return 0.5 * (a + b)

    lo = 0.0 if i0 == 0 else edge(grid[i0 - 1], grid[i0])
    up = math.inf if i1 == len(ok) - 1 else edge(grid[i1], grid[i1 + 1])
    return (lo, up)


# --------------------------------------------------------------------------- CLI


#: The LMS's noise-free equilibrium: the least-squares fit of the inverse dynamics (H qdd + C qd, Table 1,
#: horizontal) along the circle onto the inputs [q, qd, qr_dot = qd, qdd_cont = qdd] (minimum norm:
#: qd and qr_dot coincide on the path). path_ls_weights() recomputes it.
def path_ls_weights(arm: SM.ArmParams | None = None, n: int = 360) -> np.ndarray:
    arm = arm or SM.ArmParams(gravity=False)
    X: list[list[list[float]]] = [[], []]
    T: list[list[float]] = [[], []]
    for th in np.linspace(0, 2 * math.pi, n + 1)[:-1]:
        q, qd, qdd = circle_point(th, arm)
        tau = SM.H(arm, q) @ qdd + SM.C(arm, q, qd) @ qd + SM.g(arm, q)
        for j in range(2):
            X[j].append([q[j], qd[j], qd[j], qdd[j]])
            T[j].append(tau[j])
    return np.array([np.linalg.pinv(np.array(X[j])) @ np.array(T[j]) for j in range(2)])


#: weights measured in the SIL (tools/analysis/sil_probe.py; tools/analysis/learned_weights.json)
LEARNED: dict[tuple[str, float], np.ndarray] = {}
LEARNED_META: dict[tuple[str, float], dict] = {}


def load_learned(path: Path) -> None:
    if path.exists():
        for e in json.loads(path.read_text()):
            LEARNED[(e["preset"], float(e["k"]))] = np.array(e["w"], float)
            LEARNED_META[(e["preset"], float(e["k"]))] = e


def ki_schedule_factor(share: float, early: float = 0.33, threshold: float = 0.4) -> float:
    """nsm_ctrl.c's K_i schedule (envelope preset) as the model sees it: K_i x ki_early below a learned torque share of
    ki_share (0.4), full K_i from there (the firmware ramps over ki_ramp_s, 2 s: full K_i is the ramp's worst case)."""
    return early if share < threshold else 1.0


def fmt_m(x: dict) -> str:
    def v(y: float) -> str:
        return "  inf" if math.isinf(y) else f"{y:5.1f}"

    return f"+{v(x['gm_dB'])}/-{v(x['gm_down_dB'])} dB {v(x['pm_deg'])} deg"


def parse_sets(g: Gains, sets: list[str]) -> Gains:
    for s in sets:
        key, val = s.split("=", 1)
        cur = getattr(g, key)
        if isinstance(cur, tuple):
            v = tuple(float(x) for x in val.split(","))
            v = v if len(v) == 2 else (v[0], v[0])
        elif isinstance(cur, bool):
            v = bool(int(val))
        elif isinstance(cur, str):
            v = val
        else:
            v = float(val)
        g = replace(g, **{key: v})
    return g


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--preset", action="append", choices=sorted(PRESETS), help="default: tuned, robust, paper-b")
    ap.add_argument("--k", type=float, action="append", help=f"Jacobian scale(s) k = l_est / l; default {KS}")
    ap.add_argument("--pll", type=float, default=1000.0, help="drive PLL bandwidth, rad/s (0: true velocity)")
    ap.add_argument("--weights", default="early,converged,sil",
                    help="comma list of weight sets: zero, early (0.3 W*), converged (W*), sil (measured, where known)")
    ap.add_argument("--learned-json", type=Path, default=ROOT / "tools/analysis/learned_weights.json")
    ap.add_argument("--w1", type=float, nargs=4, metavar=("WQ", "WV", "WR", "WA"), help="given joint-1 weights")
    ap.add_argument("--w2", type=float, nargs=4, metavar=("WQ", "WV", "WR", "WA"), help="given joint-2 weights")
    ap.add_argument("--set", action="append", default=[], metavar="FIELD=VALUE",
                    help="override a Gains field: kd=18.4,1.82 alpha=51.2 ki=0.92 lam=34.4 gamma=2.5 mu=0.18 "
                         "vel_lp_hz=100 vel_tf_rad_s=60 qdd_lp_hz=20 qdd_ref_only=1")
    ap.add_argument("--khat", choices=("none", "converged"), default="none",
                    help="converged: the Jacobian-scale estimate k^ = k (candidate R1): the loop runs at k / k^ = 1")
    ap.add_argument("--payload", type=float, default=0.0, help="point mass at the tip, kg (plant only)")
    ap.add_argument("--delay", type=int, default=1, help="ticks of transport delay")
    ap.add_argument("--modes", action="store_true", help="print the closed-loop modes (theta = 0)")
    ap.add_argument("--critical", action="store_true", help="stable interval of W_a (qdd_cont weight) per joint and k")
    ap.add_argument("--noise", action="store_true", help="torque RMS / TV from encoder quantisation")
    ap.add_argument("--cpr", type=int, default=2**20)
    ap.add_argument("--fractions", default="",
                    help="comma list of learning fractions f: weight sets f W* (e.g. 0.2,0.3,0.4,0.5,1)")
    ap.add_argument("--ki-schedule", action="store_true",
                    help="the envelope preset's K_i schedule: K_i x ki_early (0.33) below a learned torque share of 0.4, "
                         "full K_i from 0.4, with the share taken as the weights' fraction f of W* (the slower joint's)")
    ap.add_argument("--json", type=Path, help="write every row as JSON")
    a = ap.parse_args(argv)
    load_learned(a.learned_json)
    presets = a.preset or ["tuned", "robust", "paper-b"]
    ks = a.k or list(KS)
    arm = SM.ArmParams(gravity=False, payload_kg=a.payload)
    Wstar = path_ls_weights()
    results = []
    for pn in presets:
        g = parse_sets(PRESETS[pn], a.set)
        print(f"== {pn}: K_d {g.kd}, alpha {g.alpha}, K_i {g.ki}, lambda {g.lam}, Gamma {g.gamma}, mu {g.mu}"
              f"{', vel LP %g Hz' % g.vel_lp_hz if g.vel_lp_hz else ''}"
              f"{', vel filter %g rad/s' % g.vel_tf_rad_s if g.vel_tf_rad_s else ''}"
              f"{', qdd LP %g Hz' % g.qdd_lp_hz if g.qdd_lp_hz else ''}{', qdd ref only' if g.qdd_ref_only else ''}"
              f"{', k^ converged (loop at k/k^ = 1)' if a.khat == 'converged' else ''}"
              f"{', payload %g kg' % a.payload if a.payload else ''}; PLL {a.pll:g} rad/s, delay {a.delay} tick")
        print("    k  W          stable  joint 1: GM up/down, PM     joint 2: GM up/down, PM     least-damped mode (f, zeta)"
              + ("   stable W_a: joint 1 / joint 2" if a.critical else ""))
        for k in ks:
            kl = 1.0 if a.khat == "converged" else k
            gl = learning_gain(g, path_x2(kl))
            wsets: list[tuple[str, np.ndarray]] = []
            for wn in a.weights.split(","):
                if wn == "zero":
                    wsets.append(("zero", np.zeros((2, 4))))
                elif wn == "early":
                    wsets.append(("0.3 W*", 0.3 * Wstar))
                elif wn == "converged":
                    wsets.append(("W*", Wstar))
                elif wn == "sil":
                    key = ((pn + "+khat") if a.khat == "converged" else pn, k)
                    if key in LEARNED:
                        wsets.append(("SIL", LEARNED[key]))
            for fs in filter(None, a.fractions.split(",")):
                wsets.append((f"{float(fs):g} W*", float(fs) * Wstar))
            if a.w1 is not None or a.w2 is not None:
                W = Wstar.copy()
                if a.w1 is not None:
                    W[0] = a.w1
                if a.w2 is not None:
                    W[1] = a.w2
                wsets = [("given", W)]
            for wn, W in wsets:
                gk = g
                if a.ki_schedule:
                    f = float(np.min(W[:, 3] / Wstar[:, 3]))  # the slower joint's fraction (the share is the min)
                    gk = replace(g, ki=tuple(x * ki_schedule_factor(f) for x in g.ki))  # type: ignore[arg-type]
                r = analyse(gk, kl, W, gl, a.pll, delay_ticks=a.delay, arm=arm)
                r["ki"] = list(gk.ki)
                r.update({"preset": pn, "k": k, "k_loop": kl, "weights": wn, "W": W.tolist(), "g_L": list(gl),
                          "gains": {kk: vv for kk, vv in g.__dict__.items()}, "pll_rad_s": a.pll,
                          "payload_kg": a.payload, "khat": a.khat})
                cs = ""
                if a.critical:
                    i1 = stable_interval(g, kl, W, 0, a.pll, 4.0)
                    i2 = stable_interval(g, kl, W, 1, a.pll, 1.5)
                    r["wa_stable"] = [list(i1), list(i2)]
                    cs = f"   [{i1[0]:.3f}, {i1[1]:.3f}] / [{i2[0]:.3f}, {i2[1]:.3f}]"
                if a.noise:
                    r["noise"] = noise_gain(g, kl, W, a.cpr, a.pll)
                md = r["mode"]
                mds = (f"{md['f_Hz']:6.1f} Hz {md['zeta']:+.3f}" if md else "   -") + ("" if r["stable"] else f" (|z|max {r['rho_max']:.4f})")
                kis = f"  K_i {gk.ki[0]:.2f}" if a.ki_schedule else ""
                print(f"  {k:4.2f}  {wn:9s}  {'yes' if r['stable'] else 'NO ':3s}     {fmt_m(r['j1'])}   "
                      f"{fmt_m(r['j2'])}   {mds}{cs}{kis}")
                if a.noise:
                    n = r["noise"]
                    print(f"        quantisation ({a.cpr} cpr): tau RMS {n['tau_rms_Nm'][0]:.4f} / {n['tau_rms_Nm'][1]:.4f} N m,"
                          f" TV {n['tv_Nm_s'][0]:.1f} / {n['tv_Nm_s'][1]:.1f} N m/s")
                if a.modes:
                    cl = build_loop(g, kl, 0.0, W, gl, a.pll, a.delay, arm)
                    for m in modes(cl)[:5]:
                        print(f"        mode {m['f_Hz']:7.2f} Hz  zeta {m['zeta']:+.4f}  |z| {m['abs_z']:.5f}")
                results.append(r)
    if a.json:
        a.json.parent.mkdir(parents=True, exist_ok=True)
        a.json.write_text(json.dumps(results, indent=1, default=float) + "\n")
        print(f"wrote {a.json}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
