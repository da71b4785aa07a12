"""Soak metrics of a lockstep run: does the loop hold over a long run, or drift, chatter, or cycle?

A 6 s run shows the transient; a 60 s run shows what the user meets after it.
From the arrays of one run (:class:`host.lockstep.LockstepResult`), over the
tracking phase (``t_rel`` = time since tracking started):

- ``lap_rms_mm``: RMS Cartesian error of every complete lap of the path;
  ``trend``: ``converging`` (the last lap under 0.9x the second), ``growing``
  (the last lap over 1.2x the best lap after the first, and 0.05 mm worse), or
  ``flat``;
- ``rms_last_mm``: RMS over the last ``last_s`` (10) s (not before ``window_s``,
  the scenario's metric window, in a short run); ``rms_5_15_mm``: over
  5 - 15 s; ``growth`` = their ratio (the envelope target: <= 1.2);
- ``sat_duty``: fraction of ticks after the first ``settle_s`` s of tracking
  with a joint torque within 2 % of its limit (target: 0);
- ``tv_ratio``: the torque's total variation per second over the last
  ``last_s`` s against the perfect tracker's (inverse dynamics along the path,
  one period: it is periodic), the larger of the two joints (target: <= 20);
- ``hf_frac`` / ``hf_peak_hz``: the share of the torque's AC power above
  ``hf_hz`` (20 Hz; the path itself lives below 2 Hz) over the last ``last_s``
  s, and the frequency of the strongest line there (a limit cycle of the
  sampled loop shows here as a line at tens of Hz);
- ``outcome``: ``fault:<CODE>``, ``no-tracking``, ``limit-cycle`` (torque
  saturation duty over 5 % or more than half the torque's AC power in the high
  band), ``chatter`` (``tv_ratio`` over 20), ``growing`` (``growth`` over 1.2 and
  ``rms_last_mm`` over 0.5), else ``tracking``; ``meets_targets``: every
  target of the envelope (rms_last <= 0.5 mm, growth <= 1.2, no saturation,
  tv_ratio <= 20) holds.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np
import numpy.typing as npt

from host import metrics as M
from sim.model import ArmParams

#: envelope targets (issue: a controller that holds across its envelope)
TARGET_RMS_LAST_MM = 0.5
TARGET_GROWTH = 1.2
TARGET_TV_RATIO = 20.0
LIMIT_CYCLE_SAT_DUTY = 0.05
LIMIT_CYCLE_HF_FRAC = 0.5
SAT_MARGIN = 0.98

FloatArray = npt.NDArray[np.float64]


def lap_rms_mm(t_rel_s: FloatArray, err_m: FloatArray, period_s: float) -> list[float]:
    """RMS error [mm] of each complete lap ``[k P, (k + 1) P)`` of the path."""
    if t_rel_s.size == 0 or period_s <= 0:
        return []
    dt = float(np.median(np.diff(t_rel_s))) if t_rel_s.size > 1 else 0.0
    laps = math.floor((t_rel_s[-1] + dt + 1e-9) / period_s)  # the last sample covers [t, t + dt)
    out = []
    for k in range(laps):
        sel = (t_rel_s >= k * period_s - 1e-9) & (t_rel_s < (k + 1) * period_s - 1e-9)
        if sel.any():
            out.append(M.rms(err_m[sel]) * 1e3)
    return out


def lap_trend(laps: list[float]) -> str:
    """``converging`` / ``flat`` / ``growing`` from lap RMS values (``-`` with fewer than 3 laps)."""
    if len(laps) < 3:
        return "-"
    best = min(laps[1:])
    last = laps[-1]
    if last > 1.2 * best and last - best > 0.05:
        return "growing"
    if last < 0.9 * laps[1]:
        return "converging"
    return "flat"


def high_band(t_s: FloatArray, tau_Nm: FloatArray, hf_hz: float) -> tuple[float, float | None]:
    """Share of the AC power of the torques (both joints) above ``hf_hz``, and the strongest line there [Hz]."""
    if t_s.size < 16:
        return 0.0, None
    dt = float(np.median(np.diff(t_s)))
    x = tau_Nm - tau_Nm.mean(axis=0)
    spec = np.abs(np.fft.rfft(x, axis=0)) ** 2
    f = np.fft.rfftfreq(t_s.size, dt)
    p = spec.sum(axis=1)
    total = float(p[1:].sum())
    if total <= 0:
        return 0.0, None
    hi = f >= hf_hz
    frac = float(p[hi].sum()) / total
    peak = float(f[hi][int(np.argmax(p[hi]))]) if hi.any() and p[hi].max() > 0 else None
    return frac, peak


def perfect_tv_per_s(params: ArmParams, elbow: int, path: M.CirclePath = M.PAPER_CIRCLE) -> FloatArray:
    """Total variation per second of the perfect tracker's torque (one period of the periodic path)."""
    n = max(round(path.period_s / 1e-3), 2)
    t = np.arange(n + 1) * (path.period_s / n)
    tau = M.perfect_tracker_torque(path, t, params, elbow)
    tv: FloatArray = np.sum(np.abs(np.diff(tau, axis=0)), axis=0) / path.period_s
    return tv


