#!/usr/bin/env python3
"""Who had the CPUs: sample every thread's /proc schedstat while something runs (a diagnosis aid, Linux only).

    sudo chrt -f 85 build/venv/bin/python scripts/sched_sample.py --seconds 260 --log /tmp/sched.log

Every ``--period`` seconds it reads each thread's ``/proc/<pid>/task/<tid>/schedstat`` (ns on a CPU, ns runnable
and waiting for one) and ``stat`` (state, CPU, priority); ``--log`` keeps the threads that ran or waited more
than 5 ms in a period, one line per sample. At the end it prints, per group (the kernel's ``events_unbound``
workers, which carry a pty's bytes between its two ends, and each real-time thread by name and priority), the
time on a CPU and the time runnable but waiting, over the sampled span. Run it at a real-time priority above the
threads it watches, or it is starved with them; it costs itself about 15% of a CPU at the default 50 ms (issue
#15: this showed the tty workers waiting while the soak's plant stalled in pty calls, docs/sil.md).
"""

from __future__ import annotations

import argparse
import collections
import os
import sys
import time


def _threads() -> dict[str, tuple[int, int, str, str, int, str]]:
    """tid -> (run ns, wait ns, state, cpu, priority, comm) of every thread now."""
    out: dict[str, tuple[int, int, str, str, int, str]] = {}
    for pid in os.listdir("/proc"):
        if not pid.isdigit():
            continue
        try:
            tids = os.listdir(f"/proc/{pid}/task")
        except OSError:
            continue
        for tid in tids:
            try:
                with open(f"/proc/{pid}/task/{tid}/schedstat") as f:
                    run, wait, _ = f.read().split()
                with open(f"/proc/{pid}/task/{tid}/stat") as f:
                    st = f.read()
            except (OSError, ValueError):
                continue
            r = st.rindex(")")
            fl = st[r + 2 :].split()
            out[tid] = (int(run), int(wait), fl[0], fl[36], int(fl[15]), st[st.index("(") + 1 : r])
    return out


def _group(comm: str, prio: int) -> str | None:
    if "events_unbound" in comm:
        return "kworker events_unbound (tty flip buffers, ...)"
    if prio < 0:  # the kernel's prio field: -1 - the SCHED_FIFO/RR priority
        return f"{comm} SCHED_FIFO {-1 - prio}"
    return None


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--seconds", type=float, default=60.0, help="how long to sample (default 60)")
    ap.add_argument("--period", type=float, default=0.05, help="sampling period, s (default 0.05)")
    ap.add_argument("--log", help="one line per sample of the threads that ran or waited > 5 ms")
    a = ap.parse_args(argv)
    if not (0 < a.seconds <= 86400 and 0.005 <= a.period <= 10):
        print("sched_sample: error: --seconds 0 .. 86400, --period 0.005 .. 10", file=sys.stderr)
        return 2
    log = open(a.log, "w", buffering=1) if a.log else None  # noqa: SIM115 - open for the whole run
    run: collections.Counter[str] = collections.Counter()
    wait: collections.Counter[str] = collections.Counter()
    prev = _threads()
    t_start = time.monotonic()
    end = t_start + a.seconds
    while time.monotonic() < end:
        time.sleep(a.period)
        cur = _threads()
        rows = []
        for tid, v in cur.items():
            p = prev.get(tid)
            if p is None:
                continue
            dr, dw = v[0] - p[0], v[1] - p[1]
            g = _group(v[5], v[4])
            if g is not None:
                run[g] += dr
                wait[g] += dw
            if log is not None and (dr > 5e6 or dw > 5e6):
                rows.append(f"{tid}:{v[5]}:{v[2]}:cpu{v[3]}:pr{v[4]}:run{dr / 1e6:.0f}:wait{dw / 1e6:.0f}")
        if log is not None:
            log.write(f"{time.monotonic():.3f} | {' '.join(rows)}\n")
        prev = cur
    span = time.monotonic() - t_start
    print(f"sampled {span:.1f} s every {a.period * 1e3:g} ms, {os.cpu_count()} CPUs, load average "
          f"{os.getloadavg()[0]:.2f}")
    for g in sorted(run, key=lambda k: -(run[k] + wait[k])):
        print(f"  {g}: on a CPU {run[g] / 1e9:.1f} s, runnable and waiting {wait[g] / 1e9:.1f} s")
    if log is not None:
        log.close()
    return 0


if __name__ == "__main__":
    sys.exit(main())
