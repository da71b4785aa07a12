"""Processor-in-the-loop commands (docs/pil.md): the ARM image in QEMU closes the loop with the pymunk arm.

    python -m host.pil run [SCENARIO] [--variant float|fixed|both] [--duration S]   # trace, metrics, plots
    python -m host.pil compare [SCENARIO] [--variant both] [--duration S]           # SIL vs PIL, per tick
    python -m host.pil faults [--cases silence-drive1,...] [--variant float]        # fault cases, SIL vs PIL

``make pil`` / ``make pil-compare`` / ``make pil-faults`` call these. A run is the lockstep SIL loop
(:func:`host.lockstep.run_lockstep`, :func:`host.runs.run_scenario`) with :class:`host.pil_target.PilTarget`
in place of the SIL library: the same trace, metrics and plots, from the image that gets flashed.
The image is configured from the scenario over its link as on a bench (nsm-board's requests: version,
stop, defaults, one SET_PARAM per parameter of the scenario, start; :func:`host.pil_target.configure_over_link`),
and the SIL side of ``compare`` and ``faults`` gets the same requests on the same ticks
(:class:`host.pil_target.LinkConfiguredSil`).
"""

from __future__ import annotations

import argparse
import json
import struct
import sys
import time
from collections.abc import Sequence
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any, cast

import can
import numpy as np

from host import metrics as M
from host.fault_inject import Injector
from host.fault_matrix import CASE_NAMES, ONSET_S, case
from host.fault_outcome import Outcome, analyze
from host.lockstep import OUT_ROOT, FrameInjector, LockstepResult, run_lockstep
from host.pil_target import LinkConfiguredSil, PilError, PilTarget, image_path, qemu_version
from host.plant_config import arm_params
from host.runs import run_scenario
from host.scenario import Scenario, ScenarioError, load
from host.sil_lib import SilLib, SilLibraryError
from host.vocab import AXES, CMD_BITS, CMD_IDS, STATE_TRACKING, TICK_S

PROG = "python -m host.pil"
PIL_OUT = OUT_ROOT / "pil"
DEFAULT_SCENARIO = "tuned-90-minus"
#: Fault cases of the matrix run against the image by default (docs/pil.md): the drive silences, the
#: operator's estop (a Board_Request over the link) and the bus flood after it (the flood's frames on the serial line).
DEFAULT_FAULT_CASES = ("silence-drive1", "silence-drive2", "silence-bus", "estop", "flood-after-estop")
#: Bytes of one flood frame on the serial link: an SLCAN line ``t`` + 3 id + 1 DLC + 16 data hex digits + ``\r``.
SLCAN_LINE_BYTES = 22
#: Nominal capacity of the PIL link: USART2 at 921600 baud, 10 bits a byte, per 1 ms tick (QEMU's USART has no
#: baud-rate timing; a board's would).
LINK_BYTES_PER_TICK = 921600 // 10 // 1000
#: Fault onset of a PIL fault run [s]: the 90% scenario tracks from 0.71 s.
FAULT_ONSET_S = 1.5
#: Length of a PIL fault run [s]: the onset, the fault, the operator's clear 50 ms after it and the
#: way back to TRACKING (about 1.42 s; host/fault_matrix.py).
FAULT_DURATION_S = 3.2
TORQUE_IDS = {(a << CMD_BITS) | CMD_IDS["Set_Input_Torque"]: k for k, a in enumerate(AXES)}


def variants(v: str) -> list[str]:
    return ["float", "fixed"] if v == "both" else [v]


def pil_scenario(name: str, sets: Sequence[str] = (), duration_s: float | None = None) -> Scenario:
    """The scenario with ``sets`` and the duration (its firmware parameters go to the image over the link)."""
    extra = list(sets) + ([f"run.duration_s={duration_s:g}"] if duration_s else [])
    return load(name, extra)


def link_summary(requests: Sequence[str]) -> str:
    """The configuration requests in one line."""
    return "; ".join(requests)


