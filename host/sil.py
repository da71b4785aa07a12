"""Command line of the software-in-the-loop: ``build/venv/bin/python -m host.sil`` (``nsm-sil``).

Commands::

    run SCENARIO [--variant float|fixed] [--set k=v ...] [--out DIR] [--no-plots] [--no-trace] [--seed N]
    compare [SET] [--scenarios a,b,...] [--variant float|fixed|both] [--set k=v ...] [--no-plots] [--out DIR]
    list
    params [--variant float|fixed]
    realtime SCENARIO [--transport slcan-pty|vcan] [--duration S] [--variant ...] [--set k=v ...] [--out DIR]
             [--allow-timing-faults] [--rt-prio N] [--rms-limit MM] [--no-plots]
    faults matrix [--variant float|fixed] [--scenario NAME] [--cases a,b] [--all] [--quiet]
    faults types
    sweep [SCENARIO] [--spec FILE] ...   (host/sweep.py: ``nsm-sil sweep --help``)

A scenario with ``[[faults]]`` runs with the fault injector (host/fault_inject.py) and writes the same
outputs plus the fault outcome (host/runs.py). ``nsm-faults`` is an alias of ``nsm-sil faults``
(``nsm-faults run`` = ``nsm-sil run``). ``compare`` runs a named list of scenarios (:data:`COMPARE_SETS`:
``90``, the default, = ``make sil``; ``paper``: the paper's two experiments) or ``--scenarios``.

Exit status: 0 all thresholds passed, 1 a threshold failed, 2 a usage, scenario or library error.
See docs/sil.md.
"""

from __future__ import annotations

import argparse
import math
import sys
from collections.abc import Sequence
from pathlib import Path
from typing import Any

from host import cli_args as A
from host import fault_matrix as FM
from host import plots as PL
from host import realtime as RT
from host import scenario as S
from host import sweep as SW
from host.fault_spec import FaultSpecError
from host.lockstep import OUT_ROOT
from host.progress import Progress
from host.runs import RunReport, run_scenario
from host.sil_lib import SilLib, SilLibraryError
from host.vocab import LAWS, PRESETS

#: The comparison of ``compare`` (the main job, ``make sil``): the paper's 90% experiment (5 cm off
#: the path) under the tuned preset with NSMC and each baseline, and the paper's own Table 2 gains,
#: in both directions of the uncertainty.
COMPARE: tuple[tuple[str, str], ...] = (
    ("NSMC tuned", "tuned-90-minus"),
    ("adaptive (Thm 1) tuned", "tuned-90-minus-adaptive"),
    ("PD tuned", "tuned-90-minus-pd"),
    ("JT-PD tuned", "tuned-90-minus-jtpd"),
    ("NSMC paper Table 2 B", "paper-90-B"),
    ("NSMC tuned", "tuned-90-plus"),
    ("adaptive (Thm 1) tuned", "tuned-90-plus-adaptive"),
    ("PD tuned", "tuned-90-plus-pd"),
    ("JT-PD tuned", "tuned-90-plus-jtpd"),
    ("NSMC paper Table 2 B", "paper-90-B-plus"),
)
#: The paper's two experiments as published (Fig. 3-4: gain set A, 75%, on the path; Fig. 5-7: set B,
#: 90%, 5 cm off), NSMC and each baseline law with the same gain set, and the tuned NSMC in each.
PAPER: tuple[tuple[str, str], ...] = (
    ("NSMC paper Table 2 A", "paper-75-A"),
    ("adaptive (Thm 1) A", "paper-75-A-adaptive"),
    ("PD A", "paper-75-A-pd"),
    ("JT-PD", "paper-75-A-jtpd"),
    ("NSMC tuned", "tuned-75"),
    ("NSMC paper Table 2 B", "paper-90-B"),
    ("adaptive (Thm 1) B", "paper-90-B-adaptive"),
    ("PD B", "paper-90-B-pd"),
    ("JT-PD", "paper-90-B-jtpd"),
    ("NSMC tuned", "tuned-90-minus"),
)
#: Named lists of ``(label, scenario)`` for ``compare SET``.
COMPARE_SETS: dict[str, tuple[tuple[str, str], ...]] = {"90": COMPARE, "paper": PAPER}
_LAW_LABELS = {LAWS["nsmc"]: "NSMC", LAWS["adaptive"]: "adaptive (Thm 1)", LAWS["pd"]: "PD", LAWS["jt_pd"]: "JT-PD"}
_PRESET_NAMES = {v: k for k, v in PRESETS.items()}


