"""``make results``: the one generated results page (docs/results.md), from the JSON and CSV the runs wrote.

Nothing here measures: it reads what ``make envelope``, ``make montecarlo``, ``make envelope-ci``,
``make sil`` (``nsm-sil compare``), ``make soak-realtime``, ``make bench-slcan-flood``, ``make map``,
``make bench-sil``, ``make bench-sweep``, ``make stm32-bench-all``, ``make bench-trace`` and ``make figures`` left under
``out/`` and writes one Markdown page with every figure and the command that produced it; a section
whose runs are missing says which command makes them. Prose documents cite this page instead of copying
numbers. The README's headline block (between the markers
``<!-- results:begin -->`` and ``<!-- results:end -->``) is rewritten from the same figures.

    python -m host.results [--out docs/results.md] [--readme README.md] [--root out]
"""

from __future__ import annotations

import csv
import json
import math
import platform
import sys
import time
import tomllib
from collections import defaultdict
from dataclasses import fields
from pathlib import Path
from typing import Any

from host import cli_args as A
from host.figures import FIGURES
from host.pil import Comparison, FaultRow, compare_markdown, faults_markdown
from host.sil import COMPARE_SETS

REPO = Path(__file__).resolve().parent.parent
PROG = "nsm-results"
BEGIN, END = "<!-- results:begin -->", "<!-- results:end -->"
#: The README's block of the ARM image's figures (SIL vs PIL, the tick's cycle estimate)
PIL_BEGIN, PIL_END = "<!-- results:pil:begin -->", "<!-- results:pil:end -->"
#: the Monte Carlo of sweeps/montecarlo.toml (samples)
SPEC_SAMPLES = 500


def _num(v: Any) -> float | None:
    try:
        f = float(v)
    except (TypeError, ValueError):
        return None
    return f if math.isfinite(f) else None


def _cell_text(r: dict[str, str]) -> str:
    """One envelope cell: the last-10-s RMS, or the fault / the outcome class that spoils it."""
    o = r.get("outcome", "")
    rms = _num(r.get("rms_last_mm"))
    if o.startswith("fault:"):
        return f"FAULT {o[6:]}"
    if o.startswith("error:"):
        return "error"
    txt = f"{rms:.3f} mm" if rms is not None else "-"
    if o != "tracking":
        txt += f" ({o})"
    elif r.get("meets_targets") != "True":
        txt += " (misses a target)"
    return ("**" + txt + "**") if r.get("meets_targets") == "True" and o == "tracking" else txt


def _rel(path: Path) -> str:
    """``path`` relative to the repository when it is inside it, for the page."""
    try:
        return str(path.resolve().relative_to(REPO))
    except ValueError:
        return str(path)


def read_csv(path: Path) -> list[dict[str, str]]:
    with path.open(newline="", encoding="utf-8") as f:
        return list(csv.DictReader(f))


def envelope_section(root: Path) -> tuple[list[str], dict[str, Any]]:
    """The envelope table (k x case, both presets, both builds) and its counts."""
    path = root / "sweeps" / "envelope" / "sweep.csv"
    out = ["## The envelope (`make envelope`)", ""]
    if not path.exists():
        return [*out, f"Not run yet: `make envelope` writes {_rel(path)}.", ""], {}
    rows = read_csv(path)
    by: dict[tuple[str, str], dict[tuple[str, str], dict[str, str]]] = defaultdict(dict)
    presets = sorted({r["firmware.preset"] for r in rows}, key=lambda p: p != "envelope")
    for r in rows:
        by[(r["k"], r["case"])][(r["firmware.preset"], r["variant"])] = r
    cols = [(p, v) for p in presets for v in ("float", "fixed")]
    out += [
        "Every case at its edge at each Jacobian scale k, 60 s lockstep runs against the pymunk arm through CAN; "
        "figure: RMS Cartesian error over the last 10 s (**bold**: every target met: <= 0.5 mm, no growth over "
        "1.2x the 5-15 s RMS, no torque saturation after convergence, torque TV <= 20x the perfect "
        "tracker's); FAULT: the run ended in that fault (the loop monitor's TORQUE_SATURATION / OSCILLATION / "
        "TRACKING_DIVERGED stop a loop that no longer tracks). `envelope` is this project's preset "
        "(docs/design.md, \"The envelope preset\"), `tuned` the paper's law with the tuned gains.",
        "",
        "| k | case | " + " | ".join(f"{p} {v}" for p, v in cols) + " |",
        "|---|---|" + "---|" * len(cols),
    ]
    order = list(dict.fromkeys((r["k"], r["case"]) for r in rows))
    for key in sorted(order, key=lambda kc: (float(kc[0]), order.index(kc))):
        cells = by[key]
        out.append(f"| {key[0]} | {key[1]} | " + " | ".join(_cell_text(cells[c]) if c in cells else "-"
                                                             for c in cols) + " |")
    counts = {}
    out.append("")
    for p in presets:
        pr = [r for r in rows if r["firmware.preset"] == p]
        met = sum(r["meets_targets"] == "True" and r["outcome"] == "tracking" for r in pr)
        faults = sum(r["outcome"].startswith("fault:") for r in pr)
        silent = sum(r["outcome"] in ("limit-cycle", "growing") for r in pr)
        worst = max((_num(r["rms_last_mm"]) or 0.0) for r in pr if not r["outcome"].startswith("fault:")) \
            if any(not r["outcome"].startswith("fault:") for r in pr) else None
        counts[p] = {"cells": len(pr), "met": met, "faults": faults, "silent": silent, "worst_mm": worst}
        out.append(f"- `{p}`: {met} of {len(pr)} cells meet every target; {faults} end in a fault; {silent} "
                   f"run on in a limit cycle or a growing error without one"
                   + (f"; the worst tracking cell {worst:.3f} mm" if worst is not None else "") + ".")
    out += ["", f"Table: {_rel(path)}; replay any cell with the `nsm-sil run` line in its `replay` "
            "column. Heat maps: `make envelope` writes map-*.png beside it.", ""]
    return out, counts


#: the outcome of a correct refusal before moving (not a false fault): GRAVITY_LIMIT after the gravity settle
REFUSAL = "fault:GRAVITY_LIMIT"


