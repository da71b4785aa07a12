"""The fixed-point build against the float build, directly, on the same inputs.

- One controller step: build/host-{float,fixed}/ctrl_io (tests/support/tools/ctrl_io.c) run
  nsm_ctrl_step on the same 10,200 states (tracking, reaching from 5 cm off, near the singularity
  guard; both elbow branches; Jh x0.1, x1, x1.9; tuned and robust presets). With link lengths both
  builds hold exactly, the torques each drive would get differ by at most 0.5% of its torque limit
  (50 / 20 N*m), except near the guard at 0.1x, where the Q15.16 velocities times |Jh^-1| ~ 1e3 rad/m
  allow 3%. With the preset's lengths (0.35 m is not a multiple of 2^-16) the fixed build's geometric
  bias adds to that; its measured size is recorded (docs/design.md, "Fixed point").
- Closed loop: build/host-{float,fixed}/tune (tests/bench/tune.c) on the analytic arm from 5 cm off,
  6 s, RMS for t >= 1 s: the fixed build's RMS is at most twice the float build's, in the ideal loop
  and in the CAN loop (2^20 counts per turn, PLL, one tick of delay), at Jh x0.1, x1, x1.9.

The programs are built with make (incremental) before the tests run; a failed build fails.
"""

from __future__ import annotations

import os
import re
import subprocess
from pathlib import Path

import numpy as np
import pytest

REPO_ROOT = Path(__file__).resolve().parents[2]
BUILD = REPO_ROOT / "build"
VARIANTS = ("float", "fixed")
KS = (0.1, 1.0, 1.9)
TAU_LIMIT_NM = np.array([50.0, 20.0])  # the drives' torque limits (preset tau_max)
L1, L2 = 0.5, 0.35
SIN_Q2_MIN = 0.05
# K_i (m/s^2) and alpha (1/s) of the presets (firmware/core/nsm_ctrl.c): only used to place sigma
# near its tracking value and S_d between 0 and S_x, as in test_ctrl's grid
PRESET_GAINS = {"tuned": (0.92, 51.2), "robust": (0.67, 57.5)}
KINDS = ("tracking", "reaching", "near the guard")
PER_KIND = (1400, 1200, 800)  # per k: 3400 states, 10,200 in all


def _bin(variant: str, name: str) -> Path:
    return BUILD / f"host-{variant}" / name


@pytest.fixture(scope="module")
def host_programs() -> None:
    targets = [str(_bin(v, n).relative_to(REPO_ROOT)) for v in VARIANTS for n in ("ctrl_io", "tune")]
    r = subprocess.run(["make", "-s", *targets], cwd=REPO_ROOT, capture_output=True, text=True, check=False)
    if r.returncode != 0:
        pytest.fail(f"make {' '.join(targets)} failed:\n{r.stdout[-2000:]}\n{r.stderr[-2000:]}")


def lengths(k: float, exact: bool) -> list[float]:
    """Nominal and estimated link lengths (m); exact: rounded to 2^-16 m, held exactly by both builds."""
    ls = [L1, L2, k * L1, k * L2]
    return [round(x * 65536) / 65536 for x in ls] if exact else ls