class CliError(Exception):
    """A user-facing error: printed without a traceback, exit status 2."""


def _lib(variant: str) -> SilLib:
    try:
        return SilLib(variant)
    except SilLibraryError as e:
        raise CliError(str(e)) from e


def _load(name: str, overrides: Sequence[str], lib: SilLib | None) -> S.Scenario:
    try:
        return S.load(name, overrides, firmware_names=lib.param_names() if lib else None)
    except S.ScenarioError as e:
        raise CliError(str(e)) from e


def run_any(scn: S.Scenario, variant: str, **kw: Any) -> RunReport:
    """One lockstep run with outputs (:func:`host.runs.run_scenario`; with ``[[faults]]`` the same
    outputs plus the fault outcome)."""
    return run_scenario(scn, variant, **kw)


def _label(scn: S.Scenario) -> str:
    """A table label from the scenario's law and preset (for ``compare --scenarios``)."""
    law = _LAW_LABELS.get(int(scn.firmware.get("law", LAWS["nsmc"])), "?")
    preset = _PRESET_NAMES.get(int(scn.firmware.get("preset", PRESETS["tuned"])), "?")
    return f"{law} {preset}" + (" + faults" if scn.faults else "")


def _fault_line(m: dict[str, Any]) -> str | None:
    """One line of the fault outcome (``metrics["fault"]``), or None for a run without faults."""
    f = m.get("fault")
    if f is None:
        return None
    if f["recovered"] is None:
        rec = "kept TRACKING" if f["kept_tracking"] else "no clear: " + " > ".join(f["states"])
    else:
        rec = (
            f"recovered ({_fmt(f['retrack_ms'], 0)} ms from the clear to TRACKING)"
            if f["recovered"]
            else "NOT recovered: " + " > ".join(f["states"])
        )
    line = (
        f"  fault outcome: reported {f['code']}, zero torque commanded from {_fmt(f['zero_torque_from_ms'], 0)} ms "
        f"after t = {f['onset_s']:g} s, NaN/Inf torques {f['nonfinite_torques']}, {rec}"
    )
    a = m.get("after_recovery")
    if a is not None:
        line += (
            f"\n  after the recovery: RMS t>={m.get('window_s', 1.0):g}s {_fmt(a['rms_window_mm'])} mm, "
            f"whole segment {_fmt(a['rms_track_mm'])} mm over {_fmt(a['tracking_s'], 2)} s"
        )
    return line


def _fmt(v: Any, nd: int = 3) -> str:
    if v is None:
        return "-"
    if isinstance(v, list | tuple):
        return "/".join(_fmt(x, nd) for x in v)
    if isinstance(v, float):
        if not math.isfinite(v):
            return str(v)
        if v != 0 and (abs(v) >= 10 ** (6 - nd) or abs(v) < 10 ** (-nd)):
            return f"{v:.{nd - 1}g}" if abs(v) < 1 else f"{v:.0f}"
        return f"{v:.{nd}f}"
    return str(v)


def _one_line(name: str, rep: Any) -> str:
    m = rep.metrics
    return (
        f"{name}: {m['final_state']}"
        f"{'' if m['final_fault'] == 'NONE' else ' ' + m['final_fault']}, "
        f"RMS t>={m.get('window_s', 1.0):g}s {_fmt(m['rms_window_mm'])} mm, max {_fmt(m['max_window_mm'])} mm, "
        f"t<1mm {_fmt(m['settle_1mm_s'])} s, peak {_fmt(m['peak_torque_Nm'], 1)} N m, "
        f"TV/s {_fmt(m['tv_per_s_Nm_s'], 1)} (perfect {_fmt(m['tv_perfect_per_s_Nm_s'], 2)}) N m/s, "
        f"{rep.result.speed_ratio:.1f}x real time"
    )