def montecarlo_section(root: Path) -> tuple[list[str], dict[str, Any]]:
    path = root / "sweeps" / "montecarlo" / "summary.json"
    out = ["## Monte Carlo over the envelope (`make montecarlo`)", ""]
    if not path.exists():
        return [*out, f"Not run yet: `make montecarlo` writes {_rel(path)}.", ""], {}
    s = json.loads(path.read_text(encoding="utf-8"))
    n = s["cells"]
    out += [
        f"{n} runs of 60 s with the envelope preset (float), each a random Jacobian scale k in [0.1, 1.9], a "
        "random case of the envelope (payload 1 / 2 kg, viscous + Coulomb friction 0.5, vertical plane, 2^16 "
        "counts, 300 rad/s velocity estimate, the corners vertical + Coulomb 0.5, 2^16 + 300 rad/s and vertical + "
        "2 kg, or none) and a random start within 15 cm of the path's start "
        "(sweeps/montecarlo.toml"
        + (f"; the file asks for {SPEC_SAMPLES}: `make montecarlo` runs the rest, the first {n} from the cache"
           if n < SPEC_SAMPLES else "") + "). Outcomes:",
        "",
        "| outcome | runs | share |",
        "|---|---:|---:|",
    ]
    out += [f"| {k} | {v} | {100.0 * v / n:.1f} % |" for k, v in s["outcomes"].items()]
    refused = int(s["outcomes"].get(REFUSAL, 0))
    out += ["", f"Every target met in {s['meets_targets']} of {n} runs ({100.0 * s['meets_targets'] / n:.1f} %); "
            f"limit cycles without a fault: {s['limit_cycles']}; faults: {s['faults']}"
            + (f", {refused} of them {REFUSAL[6:]} (refused before moving: an arm the motors cannot carry along the "
               "path, the vertical + 2 kg case)" if refused else "") + " "
            f"({'complete' if s.get('complete') else 'INCOMPLETE: resume with the same command'}).", "",
            "Worst runs (faults first, then the largest last-10-s RMS):", "", "| outcome | RMS last 10 s | replay |",
            "|---|---:|---|"]
    for w in s["worst"]:
        rms = _num(w.get("rms_last_mm"))
        out.append(f"| {w['outcome']} | {f'{rms:.3f} mm' if rms is not None else '-'} | `{w['replay']}` |")
    out.append("")
    return out, {"cells": n, "met": s["meets_targets"], "faults": s["faults"], "limit_cycles": s["limit_cycles"],
                 "outcomes": s["outcomes"], "refused": refused}


COMPARE_TITLES = {
    "90": ("## The paper's 90% experiment (`make sil`)",
           "6 s lockstep runs from 5 cm off the circle; RMS and max over t >= 1 s of tracking."),
    "paper": ("## The paper's two experiments, every law (`make sil-paper`)",
              "Figs. 3-4 of the paper: 75% uncertainty (est_scale 0.25), Table 2 gain set A, starting on the path; "
              "Figs. 5-7: 90% (0.1), set B, 5 cm off. Each law with the same gain set, the tuned NSMC for "
              "comparison; 6 s lockstep runs, RMS and max over t >= 1 s of tracking."),
}


def sil_section(root: Path, set_name: str = "90") -> tuple[list[str], dict[str, Any]]:
    """The table of one `nsm-sil compare SET` (float and fixed rows) from out/<scenario>[-fixed]/metrics.json."""
    title, intro = COMPARE_TITLES[set_name]
    out = [title, ""]
    rows = []
    for label, name in COMPARE_SETS[set_name]:
        for v in ("float", "fixed"):
            p = root / (name if v == "float" else f"{name}-{v}") / "metrics.json"
            if p.exists():
                doc = json.loads(p.read_text(encoding="utf-8"))
                rows.append((label or name, name, v, doc))
    if not rows:
        cmd = "make sil" if set_name == "90" else "make sil-paper"
        return [*out, f"Not run yet: `{cmd}` writes out/<scenario>/metrics.json.", ""], {}
    out += [intro, "", "| controller | scenario | build | RMS | max | final |", "|---|---|---|---:|---:|---|"]
    heads = {}
    for label, name, v, doc in rows:
        m = doc["metrics"]
        rms, mx = _num(m.get("rms_window_mm")), _num(m.get("max_window_mm"))
        fin = m.get("final_state", "?") + ("" if m.get("final_fault") in ("NONE", None) else f" {m['final_fault']}")
        out.append(f"| {label} | {name} | {v} | {f'{rms:.3f} mm' if rms is not None else '-'} | "
                   f"{f'{mx:.2f} mm' if mx is not None else '-'} | {fin} |")
        heads[(name, v)] = rms
    out.append("")
    return out, {"rms": heads}


#: the map's threshold: a cell "stays under" it when it ends without a fault with the last-window RMS below
#: it (a cell whose torque chatters or grows still counts, marked with its outcome class)
MAP_MM = 0.5
MAP_SPEC = REPO / "sweeps" / "map.toml"


def _spec_runs(path: Path) -> str:
    """``5 s of 10 s runs``: the measured window and the run length of a sweep file, as its text says."""
    try:
        doc = tomllib.loads(path.read_text(encoding="utf-8"))
        dur = next(float(x.split("=", 1)[1]) for x in doc.get("set", []) if x.startswith("run.duration_s="))
        return f"{float(doc.get('last_s', 10.0)):g} s of {dur:g} s runs"
    except (OSError, ValueError, StopIteration, tomllib.TOMLDecodeError):
        return "part of each run (see sweeps/map.toml)"
_LAW_LABELS = {"nsmc": "NSMC (tuned)", "pd": "PD", "jt_pd": "JT-PD", "adaptive": "adaptive (Thm 1)"}


def _under(r: dict[str, str]) -> bool:
    rms = _num(r.get("rms_last_mm"))
    o = r.get("outcome", "")
    return not o.startswith(("fault:", "error:")) and rms is not None and rms <= MAP_MM


def _k_ranges(ks: list[float], good: set[float]) -> str:
    """``0.1-0.7, 1.3`` : the runs of consecutive grid values of ``ks`` in ``good``."""
    runs: list[list[float]] = []
    prev = False
    for k in ks:
        if k in good:
            if prev:
                runs[-1].append(k)
            else:
                runs.append([k])
        prev = k in good
    if not runs:
        return "none"
    return ", ".join(f"{r[0]:g}" if len(r) == 1 else f"{r[0]:g}-{r[-1]:g}" for r in runs)