class FrameTap(FrameInjector):
    """Records the firmware's frames per tick (what ``to_drives`` sees), changing nothing."""

    def __init__(self) -> None:
        self.board_tx: list[tuple[int, int, bytes]] = []

    def to_drives(self, i: int, frames: list[can.Message]) -> list[can.Message]:
        self.board_tx.extend((i, m.arbitration_id, bytes(m.data)) for m in frames)
        return frames


def torque_frames(tx: Sequence[tuple[int, int, bytes]]) -> list[tuple[int, int, bytes]]:
    """The Set_Input_Torque frames of a run: (tick, id, data)."""
    return [f for f in tx if f[1] in TORQUE_IDS]


def commanded_torque(tx: Sequence[tuple[int, int, bytes]], n: int) -> np.ndarray:
    """(n, 2) commanded torque per tick [N m] from the Set_Input_Torque frames (NaN: none that tick)."""
    out = np.full((n, 2), np.nan)
    for i, fid, d in torque_frames(tx):
        if i < n and len(d) >= 4:
            out[i, TORQUE_IDS[fid]] = struct.unpack("<f", d[:4])[0]
    return out


# --------------------------------------------------------------------------- run


def cmd_run(a: argparse.Namespace) -> int:
    rc = 0
    for v in variants(a.variant):
        scn = pil_scenario(a.scenario, a.set, a.duration)
        out = Path(a.out) if a.out else PIL_OUT / f"{scn.name}-{v}"
        print(f"PIL {scn.name} ({v}): {image_path(v)} in QEMU netduinoplus2, {scn.values['run']['duration_s']:g} s; "
              "the board configured from the scenario over its link (nsm-board's requests)", flush=True)
        out.mkdir(parents=True, exist_ok=True)
        with PilTarget(v, log_path=out / "usart1.log") as pil:
            rep = run_scenario(scn, v, out_dir=out, plots=not a.no_plots, lib=cast(SilLib, pil))
        assert pil.link is not None
        print(f"  board: {link_summary(pil.link.requests)} ({pil.link.ticks} ticks)")
        doc = json.loads((out / "metrics.json").read_text())
        doc["target"] = {"kind": "pil", "image": str(pil.path), "qemu": qemu_version(), "machine": "netduinoplus2",
                         "boot_wall_s": round(pil.wall_boot_s, 2), "ticks": pil.ticks - pil.link.ticks,
                         "config_ticks": pil.link.ticks, "config": pil.link.requests}
        (out / "metrics.json").write_text(json.dumps(doc, indent=2) + "\n")
        m = rep.metrics
        rms = m.get("rms_window_mm")
        print(f"  {rep.result.final_state} fault={rep.result.final_fault} rms_window={_mm(rms)} "
              f"max={_mm(m.get('max_window_mm'))} tracking={m.get('tracking_s', 0):.2f} s "
              f"overruns={m.get('overruns')} wall={rep.result.wall_s:.1f} s "
              f"({rep.result.speed_ratio:.3f}x real time); {out}")
        if not rep.passed:
            rc = 1
            for c in rep.checks:
                if not c["ok"]:
                    print(f"  FAILED {c}")
    return rc


def _mm(v: Any) -> str:
    return "-" if v is None else f"{float(v):.3f} mm"


# --------------------------------------------------------------------------- compare


@dataclass
class Comparison:
    """SIL vs PIL of one variant on one scenario, per tick."""

    variant: str
    scenario: str
    duration_s: float
    ticks: int
    torque_frames: int
    torque_frames_pil: int
    identical_frames: int
    first_diff_tick: int | None
    max_dtau_Nm: float
    max_dtau_tick: int | None
    max_dtau_rel: float
    rms_sil_mm: float | None
    rms_pil_mm: float | None
    rms_rel_diff: float | None
    max_derr_mm: float
    final_sil: str
    final_pil: str
    pil_status_lag_ticks: int | None
    wall_sil_s: float
    wall_pil_s: float
    notes: list[str] = field(default_factory=list)
    #: the configuration requests both runs got over the link (one a tick, before the plant starts)
    config: list[str] = field(default_factory=list)

    @property
    def bit_identical(self) -> bool:
        return self.torque_frames == self.torque_frames_pil == self.identical_frames and self.torque_frames > 0