def grid(rng: np.random.Generator, k: float, kind: int, n: int, ki: float, alpha: float,
         exact_lengths: bool = True) -> np.ndarray:
    """n states of one kind: rows of ctrl_io's 27 input numbers (see tests/support/tools/ctrl_io.c)."""
    elbow = np.where(rng.uniform(size=n) < 0.5, -1.0, 1.0)
    if kind == 2:  # |sin q2| in [1.01, 3] x the guard, stretched or folded
        s2 = rng.uniform(1.01, 3.0, n) * SIN_Q2_MIN
        q2 = elbow * np.where(rng.uniform(size=n) < 0.5, np.arcsin(s2), np.pi - np.arcsin(s2))
        q1 = rng.uniform(-np.pi, np.pi, n)
    else:  # end effector in the circle task's neighbourhood
        xe, ye = rng.uniform(0.35, 0.75, n), rng.uniform(-0.25, 0.25, n)
        q2 = elbow * np.arccos((xe**2 + ye**2 - L1**2 - L2**2) / (2 * L1 * L2))
        q1 = np.arctan2(ye, xe) - np.arctan2(L2 * np.sin(q2), L1 + L2 * np.cos(q2))
    x = np.stack([L1 * np.cos(q1) + L2 * np.cos(q1 + q2), L1 * np.sin(q1) + L2 * np.sin(q1 + q2)], axis=1)
    vmax = 0.05 if kind == 2 else 0.3
    v = rng.uniform(-vmax, vmax, (n, 2))  # Cartesian velocity of the arm, m/s
    s1, c1, s12, c12 = np.sin(q1), np.cos(q1), np.sin(q1 + q2), np.cos(q1 + q2)
    det = L1 * L2 * np.sin(q2)
    qd = np.stack([(L2 * c12 * v[:, 0] + L2 * s12 * v[:, 1]) / det,
                   (-(L1 * c1 + L2 * c12) * v[:, 0] - (L1 * s1 + L2 * s12) * v[:, 1]) / det], axis=1)
    ex, ev = (2e-4, 0.05, 2e-3)[kind], (2e-3, 0.3, 0.02)[kind]  # position (m) and velocity (m/s) errors
    dx, dxd = rng.uniform(-ex, ex, (n, 2)), rng.uniform(-ev, ev, (n, 2))
    xd, vd, ad = x - dx, v - dxd, rng.uniform(-0.7, 0.7, (n, 2))
    sigma = ((1.0 - k) * vd + rng.uniform(-0.005, 0.005, (n, 2))) / ki
    sd = rng.uniform(0, 1, (n, 1)) * (dxd + alpha * dx) if kind == 1 else rng.uniform(-0.005, 0.005, (n, 2))
    wmax = 0.1 if kind == 0 else 1.0
    w = rng.uniform(-wmax, wmax, (n, 8))
    geom = np.tile(lengths(k, exact_lengths), (n, 1))
    cols = [geom, q1, q2, qd, xd, vd, ad, sd, sigma, w, np.full(n, 1000.0)]
    return np.column_stack([c if c.ndim == 2 else c[:, None] for c in cols])


def run_ctrl_io(variant: str, preset: str, states: np.ndarray) -> np.ndarray:
    text = "\n".join(" ".join(f"{x:.17g}" for x in row) for row in states) + "\n"
    r = subprocess.run([str(_bin(variant, "ctrl_io")), preset], input=text, capture_output=True, text=True,
                       check=False, timeout=120)
    assert r.returncode == 0, f"{variant} ctrl_io: {r.stderr}"
    out = np.array([[float(t) for t in line.split()] for line in r.stdout.splitlines()])
    assert out.shape == (len(states), 4), out.shape
    return out


def compare_one_step(preset: str, exact_lengths: bool) -> dict[tuple[float, int], float]:
    """Worst |tau_fixed - tau_float| per (k, kind), as a share of the torque limit; prints the table."""
    ki, alpha = PRESET_GAINS[preset]
    rng = np.random.default_rng(20240611)
    blocks, labels = [], []
    for k in KS:
        for kind, n in enumerate(PER_KIND):
            blocks.append(grid(rng, k, kind, n, ki, alpha, exact_lengths))
            labels += [(k, kind)] * n
    states = np.vstack(blocks)
    assert len(states) >= 10_000
    assert np.all(np.abs(np.sin(states[:, 5])) > SIN_Q2_MIN)
    assert (states[:, 5] < 0).mean() > 0.4  # both elbow branches
    out = {v: run_ctrl_io(v, preset, states) for v in VARIANTS}
    for v in VARIANTS:
        assert np.all(out[v][:, 0] == 0), f"{v}: a step returned an error"
        assert np.all(out[v][:, 3] == 0), f"{v}: a step saturated or hit the guard"
    tau = {v: out[v][:, 1:3] for v in VARIANTS}
    # the torques the drives would get: clamping is 1-Lipschitz, it never hides a difference, only cuts it
    clamped = {v: np.clip(tau[v], -TAU_LIMIT_NM, TAU_LIMIT_NM) for v in VARIANTS}
    diff = np.abs(clamped["fixed"] - clamped["float"])
    within = np.abs(tau["float"]) <= TAU_LIMIT_NM
    assert within.mean() > 0.5 and np.abs(tau["float"][within]).max() > 10.0  # not a vacuous comparison
    lab = np.array(labels)
    worst, lines = {}, []
    for k in KS:
        parts = []
        for kind, name in enumerate(KINDS):
            sel = (lab[:, 0] == k) & (lab[:, 1] == kind)
            worst[(k, kind)] = (diff[sel] / TAU_LIMIT_NM).max()
            parts.append(f"{name} {100 * worst[(k, kind)]:.3g}% ({diff[sel].max():.3g} N*m)")
        lines.append(f"  Jh x{k}: " + ", ".join(parts))
    what = "link lengths held exactly by both builds" if exact_lengths else "the preset's link lengths (0.35 m)"
    print(f"\n{preset}, {what}: |tau_fixed - tau_float| over {len(states)} states "
          f"({(~within).sum()} of {within.size} joint torques beyond the limit, compared clamped), "
          "in % of the torque limit:")
    print("\n".join(lines))
    return worst