def map_section(root: Path) -> tuple[list[str], dict[str, Any]]:
    """The map (sweeps/map.toml): for each law, where it stays under :data:`MAP_MM` over k x payload."""
    path = root / "sweeps" / "map" / "sweep.csv"
    out = ["## The map: k x payload, NSMC vs two baselines (`make map`)", ""]
    if not path.exists():
        return [*out, f"Not run yet: `make map` writes {_rel(path)}.", ""], {}
    rows = read_csv(path)
    law_key, k_key, m_key = "firmware.law", "firmware.est_scale", "arm.payload_kg"
    if not rows or not all(c in rows[0] for c in (law_key, k_key, m_key)):
        return [*out, f"{_rel(path)} lacks the {law_key} / {k_key} / {m_key} columns: rerun `make map`.", ""], {}
    laws = list(dict.fromkeys(r[law_key] for r in rows))
    ks = sorted({float(r[k_key]) for r in rows})
    masses = sorted({float(r[m_key]) for r in rows})
    out += [
        f"{len(rows)} lockstep runs from 5 cm off the circle (sweeps/map.toml: the Jacobian estimate's scale k = "
        f"firmware.est_scale {ks[0]:g} - {ks[-1]:g} x the payload {masses[0]:g} - {masses[-1]:g} kg, tuned preset, "
        f"float); figure: RMS Cartesian error over the last {_spec_runs(MAP_SPEC)}; **bold**: tracking under "
        f"{MAP_MM} mm without a fault (in brackets: the sweep's outcome class when it is not plain tracking, e.g. "
        "chatter: the torque's total variation beyond 20x the perfect tracker's); FAULT: the run ended in that "
        f"fault. The k at which each law stays under {MAP_MM} mm, per payload:",
        "",
        "| law | " + " | ".join(f"{m:g} kg" for m in masses) + " | cells under |",
        "|---|" + "---|" * len(masses) + "---:|",
    ]
    heads: dict[str, Any] = {}
    for law in laws:
        lr = [r for r in rows if r[law_key] == law]
        cells = [_k_ranges(ks, {float(r[k_key]) for r in lr if float(r[m_key]) == m and _under(r)}) for m in masses]
        n_under = sum(_under(r) for r in lr)
        n_odd = sum(_under(r) and r.get("outcome") != "tracking" for r in lr)
        heads[law] = {"under": n_under, "cells": len(lr), "faults": sum(r["outcome"].startswith("fault:") for r in lr),
                      "not_plain": n_odd}
        out.append(f"| {_LAW_LABELS.get(law, law)} | " + " | ".join(cells) + f" | {n_under} of {len(lr)}"
                   + (f" ({n_odd} not plain tracking)" if n_odd else "") + " |")
    out += ["", "Cell by cell (RMS over the last part of the run, mm):", ""]
    for law in laws:
        grid = {(float(r[k_key]), float(r[m_key])): r for r in rows if r[law_key] == law}
        out += [f"{_LAW_LABELS.get(law, law)}:", "",
                "| k \\ payload | " + " | ".join(f"{m:g} kg" for m in masses) + " |", "|---|" + "---|" * len(masses)]
        for k in ks:
            txt = []
            for m in masses:
                r = grid.get((k, m))
                if r is None:
                    txt.append("-")
                    continue
                o, rms = r.get("outcome", ""), _num(r.get("rms_last_mm"))
                t = f"FAULT {o[6:]}" if o.startswith("fault:") else ("error" if o.startswith("error:") else
                                                                     (f"{rms:.3f}" if rms is not None else "-"))
                if o not in ("tracking",) and not o.startswith(("fault:", "error:")):
                    t += f" ({o})"
                txt.append(f"**{t}**" if _under(r) else t)
            out.append(f"| {k:g} | " + " | ".join(txt) + " |")
        out.append("")
    out += [f"Table: {_rel(path)} (replay any cell with its `replay` column); heat maps: map-*.png beside it.", ""]
    return out, heads


def speed_section(root: Path) -> list[str]:
    """The lockstep SIL's speed (``make bench-sil``), the sweep's throughput on 1 and 2 cores (``make bench-sweep``)."""
    out = ["## Speed of the lockstep SIL (`make bench-sil`, `make bench-sweep`)", ""]
    b, t = root / "bench-sil" / "bench.json", root / "bench-sil" / "throughput.json"
    if b.exists():
        d = json.loads(b.read_text(encoding="utf-8"))
        sb, sm = d["split_us_best"], d["split_us_median"]
        out += [
            f"{d['scenario']} ({d['variant']}), {d['duration_s']:g} s simulated x {d['repeat']} runs, full stack (the "
            "pymunk plant, every frame a python-can Message through the lockstep's python-can bus, the firmware "
            f"library, the trace on), one process; {d['machine']}, {d['cores']} cores, Python {d['python']}, load "
            f"average {d['load_average']:.2f} before and {d['load_average_after']:.2f} after (other jobs: the "
            "figures are upper bounds of the code's cost).",
            "",
            "| | best | median |",
            "|---|---:|---:|",
            f"| simulated / wall time | {d['ratio_best']:.1f}x | {d['ratio_median']:.1f}x |",
            f"| simulated / CPU time | {d['cpu_ratio_best']:.1f}x | {d['cpu_ratio_median']:.1f}x |",
            f"| against the {d['target_ratio']:g}x target (wall) | {d['ratio_best'] / d['target_ratio']:.2f} | "
            f"{d['ratio_median'] / d['target_ratio']:.2f} |",
            f"| against the {d['target_ratio']:g}x target (CPU time) | {d['cpu_ratio_best'] / d['target_ratio']:.2f} | "
            f"{d['cpu_ratio_median'] / d['target_ratio']:.2f} |",
            "",
            f"Plant kernels: {d.get('plant_kernels', 'Python')}."
            + (f" Instructions per tick (callgrind, independent of the load): {d['instructions_per_tick']:,.0f}."
               if d.get("instructions_per_tick") is not None else ""),
            "",
            *([f"The load was above half the cores ({d['load_average']:.2f} on {d['cores']}): the wall-clock "
               "figures are inflated by the other processes, the CPU-time ratio less so; rerun `make bench-sil` "
               "on a quiet machine, or compare `BENCH_SIL_ARGS=--instructions`.", ""]
              if max(d["load_average"], d["load_average_after"]) > 0.5 * float(d.get("cores") or 1) else []),
            "Cost per 1 ms tick, us (separately timed runs):",
            "",
            "| part | best | median |",
            "|---|---:|---:|",
        ]
        for key, label in (("plant_s", "plant (arm + drive logic)"), ("bus_s", "bus (python-can send / recv)"),
                           ("firmware_s", "firmware (one ctypes call, frames)"), ("trace_s", "trace writer"),
                           ("other_s", "loop and recording"), ("wall_s", "total")):
            out.append(f"| {label} | {sb[key]:.1f} | {sm[key]:.1f} |")
        out.append("")
    else:
        out += [f"Not run yet: `make bench-sil` writes {_rel(b)}.", ""]
    if t.exists():
        d = json.loads(t.read_text(encoding="utf-8"))
        c1, c2 = d["cells_per_min"]["1"], d["cells_per_min"]["2"]
        out += [
            f"Sweep throughput (`nsm-sil sweep`'s cell function, no cache): {d['cells']} cells of "
            f"{d['duration_s']:g} s, "
            f"{d['repeat']} interleaved repeats, load average {d['load_average']:.2f} before and "
            f"{d['load_average_after']:.2f} after: 1 process best {c1['best']:.1f} / median {c1['median']:.1f} "
            f"cells/min, 2 processes best {c2['best']:.1f} / median {c2['median']:.1f}: "
            f"{d['scaling_best']:.2f}x (best) / {d['scaling_median']:.2f}x (median) more cells per minute on 2 cores "
            f"(target {d['target_scaling']:g}x).",
            "",
        ]
        if max(d["load_average"], d["load_average_after"]) > 0.5 * float(d.get("cores") or 1):
            why = ("the kernel schedules by session (autogroup, `sched_autogroup_enabled = 1`): one session's "
                   "processes share one fair share of a busy machine, so 2 processes got about the CPU time of 1"
                   if d.get("autogroup") else "a 2-process run then mostly gets a larger share of a busy machine")
            out += [
                "The load was above half the cores: other processes shared them, so these rates and their "
                f"ratio say little about the code ({why}); rerun `make bench-sweep` on a quiet machine.",
                "",
            ]
    else:
        out += [f"Sweep throughput not run yet: `make bench-sweep` writes {_rel(t)}.", ""]
    return out