def _tracking_error_m(res: LockstepResult) -> np.ndarray:
    x = M.ee_position(res.q_rad, arm_params(res.scenario))
    return np.asarray(M.error_norm_m(x, res.xd_m))


def _first_tracking(state: np.ndarray) -> int | None:
    idx = np.nonzero(state == STATE_TRACKING)[0]
    return int(idx[0]) if idx.size else None


def compare_variant(scn: Scenario, v: str, target: PilTarget | None = None
                    ) -> tuple[Comparison, LockstepResult, LockstepResult]:
    """Run ``scn`` in the SIL library and on the PIL image (``target``: a started one, left running;
    default a new one), both configured over the link with the same requests, both with a
    :class:`FrameTap`; compare."""
    sil_tap, pil_tap = FrameTap(), FrameTap()
    sil_lib = LinkConfiguredSil(v)
    sil = run_lockstep(scn, v, lib=cast(SilLib, sil_lib), injector=sil_tap)
    if target is None:
        with PilTarget(v) as t:
            pil_raw = run_lockstep(scn, v, lib=cast(SilLib, t), injector=pil_tap)
        link = t.link
    else:
        pil_raw = run_lockstep(scn, v, lib=cast(SilLib, target), injector=pil_tap)
        link = target.link
    assert link is not None and sil_lib.link is not None
    if link.requests != sil_lib.link.requests or link.ticks != sil_lib.link.ticks:
        raise PilError(f"the SIL and the image were configured differently: {sil_lib.link.requests} vs "
                       f"{link.requests}")
    # The PIL's state comes from the 10-tick Board_Status: the comparison uses the SIL's per-tick
    # state (the same firmware decisions when the frames agree) for both error series.
    lag = None
    a, b = _first_tracking(sil.state), _first_tracking(pil_raw.state)
    if a is not None and b is not None:
        lag = b - a
    pil = replace(pil_raw, tracking=sil.tracking, xd_m=sil.xd_m)
    n = sil.t_s.size
    ts, tp = torque_frames(sil_tap.board_tx), torque_frames(pil_tap.board_tx)
    same = sum(1 for x, y in zip(ts, tp, strict=False) if x == y)
    first = next((x[0] for x, y in zip(ts, tp, strict=False) if x != y), None)
    if first is None and len(ts) != len(tp):
        first = min(len(ts), len(tp))
    cs, cp = commanded_torque(sil_tap.board_tx, n), commanded_torque(pil_tap.board_tx, n)
    d = np.abs(cs - cp)
    d = np.where(np.isnan(d), 0.0, d)
    k = int(np.argmax(d.max(axis=1))) if d.size else 0
    dmax = float(d.max()) if d.size else 0.0
    axis = int(np.argmax(d[k])) if d.size else 0
    rel = dmax / abs(cs[k, axis]) if dmax > 0 and np.isfinite(cs[k, axis]) and cs[k, axis] != 0 else 0.0
    es, ep = _tracking_error_m(sil), _tracking_error_m(pil)
    derr = np.abs(es - ep)
    derr = derr[np.isfinite(derr)]
    ms, mp = sil.metrics(), pil.metrics()
    rs, rp = ms.get("rms_window_mm"), mp.get("rms_window_mm")
    rrel = abs(rp - rs) / rs if rs and rp is not None else None
    c = Comparison(
        variant=v, scenario=scn.name, duration_s=sil.duration_s, ticks=n, torque_frames=len(ts),
        torque_frames_pil=len(tp), identical_frames=same, first_diff_tick=first, max_dtau_Nm=dmax,
        max_dtau_tick=k if dmax > 0 else None, max_dtau_rel=rel, rms_sil_mm=rs, rms_pil_mm=rp, rms_rel_diff=rrel,
        max_derr_mm=float(derr.max() * 1e3) if derr.size else 0.0,
        final_sil=f"{sil.final_state}/{sil.final_fault}", final_pil=f"{pil_raw.final_state}/{pil_raw.final_fault}",
        pil_status_lag_ticks=lag, wall_sil_s=sil.wall_s, wall_pil_s=pil_raw.wall_s, config=link.requests,
    )
    return c, sil, pil