def soak_metrics(
    t_s: FloatArray,
    q_rad: FloatArray,
    tau_Nm: FloatArray,
    xd_m: FloatArray,
    tracking: npt.NDArray[np.bool_],
    params: ArmParams,
    elbow: int,
    torque_limit_Nm: tuple[float, float],
    final_fault: str = "NONE",
    last_s: float = 10.0,
    settle_s: float = 5.0,
    window_s: float = 1.0,
    hf_hz: float = 20.0,
    path: M.CirclePath = M.PAPER_CIRCLE,
) -> dict[str, Any]:
    """The soak metrics of one run (module docstring); JSON-ready (floats, None, strings)."""
    out: dict[str, Any] = {
        "lap_rms_mm": [], "trend": "-", "rms_last_mm": None, "rms_5_15_mm": None, "growth": None,
        "sat_duty": None, "tv_ratio": None, "hf_frac": None, "hf_peak_hz": None, "tracked_s": 0.0,
    }
    idx = np.nonzero(tracking)[0]
    if idx.size:
        t = t_s[idx]
        t_rel = t - t[0]
        err = M.error_norm_m(M.ee_position(q_rad[idx], params), xd_m[idx])
        tau = tau_Nm[idx]
        span = float(t_rel[-1]) + 1e-3
        out["tracked_s"] = span
        laps = lap_rms_mm(t_rel, err, path.period_s)
        out["lap_rms_mm"] = [round(v, 5) for v in laps]
        out["trend"] = lap_trend(laps)
        # the last last_s s, never reaching into the first window_s s of tracking (a short run's transient)
        last = t_rel >= max(span - last_s, min(window_s, 0.5 * span)) - 1e-9
        out["rms_last_mm"] = M.rms(err[last]) * 1e3
        early = (t_rel >= 5.0 - 1e-9) & (t_rel < 15.0 - 1e-9)
        if span >= 15.0:
            out["rms_5_15_mm"] = M.rms(err[early]) * 1e3
            out["growth"] = out["rms_last_mm"] / out["rms_5_15_mm"] if out["rms_5_15_mm"] > 0 else None
        after = t_rel >= min(settle_s, 0.5 * span)
        lim = np.asarray(torque_limit_Nm, dtype=float)
        sat = np.any(np.abs(tau[after]) >= SAT_MARGIN * lim, axis=1)
        out["sat_duty"] = float(sat.mean()) if sat.size else 0.0
        if int(last.sum()) > 2:
            tv = M.total_variation_per_s(t[last], tau[last])
            tvp = perfect_tv_per_s(params, elbow, path)
            out["tv_ratio"] = float(np.max(tv / np.maximum(tvp, 1e-9)))
            frac, peak = high_band(t[last], tau[last], hf_hz)
            out["hf_frac"] = frac
            out["hf_peak_hz"] = peak
    out["outcome"] = outcome(out, final_fault, reached=bool(idx.size))
    out["meets_targets"] = out["outcome"] == "tracking" and meets_targets(out)
    return out


def outcome(m: dict[str, Any], final_fault: str, reached: bool) -> str:
    """The outcome class of a run (module docstring)."""
    if final_fault not in ("NONE", "", None):
        return f"fault:{final_fault}"
    if not reached:
        return "no-tracking"
    if (m["sat_duty"] or 0.0) > LIMIT_CYCLE_SAT_DUTY or (m["hf_frac"] or 0.0) > LIMIT_CYCLE_HF_FRAC:
        return "limit-cycle"
    if m["tv_ratio"] is not None and m["tv_ratio"] > TARGET_TV_RATIO:
        return "chatter"
    if m["growth"] is not None and m["growth"] > TARGET_GROWTH and (m["rms_last_mm"] or 0.0) > TARGET_RMS_LAST_MM:
        return "growing"
    return "tracking"


def meets_targets(m: dict[str, Any]) -> bool:
    """Every envelope target holds: rms_last <= 0.5 mm, growth <= 1.2 (when measured), no saturation after
    convergence, tv_ratio <= 20, and the run tracked."""
    if m["rms_last_mm"] is None:
        return False
    return bool(
        m["rms_last_mm"] <= TARGET_RMS_LAST_MM
        and (m["growth"] is None or m["growth"] <= TARGET_GROWTH)
        and (m["sat_duty"] or 0.0) == 0.0
        and (m["tv_ratio"] is None or m["tv_ratio"] <= TARGET_TV_RATIO)
    )
