#!/usr/bin/env python3
"""Recovery from a latched fault at many onsets: does the arm track again? (docs/design.md, "The recovery's return")

    build/venv/bin/python scripts/recovery_onsets.py --cases estop,silence-bus --variants float,fixed \\
        --onsets 1.0:3.5:0.1 --after 3.0

Each fault-matrix case (host/fault_matrix.py) is moved to each onset (s from power-on; the 90% scenario tracks
from 0.71 s), with the matrix's operator clear 50 ms after its window, and run ``--after`` s past the onset in
the SIL library. Per case and build it prints how many onsets ended in TRACKING, the ones that did not (final
state / fault) and the true tracking error's RMS over the last 0.5 s of each run (mm; the reference restarted
at each tracking segment, host.fault_outcome.segment_reference).
"""

from __future__ import annotations

import argparse
import sys
import time
from dataclasses import replace

import numpy as np

from host import metrics as M
from host.fault_inject import Injector
from host.fault_matrix import ONSET_S, case, matrix_scenario
from host.fault_outcome import segment_reference
from host.lockstep import run_lockstep
from host.plant_config import arm_params
from host.sil_lib import SilLib

TAIL_TICKS = 500


def onsets(spec: str) -> list[float]:
    """``lo:hi:step`` (hi excluded) -> onsets in s."""
    lo, hi, step = (float(x) for x in spec.split(":"))
    return [round(float(x), 3) for x in np.arange(lo, hi, step)]


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="recovery_onsets", description=__doc__,
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--cases", default="estop,silence-bus", help="comma-separated fault-matrix cases")
    ap.add_argument("--variants", default="float,fixed")
    ap.add_argument("--onsets", default="1.0:3.5:0.1", help="lo:hi:step in s (hi excluded)")
    ap.add_argument("--after", type=float, default=3.0, help="run length past the onset, s")
    a = ap.parse_args(argv)
    t0 = time.perf_counter()
    for v in a.variants.split(","):
        lib = SilLib(v)
        for name in a.cases.split(","):
            c = case(name)
            bad: list[str] = []
            rms: list[str] = []
            for o in onsets(a.onsets):
                specs = [replace(f, start_s=round(f.start_s - ONSET_S + o, 6)) for f in c.specs()]
                res = run_lockstep(matrix_scenario(duration_s=o + a.after), v, lib=lib, injector=Injector(specs))
                if res.final_state != "TRACKING":
                    bad.append(f"{o:g}: {res.final_state}/{res.final_fault}")
                    rms.append("-")
                    continue
                x = M.ee_position(res.q_rad, arm_params(res.scenario))
                e = np.asarray(M.error_norm_m(x, segment_reference(res)))[-TAIL_TICKS:]
                rms.append(f"{float(np.sqrt(np.nanmean(e**2))) * 1e3:.2f}")
            n = len(rms)
            print(f"{name} ({v}): {n - len(bad)} of {n} onsets back in TRACKING"
                  + (f"; not: {', '.join(bad)}" if bad else "")
                  + f"; RMS over the last 0.5 s (mm): {' '.join(rms)}", flush=True)
    print(f"{time.perf_counter() - t0:.0f} s wall", file=sys.stderr)
    return 0


if __name__ == "__main__":
    sys.exit(main())
