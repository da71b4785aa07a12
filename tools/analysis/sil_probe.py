#!/usr/bin/env python3
"""Run one lockstep SIL scenario and record the controller's internals every tick.

``host.sil run`` writes the CAN trace and the metrics; the ADALINE weights,
S_q and qdd_cont are not on the bus. This probe runs the same lockstep loop
(:func:`host.lockstep.run_lockstep`, same firmware library, same plant) with a
do-nothing frame hook whose ``before_plant`` reads ``nsm_sil_get_status``, so
the run itself is unchanged (the status read has no side effect), and saves

    t_s, q_rad, qd_rad_s (true), tau_Nm (applied), tracking, xd_m,
    w (n, 2, 4), sq_rad_s, qdd_cont_rad_s2, qr_dot_rad_s, nn_Nm, q_meas, qd_meas, state

into an ``.npz``, plus a JSON summary (RMS over windows, the spectrum of the
joint-2 torque, the weights at a few instants, saturation fraction).

Usage (repo root)::

    build/venv/bin/python tools/analysis/sil_probe.py tuned-90-minus --set run.duration_s=60 \
        --out out/analysis/tuned-90-minus-60.npz

The library is the one host.sil_lib finds (``NSM_SIL_LIB`` to pin another).
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[2]
sys.path.insert(0, str(ROOT))

from host import lockstep as L  # noqa: E402
from host import scenario as S  # noqa: E402
from host.sil_lib import SilLib  # noqa: E402


class Recorder(L.FrameInjector):
    """Reads the firmware status before each plant step (= after the previous tick)."""

    def __init__(self, n: int) -> None:
        self.n = n
        self.w = np.full((n, 2, 4), np.nan)
        self.sq = np.full((n, 2), np.nan)
        self.qdd = np.full((n, 2), np.nan)
        self.qr = np.full((n, 2), np.nan)
        self.nn = np.full((n, 2), np.nan)
        self.tau_cmd = np.full((n, 2), np.nan)
        self.qm = np.full((n, 2), np.nan)
        self.qdm = np.full((n, 2), np.nan)
        self.state = np.zeros(n, dtype=np.int64)
        self.theta4 = np.full(n, np.nan)  # the candidate build's k^ (NSMX_KHAT_RATE), else Theorem 1's theta_5

    def start(self, lib: SilLib, plant: object) -> None:
        self.lib = lib
        # host.sil_lib's public snapshot API (its internals change); fall back to the older one
        if hasattr(lib, "refresh_status") and hasattr(lib, "snapshot"):
            self.get = lambda _ref: lib.refresh_status()
            self.st = lib.snapshot
        else:
            self.get = lambda _ref: lib.status()
            self.st = lib.status()
        self.ref = None

    def before_plant(self, i: int) -> None:
        if i == 0:
            return
        self.get(self.ref)
        s, j = self.st, i - 1  # status after tick i-1
        for a in range(2):
            for k in range(4):
                self.w[j, a, k] = s.w[a][k]
            self.sq[j, a] = s.sq_rad_s[a]
            self.qdd[j, a] = s.qdd_cont_rad_s2[a]
            self.qr[j, a] = s.qr_dot_rad_s[a]
            self.nn[j, a] = s.nn_Nm[a]
            self.tau_cmd[j, a] = s.tau_cmd_Nm[a]
            self.qm[j, a] = s.q_rad[a]
            self.qdm[j, a] = s.qd_rad_s[a]
        self.state[j] = s.state
        self.theta4[j] = s.theta[4]


def spectrum_peak(x: np.ndarray, fs: float = 1000.0, fmin: float = 20.0, fmax: float = 200.0) -> dict:
    """Peak of the Hann-windowed amplitude spectrum of x between fmin and fmax."""
    x = np.asarray(x, float)
    x = x[np.isfinite(x)]
    if x.size < 256:
        return {}
    x = x - x.mean()
    win = np.hanning(x.size)
    X = np.abs(np.fft.rfft(x * win)) * 2.0 / win.sum()
    f = np.fft.rfftfreq(x.size, 1.0 / fs)
    sel = (f >= fmin) & (f <= fmax)
    k = np.argmax(np.where(sel, X, 0.0))
    return {"f_Hz": float(f[k]), "amp_Nm": float(X[k]), "rms_Nm": float(np.std(x))}


def damping_from_envelope(x: np.ndarray, f0: float, fs: float = 1000.0, bw: float = 8.0, seg_s: float = 0.25) -> dict:
    """Growth rate of the f0 component: band-pass by FFT mask, RMS per segment, fit log-linear.

    Returns sigma (1/s, > 0 growing) and the equivalent damping ratio zeta = -sigma / (2 pi f0).
    """
    x = np.asarray(x, float) - np.nanmean(x)
    X = np.fft.rfft(np.nan_to_num(x))
    f = np.fft.rfftfreq(x.size, 1.0 / fs)
    X[(f < f0 - bw) | (f > f0 + bw)] = 0.0
    y = np.fft.irfft(X, x.size)
    m = int(seg_s * fs)
    nseg = x.size // m
    if nseg < 3:
        return {}
    r = np.array([np.sqrt(np.mean(y[i * m : (i + 1) * m] ** 2)) for i in range(nseg)])
    tt = (np.arange(nseg) + 0.5) * seg_s
    ok = r > 0
    p = np.polyfit(tt[ok], np.log(r[ok]), 1)
    return {"sigma_1_s": float(p[0]), "zeta": float(-p[0] / (2 * np.pi * f0)), "band_rms_first": float(r[0]),
            "band_rms_last": float(r[-1])}


def summarize(rec: Recorder, res: L.LockstepResult, windows: list[tuple[float, float]]) -> dict:
    t = res.t_s
    idx = np.nonzero(res.tracking)[0]
    out: dict = {"final_state": res.final_state, "final_fault": res.final_fault}
    if idx.size == 0:
        return out
    t0 = t[idx[0]]
    m = res.metrics()
    out["rms_window_mm"] = m.get("rms_window_mm")
    out["tv_per_s_Nm_s"] = m.get("tv_per_s_Nm_s")
    p = L.arm_params(res.scenario)
    # true error along the tracking phase
    e = np.full(t.size, np.nan)
    for i in idx:
        x = M_fk(p, res.q_rad[i])
        e[i] = np.hypot(*(x - res.xd_m[i]))
    out["windows"] = []
    lim = np.array(res.scenario.values["drive"]["torque_limit_Nm"], float)
    for a, b in windows:
        sel = (t - t0 >= a) & (t - t0 < b) & res.tracking
        if not sel.any():
            continue
        tau2 = res.tau_Nm[sel, 1]
        tau2_tv = np.sum(np.abs(np.diff(tau2))) / max(1e-9, (sel.sum() - 1) * 1e-3)
        out["windows"].append(
            {
                "from_s": a,
                "to_s": b,
                "rms_mm": float(np.sqrt(np.nanmean(e[sel] ** 2)) * 1e3),
                "max_mm": float(np.nanmax(e[sel]) * 1e3),
                "tau2_tv_Nm_s": float(tau2_tv),
                "sat_frac": [float(np.mean(np.abs(res.tau_Nm[sel, j]) >= 0.999 * min(lim[j], [50, 20][j]))) for j in range(2)],
                "tau2_peak": spectrum_peak(res.tau_Nm[sel, 1]),
                "tau1_peak": spectrum_peak(res.tau_Nm[sel, 0]),
                "w_end": rec.w[np.nonzero(sel)[0][-2]].tolist(),
                "theta4_end": float(rec.theta4[np.nonzero(sel)[0][-2]]),
            }
        )
    return out


def M_fk(p, q):
    from sim.model import forward_kinematics

    return forward_kinematics(p, q)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("scenario")
    ap.add_argument("--set", action="append", default=[], metavar="KEY=VALUE")
    ap.add_argument("--variant", default="float")
    ap.add_argument("--out", type=Path, required=True, help=".npz path (a .json summary is written beside it)")
    ap.add_argument("--window", type=float, default=10.0, help="summary window length, s of tracking")
    a = ap.parse_args(argv)
    lib = SilLib(a.variant)
    scn = S.load(a.scenario, a.set, firmware_names=lib.param_names())
    n = round(scn.values["run"]["duration_s"] * 1e3)
    rec = Recorder(n)
    res = L.run_lockstep(scn, a.variant, trace_path=None, lib=lib, injector=rec)
    dur = scn.values["run"]["duration_s"]
    wins = [(x, x + a.window) for x in np.arange(0.0, dur, a.window)]
    wins.append((max(0.0, dur - 0.7 - a.window), dur))  # the last window of the run (tracking starts ~0.7 s)
    summ = summarize(rec, res, wins)
    summ["scenario"] = scn.name
    summ["overrides"] = a.set
    summ["library"] = str(lib.path)
    a.out.parent.mkdir(parents=True, exist_ok=True)
    np.savez_compressed(
        a.out,
        t_s=res.t_s, q_rad=res.q_rad, qd_rad_s=res.qd_rad_s, tau_Nm=res.tau_Nm, tracking=res.tracking,
        xd_m=res.xd_m, w=rec.w, sq_rad_s=rec.sq, qdd_cont_rad_s2=rec.qdd, qr_dot_rad_s=rec.qr, nn_Nm=rec.nn,
        tau_cmd_Nm=rec.tau_cmd, q_meas=rec.qm, qd_meas=rec.qdm, state=rec.state, theta4=rec.theta4,
    )
    a.out.with_suffix(".json").write_text(json.dumps(summ, indent=1) + "\n")
    print(json.dumps({k: v for k, v in summ.items() if k != "windows"}))
    for w in summ.get("windows", []):
        print(
            f"  {w['from_s']:5.1f}-{w['to_s']:5.1f} s: RMS {w['rms_mm']:8.3f} mm  max {w['max_mm']:8.3f}  "
            f"TV2 {w['tau2_tv_Nm_s']:8.1f} N m/s  sat {w['sat_frac'][0]:.2f}/{w['sat_frac'][1]:.2f}  "
            f"tau2 peak {w['tau2_peak'].get('f_Hz', 0):6.1f} Hz {w['tau2_peak'].get('amp_Nm', 0):.3f} N m  "
            f"w2 {np.round(w['w_end'][1], 3).tolist()}"
        )
    return 0


if __name__ == "__main__":
    sys.exit(main())
