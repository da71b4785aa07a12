#!/usr/bin/env python3
"""The ~72 Hz mode: the SIL against the linear model, along a probe run.

For each window of a sil_probe.py record: the peak of the joint-2 torque spectrum (40-120 Hz),
the band RMS around it and its growth rate (log-linear fit of the band RMS per 0.25 s), and the
model's least-damped mode (loop_margins.build_loop) with the weights the SIL had at the window's
start, at four points of the circle (frequency, damping, growth rate sigma = -zeta w_n; mean and
range over the points).

    build/venv/bin/python tools/analysis/mode_check.py out/analysis/tuned-90-minus-60.npz --preset tuned --k 0.1
"""

from __future__ import annotations

import argparse
import json
import math
import sys
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
import loop_margins as LM
import sil_probe as SP


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("npz", type=Path)
    ap.add_argument("--preset", default="tuned", choices=sorted(LM.PRESETS))
    ap.add_argument("--k", type=float, required=True)
    ap.add_argument("--from-s", type=float, default=2.5)
    ap.add_argument("--to-s", type=float, default=30.0)
    ap.add_argument("--step-s", type=float, default=2.5)
    ap.add_argument("--json", type=Path)
    a = ap.parse_args(argv)
    d = np.load(a.npz)
    t, tau, w, tr = d["t_s"], d["tau_Nm"], d["w"], d["tracking"]
    t0 = t[np.argmax(tr)]
    g = LM.PRESETS[a.preset]
    gl = LM.learning_gain(g, LM.path_x2(a.k))
    rows = []
    print(f"{a.npz.name}: {a.preset} at k = {a.k}; t = seconds of tracking")
    print("  window s     SIL: peak Hz  band RMS N m  growth 1/s | model: f Hz   zeta (range)          sigma 1/s")
    for s0 in np.arange(a.from_s, a.to_s, a.step_s):
        sel = (t - t0 >= s0) & (t - t0 < s0 + a.step_s)
        if sel.sum() < 500:
            continue
        x = tau[sel, 1]
        pk = SP.spectrum_peak(x, fmin=40.0, fmax=120.0)
        env = SP.damping_from_envelope(x, pk["f_Hz"], bw=6.0)
        W = w[np.nonzero(sel)[0][0]]
        ms = []
        for th in (0.0, math.pi / 2, math.pi, 1.5 * math.pi):
            md = [m for m in LM.modes(LM.build_loop(g, a.k, th, W, gl)) if 40.0 < m["f_Hz"] < 120.0]
            if md:
                ms.append(md[0])
        f = float(np.mean([m["f_Hz"] for m in ms]))
        z = [m["zeta"] for m in ms]
        sg = float(np.mean([m["sigma_1_s"] for m in ms]))
        sat = float(np.mean(np.abs(x) >= 19.9))
        rows.append({"from_s": float(s0), "to_s": float(s0 + a.step_s), "sil_f_Hz": pk["f_Hz"],
                     "sil_band_rms_Nm": env.get("band_rms_last"), "sil_growth_1_s": env.get("sigma_1_s"),
                     "sat_frac_j2": sat, "model_f_Hz": f, "model_zeta_mean": float(np.mean(z)),
                     "model_zeta_min": float(min(z)), "model_zeta_max": float(max(z)), "model_sigma_1_s": sg,
                     "w_start": W.tolist()})
        print(f"  {s0:5.1f}-{s0 + a.step_s:5.1f}   {pk['f_Hz']:6.1f}      {env.get('band_rms_last', 0):9.4f}   "
              f"{env.get('sigma_1_s', 0):+7.2f}   |  {f:6.1f}   {np.mean(z):+.4f} ({min(z):+.4f}..{max(z):+.4f})  "
              f"{sg:+7.2f}{'   saturating %.0f%%' % (100 * sat) if sat > 0.01 else ''}")
    if a.json:
        a.json.write_text(json.dumps(rows, indent=1) + "\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())
