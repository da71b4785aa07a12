#!/usr/bin/env python3
"""Markdown table (worst joint per row) from loop_margins.py --json files.

    build/venv/bin/python tools/analysis/md_table.py tools/analysis/results/margins.json
"""
import json
import math
import sys


def f(x: float, nd: int = 1) -> str:
    return "inf" if x is None or (isinstance(x, float) and math.isinf(x)) else f"{x:.{nd}f}"


def main() -> int:
    print("| preset | k | W | stable | GM up dB | GM down dB | PM deg | least-damped mode |")
    print("|---|---|---|---|---|---|---|---|")
    for path in sys.argv[1:]:
        for r in json.load(open(path)):
            gm = min(r["j1"]["gm_dB"], r["j2"]["gm_dB"])
            gd = min(r["j1"]["gm_down_dB"], r["j2"]["gm_down_dB"])
            pm = min(r["j1"]["pm_deg"], r["j2"]["pm_deg"])
            md = r["mode"]
            ms = f"{md['f_Hz']:.1f} Hz, zeta {md['zeta']:+.3f}" if md else "-"
            name = r["preset"] + (" + k^" if r.get("khat") == "converged" else "")
            st = "yes" if r["stable"] else "**no**"
            if not r["stable"]:
                gm_s, gd_s, pm_s = "-", "-", "-"
            else:
                gm_s, gd_s, pm_s = f(gm), f(gd), f(pm)
            print(f"| {name} | {r['k']:g} | {r['weights']} | {st} | {gm_s} | {gd_s} | {pm_s} | {ms} |")
    return 0


if __name__ == "__main__":
    sys.exit(main())
