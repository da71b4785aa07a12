"""The fault matrix (docs/sil.md): one case per fault, run on the 90% experiment, as a Markdown table.

``nsm-sil faults matrix [--variant float|fixed] [--scenario NAME] [--cases a,b]`` and
``nsm-sil faults types`` (``nsm-faults`` / ``python -m host.faults`` are the same).
"""

from __future__ import annotations

import argparse
import sys
import time
from collections.abc import Iterable, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from host.cli_args import csv_list
from host.fault_inject import Injector
from host.fault_outcome import Outcome, analyze
from host.fault_spec import FAULT_HELP, FAULT_TYPES, FaultSpec
from host.lockstep import LockstepResult, run_lockstep
from host.scenario import Scenario, load
from host.sil_lib import SilLib
from host.vocab import TICK_S

# --------------------------------------------------------------------------- the matrix


#: Base of the matrix: the paper's 90% experiment (tuned NSMC, est_scale 0.1), 5 s from power-on
#: (TRACKING from 0.71 s; the faults start at 3 s; a latched fault is cleared 50 ms after its window,
#: and the app is back in TRACKING about 1.42 s later: enabling, the joint-space return of at least 0.7 s,
#: the 0.5 s approach and the 0.2 s hold; docs/design.md, "The recovery's return").
MATRIX_SCENARIO = "tuned-90-minus"
MATRIX_DURATION_S = 5.0
ONSET_S = 3.0
CLEAR_AFTER_S = 0.05


#: Cases the firmware does not detect and that degrade tracking (no RMS bound; see docs/sil.md). The two
#: sustained delays were here until the loop monitor: they drive the tuned preset at 0.1x into its
#: oscillation at the torque limit, which now latches OSCILLATION.
DEGRADED: tuple[str, ...] = ()


@dataclass(frozen=True)
class Case:
    """One row of the matrix: the faults, the documented outcome and its time bounds (ms from the onset).

    :param expect: Fault_Code the firmware must report ("NONE": a fault that clears itself; the
        arm must keep TRACKING with RMS < 1 mm over the second after the onset).
    :param detect_ms: documented latest fault tick after the onset.
    :param zero_ms: documented latest start of zero commanded torque after the onset.
    :param rule: where the bound comes from (docs/protocol.md).
    """

    name: str
    faults: tuple[FaultSpec, ...]
    expect: str
    detect_ms: int | None = None
    zero_ms: int | None = None
    rule: str = ""

    @property
    def latched(self) -> bool:
        return self.expect != "NONE"

    @property
    def self_clearing(self) -> bool:
        return not self.latched and self.name not in DEGRADED

    def specs(self) -> list[FaultSpec]:
        """The faults, plus the operator's clear 50 ms after the window for a latched one."""
        out = list(self.faults)
        if self.latched:
            end = max(f.end_tick for f in self.faults)
            out.append(FaultSpec("clear_faults", start_s=round(end * TICK_S + CLEAR_AFTER_S, 6)))
        return out


def _f(type_: str, start_s: float = ONSET_S, duration_s: float = 0.0, **kw: Any) -> FaultSpec:
    return FaultSpec(type_, start_s=start_s, duration_s=duration_s, **kw)