#: the builds of `make stm32-bench-all`, in its order
BENCH_VARIANTS = ("float", "fixed", "fixed-m3")


def bench_docs(root: Path) -> dict[str, dict[str, Any]]:
    """``make stm32-bench-all``'s JSON per build (out/stm32-bench/<build>.json), those that exist."""
    docs = {}
    for v in BENCH_VARIANTS:
        p = root / "stm32-bench" / f"{v}.json"
        if p.exists():
            docs[v] = json.loads(p.read_text(encoding="utf-8"))
    return docs


def tick_cost_table(docs: dict[str, dict[str, Any]]) -> list[str]:
    """The tick's instructions and cycle estimate per build, with the model and the target."""
    out = ["| build | model | TRACKING median: instructions / cycles | worst case: instructions / cycles | "
           "% of 1 ms (cycles) | target | housekeeping max, cycles; with it, the worst tick |",
           "|---|---|---:|---:|---:|---|---:|"]
    for v, d in docs.items():
        tgt = d.get("target_pct")
        target = "none" if tgt is None else (f"< {tgt:g} % = {round(tgt / 100 * d['clock_hz'] * 1e-3)} cycles: "
                                             + ("met" if d.get("met") else "**missed**"))
        hk, total = d.get("housekeeping"), d.get("tick_total_cycles_max")
        hk_text = ("-" if hk is None or total is None else
                   f"{hk['cycles_max']}; {total} = {100 * total / d['clock_hz'] / 1e-3:.2f} %")
        out.append(f"| {v}, {d['clock_hz'] / 1e6:g} MHz | {d['model']} | {d['tracking_insns_median']:.0f} / "
                   f"{d['tracking_cycles_median']:.0f} | {d['worst_insns']} / {d['worst_cycles']} | "
                   f"{d['worst_pct']:.2f} % | {target} | {hk_text} |")
    return out


def tick_cost_section(root: Path) -> list[str]:
    """The control tick on the target: instructions counted in unicorn and the cycle estimate beside them."""
    out = ["## The control tick on the target (`make stm32-bench-all`)", ""]
    docs = bench_docs(root)
    if not docs:
        return [*out, f"Not run yet: `make stm32-bench-all` writes {_rel(root / 'stm32-bench')}/<build>.json.", ""]
    out += [
        "The benchmark image (the board image's core objects) closed over the emulated drives and arm in unicorn, "
        "5 s; every executed instruction counted, and its cycles estimated from the Cortex-M3 / M4 instruction "
        "timings and a model of the flash (wait states, ART accelerator or prefetch buffer): "
        "tools/stm32/cycles.py, docs/ports.md, \"Cycles per tick\". The tick is its control part "
        "(`nsm_app_tick_control`, the TIM2 interrupt: frames, supervision, the controller step, the torque frames); "
        "its housekeeping (`nsm_app_tick_housekeeping`: board protocol, status and telemetry, the next step's "
        "reference, the watchdog) runs after it in PendSV and is counted on its own (last column: its largest, and "
        "the largest control part + housekeeping of one tick). Worst case: the largest rest of a TRACKING control "
        "part plus the largest controller step (closed loop and 2000 worst-case inputs), or a worse tick of any "
        "state; the cycles add 24 of interrupt entry and return. An estimate, not a measurement (the board's "
        "`Tick_Time_Max` is one).", "",
        *tick_cost_table(docs),
    ]
    out += ["", "Where the cycles of a median TRACKING tick go (the instructions' own timings, the operand-dependent "
            "rest of divides and M3 long multiplies, pipeline refills of taken branches, flash wait states of "
            "instruction fetches and of data reads):", "",
            "| build | " + " | ".join(str(k) for k in next(iter(docs.values())).get("tracking_parts", {})) + " |",
            "|---|" + "---:|" * len(next(iter(docs.values())).get("tracking_parts", {}))]
    for v, d in docs.items():
        parts = d.get("tracking_parts", {})
        out.append(f"| {v} | " + " | ".join(f"{c:.0f}" for c in parts.values()) + " |")
    out += ["", "Per function, cycles per TRACKING tick (inlined code counts for its caller; the 8 largest):", ""]
    for v, d in docs.items():
        rows = d.get("profile", [])[:8]
        if rows:
            out.append(f"- {v}: " + ", ".join(f"`{r['function']}` {r['cycles']:.0f} ({r['insns']:.0f} insns)"
                                             for r in rows) + ".")
    if any(d.get("profile_inclusive") for d in docs.values()):
        out += ["", "The same ticks' control part by function with its callees (a shadow call stack), mean / max "
                "cycles (the 10 largest):", ""]
        for v, d in docs.items():
            rows = d.get("profile_inclusive", [])[:10]
            if rows:
                out.append(f"- {v}: " + ", ".join(f"`{r['function']}` {r['cycles_mean']:.0f} / {r['cycles_max']}"
                                                 for r in rows) + ".")
    return [*out, ""]


def faults_section(root: Path) -> list[str]:
    path = root / "faults" / "matrix.md"
    out = ["## Faults (`make faults-matrix`)", ""]
    if not path.exists():
        return [*out, f"Not run yet: `make faults-matrix` writes {_rel(path)}.", ""]
    out += ["Every fault type injected between the firmware and the drives in the lockstep SIL (the 90% scenario, "
            "tuned preset, float build; docs/sil.md has the injector, docs/design.md the reaction table):", ""]
    return [*out, path.read_text(encoding="utf-8").strip(), ""]