def _default_out(scn: S.Scenario, variant: str) -> Path:
    """``out/<scenario>[-fixed]``, checked as ``--out`` would be (a file there is an error before the run)."""
    p = OUT_ROOT / (scn.name if variant == "float" else f"{scn.name}-{variant}")
    try:
        return A.out_dir(str(p))
    except argparse.ArgumentTypeError as e:
        raise CliError(f"the default output folder: {e}; give --out DIR") from e


def cmd_run(a: argparse.Namespace) -> int:
    lib = _lib(a.variant)
    scn = _load(a.scenario, a.set, lib)
    prog = Progress(f"{scn.name} ({a.variant})")
    try:
        rep = run_any(
            scn,
            a.variant,
            out_dir=a.out if a.out is not None else _default_out(scn, a.variant),
            plots=not a.no_plots,
            trace=not a.no_trace,
            progress=prog,
            lib=lib,
            seed=a.seed,
        )
    except SilLibraryError as e:
        raise CliError(f"{scn.source}: {e}") from e
    print(_one_line(f"{scn.name} ({rep.result.variant})", rep))
    fl = _fault_line(rep.metrics)
    if fl:
        print(fl)
    for c in rep.checks:
        print(f"  {'ok  ' if c['ok'] else 'FAIL'} {c['name']}: {_fmt(c['value'])} (limit {_fmt(c['limit'])})")
    print(f"outputs in {rep.out_dir}/:")
    for f in rep.files:
        print(f"  {f}")
    print("PASS" if rep.passed else "FAIL")
    return 0 if rep.passed else 1


def cmd_compare(a: argparse.Namespace) -> int:
    variants = ("float", "fixed") if a.variant == "both" else (a.variant,)
    if a.scenarios and a.set_name:
        raise CliError(f"give either a SET ({a.set_name}) or --scenarios, not both")
    if a.scenarios:
        names = a.scenarios
        entries: list[tuple[str | None, str]] = [(None, n) for n in names]
        title = f"compare: {', '.join(names)}"
    else:
        set_name = a.set_name or "90"
        entries = list(COMPARE_SETS[set_name])
        title = f"compare {set_name}: {len(entries)} scenarios"
    libs = {v: _lib(v) for v in variants}
    # every scenario checked before the first run
    scns = {v: [(label, _load(name, a.set, libs[v])) for label, name in entries] for v in variants}
    root = a.out if a.out is not None else OUT_ROOT
    for v in variants:  # every output folder checked before the first run too
        for _, scn in scns[v]:
            try:
                A.out_dir(str(root / (scn.name if v == "float" else f"{scn.name}-{v}")))
            except argparse.ArgumentTypeError as e:
                raise CliError(f"output folder: {e}") from e
    rows = []
    ok = True
    for v in variants:
        lib = libs[v]
        for label, scn in scns[v]:
            name = scn.name
            out = root / (name if v == "float" else f"{name}-{v}")
            rep = run_any(
                scn, v, out_dir=out, plots=not a.no_plots, progress=Progress(f"{name} ({v})"), lib=lib
            )
            ok = ok and rep.passed
            rows.append((label or _label(scn), scn, v, rep))
            print(_one_line(f"  {name} ({v})", rep), file=sys.stderr)
    hdr = (
        "controller",
        "scenario",
        "var",
        "est",
        "RMS>=1s mm",
        "max mm",
        "t<1mm s",
        "peak tau Nm",
        "TV/s Nm/s",
        "TV/TVmin",
        "pass",
    )
    table = []
    for label, scn, v, rep in rows:
        m = rep.metrics
        state = (
            "" if m["final_state"] in ("TRACKING", "STOPPED") else f" ({m['final_state']} {m['final_fault']})"
        )
        f = m.get("fault")
        if f is not None:
            state += f" (fault {f['code']}{', recovered' if f['recovered'] else ''})"
        table.append(
            (
                label,
                scn.name,
                v,
                f"{scn.est_scale:g}",
                _fmt(m["rms_window_mm"]),
                _fmt(m["max_window_mm"]),
                _fmt(m["settle_1mm_s"]),
                _fmt(m["peak_torque_Nm"], 1),
                _fmt(m["tv_per_s_Nm_s"], 0),
                _fmt(m["tv_ratio"], 0),
                ("yes" if rep.passed else "NO") + state,
            )
        )
    print(title)
    widths = [max(len(r[i]) for r in [hdr, *table]) for i in range(len(hdr))]
    line = "  ".join(h.ljust(w) for h, w in zip(hdr, widths, strict=True))
    print(line)
    print("-" * len(line))
    for r in table:
        print("  ".join(c.ljust(w) for c, w in zip(r, widths, strict=True)))
    if rows:
        m0 = rows[0][3].metrics
        print(
            f"TV/TVmin: torque total variation per second over the perfect tracker's "
            f"({_fmt(m0['tv_perfect_per_s_Nm_s'], 2)} N m/s), per joint; metrics: host/metrics.py"
        )
    print(f"outputs (trace.log, metrics.json{'' if a.no_plots else ', *.png'}):")
    for *_, rep in rows:
        print(f"  {rep.out_dir}/")
    print("PASS" if ok else "FAIL: some scenario missed its thresholds (see the pass column)")
    return 0 if ok else 1