def compare_markdown(rows: Sequence[Comparison]) -> list[str]:
    out = [
        "| build | scenario, s | torque frames (SIL / PIL) | bit-identical | first difference (tick) "
        "| largest \\|dtau\\| (N m, tick, relative) | RMS SIL / PIL (mm) | RMS difference | largest \\|d err\\| (mm) "
        "| end (SIL / PIL) |",
        "|---|---|---|---|---|---|---|---|---|---|",
    ]
    for c in rows:
        dt = "0" if c.max_dtau_Nm == 0 else f"{c.max_dtau_Nm:.3g} (t {c.max_dtau_tick}, {c.max_dtau_rel:.2g})"
        rr = "-" if c.rms_rel_diff is None else f"{100 * c.rms_rel_diff:.3f}%"
        out.append(
            f"| {c.variant} | {c.scenario}, {c.duration_s:g} | {c.torque_frames} / {c.torque_frames_pil} "
            f"| {'yes' if c.bit_identical else f'no ({c.identical_frames} equal)'} "
            f"| {'-' if c.first_diff_tick is None else c.first_diff_tick} | {dt} "
            f"| {_n(c.rms_sil_mm)} / {_n(c.rms_pil_mm)} | {rr} | {c.max_derr_mm:.3g} | {c.final_sil} / {c.final_pil} |"
        )
    return out


def _n(v: float | None) -> str:
    return "-" if v is None else f"{v:.4f}"


def cmd_compare(a: argparse.Namespace) -> int:
    scn = pil_scenario(a.scenario, a.set, a.duration)
    rows: list[Comparison] = []
    for v in variants(a.variant):
        print(f"compare {scn.name} ({v}, {scn.values['run']['duration_s']:g} s): SIL library, then the PIL image ...",
              flush=True)
        c, _, _ = compare_variant(scn, v)
        rows.append(c)
    print("\n".join(compare_markdown(rows)))
    out = Path(a.json) if a.json else PIL_OUT / "compare.json"
    out.parent.mkdir(parents=True, exist_ok=True)
    dur = scn.values["run"]["duration_s"]
    sets = "".join(f" --set {x}" for x in a.set)
    doc = {"command": f"{PROG} compare {a.scenario} --variant {a.variant} --duration {dur:g}{sets}",
           "qemu": qemu_version(), "generated_unix": int(time.time()),
           "rows": [c.__dict__ | {"bit_identical": c.bit_identical} for c in rows]}
    out.write_text(json.dumps(doc, indent=2) + "\n")
    print(f"wrote {out}")
    bad = [c for c in rows if (c.variant == "fixed" and not c.bit_identical)
           or (c.variant == "float" and c.rms_rel_diff is not None and c.rms_rel_diff > 0.01)]
    for c in bad:
        print(f"{PROG}: {c.variant}: the PIL does not agree with the SIL (see the table)", file=sys.stderr)
    return 1 if bad else 0


# --------------------------------------------------------------------------- faults


@dataclass
class FaultRow:
    case: str
    variant: str
    expect: str
    sil: dict[str, Any]
    pil: dict[str, Any]

    @property
    def same(self) -> bool:
        keys = ("code", "detect_ms", "zero_ms", "applied_off_ms", "drives_end", "states")
        return all(self.sil.get(k) == self.pil.get(k) for k in keys)


def _outcome(o: Outcome) -> dict[str, Any]:
    return {"code": o.code, "detect_ms": o.ms(o.detect_tick), "zero_ms": o.ms(o.zero_tick),
            "applied_off_ms": o.ms(o.applied_off_tick), "drives_end": [list(x) for x in o.drives_end],
            "max_tau_after_detect_Nm": o.max_tau_after_detect_Nm, "states": o.states}