def _f(v: Any, nd: int = 1) -> str:
    x = _num(v)
    return "-" if x is None else f"{x:,.{nd}f}"


def _stalls_cell(st: dict[str, Any] | None) -> str:
    """A soak's long plant steps (sim.stall_probe summary): count (worst ms; blocked share; the commonest call)."""
    if not st:
        return "-"
    kept = st.get("kept") or []
    if not st.get("stalls"):
        return "0"
    wall = sum(_num(k.get("wall_ms")) or 0.0 for k in kept)
    blocked = sum(_num(k.get("blocked_ms")) or 0.0 for k in kept)
    where: dict[str, int] = defaultdict(int)
    for k in kept:
        if k.get("stack"):
            where[str(k["stack"][-1]).split(" ")[0]] += 1
    top = max(where, key=lambda w: where[w]) if where else "-"
    share = f"{100.0 * blocked / wall:.0f}%" if wall > 0 else "-"
    return f"{st['stalls']} ({_f(st.get('worst_ms'), 0)} ms; {share}; `{top}`)"


def realtime_section(root: Path) -> list[str]:
    """The real-time soaks (``out/soak-realtime*/soak.json``, host/soak_realtime.py) and the SLCAN flood
    (``out/bench-flood/flood.json``, host/bench_flood.py)."""
    out = ["## Real time (`make soak-realtime`, `make bench-slcan-flood`)", ""]
    soaks = []
    for p in sorted(root.glob("soak-realtime*/soak.json")):
        soaks.append((p, json.loads(p.read_text(encoding="utf-8"))))
    if not soaks:
        out += ["Not run yet: `make soak-realtime SOAK_S=600 LOAD=2` writes out/soak-realtime/soak.json.", ""]
    else:
        out += ["`nsm_linux` on its 1 kHz timer (SCHED_FIFO 80, mlockall) and the Python plant (SCHED_FIFO 40) over "
                "slcan-pty or loopback TCP, beside LOAD busy processes at nice 19 and whatever else the machine ran "
                "(its load average at the start and the end) (host/soak_realtime.py). Jitter: the tick's wake-up "
                "latency. Missed ticks: periods with no tick (wake-up more than one period late); \"tolerated\": "
                "missed ticks nsm_linux counts but does not report to the firmware (`SOAK_TOLERATE`; 0: each one "
                "latches TICK_OVERRUN, as on the board). Tracked: time in TRACKING against the run after TRACKING "
                "was reached. PASS needs tracking for the whole run, no fault, and every complete error window "
                "within the limit.", "",
                "Plant steps > 20 ms: the plant's steps that took longer (sim.stall_probe; `-`: a run without "
                "the probe), the share of their time the thread was blocked (neither on a CPU nor runnable) and "
                "the call they were in; plant CPU: the share of the loop its thread was on a CPU; output dropped: "
                "SLCAN frames the plant's non-blocking writer dropped for a full buffer (host.bus), and the most it "
                "held for a peer that did not take it (B).", "",
                "| run (scenario) | transport | when | s | load: busy / load average | "
                "jitter p50 / p99 / p99.9 / max (us) | missed ticks (tolerated) | loop work max | "
                "plant late ticks / resyncs | plant steps > 20 ms (worst; blocked; in) | plant CPU | "
                "output dropped (backlog) | tracked | fault | worst window RMS | result |",
                "|---|---|---|---:|---|---|---|---:|---|---|---:|---:|---|---|---:|---|"]
        for p, d in soaks:
            fw, pl, tr = d["fw"], d["plant"], d["tracking"]
            j = fw["jitter_us"]
            worst = next((c["value"] for c in d["checks"] if c["name"] == "every_window_tracked_rms_mm"), None)
            need = _num(tr.get("tracked_needed_s"))
            la = d.get("loadavg") or {}
            io = pl.get("io") or {}
            out.append(
                f"| `{_rel(p.parent)}` (`{d['scenario']}`) | {d.get('transport', '-')} | {d['date_utc']} | "
                f"{d['duration_s']:g} | {d['load_processes']} / "
                f"{_f(la.get('start_1min'), 1)} -> {_f(la.get('end_1min'), 1)} | "
                f"{_f(j['p50'])} / {_f(j['p99'])} / {_f(j['p99_9'])} / {_f(j['max'])} | "
                f"{fw['missed_ticks']} of {fw['wakeups']:,} ({d['overruns_tolerated']}) | {_f(fw['work_max_us'])} us | "
                f"{pl['late_ticks']} / {pl['resyncs']} | {_stalls_cell(pl.get('stalls'))} | "
                f"{_f(_num((pl.get('stalls') or {}).get('loop_cpu_share')), 2)} | {io.get('tx_overflow', '-')}"
                f"{'' if not io else ' (' + format(int(io.get('tx_backlog_max_bytes', 0)), ',') + ' B)'} | "
                f"{_f(tr.get('tracked_s'), 1)} s"
                f"{f' of {need:.1f} s' if need is not None else ''} | {tr.get('fault_before_stop')} | "
                f"{_f(worst, 3)} mm | {'PASS' if d['passed'] else 'FAIL'} |")
        out.append("")
        main = next((d for p, d in soaks if p.parent.name == "soak-realtime"), soaks[-1][1])
        ck, mp = main.get("clock", {}), main["plant"]
        out += [f"Tracking error over time, `{main['scenario']}` ({main['variant']}), {main['duration_s']:g} s, "
                f"per {main['window_s']:g} s of plant time (machine: {main['machine']}): the plant's true "
                "Cartesian error at each Board_Telemetry frame against the board's path at the board's own clock "
                "(the frames' count, one per telemetry period of its ticks, with one path start fitted for the "
                "whole run), and the controller's own Delta X. Clock lag: how far the board's clock is behind the "
                "plant's at the window's end (its missed ticks minus the plant's skipped ticks: neither moves the "
                "error); lost: telemetry frames the board did not send or its transport dropped, found on the "
                "path and checked against the board's own counts.", "",
                "| window | tracked | RMS | max | controller's RMS | clock lag | lost frames |",
                "|---|---:|---:|---:|---:|---:|---:|"]
        for w in main["windows"]:
            out.append(f"| {w['t0_s']:g} - {w['t1_s']:g} s | {100.0 * w['tracked']:.0f}% | "
                       f"{_f(w['rms_mm'], 3)} mm | {_f(w['max_mm'], 2)} mm | {_f(w.get('fw_rms_mm'), 3)} mm | "
                       f"{_f(w.get('clock_lag_ms'), 0)} ms | "
                       f"{'-' if w.get('lost_frames') is None else w['lost_frames']} |")
        out.append("")
        if ck:
            out += [f"Whole run: true RMS {_f(ck.get('rms_mm'), 3)} mm, controller's {_f(ck.get('fw_rms_mm'), 3)} mm; "
                    f"drift: the board's clock ended {_f(ck.get('clock_lag_ms'), 0)} ms behind the plant's "
                    f"({main['fw']['missed_ticks']} missed ticks, {mp.get('skipped_ticks', '-')} ticks the plant "
                    f"skipped in {mp['resyncs']} resyncs); telemetry frames lost {ck.get('lost_frames', '-')} "
                    f"(board tx dropped {ck.get('fw_tx_dropped', '-')}, deferred {ck.get('fw_tx_deferred', '-')}); "
                    f"plant lateness p99 {_f(mp.get('p99_lateness_us'), 0)} us, max "
                    f"{_f(mp.get('max_lateness_us'), 0)} us; Python's garbage collector "
                    f"{'off' if mp.get('gc_off') else 'on'} during the loop.", ""]
    fp = root / "bench-flood" / "flood.json"
    if not fp.exists():
        return [*out, "SLCAN flood: not run yet (`make bench-slcan-flood` writes out/bench-flood/flood.json).", ""]
    fd = json.loads(fp.read_text(encoding="utf-8"))
    runs = fd["runs"]
    out += [f"SLCAN flood of `nsm_linux` over loopback TCP, {fd['seconds']:g} s per run, {fd['date_utc']} "
            f"({fd['machine']}): a quiet host against one writing SLCAN frames as fast as the socket takes them. "
            "The tick takes at most its budget of frames; the parsing is in the transport's I/O thread; what "
            "the buffers cannot hold is lost and counted (overflow).", "",
            "| | " + " | ".join(runs) + " |", "|---|" + "---:|" * len(runs)]
    for k in next(iter(runs.values())):
        cells = []
        for r in runs.values():
            v = r[k]
            cells.append(_f(v, 1) if isinstance(v, float) else f"{v:,}" if isinstance(v, int) else str(v or "-"))
        out.append(f"| {k} | " + " | ".join(cells) + " |")
    return [*out, ""]