_FB = "encoder sample > feedback_timeout_ticks (3) old: FEEDBACK_TIMEOUT; zero torque from age 2"
_NOW = "checked on the tick of the request / frame; zero torque on the fault tick"
CASES: tuple[Case, ...] = (
    Case("none", (), "NONE", rule="reference: the same run without a fault"),
    Case(
        "error-passive",
        (_f("error_passive", duration_s=0.15, tx_errors=130),),
        "CAN_ERROR_PASSIVE",
        detect_ms=101,
        zero_ms=101,
        rule="error-passive for more than error_passive_ticks (100) latches CAN_ERROR_PASSIVE",
    ),
    # --- faults that clear themselves (docs/protocol.md "Torque and data freshness")
    Case(
        "drop-2pct",
        (_f("drop", duration_s=1.0, rate=0.02, seed=1),),
        "NONE",
        rule="a lost frame: the next one is fresh; torque held for age 1, zero for age 2..3",
    ),
    Case(
        "drop-encoder-3ms",
        (_f("drop", duration_s=0.003, target="drive1.encoder"),),
        "NONE",
        rule="3 missing samples: age 3 = feedback_timeout_ticks, not above it",
    ),
    Case(
        "duplicate-5pct",
        (_f("duplicate", duration_s=1.0, rate=0.05, seed=2),),
        "NONE",
        rule="a same-tick copy is the same sample",
    ),
    Case(
        "duplicate-late-5pct",
        (_f("duplicate", duration_s=1.0, rate=0.05, ticks=1, seed=6),),
        "NONE",
        rule="a copy one tick later overrides that tick's sample: 1 ms stale data used as fresh",
    ),
    Case(
        "reorder-5pct",
        (_f("reorder", duration_s=1.0, rate=0.05, seed=3),),
        "NONE",
        rule="swapped frames arrive at most one tick late (hold); an older sample may win",
    ),
    Case(
        "delay-jitter-5pct",
        (_f("delay", duration_s=1.0, ticks=1, rate=0.05, seed=7),),
        "NONE",
        rule="one late frame is ordinary jitter: torque held for one tick",
    ),
    Case(
        "delay-2ticks-50ms",
        (_f("delay", duration_s=0.05, ticks=2, target="all.encoder"),),
        "NONE",
        rule="gap of 2 ticks (hold, zero), then 2 ms old samples used as fresh for 50 ms",
    ),
    Case(
        "corrupt-dlc-5pct",
        (_f("corrupt", duration_s=1.0, rate=0.05, mode="dlc", seed=4),),
        "NONE",
        rule="wrong DLC: dropped (rx_malformed / the drive's wrong_dlc), as a lost frame",
    ),
    Case(
        "corrupt-id-5pct",
        (_f("corrupt", duration_s=1.0, rate=0.05, mode="id", seed=5),),
        "NONE",
        rule="unknown id: dropped (rx_unknown / foreign_id), as a lost frame",
    ),
    Case(
        "heartbeat-gap-30ms",
        (_f("drop", duration_s=0.03, target="drive2.heartbeat"),),
        "NONE",
        rule="heartbeat age below heartbeat_timeout_ticks (50)",
    ),
    Case(
        "error-passive-50ms",
        (_f("error_passive", duration_s=0.05, tx_errors=130),),
        "NONE",
        rule="error-passive shorter than error_passive_ticks (100): tolerated; TEC reported in Board_Status",
    ),
    # --- not detectable (no sequence counter; the samples stay within the plausibility bound): degradation only
    Case(
        "delay-1tick-sustained",
        (_f("delay", duration_s=0.3, ticks=1),),
        "OSCILLATION",
        detect_ms=500,
        zero_ms=500,
        rule="every frame 1 ms later each way for 0.3 s: loop delay 3 ms instead of 1; the delay itself is not "
        "detectable, but the tuned preset at 0.1x oscillates at its torque limit: the loop monitor's OSCILLATION "
        "within 0.5 s",
    ),
    Case(
        "delay-2ticks-sustained",
        (_f("delay", duration_s=0.3, ticks=2, target="all.encoder"),),
        "OSCILLATION",
        detect_ms=500,
        zero_ms=500,
        rule="encoder stream 2 ms late for 0.3 s: stale samples used as fresh (not detectable); the oscillation "
        "they cause is: the loop monitor's OSCILLATION within 0.5 s",
    ),
    # --- latched faults
    Case(
        "corrupt-bits-5pct",
        (_f("corrupt", duration_s=0.1, rate=0.05, target="all.encoder", seed=1),),
        "BAD_MEASUREMENT",
        detect_ms=100,
        zero_ms=100,
        rule="random payload bit flips: a jump the previous velocity cannot explain (|dq - qd dt| > max_jump_rad, "
        "2 mrad) is a BAD_MEASUREMENT; flips below that are used, and harmless",
    ),
    Case(
        "drop-encoder-4ms",
        (_f("drop", duration_s=0.004, target="drive1.encoder"),),
        "FEEDBACK_TIMEOUT",
        3,
        1,
        _FB,
    ),
    Case(
        "delay-5ticks",
        (_f("delay", duration_s=0.02, ticks=5, direction="to_board"),),
        "FEEDBACK_TIMEOUT",
        3,
        1,
        _FB,
    ),
    Case("silence-drive1", (_f("silence", duration_s=0.02, target="drive1"),), "FEEDBACK_TIMEOUT", 3, 1, _FB),
    Case("silence-drive2", (_f("silence", duration_s=0.02, target="drive2"),), "FEEDBACK_TIMEOUT", 3, 1, _FB),
    Case(
        "silence-bus",
        (_f("silence", duration_s=0.02, target="bus"),),
        "FEEDBACK_TIMEOUT",
        3,
        1,
        _FB + "; the drives never get it: their 10 ms watchdog stops them",
    ),
    Case(
        "silence-board",
        (_f("silence", duration_s=0.03, target="board"),),
        "DRIVE_ERROR",
        21,
        21,
        "drive watchdog (10 ms) -> WATCHDOG_TIMER_EXPIRED in the next heartbeat (<= 10 ms)",
    ),
    Case(
        "heartbeat-loss",
        (_f("drop", duration_s=0.08, target="drive1.heartbeat"),),
        "HEARTBEAT_TIMEOUT",
        51,
        51,
        "heartbeat older than heartbeat_timeout_ticks (50)",
    ),
    Case(
        "corrupt-encoder-exponent",
        (_f("corrupt", target="drive2.encoder", xor="00000040"),),
        "BAD_MEASUREMENT",
        0,
        0,
        "flipped exponent bit: position out of the DBC range -> " + _NOW,
    ),
    Case(
        "nan-pos", (_f("nan", target="drive1", field="pos"),), "BAD_MEASUREMENT", 0, 0, "NaN sample: " + _NOW
    ),
    Case(
        "nan-vel", (_f("nan", target="drive2", field="vel"),), "BAD_MEASUREMENT", 0, 0, "NaN sample: " + _NOW
    ),
    Case(
        "drive-error",
        (_f("drive_error", start_s=ONSET_S + 0.003, duration_s=0.02, target="drive1"),),
        "DRIVE_ERROR",
        10,
        10,
        "Axis_Error in the next heartbeat (10 ms period)",
    ),
    Case(
        "drive-idle",
        (_f("drive_idle", start_s=ONSET_S + 0.003, target="drive2"),),
        "DRIVE_LEFT_CLOSED_LOOP",
        10,
        10,
        "Axis_State in the next heartbeat (10 ms period)",
    ),
    Case("estop", (_f("estop"),), "ESTOP", 0, 0, _NOW + "; Estop to both drives 2 ticks later"),
    Case(
        "bus-off",
        (_f("bus_off", duration_s=0.02),),
        "CAN_BUS_OFF",
        20,
        0,
        "latched on the tick of the health flag (the firmware's state); nsm_hal_can_send refuses every frame while "
        "bus-off, so the bus sees the fault with the first IDLE once the board is back (20 ms); off the bus, the "
        "drives stop on their 10 ms watchdog",
    ),
    Case("tick-overrun", (_f("overrun"),), "TICK_OVERRUN", 0, 0, _NOW),
    # --- safe-state frames that must arrive (nsm_safe.h): the drives without their command watchdog (ODrive's
    # default), so only the board's IDLE stops them
    Case(
        "flood-after-fault",
        (
            _f("overrun"),
            _f("flood", duration_s=0.02),
            _f("no_watchdog"),
        ),
        "TICK_OVERRUN",
        0,
        0,
        _NOW + "; the bus flooded for 20 ms: every board frame lost (zero torque, IDLE); IDLE re-sent on each "
        "heartbeat still in closed loop (10 ms), so the first after the flood stops the drives",
    ),
    Case(
        "flood-after-estop",
        (
            _f("estop"),
            _f("flood", duration_s=0.02),
            _f("no_watchdog"),
        ),
        "ESTOP",
        0,
        0,
        _NOW + "; the operator's estop, then the bus flooded for 20 ms: every board frame lost (zero torque, IDLE, "
        "Estop); IDLE and Estop re-sent on each heartbeat still in closed loop (10 ms), so the first after the flood "
        "stops the drives. No hook of the SIL library: the PIL runs it (the estop over the link, the flood's frames "
        "on the serial line)",
    ),
    Case(
        "ignored-idle",
        (
            _f("overrun"),
            _f("ignore_idle", target="drive1"),
            _f("no_watchdog", target="drive1"),
        ),
        "TICK_OVERRUN",
        0,
        0,
        _NOW + "; drive 1 ignores the first IDLE: its next heartbeat (<= 10 ms) still says closed loop, IDLE again "
        "2 ticks after the first",
    ),
)
CASE_NAMES = tuple(c.name for c in CASES)
#: The representative cases also run on the fixed-point build (tests and ``--variant fixed``).
FIXED_CASES = (
    "none",
    "drop-2pct",
    "delay-2ticks-50ms",
    "silence-drive1",
    "nan-pos",
    "drive-error",
    "estop",
    "bus-off",
    "flood-after-estop",
)