def fault_case_run(name: str, v: str, scn: Scenario, onset_s: float, clear: bool = True,
                   flood_frames: int | None = None) -> FaultRow:
    """One fault case of the matrix, its faults moved to ``onset_s``, with the operator's clear of a
    latched fault (``clear``; a CLEAR_FAULTS request over the link), in the SIL library and on the PIL
    image, both configured over the link. ``flood_frames``: the foreign frames per tick of its floods
    (default the case's). The PIL side adds what the image says of its ticks (``image``: Board_Status's
    largest Tick_Time_Max and Tick_Overruns, its USART1 status line's overruns, tick_max_us and rx_drop)."""
    c = case(name)
    specs = [replace(f, start_s=round(f.start_s - ONSET_S + onset_s, 6)) for f in (c.specs() if clear else c.faults)]
    if flood_frames is not None:
        specs = [replace(f, frames=flood_frames) if f.type == "flood" else f for f in specs]
    onset = round(onset_s / TICK_S)
    inj_s = Injector(specs)
    sil = run_lockstep(scn, v, lib=cast(SilLib, LinkConfiguredSil(v)), injector=inj_s)
    inj_p = Injector(specs)
    with PilTarget(v) as target:
        pil = run_lockstep(scn, v, lib=cast(SilLib, target), injector=inj_p)
        log = target.log_status()
        snap = target.snapshot
    floods = [f for f in inj_p.specs if f.type == "flood"]
    frames = max((f.frames or 0 for f in floods), default=0)
    image = {"status_tick_max_us": round(snap.tick_max_us, 1), "status_overruns": snap.overruns_max,
             "log_overruns": _int(log.get("overruns")), "log_tick_max_us": _int(log.get("tick_max_us")),
             "log_rx_drop": _int(log.get("rx_drop")), "flood_frames_per_tick": frames,
             "flood_link_bytes_per_tick": frames * SLCAN_LINE_BYTES}
    return FaultRow(name, v, c.expect, _outcome(analyze(sil, inj_s, onset)),
                    _outcome(analyze(pil, inj_p, onset)) | {"image": image})


def _int(v: str | None) -> int | None:
    try:
        return None if v is None else int(v)
    except ValueError:
        return None


def faults_markdown(rows: Sequence[FaultRow]) -> list[str]:
    out = ["| case | build | expected | SIL: code, fault tick, zero torque from, drives apply 0 from (ms) "
           "| PIL: the same | drives before the clear (PIL) | states from the onset (PIL) "
           "| image: tick max (us), overruns, RX drops | same outcome |",
           "|---|---|---|---|---|---|---|---|---|"]
    for r in rows:
        def f(d: dict[str, Any]) -> str:
            return f"{d['code']}, {_i(d['detect_ms'])}, {_i(d['zero_ms'])}, {_i(d['applied_off_ms'])}"
        drives = ", ".join(f"{s}{'' if e == 'NONE' else ' ' + e}" for s, e in r.pil["drives_end"])
        states = " > ".join(r.pil.get("states", []))
        im = r.pil.get("image", {})
        tick = (f"{im.get('status_tick_max_us', 0):g}, {_i(im.get('status_overruns'))}, {_i(im.get('log_rx_drop'))}"
                if im else "-")
        if im.get("flood_frames_per_tick"):
            tick += f" (flood: {im['flood_link_bytes_per_tick']} B/tick on the link)"
        out.append(f"| {r.case} | {r.variant} | {r.expect} | {f(r.sil)} | {f(r.pil)} | {drives} | {states} | {tick} "
                   f"| {'yes' if r.same and r.pil['code'] == r.expect else 'NO'} |")
    return out


def _i(v: float | None) -> str:
    return "-" if v is None else f"{v:.0f}"