def trace_tools_section(root: Path) -> list[str]:
    """``make bench-trace``: nsm-analyze / nsm-plot on a big candump trace, this tree and any other checkout
    timed with ``--src`` (out/bench/trace-tools*.json)."""
    out = ["## Big traces (`make bench-trace`)", ""]
    files = sorted((root / "bench").glob("trace-tools*.json"), key=lambda p: (p.name != "trace-tools.json", p.name))
    if not files:
        return [*out, "Not run yet: `make bench-trace` writes out/bench/trace-tools.json.", ""]
    docs = [json.loads(p.read_text(encoding="utf-8")) for p in files]
    t = docs[0]["trace"]
    out += [f"`nsm-analyze TRACE --json` and `nsm-plot TRACE` on a {t['bytes'] / 1e6:.0f} MB candump trace "
            f"({t['frames']:,} frames, {t['seconds']:.0f} s: {t['seed']} repeated {t['copies']} times); wall "
            "time, CPU time (user + system; a loaded machine stretches the wall time most) and peak memory "
            "(maximum resident set size) from `/usr/bin/time -v`. Other checkouts: "
            "`make bench-trace BENCH_TRACE_ARGS='--src DIR --label NAME'`.", "",
            "| tools of | command | wall time | CPU time | peak memory | machine (1-min load) | date |",
            "|---|---|---:|---:|---:|---|---|"]
    for d in docs:
        for k, name in (("analyze", "nsm-analyze"), ("plot", "nsm-plot")):
            r = d["results"][k]
            mem = f"{r['max_rss_mb']:.0f} MB" if r.get("max_rss_mb") is not None else "-"
            cpu = f"{r['cpu_s']:.1f} s" if r.get("cpu_s") is not None else "-"
            out.append(f"| {d['label']} | {name} | {r['wall_s']:.1f} s | {cpu} | {mem} | {d['machine']} "
                       f"({d['load_avg_1min']:g}) | {d['date']} |")
    out.append("")
    return out


def pil_rows(root: Path) -> tuple[dict[str, Any], list[Comparison]] | None:
    """``make pil-compare``'s out/pil/compare.json and its rows (None: not run)."""
    path = root / "pil" / "compare.json"
    if not path.exists():
        return None
    doc = json.loads(path.read_text(encoding="utf-8"))
    names = {f.name for f in fields(Comparison)}
    return doc, [Comparison(**{k: v for k, v in r.items() if k in names}) for r in doc["rows"]]


def configuration_text(doc: dict[str, Any], rows: list[Comparison]) -> str:
    """How the firmware of a comparison was configured (over the link; older runs: the image's defaults)."""
    if rows and rows[0].config:
        sets = [r for r in rows[0].config if r.startswith("set ")]
        return ("Both boards configured from the scenario over their link, as on a bench (nsm-board's requests, "
                f"one a tick before the plant starts: version, stop, defaults, {len(sets)} parameters: "
                + ", ".join(r.split(" -> ")[0].removeprefix("set ") for r in sets) + ", start).")
    return "Firmware at the image's defaults (" + ", ".join(doc.get("overrides", [])) + ")."


def dtau_note(c: Comparison) -> str:
    """The largest torque difference of a comparison row, and where it comes from (docs/pil.md)."""
    if c.variant == "fixed":
        return (f"fixed: {'every torque frame bit-identical' if c.bit_identical else 'torque frames DIFFER'}"
                f" (integer Q15.16 / Q31.32 arithmetic: any difference is a portability defect); "
                f"largest |dtau| {c.max_dtau_Nm:.3g} N m.")
    if c.max_dtau_Nm == 0.0:
        return ("float: largest |dtau| 0 N m: on this run the image's torques equal the SIL's bit for bit. No "
                "compiler contracts a*b+c into an FMA (`-std=c11`: `-ffp-contract=off`), both compute IEEE single "
                "precision (SSE, FPv4-SP), so libm (newlib vs glibc `sinf`/`cosf`/`sqrtf`/`expf`, last-ulp "
                "rounding) is the one source of a difference, and here it gave none.")
    return (f"float: largest |dtau| {c.max_dtau_Nm:.3g} N m at tick {c.max_dtau_tick} ({c.max_dtau_rel:.2g} of "
            f"that torque), first differing frame at tick {c.first_diff_tick}: no FMA contraction under "
            "`-std=c11` and IEEE single on both, so it starts in libm's last-ulp rounding (newlib vs glibc) and "
            f"the closed loop carries it on; RMS difference {100 * (c.rms_rel_diff or 0.0):.3f}%.")