def case(name: str) -> Case:
    for c in CASES:
        if c.name == name:
            return c
    raise KeyError(f"unknown case {name!r}; known: {', '.join(CASE_NAMES)}")


@dataclass
class CaseRun:
    case: Case
    variant: str
    result: LockstepResult
    injector: Injector
    outcome: Outcome
    wall_s: float


def matrix_scenario(name: str = MATRIX_SCENARIO, duration_s: float = MATRIX_DURATION_S) -> Scenario:
    return load(name, [f"run.duration_s={duration_s}"])


def run_case(
    c: Case | str,
    variant: str = "float",
    scenario: Scenario | None = None,
    lib: SilLib | None = None,
    trace_path: Path | None = None,
) -> CaseRun:
    """One matrix row: the scenario with the case's faults (and the clear), analysed."""
    c = case(c) if isinstance(c, str) else c
    scn = scenario or matrix_scenario()
    inj = Injector(c.specs())
    t0 = time.perf_counter()
    res = run_lockstep(scn, variant, trace_path=trace_path, lib=lib, injector=inj)
    onset = None if c.faults else round(ONSET_S / TICK_S)
    return CaseRun(c, variant, res, inj, analyze(res, inj, onset), time.perf_counter() - t0)


def _num(v: float | None, nd: int = 0) -> str:
    if v is None:
        return "-"
    return f"{v:.{nd}f}"