def check(worst: dict[tuple[float, int], float], bound) -> None:
    bad = [f"Jh x{k} {KINDS[kind]}: {100 * w:.3g}% >= {100 * bound(k, kind):.3g}% of the torque limit"
           for (k, kind), w in worst.items() if w >= bound(k, kind)]
    assert not bad, "; ".join(bad)


@pytest.mark.parametrize("preset", sorted(PRESET_GAINS))
def test_one_step_fixed_matches_float_on_the_same_10200_states(host_programs: None, preset: str) -> None:
    """The arithmetic: same inputs, same constants (lengths multiples of 2^-16 m). 0.5% of the torque limit;
    near the guard at 0.1x 3% (measured 1.83% tuned, 2.24% robust): the Q15.16 velocities (Xd_dot,
    J qdot, Jh_dot qr_dot, ~1e-5 m/s) times alpha and |Jh^-1| ~ 1e3 rad/m reach qdd_cont and qr_dot."""
    worst = compare_one_step(preset, exact_lengths=True)
    check(worst, lambda k, kind: 0.03 if (kind == 2 and k < 0.5) else 0.005)


@pytest.mark.parametrize("preset", sorted(PRESET_GAINS))
def test_one_step_with_the_presets_link_lengths(host_programs: None, preset: str) -> None:
    """What the builds command with the preset as configured: 0.35 m is 6.1e-6 m off in Q15.16, a geometric
    bias (the fixed build tracks a point 6 um away) that alpha K_d |Jh^-1| turns into torque: measured
    0.43% / 0.56% (tuned / robust) tracking, 0.63% / 0.74% reaching, near the guard 3.1-4.7% at 1x and
    1.9x and 14-18% at 0.1x. Bounds at ~1.3x those: this records the effect, docs/design.md explains it."""
    worst = compare_one_step(preset, exact_lengths=False)
    check(worst, lambda k, kind: (0.25 if k < 0.5 else 0.065) if kind == 2 else 0.01)


RMS_LINE = re.compile(r"^k=(\d+\.\d+) .*rms>1s=(\d+\.\d+)mm .*err=(\d+)$")
LOOPS = {"ideal": {}, "CAN loop": {"REAL": "1", "CPR": "1048576"}}


def run_tune(variant: str, loop_env: dict[str, str]) -> dict[float, float]:
    env = {**os.environ, **loop_env, "KS": ",".join(str(k) for k in KS), "DUR": "6"}
    r = subprocess.run([str(_bin(variant, "tune"))], env=env, capture_output=True, text=True, check=False,
                       timeout=300)
    assert r.returncode == 0, r.stderr
    rms = {}
    for line in r.stdout.splitlines():
        m = RMS_LINE.match(line)
        if m:
            assert int(m.group(3)) == 0, f"{variant}: controller errors: {line}"
            rms[float(m.group(1))] = float(m.group(2)) * 1e-3
    assert sorted(rms) == sorted(KS), r.stdout
    return rms


@pytest.mark.parametrize("loop", list(LOOPS))
def test_closed_loop_fixed_rms_is_at_most_twice_float(host_programs: None, loop: str) -> None:
    rms = {v: run_tune(v, LOOPS[loop]) for v in VARIANTS}
    print(f"\n{loop}, 6 s from 5 cm off, RMS t >= 1 s (float / fixed): "
          + ", ".join(f"x{k}: {1e3 * rms['float'][k]:.4f} / {1e3 * rms['fixed'][k]:.4f} mm" for k in KS))
    for k in KS:
        assert 0 < rms["float"][k] < 5e-3 and rms["fixed"][k] > 0, (loop, k, rms)  # it tracked
        assert rms["fixed"][k] <= 2.0 * rms["float"][k], f"{loop} Jh x{k}: fixed {rms['fixed'][k]} > 2 x float"