def pil_section(root: Path) -> list[str]:
    """SIL vs PIL (``make pil-compare``: out/pil/compare.json) and the PIL fault cases (``make pil-faults``)."""
    out = ["## SIL vs PIL: the ARM image in QEMU (`make pil-compare`, `make pil-faults`)", ""]
    got = pil_rows(root)
    if got is None:
        out += [f"Not run yet: `make pil-compare` writes {_rel(root / 'pil' / 'compare.json')}.", ""]
    else:
        doc, rows = got
        out += [f"`{doc['command']}` (QEMU {doc.get('qemu', '?')}, `-M netduinoplus2 -icount shift=0,sleep=off`): "
                "the same scenario in the SIL library (x86-64, gcc, glibc) and on the STM32F405 PIL image "
                "(arm-none-eabi-gcc, newlib; float: Cortex-M4F FPU, fixed: soft float, integer Q15.16), one clock "
                "frame per tick (docs/pil.md). " + configuration_text(doc, rows) + " "
                "Torque frames compared byte for byte per tick; |dtau| from their float32 values; RMS over t >= "
                "window of tracking with the SIL's per-tick state for both (the image's Board_Status comes every "
                "10 ticks).", "", *compare_markdown(rows), ""]
        out += [f"- {dtau_note(c)}" for c in rows]
        out += [f"- {c.variant}: the image's Board_Status reported TRACKING {c.pil_status_lag_ticks} ticks after the "
                f"SIL's state; wall time SIL {c.wall_sil_s:.1f} s, PIL {c.wall_pil_s:.1f} s." for c in rows]
        out.append("")
    fpath = root / "pil" / "faults.json"
    if not fpath.exists():
        return [*out, f"Fault cases not run yet: `make pil-faults` writes {_rel(fpath)}.", ""]
    fdoc, frows = fault_rows(fpath)
    clear = ("the operator's clear 50 ms after the fault window as a CLEAR_FAULTS request over the link"
             if fdoc.get("clear") else "the operator's clear left out")
    out += [f"Fault cases of the matrix on the image (`{fdoc['command']}`; {clear}). The image's tick: the largest "
            "Tick_Time_Max and Tick_Overruns of its Board_Status, the RX drops of its last USART1 status line:", "",
            *faults_markdown(frows), ""]
    lpath = root / "pil" / "link-flood.json"
    if not lpath.exists():
        return [*out, f"The link flood not run yet: `make pil-link-flood` writes {_rel(lpath)}.", ""]
    ldoc, lrows = fault_rows(lpath)
    link = ldoc.get("link_bytes_per_tick") or 92
    return [*out, f"A flood of the link itself (`{ldoc['command']}`): each tick the host writes "
            f"{lrows[0].pil.get('image', {}).get('flood_link_bytes_per_tick', '?')} bytes of SLCAN lines of a foreign "
            f"id, {_ratio(lrows, link)} the {link} bytes a 921600-baud USART carries in 1 ms. The image takes the "
            "lines in `board_can_tick_begin` while its time base is stopped (docs/pil.md, \"Exact time\"), so they "
            "cannot overrun its tick on the PIL by construction, and this figure does not include their parsing; its "
            "driver drops the foreign ids as the bxCAN's filters do. The SIL library has no acceptance filter: "
            "there the flood's frames take the RX budget ahead of the drives' and the Board_Request (a later "
            "fault tick is a SIL artefact, not the image's):", "", *faults_markdown(lrows), ""]


def fault_rows(path: Path) -> tuple[dict[str, Any], list[FaultRow]]:
    """``make pil-faults``' (or ``make pil-link-flood``'s) JSON and its rows."""
    doc = json.loads(path.read_text(encoding="utf-8"))
    names = {f.name for f in fields(FaultRow)}
    return doc, [FaultRow(**{k: v for k, v in r.items() if k in names}) for r in doc["rows"]]


def _ratio(rows: list[FaultRow], link: int) -> str:
    b = rows[0].pil.get("image", {}).get("flood_link_bytes_per_tick") if rows else None
    return f"{b / link:.1f}x" if b else "?"


def readme_pil_block(root: Path) -> list[str]:
    """The README's block of the ARM image's figures: SIL vs PIL and the tick's cycle estimate."""
    lines = [PIL_BEGIN, "", "Generated by `make results` from [docs/results.md](docs/results.md) (do not edit here).",
             ""]
    got = pil_rows(root)
    if got is None:
        lines += ["SIL vs PIL: not run yet (`make pil-compare results`).", ""]
    else:
        doc, rows = got
        lines += [f"SIL vs PIL, per tick (`{doc['command']}`, QEMU {doc.get('qemu', '?')}): "
                  + configuration_text(doc, rows), "", *compare_markdown(rows), ""]
        lines += [f"- {dtau_note(c)}" for c in rows]
        lines.append("")
    fpath = root / "pil" / "faults.json"
    if fpath.exists():
        fdoc, frows = fault_rows(fpath)
        same = [r for r in frows if r.same and r.pil["code"] == r.expect]
        lines += [f"Fault cases on the image (`{fdoc['command']}`): {len(same)} of {len(frows)} with the SIL's "
                  "outcome (fault code, fault tick, zero torque, drives applying 0, the drives' states, the board's "
                  "states through the recovery):", "",
                  "| case | build | expected | SIL / PIL: code, fault tick, zero torque from, drives apply 0 from (ms) "
                  "| image: tick max (us), overruns | same |", "|---|---|---|---|---|---|"]
        for r in frows:
            im = r.pil.get("image", {})
            tick = f"{im.get('status_tick_max_us', 0):g}, {im.get('status_overruns', '-')}" if im else "-"
            lines.append(f"| {r.case} | {r.variant} | {r.expect} | {_outcome_cell(r.sil)} / {_outcome_cell(r.pil)} "
                         f"| {tick} | {'yes' if r in same else 'NO'} |")
        lines.append("")
    docs = bench_docs(root)
    if not docs:
        lines += ["The control tick's cycle estimate: no `make stm32-bench-all` JSON under the runs' folder; "
                  "`make stm32-bench-all results` puts its table (instructions, cycles and their model, per build) "
                  "here and on the results page (\"The control tick on the target\").", ""]
    else:
        lines += ["The control tick on the target (`make stm32-bench-all`): instructions counted in unicorn, cycles "
                  "estimated from the Cortex-M3 / M4 instruction timings and the flash model of each part "
                  "(tools/stm32/cycles.py; docs/ports.md, \"Cycles per tick\"): an estimate, not a measurement.", "",
                  *tick_cost_table(docs), ""]
    return [*lines, PIL_END]


def _outcome_cell(d: dict[str, Any]) -> str:
    def n(v: Any) -> str:
        return "-" if v is None else f"{v:.0f}"

    return f"{d['code']}, {n(d['detect_ms'])}, {n(d['zero_ms'])}, {n(d['applied_off_ms'])}"