MATRIX_HEADER = (
    (
        "| fault | injected (from t = 3 s) | expected | detected | fault tick (ms) | zero torque from (ms) "
        "| max \\|tau\\| cmd after detection (N m) | peak \\|tau\\| cmd until detection or 1 s (N m) "
        "| NaN/Inf commanded "
        "| drives apply 0 from (ms) | drives at clear | recovered | RMS 1 s after (mm) |"
    ),
    "|---|---|---|---|---|---|---|---|---|---|---|---|---|",
)


def matrix_row(r: CaseRun) -> str:
    o, c = r.outcome, r.case
    spec = "; ".join(f.label() for f in c.faults) or "nothing (reference)"
    if c.latched:
        drives = ", ".join(f"{s}{'' if e == 'NONE' else ' ' + e}" for s, e in o.drives_end)
        again = [f"{n} to drive {ax}" for ax, n in enumerate(o.idles_sent, 1) if n > 1]
        if again:
            drives += f" (IDLE sent {', '.join(again)})"
        rec = "yes" if o.recovered else "no"
        if o.recovered and o.retrack_ms is not None:
            rec += f" ({o.retrack_ms:.0f} ms to TRACKING)"
    else:
        drives = "-"
        rec = "kept TRACKING" if o.kept_tracking else "no: " + " > ".join(o.states)
        if o.zero_torque_ticks:
            rec += f" ({o.zero_torque_ticks} zero-torque tick{'s' if o.zero_torque_ticks > 1 else ''})"
    return (
        f"| {c.name} | {spec} | {c.expect} | {o.code} | {_num(o.ms(o.detect_tick))} | {_num(o.ms(o.zero_tick))} "
        f"| {_num(o.max_tau_after_detect_Nm, 3)} | {_num(o.peak_tau_Nm, 2)} "
        f"| {'never' if o.nonfinite_torques == 0 else o.nonfinite_torques} "
        f"| {_num(o.ms(o.applied_off_tick))} | {drives} | {rec} | {_num(o.rms_mm, 3)} |"
    )