def cmd_list(a: argparse.Namespace) -> int:
    names = S.scenario_names()
    if not names:
        print(f"no scenarios in {S.SCENARIO_DIR}")
        return 0
    w = max(len(n) for n in names)
    for n in names:
        try:
            scn = S.load(n)
            print(f"{n.ljust(w)}  {scn.description}")
        except S.ScenarioError as e:
            print(f"{n.ljust(w)}  INVALID: {e}")
    return 0


def cmd_params(a: argparse.Namespace) -> int:
    lib = _lib(a.variant)
    lib.params_reset()
    helps = lib.param_help()
    for name in lib.param_names():
        print(f"{name} = {lib.param_get(name):g}  # {helps.get(name, '')}")
    return 0


def cmd_realtime(a: argparse.Namespace) -> int:
    scn = _load(a.scenario, a.set, None)
    if a.out is None:  # the default folder, checked as --out would be
        try:
            A.out_dir(str(OUT_ROOT / f"{scn.name}-realtime{'' if a.variant == 'float' else '-' + a.variant}"))
        except argparse.ArgumentTypeError as e:
            raise CliError(f"the default output folder: {e}; give --out DIR") from e
    try:
        rep = RT.run_realtime(
            scn,
            variant=a.variant,
            transport=a.transport,
            duration_s=a.duration,
            out_dir=a.out,
            exe=None if a.exe is None else str(a.exe),
            allow_timing_faults=a.allow_timing_faults,
            rt_prio=a.rt_prio,
            rms_limit_mm=a.rms_limit,
            plot=None if a.no_plots else PL.plot_run,
            min_tracked_s=a.min_tracked,
            overruns_tolerated=a.overruns_tolerated,
        )
    except RT.RealtimeError as e:
        raise CliError(str(e)) from e
    print(RT.format_report(rep))
    return 0 if rep.passed else 1