def replace_block(text: str, begin: str, end: str, block: list[str]) -> str | None:
    """text with the lines between begin and end replaced by block (None: no such block)."""
    if begin not in text or end not in text:
        return None
    head, rest = text.split(begin, 1)
    _, tail = rest.split(end, 1)
    return head + "\n".join(block) + tail


def figures_section(root: Path) -> list[str]:
    """``make figures``: the cheap measurements (analytic model, coverage, fuzzing, sizes, stack, host step cost,
    plant check, real time), each as its command printed it (out/figures/<name>.txt and .json)."""
    out = ["## Measured by command (`make figures`)", "",
           "Each block is what its command printed, kept verbatim by `make figures` (`python -m host.figures "
           "--only NAME` reruns one), with the commit, the date and the machine's 1-min load around the run.", ""]
    for fig in FIGURES:
        meta_p, text_p = root / "figures" / f"{fig.name}.json", root / "figures" / f"{fig.name}.txt"
        out += [f"### {fig.title}", "", f"{fig.about[0].upper()}{fig.about[1:]}.", ""]
        if not (meta_p.exists() and text_p.exists()):
            out += [f"Not measured yet: `python -m host.figures --only {fig.name}`.", ""]
            continue
        m = json.loads(meta_p.read_text(encoding="utf-8"))
        status = "exit 0" if m["exit_code"] == 0 else f"**FAILED, exit {m['exit_code']}**"
        out += [f"`{m['command']}`: {status}, {m['seconds']:.0f} s, load {m['load_before']:g} -> {m['load_after']:g}, "
                f"commit {m['commit']}, {m['date']}.", "", "```text",
                *text_p.read_text(encoding="utf-8", errors="replace").rstrip("\n").splitlines(), "```", ""]
    return out


def readme_block(env: dict[str, Any], mc: dict[str, Any], mp: dict[str, Any] | None = None,
                 sil: dict[str, Any] | None = None, env_table: list[str] | None = None) -> list[str]:
    lines = [BEGIN, "", "Generated by `make results` from [docs/results.md](docs/results.md) (do not edit here).", ""]
    rms = (sil or {}).get("rms", {})
    pair = [(n, rms.get((n, "float")), rms.get((n, "fixed"))) for n in ("tuned-90-minus", "tuned-90-plus")]
    if all(f is not None and x is not None for _n, f, x in pair):
        lines.append("- The paper's 90% experiment (`make sil`), tuned NSMC, RMS float / fixed: "
                     + ", ".join(f"{n} {f:.3f} / {x:.3f} mm" for n, f, x in pair) + ".")
    for p in ("envelope", "tuned"):
        if p in env:
            e = env[p]
            lines.append(f"- Envelope, preset `{p}`: {e['met']} of {e['cells']} cells meet every target, "
                         f"{e['faults']} end in a fault, {e['silent']} limit cycles without a fault.")
    if mc:
        lines.append(f"- Monte Carlo, envelope preset: {mc['met']} of {mc['cells']} runs meet every target; "
                     f"{mc['limit_cycles']} silent limit cycles, {mc['faults']} faults"
                     + (f" ({mc['refused']} of them GRAVITY_LIMIT refusals before moving)" if mc.get("refused") else "")
                     + ".")
    if mp:
        lines.append(f"- Map (k 0.1-1.9 x payload 0-2 kg): under {MAP_MM} mm in "
                     + ", ".join(f"{h['under']} of {h['cells']} cells for {_LAW_LABELS.get(law, law)}"
                                 + (f" ({h['not_plain']} of them chatter or grow)" if h.get("not_plain") else "")
                                 for law, h in mp.items()) + " (docs/results.md, the map).")
    if len(lines) == 4:
        lines.append("- No runs yet: `make envelope montecarlo results`.")
    if env_table:
        lines += ["", "The envelope, every cell (`make envelope`; the page explains the columns and gives each "
                  "cell's replay line):", "", *env_table]
    return [*lines, "", END]


def machine() -> str:
    return f"{platform.machine()}, {platform.system()} {platform.release()}, CPython {platform.python_version()}"


def main(argv: list[str] | None = None) -> int:
    ap = A.Parser(prog=PROG, description="Write the generated results page from out/.")
    ap.add_argument("--out", type=A.out_file, default=str(REPO / "docs" / "results.md"),
                    help="the page (default docs/results.md)")
    ap.add_argument("--readme", default=str(REPO / "README.md"), help="README whose results block to rewrite "
                    "('' : none)")
    ap.add_argument("--root", default=str(REPO / "out"), help="where the runs wrote their outputs (default out/)")
    a = ap.parse_args(argv)
    root = Path(a.root)
    if not root.is_dir():
        print(f"{PROG}: error: --root {root}: no such folder (run make envelope / montecarlo / sil first)",
              file=sys.stderr)
        return 2
    env_lines, env = envelope_section(root)
    mc_lines, mc = montecarlo_section(root)
    sil_lines, sil = sil_section(root)
    paper_lines, _paper = sil_section(root, "paper")
    map_lines, mp = map_section(root)
    page = ["# Results (generated)", "",
            f"Written by `make results` on {time.strftime('%Y-%m-%d')} from the runs under out/ "
            f"(machine of the runs: {machine()}, 2 cores). Every figure below comes from a command named in its "
            "section; rerun it and then `make results` to refresh the page.", "",
            *env_lines, *mc_lines, *map_lines, *sil_lines, *paper_lines, *faults_section(root), *realtime_section(root),
            *speed_section(root), *pil_section(root), *tick_cost_section(root),
            *trace_tools_section(root), *figures_section(root)]
    out = Path(a.out)
    tmp = out.with_suffix(".md.tmp")
    tmp.write_text("\n".join(page) + "\n", encoding="utf-8")
    tmp.replace(out)
    print(f"{PROG}: wrote {out}")
    if a.readme:
        rp = Path(a.readme)
        text = rp.read_text(encoding="utf-8")
        env_table = [ln for ln in env_lines if ln.startswith("|")]
        blocks = ((BEGIN, END, readme_block(env, mc, mp, sil, env_table)), (PIL_BEGIN, PIL_END, readme_pil_block(root)))
        for begin, end, block in blocks:
            new = replace_block(text, begin, end, block)
            if new is None:
                print(f"{PROG}: {rp} has no {begin} ... {end} block: left as it is", file=sys.stderr)
            else:
                text = new
                print(f"{PROG}: rewrote the {begin} block of {rp}")
        rp.write_text(text, encoding="utf-8")
    return 0


if __name__ == "__main__":
    sys.exit(main())