def run_matrix(
    variant: str = "float",
    names: Sequence[str] | None = None,
    scenario: str = MATRIX_SCENARIO,
    progress: bool = True,
) -> list[CaseRun]:
    scn = matrix_scenario(scenario)
    lib = SilLib(variant)
    runs = []
    sel = [case(n) for n in names] if names else list(CASES)
    for k, c in enumerate(sel):
        if progress:
            print(f"[{k + 1}/{len(sel)}] {c.name} ({variant})", file=sys.stderr, flush=True)
        runs.append(run_case(c, variant, scn, lib))
    return runs


def matrix_markdown(runs: Sequence[CaseRun]) -> str:
    lines = list(MATRIX_HEADER)
    lines.extend(matrix_row(r) for r in runs)
    return "\n".join(lines)


# --------------------------------------------------------------------------- command line (nsm-sil faults)


def cmd_matrix(a: argparse.Namespace) -> int:
    names = list(a.cases) if a.cases is not None else None
    unknown = [n for n in names or () if n not in CASE_NAMES]
    if unknown:
        print(f"nsm-sil faults: error: unknown case {unknown[0]!r}; known: {', '.join(CASE_NAMES)}", file=sys.stderr)
        return 2
    if names is None and a.variant == "fixed" and not a.all:
        names = list(FIXED_CASES)
    t0 = time.perf_counter()
    runs = run_matrix(a.variant, names, a.scenario, progress=not a.quiet)
    print(
        f"Fault matrix, {a.scenario} ({a.variant} build), {MATRIX_DURATION_S:g} s runs; times in ms after the "
        f"injection at t = {ONSET_S:g} s; `nsm-sil faults matrix --variant {a.variant}`\n"
    )
    print(matrix_markdown(runs))
    bad = [r.case.name for r in runs if r.outcome.code != r.case.expect or r.outcome.nonfinite_torques]
    print(
        f"\n{len(runs)} cases in {time.perf_counter() - t0:.1f} s wall"
        + (f"; NOT as expected: {', '.join(bad)}" if bad else "; all as expected")
    )
    return 1 if bad else 0


def cmd_types(a: argparse.Namespace) -> int:
    for t, opts in FAULT_TYPES.items():
        o = ", ".join(f"{k}={v!r}" for k, v in opts.items())
        print(f"{t:14s} {FAULT_HELP[t]}\n{'':14s} options: {o or '-'}")
    return 0


def add_parsers(sub: Any) -> None:
    """The ``matrix`` and ``types`` subcommands (of ``nsm-sil faults``; ``nsm-faults`` is an alias)."""
    p = sub.add_parser("matrix", help="run the fault matrix and print it as Markdown")
    p.add_argument("--variant", choices=("float", "fixed"), default="float")
    p.add_argument("--scenario", default=MATRIX_SCENARIO)
    p.add_argument("--cases", type=csv_list, help=f"comma-separated subset of: {', '.join(CASE_NAMES)}")
    p.add_argument(
        "--all",
        action="store_true",
        help="with --variant fixed: every case (default: the representative ones)",
    )
    p.add_argument("--quiet", action="store_true", help="no progress on stderr")
    p.set_defaults(func=cmd_matrix)
    p = sub.add_parser("types", help="list the fault types and their options")
    p.set_defaults(func=cmd_types)


def load_scenario(
    name_or_path: str, overrides: Sequence[str] = (), firmware_names: Iterable[str] | None = None
) -> tuple[Scenario, list[FaultSpec]]:
    """A scenario with optional ``[[faults]]`` tables -> ``(Scenario, specs)`` (:func:`host.scenario.load`
    validates both; the specs are ``scenario.faults``)."""
    scn = load(name_or_path, overrides, firmware_names=firmware_names)
    return scn, list(scn.faults)