def cmd_faults(a: argparse.Namespace) -> int:
    names = [c for c in (a.cases.split(",") if a.cases else DEFAULT_FAULT_CASES) if c]
    for n in names:
        if n not in CASE_NAMES:
            print(f"{PROG}: unknown fault case {n!r}; known: {', '.join(CASE_NAMES)}", file=sys.stderr)
            return 2
    scn = pil_scenario(a.scenario, a.set, a.duration)
    rows: list[FaultRow] = []
    for v in variants(a.variant):
        for n in names:
            print(f"fault case {n} ({v}), onset {a.onset:g} s: SIL, then PIL ...", flush=True)
            rows.append(fault_case_run(n, v, scn, a.onset, a.clear, a.flood_frames))
    print("\n".join(faults_markdown(rows)))
    out = Path(a.json) if a.json else PIL_OUT / ("faults.json" if a.flood_frames is None else "link-flood.json")
    out.parent.mkdir(parents=True, exist_ok=True)
    flood = "" if a.flood_frames is None else f" --flood-frames {a.flood_frames}"
    doc = {"command": f"{PROG} faults --cases {','.join(names)} --variant {a.variant} --onset {a.onset:g} "
                      f"--duration {scn.values['run']['duration_s']:g}{'' if a.clear else ' --no-clear'}{flood}",
           "clear": a.clear, "flood_frames": a.flood_frames, "link_bytes_per_tick": LINK_BYTES_PER_TICK,
           "rows": [r.__dict__ | {"same": r.same} for r in rows]}
    out.write_text(json.dumps(doc, indent=2) + "\n")
    print(f"wrote {out}")
    if a.flood_frames is not None:
        # a flood of the link: judged on the image (the SIL library has no acceptance filter, docs/pil.md)
        return 0 if all(r.pil["code"] == r.expect and r.pil["image"]["status_overruns"] == 0 for r in rows) else 1
    return 0 if all(r.same and r.pil["code"] == r.expect for r in rows) else 1


# --------------------------------------------------------------------------- main


def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog=PROG, description="Processor-in-the-loop: the ARM image in QEMU (docs/pil.md)")
    sub = p.add_subparsers(dest="cmd", required=True)

    def common(sp: argparse.ArgumentParser, variant: str, duration: float | None) -> None:
        sp.add_argument("scenario", nargs="?", default=DEFAULT_SCENARIO, help=f"scenario (default {DEFAULT_SCENARIO})")
        sp.add_argument("--variant", choices=("float", "fixed", "both"), default=variant)
        sp.add_argument("--duration", type=float, default=duration, help="simulated seconds (default: the scenario's)")
        sp.add_argument("--set", action="append", default=[], metavar="SECTION.KEY=VALUE",
                        help="scenario override (its firmware parameters go to the board over the link)")

    r = sub.add_parser("run", help="one scenario on the PIL image: trace, metrics, plots in out/pil/")
    common(r, "float", None)
    r.add_argument("--out", help="output folder (default out/pil/<scenario>-<variant>)")
    r.add_argument("--no-plots", action="store_true")
    r.set_defaults(func=cmd_run)
    c = sub.add_parser("compare", help="SIL vs PIL per tick: torque frames, tracking error (out/pil/compare.json)")
    common(c, "both", None)
    c.add_argument("--json", help="output JSON (default out/pil/compare.json)")
    c.set_defaults(func=cmd_compare)
    f = sub.add_parser("faults", help="fault-matrix cases on the PIL image vs the SIL (out/pil/faults.json)")
    common(f, "float", FAULT_DURATION_S)
    f.add_argument("--cases", help=f"comma-separated matrix cases (default {','.join(DEFAULT_FAULT_CASES)})")
    f.add_argument("--onset", type=float, default=FAULT_ONSET_S, help=f"fault onset, s (default {FAULT_ONSET_S:g})")
    f.add_argument("--no-clear", dest="clear", action="store_false",
                   help="leave out the operator's clear of a latched fault (CLEAR_FAULTS over the link)")
    f.add_argument("--flood-frames", type=int, default=None, metavar="N",
                   help="foreign frames per tick of the cases' floods (default the matrix's 7: 154 bytes of SLCAN "
                        "a tick on the link); the exit status then judges the image alone (code, no overrun)")
    f.add_argument("--json",
                   help="output JSON (default out/pil/faults.json; out/pil/link-flood.json with --flood-frames)")
    f.set_defaults(func=cmd_faults)
    return p


def main(argv: list[str] | None = None) -> int:
    a = build_parser().parse_args(argv)
    try:
        return int(a.func(a))
    except (PilError, ScenarioError, SilLibraryError) as e:
        print(f"{PROG}: {e}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        return 130


if __name__ == "__main__":
    sys.exit(main())