def build_parser() -> argparse.ArgumentParser:
    ap = A.Parser(
        prog="nsm-sil", description="Software-in-the-loop runs of the NSMC arm firmware (docs/sil.md)."
    )
    sub = ap.add_subparsers(dest="cmd", required=True)

    def common(p: argparse.ArgumentParser, both: bool = False) -> None:
        p.add_argument(
            "--variant",
            choices=("float", "fixed", "both") if both else ("float", "fixed"),
            default="float",
            help="firmware build (default float)",
        )
        p.add_argument(
            "--set",
            action="append",
            default=[],
            metavar="KEY=VALUE",
            help="override a scenario key, e.g. firmware.kd1=300, drive.cpr=1048576 (repeatable)",
        )

    p = sub.add_parser("run", help="run one scenario in lockstep; outputs into out/<scenario>/")
    p.add_argument("scenario", help="scenario name (see `list`) or path to a .toml file")
    common(p)
    p.add_argument("--out", type=A.out_dir, help="output folder (default out/<scenario>[-fixed])")
    p.add_argument("--no-plots", action="store_true", help="skip the PNG plots")
    p.add_argument("--no-trace", action="store_true", help="skip the CAN trace (and the S_x plot)")
    p.add_argument(
        "--seed", type=A.int_range(0, 2**63 - 1), default=0,
                                   help="with [[faults]]: base seed of the specs without one (default 0)"
    )
    p.set_defaults(func=cmd_run)

    p = sub.add_parser(
        "compare",
        help="a table of several scenarios: the 90%% experiment (default), the paper's two (paper), or a list",
    )
    p.add_argument(
        "set_name",
        nargs="?",
        choices=tuple(COMPARE_SETS),
        metavar="SET",
        help="90 (default, make sil): tuned NSMC vs the baselines vs the paper's gains at 90%%, both "
        "directions; paper: the paper's 75%% (set A) and 90%% (set B) experiments with each law",
    )
    p.add_argument("--scenarios", type=A.csv_list, help="instead of a SET: scenario names separated by commas")
    common(p, both=True)
    p.add_argument("--out", type=A.out_dir, help="output root (default out/)")
    p.add_argument("--no-plots", action="store_true", help="skip the PNG plots")
    p.set_defaults(func=cmd_compare)

    p = sub.add_parser("list", help="list the scenarios")
    p.set_defaults(func=cmd_list)

    p = sub.add_parser(
        "params", help="list the firmware parameters (keys for [firmware] and --set firmware.KEY)"
    )
    p.add_argument("--variant", choices=("float", "fixed"), default="float")
    p.set_defaults(func=cmd_params)

    p = sub.add_parser(
        "realtime", help="two processes in real time: nsm_linux + the plant over slcan-pty or vcan"
    )
    p.add_argument("scenario")
    common(p)
    p.add_argument("--transport", choices=("slcan-pty", "vcan"), default="slcan-pty")
    p.add_argument("--duration", type=A.float_range(0.0, 86400.0, lo_open=True), default=10.0,
                   help="plant run time, s (0 < s <= 86400; default 10)")
    p.add_argument("--out", type=A.out_dir, help="output folder (default out/<scenario>-realtime)")
    p.add_argument("--exe", type=A.executable, help="nsm_linux executable (default build/linux-<variant>/nsm_linux)")
    p.add_argument(
        "--allow-timing-faults",
        action="store_true",
        help="accept TICK_OVERRUN / FEEDBACK_TIMEOUT after TRACKING (a loaded machine); the run still "
        "has to track to its end unless --min-tracked asks for less",
    )
    p.add_argument(
        "--min-tracked",
        type=A.nonneg_float,
        default=None,
        metavar="S",
        help="pass with at least S seconds in TRACKING (default: the whole run after TRACKING was reached)",
    )
    p.add_argument(
        "--rt-prio",
        type=A.int_range(0, 99),
        default=40,
        help="SCHED_FIFO priority of the plant process while it runs (0 = do not ask; default 40)",
    )
    p.add_argument("--rms-limit", type=A.positive_float, default=5.0,
                   help="pass limit of the RMS error, mm (> 0; default 5)")
    p.add_argument("--overruns-tolerated", type=A.int_range(0, 10**9), default=0, metavar="N",
                   help="missed ticks nsm_linux counts and reports here but not to the firmware (0 .. 10^9; "
                   "default 0: each one latches TICK_OVERRUN, the board's rule)")
    p.add_argument("--no-plots", action="store_true", help="skip the PNG plots")
    p.set_defaults(func=cmd_realtime)

    p = sub.add_parser("faults", help="fault injection: the fault matrix, the fault types (docs/sil.md)")
    FM.add_parsers(p.add_subparsers(dest="faults_cmd", required=True))

    p = sub.add_parser("sweep", help="maps, soak and Monte Carlo runs of one scenario, in parallel, resumable")
    SW.add_arguments(p)
    p.set_defaults(func=SW.main_args)
    return ap


def main(argv: Sequence[str] | None = None) -> int:
    ap = build_parser()
    a = ap.parse_args(argv)
    try:
        return int(a.func(a))
    except CliError as e:
        print(f"nsm-sil: error: {e}", file=sys.stderr)
        return 2
    except (S.ScenarioError, FaultSpecError) as e:
        print(f"nsm-sil: error: {e}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print("nsm-sil: interrupted", file=sys.stderr)
        return 130
    except BrokenPipeError:  # e.g. piped into head
        sys.stderr.close()
        return 1


if __name__ == "__main__":
    sys.exit(main())
