#!/usr/bin/env python3
"""Random search of the NSMC gains on the analytic closed loop (tests/bench/tune.c).

Objective: the worst RMS Cartesian error for t >= 1 s over a sweep of Jacobian
scale factors, times a penalty when the torque's total variation exceeds
TV_LIMIT N*m/s. Prints the best candidates. Reproducible: fixed seed.

usage: tune_search.py TUNE_BINARY [--iters N] [--seed S] [--spread X] [--base kd1,kd2,alpha,ki,kappa,gamma,lambda,mu]
The environment (REAL=1, CPR, PLL, DELAY) selects the loop model of tests/bench/tune.c.
"""
import argparse
import math
import os
import random
import subprocess

KS = os.environ.get("KS", "0.1,0.2,0.3,0.45,0.7,1,1.3,1.6,1.9")
TV_LIMIT = 15.0


def run(binary: str, p: list[float]) -> list[tuple[float, float]]:
    """Metrics of one gain set over the KS sweep and every loop of COND: [(rms_mm, tv_Nm_s), ...].

    COND (environment) is a ';'-separated list of loop models, each a space-separated list of
    tune.c's variables (e.g. "REAL=1 CPR=1048576;DELAY=1;DELAY=0"); empty: the environment as is.
    """
    res: list[tuple[float, float]] = []
    for cond in os.environ.get("COND", "").split(";"):
        extra = dict(kv.split("=", 1) for kv in cond.split())
        res += run_one(binary, p, extra)
    return res


def run_one(binary: str, p: list[float], extra: dict[str, str]) -> list[tuple[float, float]]:
    args = [*map(str, p[:7]), "1", "-1", "0", str(p[7])]  # sigma_smooth, keep cpr, law NSMC, mu
    out = subprocess.run([binary, *args], capture_output=True, text=True,
                         env={**os.environ, **extra, "KS": KS}, check=True).stdout
    res = []
    for line in out.splitlines():
        if "rms>1s=" not in line:
            continue
        rms = float(line.split("rms>1s=")[1].split("mm")[0])
        tv = sum(float(v) for v in line.split("tv=")[1].split("Nm/s")[0].split())
        res.append((rms, tv))
    return res


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("binary")
    ap.add_argument("--iters", type=int, default=300)
    ap.add_argument("--seed", type=int, default=7)
    ap.add_argument("--spread", type=float, default=0.7, help="log-uniform spread around --base")
    ap.add_argument("--base", default="330,68,28,0.9,20,10,220,0.01")
    ap.add_argument(
        "--tv-limit", type=float, default=TV_LIMIT, help="total variation (N*m/s) above which the score is penalised"
    )
    a = ap.parse_args()
    rng = random.Random(a.seed)
    base = [float(v) for v in a.base.split(",")]
    best = []
    for _ in range(a.iters):
        p = [round(b * math.exp(rng.uniform(-a.spread, a.spread)), 3) for b in base]
        r = run(a.binary, p)
        if not r:
            continue
        worst = max(x[0] for x in r)
        tv = max(x[1] for x in r)
        best.append((worst * (1 + max(0.0, tv / a.tv_limit - 1)), worst, tv, p))
    best.sort()
    print("score  worst_rms_mm  worst_tv  kd1,kd2,alpha,ki,kappa,gamma,lambda,mu")
    for b in best[:10]:
        print(f"{b[0]:.3f}  {b[1]:.3f}  {b[2]:.1f}  {','.join(map(str, b[3]))}")


if __name__ == "__main__":
    main()
