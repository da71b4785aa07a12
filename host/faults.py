"""Seeded fault injection for the lockstep SIL, and the fault matrix (docs/faults.md).

:class:`Injector` sits between the firmware library and the emulated drives in
:func:`host.lockstep.run_lockstep` (its ``injector`` hook) and acts on the frames
in both directions and on the library's and the drives' side channels:

===============  ===================================================================
type             what it does (while active: ``start_s`` .. ``start_s + duration_s``)
===============  ===================================================================
drop             a matching frame vanishes (probability ``rate``)
delay            a matching frame arrives ``ticks`` ticks later (before that tick's frames)
duplicate        a matching frame arrives twice (the copy ``ticks`` later; 0: right after it)
reorder          a matching frame is held and delivered right after the next matching one
corrupt          ``mode`` bits: flip ``bits`` random payload bits (or XOR ``xor``, hex bytes);
                 dlc: a wrong DLC (payload cut or zero-padded); id: an id outside the DBC
silence          every frame of ``target`` vanishes: drive1 / drive2 (the frames it sends),
                 board (every frame the board sends), bus (everything, both directions)
nan              an encoder frame of ``target`` with ``field`` (pos / vel) = ``value`` (NaN)
drive_error      the emulated drive latches Axis_Error ``error`` and goes IDLE (kept latched
                 while active, so a Clear_Errors in the window does not clear it)
drive_idle       the emulated drive goes IDLE without an error (once)
estop            ``nsm_sil_request_estop`` (once)
bus_off          ``nsm_sil_set_health(bus_off)`` while active; with ``silence`` (default) the
                 board's node is off the bus too: its frames and the frames to it vanish
error_passive    ``nsm_sil_set_health(error_passive, tx_errors, rx_errors)`` while active
overrun          ``nsm_sil_report_overrun`` ``count`` times (once)
clear_faults     ``nsm_sil_clear_faults`` (once): the operator's reset, for the recovery path
===============  ===================================================================

A fault spec (:class:`FaultSpec`, or a dict with the same keys; in a scenario TOML
one ``[[faults]]`` table each: a first-class section of :mod:`host.scenario`, run by
``nsm-sil run`` through :func:`run_scenario`)::

    [[faults]]
    type = "drop"            # one of FAULT_TYPES
    target = "drive1.encoder"  # all | drive1 | drive2 | board, optionally .message
    direction = "to_board"   # both | to_board (drives -> firmware) | to_drives
    start_s = 3.0            # simulated time from power-on
    duration_s = 0.004       # active ticks: max(1, round(duration_s * 1000))
    rate = 1.0               # probability per matching frame
    seed = 7                 # own random stream (default: the injector's seed + index)

Everything is deterministic: the random streams are ``random.Random`` seeded per
spec and drawn only for matching frames, so a run is a pure function of the
scenario and the specs (the trace of two runs is byte-identical).

Command line (``nsm-faults`` is the same)::

    build/venv/bin/python -m host.faults matrix [--variant float|fixed] [--scenario NAME] [--cases a,b]
    build/venv/bin/python -m host.faults run SCENARIO [...]    # = nsm-sil run: trace, metrics, plots
    build/venv/bin/python -m host.faults types
"""

from __future__ import annotations

import argparse
import difflib
import json
import math
import random
import struct
import sys
import time
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import asdict, dataclass, field, fields, replace
from pathlib import Path
from typing import Any

import can
import numpy as np

from host import lockstep as L
from host import metrics as M
from host import scenario as S
from host.sil_lib import SilLib
from host.trace import FAULT_NAMES, STATE_NAMES, axis_error_names, axis_state_name
from sim import protocol as P
from sim.plant import Plant

# --------------------------------------------------------------------------- protocol ids

_CMDS = P.cmd_ids()
#: Message names of a ``target``'s optional ``.message`` part -> CAN Simple command id (board: own ids).
MESSAGES: dict[str, int] = {
    "heartbeat": _CMDS["Heartbeat"],
    "estop": _CMDS["Estop"],
    "axis_state": _CMDS["Set_Axis_State"],
    "encoder": _CMDS["Get_Encoder_Estimates"],
    "mode": _CMDS["Set_Controller_Mode"],
    "torque": _CMDS["Set_Input_Torque"],
    "clear_errors": _CMDS["Clear_Errors"],
    "status": P.BOARD_STATUS_ID,
    "telemetry": P.BOARD_TELEMETRY_ID,
}
BOARD_NODE = P.BOARD_STATUS_ID >> P.CMD_BITS
NODES: dict[str, int | None] = {"all": None, "drive1": 1, "drive2": 2, "board": BOARD_NODE}
TORQUE_IDS = {P.msg_id(a, "Set_Input_Torque"): a for a in P.AXES}
AXIS_STATE_IDS = {P.msg_id(a, "Set_Axis_State"): a for a in P.AXES}
ESTOP_IDS = {P.msg_id(a, "Estop"): a for a in P.AXES}
CLEAR_IDS = {P.msg_id(a, "Clear_Errors"): a for a in P.AXES}
HEARTBEAT_IDS = {P.msg_id(a, "Heartbeat"): a for a in P.AXES}
ENCODER_IDS = {P.msg_id(a, "Get_Encoder_Estimates"): a for a in P.AXES}
#: Every id of the DBC (a garbage id is drawn outside these).
DBC_IDS: frozenset[int] = frozenset(int(m.frame_id) for m in P.load_db().messages)
_F32 = struct.Struct("<f")
_ENC = struct.Struct("<ff")
_HB = struct.Struct("<IBBBx")
_U32 = struct.Struct("<I")

TICK_S = L.TICK_US * 1e-6
STATE_FAULT = 6
STATE_TRACKING = 4


def fault_name(code: int) -> str:
    """Fault_Code name from the DBC's value table (``17`` -> ``HEARTBEAT_TIMEOUT``)."""
    return FAULT_NAMES.get(int(code), str(int(code)))


def state_name(code: int) -> str:
    return STATE_NAMES.get(int(code), str(int(code)))


# --------------------------------------------------------------------------- fault specs


class FaultSpecError(ValueError):
    """A fault spec is invalid (message says which key and why)."""


#: Options each fault type accepts besides ``type``, ``start_s``, ``duration_s`` (and their defaults).
_FRAME_OPTS: dict[str, Any] = {"target": "all", "direction": "both", "rate": 1.0, "seed": None}
FAULT_TYPES: dict[str, dict[str, Any]] = {
    "drop": dict(_FRAME_OPTS),
    "delay": {**_FRAME_OPTS, "ticks": 1},
    "duplicate": {**_FRAME_OPTS, "ticks": 0},
    "reorder": {**_FRAME_OPTS, "ticks": 10},
    "corrupt": {**_FRAME_OPTS, "mode": "bits", "bits": 1, "xor": None},
    "silence": {"target": "bus"},
    "nan": {"target": "drive1", "field": "pos", "value": math.nan, "rate": 1.0, "seed": None},
    "drive_error": {"target": "drive1", "error": P.DRV_FAULT},
    "drive_idle": {"target": "drive1"},
    "estop": {},
    "bus_off": {"silence": True},
    "error_passive": {"tx_errors": 128, "rx_errors": 0},
    "overrun": {"count": 1},
    "clear_faults": {},
}
#: One-line help per type (``python -m host.faults types``).
FAULT_HELP: dict[str, str] = {
    "drop": "matching frames vanish with probability rate",
    "delay": "matching frames arrive `ticks` ticks later (before that tick's own frames)",
    "duplicate": "matching frames arrive twice; the copy `ticks` later (0: right after; >0: after that tick's frames)",
    "reorder": "a matching frame is swapped with the next matching one (held at most `ticks` ticks)",
    "corrupt": "mode=bits: flip `bits` random payload bits (or XOR `xor`, hex); dlc: wrong DLC; id: id not in the DBC",
    "silence": "target drive1|drive2: its frames vanish; board: the board's frames vanish; bus: everything",
    "nan": "encoder frame of target drive with field pos|vel = value (default NaN float32)",
    "drive_error": "emulated drive latches Axis_Error `error` (default DRV_FAULT) and goes IDLE",
    "drive_idle": "emulated drive goes IDLE without an error",
    "estop": "nsm_sil_request_estop",
    "bus_off": "nsm_sil_set_health(bus_off=1) while active; silence: the board is off the bus",
    "error_passive": "nsm_sil_set_health(error_passive=1, tx_errors, rx_errors) while active",
    "overrun": "nsm_sil_report_overrun `count` times",
    "clear_faults": "nsm_sil_clear_faults (the operator's reset)",
}
_COMMON = ("type", "start_s", "duration_s")
_DIRECTIONS = ("both", "to_board", "to_drives")
_ONE_SHOT = ("drive_idle", "estop", "overrun", "clear_faults")


@dataclass(frozen=True)
class FaultSpec:
    """One fault. Options a type does not use must stay ``None`` (see :data:`FAULT_TYPES`);
    :meth:`resolved` fills the type's defaults."""

    type: str
    start_s: float = 0.0
    duration_s: float = 0.0
    target: str | None = None
    direction: str | None = None
    rate: float | None = None
    seed: int | None = None
    ticks: int | None = None
    mode: str | None = None
    bits: int | None = None
    xor: str | None = None
    field: str | None = None
    value: float | None = None
    error: int | None = None
    silence: bool | None = None
    tx_errors: int | None = None
    rx_errors: int | None = None
    count: int | None = None

    # --- construction -------------------------------------------------------

    @classmethod
    def from_dict(cls, d: Mapping[str, Any], where: str = "fault") -> FaultSpec:
        """From a dict / TOML table; unknown keys and wrong types raise :class:`FaultSpecError`."""
        if "type" not in d:
            raise FaultSpecError(f"{where}: 'type' is required (one of {', '.join(FAULT_TYPES)})")
        t = d["type"]
        _check_type(t, where)
        allowed = set(_COMMON) | set(FAULT_TYPES[t])
        for k in d:
            if k not in allowed:
                close = difflib.get_close_matches(k, sorted(allowed), n=2)
                hint = f" (did you mean {' or '.join(close)}?)" if close else ""
                raise FaultSpecError(
                    f"{where}: {t} has no option {k!r}{hint}; it takes {', '.join(sorted(allowed))}"
                )
        kw = dict(d)
        if isinstance(kw.get("value"), str):
            try:
                kw["value"] = float(kw["value"])  # "nan", "inf", "-inf"
            except ValueError as e:
                raise FaultSpecError(f"{where}: value must be a number or nan/inf, got {d['value']!r}") from e
        spec = cls(**kw)
        spec.validate(where)
        return spec

    def resolved(self) -> FaultSpec:
        """Copy with the type's defaults filled in (validated)."""
        self.validate()
        kw = {k: v for k, v in FAULT_TYPES[self.type].items() if getattr(self, k) is None}
        return replace(self, **kw)

    def as_dict(self) -> dict[str, Any]:
        """The keys that are set (a TOML ``[[faults]]`` table)."""
        return {k: v for k, v in asdict(self).items() if v is not None}

    def validate(self, where: str = "fault") -> None:
        _check_type(self.type, where)
        allowed = set(FAULT_TYPES[self.type])
        for f in fields(self):
            if f.name in _COMMON:
                continue
            if getattr(self, f.name) is not None and f.name not in allowed:
                raise FaultSpecError(f"{where}: {self.type} has no option {f.name!r}")
        for k in ("start_s", "duration_s"):
            v = getattr(self, k)
            if isinstance(v, bool) or not isinstance(v, int | float) or not math.isfinite(v) or v < 0:
                raise FaultSpecError(f"{where}: {k} must be a finite number >= 0, got {v!r}")
        if self.rate is not None and (
            isinstance(self.rate, bool)
            or not isinstance(self.rate, int | float)
            or not 0.0 <= self.rate <= 1.0
        ):
            raise FaultSpecError(f"{where}: rate must be in 0..1, got {self.rate!r}")
        for k, lo, hi in (("ticks", 0, 100000), ("bits", 1, 64), ("count", 1, 255), ("seed", 0, 2**63)):
            v = getattr(self, k)
            if v is not None and (isinstance(v, bool) or not isinstance(v, int) or not lo <= v <= hi):
                raise FaultSpecError(f"{where}: {k} must be an integer in {lo}..{hi}, got {v!r}")
        for k in ("tx_errors", "rx_errors"):
            v = getattr(self, k)
            if v is not None and (isinstance(v, bool) or not isinstance(v, int) or not 0 <= v <= 255):
                raise FaultSpecError(f"{where}: {k} must be an integer in 0..255, got {v!r}")
        if self.type == "delay" and self.ticks == 0:
            raise FaultSpecError(f"{where}: delay needs ticks >= 1")
        if self.error is not None and (
            isinstance(self.error, bool)
            or not isinstance(self.error, int)
            or not 0 < self.error <= 0xFFFFFFFF
        ):
            raise FaultSpecError(
                f"{where}: error must be a non-zero 32-bit Axis_Error bit field, got {self.error!r}"
            )
        if self.direction is not None and self.direction not in _DIRECTIONS:
            raise FaultSpecError(
                f"{where}: direction must be one of {', '.join(_DIRECTIONS)}, got {self.direction!r}"
            )
        if self.mode is not None and self.mode not in ("bits", "dlc", "id"):
            raise FaultSpecError(f"{where}: mode must be bits, dlc or id, got {self.mode!r}")
        if self.xor is not None:
            try:
                x = bytes.fromhex(self.xor)
            except (TypeError, ValueError) as e:
                raise FaultSpecError(
                    f"{where}: xor must be hex bytes (e.g. '00000040'), got {self.xor!r}"
                ) from e
            if not 1 <= len(x) <= 8:
                raise FaultSpecError(f"{where}: xor must be 1..8 bytes")
        if self.field is not None and self.field not in ("pos", "vel"):
            raise FaultSpecError(f"{where}: field must be pos or vel, got {self.field!r}")
        if self.value is not None and (
            isinstance(self.value, bool) or not isinstance(self.value, int | float)
        ):
            raise FaultSpecError(f"{where}: value must be a number, got {self.value!r}")
        if self.silence is not None and not isinstance(self.silence, bool):
            raise FaultSpecError(f"{where}: silence must be true or false")
        if self.target is not None:
            if self.type == "silence":
                ok = ("drive1", "drive2", "board", "bus")
                if self.target not in ok:
                    raise FaultSpecError(f"{where}: silence target must be one of {', '.join(ok)}")
            elif self.type in ("nan", "drive_error", "drive_idle"):
                if self.target not in ("drive1", "drive2"):
                    raise FaultSpecError(f"{where}: {self.type} target must be drive1 or drive2")
            else:
                parse_target(self.target, where)

    # --- timing ---------------------------------------------------------------

    @property
    def start_tick(self) -> int:
        return round(self.start_s / TICK_S)

    @property
    def end_tick(self) -> int:
        """First tick after the active window (one-shot types: start + 1)."""
        n = 1 if self.type in _ONE_SHOT else max(1, round(self.duration_s / TICK_S))
        return self.start_tick + n

    def label(self) -> str:
        """Short human description (the matrix's spec column)."""
        r = self.resolved()
        ms = f"{(r.end_tick - r.start_tick)} ms"
        if r.type in ("drop", "delay", "duplicate", "reorder", "corrupt"):
            extra = ""
            if r.type == "delay":
                extra = f" by {_ticks(r.ticks)}"
            elif r.type == "duplicate" and r.ticks:
                extra = f", copy {_ticks(r.ticks)} later"
            elif r.type == "corrupt":
                extra = f" {r.mode}" + (f" xor {r.xor}" if r.mode == "bits" and r.xor else "")
            d = "" if r.direction == "both" else f" {r.direction}"
            rate = f"{(r.rate or 0.0) * 100:g}%"
            tgt = "all frames" if r.target == "all" else r.target
            return f"{r.type}{extra}: {rate} of {tgt}{d}, {ms}"
        if r.type == "silence":
            return f"silence {r.target}, {ms}"
        if r.type == "nan":
            val = math.nan if r.value is None else r.value
            v = "NaN" if math.isnan(val) else f"{val:g}"
            n = r.end_tick - r.start_tick
            return f"{r.target} encoder {r.field} = {v}, {n} frame{'s' if n > 1 else ''}"
        if r.type == "drive_error":
            return f"{r.target} Axis_Error {axis_error_names(r.error or 0)}, {ms}"
        if r.type == "drive_idle":
            return f"{r.target} goes IDLE (no error)"
        if r.type == "bus_off":
            return f"bus-off{' (board off the bus)' if r.silence else ''}, {ms}"
        if r.type == "error_passive":
            return f"error-passive, TEC {r.tx_errors}, {ms}"
        if r.type == "overrun":
            return f"{r.count} tick overrun{'s' if (r.count or 1) > 1 else ''}"
        return r.type


def _ticks(n: int | None) -> str:
    return f"{n} tick{'' if n == 1 else 's'}"


def _check_type(t: Any, where: str) -> None:
    if t not in FAULT_TYPES:
        close = difflib.get_close_matches(str(t), list(FAULT_TYPES), n=2)
        hint = f" (did you mean {' or '.join(close)}?)" if close else ""
        raise FaultSpecError(f"{where}: unknown fault type {t!r}{hint}; known: {', '.join(FAULT_TYPES)}")


def parse_target(target: str, where: str = "fault") -> tuple[int | None, int | None]:
    """``'drive1.encoder'`` -> ``(node 1, cmd 0x09)``; ``'all'`` -> ``(None, None)``.

    A node matches the frames from and to it (drive1: 0x021..0x038; board: its own
    0x201/0x202); the message part (see :data:`MESSAGES`) narrows to one command.
    """
    node_s, _, msg_s = target.partition(".")
    if node_s not in NODES:
        raise FaultSpecError(f"{where}: target node must be one of {', '.join(NODES)}, got {target!r}")
    node = NODES[node_s]
    msg = None
    if msg_s:
        if msg_s not in MESSAGES:
            raise FaultSpecError(
                f"{where}: unknown message {msg_s!r} in target; known: {', '.join(MESSAGES)}"
            )
        msg = MESSAGES[msg_s]
        board_msg = msg_s in ("status", "telemetry")
        if (node == BOARD_NODE) != board_msg and node is not None:
            raise FaultSpecError(f"{where}: {node_s} has no {msg_s} frames")
    return node, msg


def as_specs(faults: Iterable[FaultSpec | Mapping[str, Any]]) -> list[FaultSpec]:
    """Specs from dataclasses or dicts (validated)."""
    out = []
    for k, f in enumerate(faults):
        out.append(f if isinstance(f, FaultSpec) else FaultSpec.from_dict(f, where=f"faults[{k}]"))
        out[-1].validate(where=f"faults[{k}]")
    return out


# --------------------------------------------------------------------------- frame handling


def _copy(
    m: can.Message, arbitration_id: int | None = None, data: bytes | None = None, dlc: int | None = None
) -> can.Message:
    d = bytes(m.data) if data is None else data
    return can.Message(
        timestamp=m.timestamp,
        arbitration_id=m.arbitration_id if arbitration_id is None else arbitration_id,
        is_extended_id=False,
        dlc=len(d) if dlc is None else dlc,
        data=d,
        is_rx=m.is_rx,
        channel=m.channel,
        check=False,
    )


class _FrameFault:
    """State of one frame-level fault (drop, delay, duplicate, reorder, corrupt, nan, silence) in one
    direction (the injector makes one per direction; they share the spec's random stream)."""

    def __init__(self, spec: FaultSpec, rng: random.Random) -> None:
        self.spec = spec
        self.rng = rng
        self.kind = spec.type
        self.k0, self.k1 = spec.start_tick, spec.end_tick
        self.rate = spec.rate if spec.rate is not None else 1.0
        self.affected = 0
        self.node: int | None = None
        self.msg: int | None = None
        self.dirs: tuple[str, ...] = ("to_board", "to_drives")
        t = spec.type
        if t in ("silence", "bus_off"):
            self.kind = "drop"
            self.rate = 1.0
            tgt = spec.target if t == "silence" else "bus"
            if tgt in ("drive1", "drive2"):
                self.node, self.dirs = NODES[tgt], ("to_board",)
            elif tgt == "board":
                self.dirs = ("to_drives",)
        elif t == "nan":
            self.node, self.msg, self.dirs = (
                NODES[spec.target or "drive1"],
                MESSAGES["encoder"],
                ("to_board",),
            )
        else:
            self.node, self.msg = parse_target(spec.target or "all")
            if spec.direction != "both":
                self.dirs = (spec.direction,)  # type: ignore[assignment]
        self.pending: list[
            tuple[int, int, can.Message]
        ] = []  # (due tick, order, frame): delay, lagged copies
        self.held: list[tuple[int, can.Message]] = []  # reorder: (tick held, frame)
        self.seq = 0

    def matches(self, m: can.Message) -> bool:
        fid = m.arbitration_id
        if self.node is not None and fid >> P.CMD_BITS != self.node:
            return False
        if self.msg is not None:
            if self.msg > P.CMD_MASK:
                return fid == self.msg
            return fid & P.CMD_MASK == self.msg and fid >> P.CMD_BITS in P.AXES
        return True

    def _hit(self, i: int, m: can.Message) -> bool:
        if not (self.k0 <= i < self.k1) or not self.matches(m):
            return False
        if self.rate < 1.0 and self.rng.random() >= self.rate:
            return False
        self.affected += 1
        return True

    def release_before(self, i: int) -> list[can.Message]:
        """Frames due at the start of tick ``i`` (delayed ones; reorder frames held too long)."""
        out: list[can.Message] = []
        if self.pending:
            due = sorted(p for p in self.pending if p[0] <= i and p[1] >= 0)
            if due:
                out.extend(m for _, _, m in due)
                self.pending = [p for p in self.pending if not (p[0] <= i and p[1] >= 0)]
        if self.held and i - self.held[0][0] > (self.spec.ticks or 0):
            out.extend(m for _, m in self.held)
            self.held = []
        return out

    def release_after(self, i: int) -> list[can.Message]:
        """Frames due at the end of tick ``i`` (a duplicate's late copy)."""
        if not self.pending:
            return []
        due = sorted(p for p in self.pending if p[0] <= i and p[1] < 0)
        if not due:
            return []
        self.pending = [p for p in self.pending if not (p[0] <= i and p[1] < 0)]
        return [m for _, _, m in due]

    def process(self, i: int, m: can.Message) -> list[can.Message]:
        k = self.kind
        if k == "reorder":
            if self.held and self.matches(m):
                held = [h for _, h in self.held]
                self.held = []
                return [m, *held]
            if self._hit(i, m):
                self.held.append((i, m))
                return []
            return [m]
        if not self._hit(i, m):
            return [m]
        if k == "drop":
            return []
        if k == "delay":
            self.seq += 1
            self.pending.append((i + (self.spec.ticks or 1), self.seq, m))
            return []
        if k == "duplicate":
            lag = self.spec.ticks or 0
            if lag == 0:
                return [m, _copy(m)]
            self.seq += 1
            self.pending.append((i + lag, -self.seq, _copy(m)))  # negative order: after the tick's frames
            return [m]
        if k == "corrupt":
            return [self._corrupt(m)]
        if k == "nan":
            if m.dlc != 8:
                return [m]
            pos, vel = _ENC.unpack(bytes(m.data))
            v = self.spec.value if self.spec.value is not None else math.nan
            pos, vel = (v, vel) if (self.spec.field or "pos") == "pos" else (pos, v)
            return [_copy(m, data=_ENC.pack(pos, vel))]
        raise AssertionError(k)

    def _corrupt(self, m: can.Message) -> can.Message:
        mode = self.spec.mode or "bits"
        data = bytearray(m.data)
        if mode == "bits":
            if self.spec.xor:
                x = bytes.fromhex(self.spec.xor)
                for j in range(min(len(x), len(data))):
                    data[j] ^= x[j]
            elif data:
                nbits = len(data) * 8
                for b in self.rng.sample(range(nbits), min(self.spec.bits or 1, nbits)):
                    data[b // 8] ^= 1 << (b % 8)
            return _copy(m, data=bytes(data))
        if mode == "dlc":
            dlc = self.rng.choice([d for d in range(9) if d != len(data)])
            d2 = bytes(data[:dlc]) + bytes(max(0, dlc - len(data)))
            return _copy(m, data=d2)
        while True:  # "id"
            fid = self.rng.randrange(0x800)
            if fid not in DBC_IDS:
                return _copy(m, arbitration_id=fid)


@dataclass
class Tap:
    """Every frame of a run at the injector, per side, as ``(tick, id, data)``.

    ``drive_tx``: what the drives sent; ``board_rx``: what the firmware received;
    ``board_tx``: what the firmware sent; ``drive_rx``: what reached the drives.
    """

    drive_tx: list[tuple[int, int, bytes]] = field(default_factory=list)
    board_rx: list[tuple[int, int, bytes]] = field(default_factory=list)
    board_tx: list[tuple[int, int, bytes]] = field(default_factory=list)
    drive_rx: list[tuple[int, int, bytes]] = field(default_factory=list)


class Injector(L.FrameInjector):
    """The fault injector (the ``injector`` of :func:`host.lockstep.run_lockstep`).

    :param faults: :class:`FaultSpec` objects or dicts, applied in this order.
    :param seed: base seed of the specs that give none (spec ``k`` uses ``seed * 1000 + k``).
    :param record: keep a :class:`Tap` of every frame (the fault analysis needs it).
    """

    def __init__(
        self, faults: Iterable[FaultSpec | Mapping[str, Any]] = (), seed: int = 0, record: bool = True
    ) -> None:
        self.specs = [s.resolved() for s in as_specs(faults)]
        self.seed = seed
        self.record = record
        self.tap = Tap()
        self.lib: SilLib | None = None
        self.plant: Plant | None = None
        self._frame: list[_FrameFault] = []
        self._actions: list[FaultSpec] = []
        for k, s in enumerate(self.specs):
            rng = random.Random(s.seed if s.seed is not None else seed * 1000 + k)
            if s.type in ("drop", "delay", "duplicate", "reorder", "corrupt", "nan", "silence") or (
                s.type == "bus_off" and s.silence
            ):
                self._frame.append(_FrameFault(s, rng))
            if s.type not in ("drop", "delay", "duplicate", "reorder", "corrupt", "nan", "silence"):
                self._actions.append(s)
        # one state per direction (delayed / held frames never cross over)
        self._to_board = [f for f in self._frame if "to_board" in f.dirs]
        self._to_drives = []
        for f in self._frame:
            if "to_drives" in f.dirs:
                g = f if f.dirs == ("to_drives",) else _FrameFault(f.spec, f.rng)
                g.dirs = ("to_drives",)
                self._to_drives.append(g)
        for f in self._to_board:
            f.dirs = ("to_board",)
        self._health: tuple[int, int, bool, bool] = (0, 0, False, False)
        #: (tick, spec index, what) for every action taken (estop, clear, drive fault, health change).
        self.events: list[tuple[int, int, str]] = []

    # --- the hook -----------------------------------------------------------------

    def start(self, lib: SilLib, plant: Plant) -> None:
        self.lib, self.plant = lib, plant
        self._health = (0, 0, False, False)
        lib.set_health()

    def before_plant(self, i: int) -> None:
        assert self.plant is not None
        for k, s in enumerate(self._actions):
            if s.type == "drive_error" and s.start_tick <= i < s.end_tick:
                d = self.plant.drives[int(s.target[-1])]  # type: ignore[index]
                err = s.error or P.DRV_FAULT
                if (d.axis_error & err) != err or d.axis_state != P.IDLE:
                    d._fault(err)  # the drive's own fault path: latch the error, go IDLE
                    self.events.append((i, k, f"{s.target} Axis_Error |= 0x{err:x}, IDLE"))
            elif s.type == "drive_idle" and i == s.start_tick:
                d = self.plant.drives[int(s.target[-1])]  # type: ignore[index]
                d._set_state(P.IDLE)
                self.events.append((i, k, f"{s.target} IDLE"))

    def before_tick(self, i: int) -> None:
        lib = self.lib
        assert lib is not None
        tec = rec = 0
        off = passive = False
        for k, s in enumerate(self._actions):
            t = s.type
            if t in ("bus_off", "error_passive"):
                if s.start_tick <= i < s.end_tick:
                    if t == "bus_off":
                        off, tec = True, 255
                    else:
                        passive = True
                        tec, rec = max(tec, s.tx_errors or 0), max(rec, s.rx_errors or 0)
                continue
            if i != s.start_tick:
                continue
            if t == "estop":
                lib.request_estop()
            elif t == "overrun":
                for _ in range(s.count or 1):
                    lib.report_overrun()
            elif t == "clear_faults":
                lib.clear_faults()
            else:
                continue
            self.events.append((i, k, t))
        h = (tec, rec, off, passive)
        if h != self._health:
            lib.set_health(tx_errors=tec, rx_errors=rec, bus_off=off, error_passive=passive)
            self.events.append(
                (i, -1, f"health tec={tec} rec={rec} bus_off={int(off)} error_passive={int(passive)}")
            )
            self._health = h

    def _apply(self, i: int, frames: list[can.Message], faults: list[_FrameFault]) -> list[can.Message]:
        if not faults:
            return frames
        out: list[can.Message] = []
        for f in faults:
            out.extend(f.release_before(i))
        for m in frames:
            items = [m]
            for f in faults:
                nxt: list[can.Message] = []
                for g in items:
                    nxt.extend(f.process(i, g))
                items = nxt
                if not items:
                    break
            out.extend(items)
        for f in faults:
            out.extend(f.release_after(i))
        return out

    def to_board(self, i: int, frames: list[can.Message]) -> list[can.Message]:
        if self.record:
            self.tap.drive_tx.extend((i, m.arbitration_id, bytes(m.data)) for m in frames)
        out = self._apply(i, frames, self._to_board)
        if self.record:
            self.tap.board_rx.extend((i, m.arbitration_id, bytes(m.data)) for m in out)
        return out

    def to_drives(self, i: int, frames: list[can.Message]) -> list[can.Message]:
        if self.record:
            self.tap.board_tx.extend((i, m.arbitration_id, bytes(m.data)) for m in frames)
        out = self._apply(i, frames, self._to_drives)
        if self.record:
            self.tap.drive_rx.extend((i, m.arbitration_id, bytes(m.data)) for m in out)
        return out

    def finish(self) -> None:
        if self.lib is not None:
            self.lib.set_health()

    def affected(self) -> list[int]:
        """Frames each frame-level spec acted on (in spec order; actions: 0)."""
        n: dict[int, int] = {}
        for f in (*self._to_board, *self._to_drives):
            n[id(f.spec)] = n.get(id(f.spec), 0) + f.affected
        return [n.get(id(s), 0) for s in self.specs]


# --------------------------------------------------------------------------- scenarios with [[faults]]


def load_scenario(
    name_or_path: str, overrides: Sequence[str] = (), firmware_names: Iterable[str] | None = None
) -> tuple[S.Scenario, list[FaultSpec]]:
    """A scenario with optional ``[[faults]]`` tables -> ``(Scenario, specs)`` (:func:`host.scenario.load`
    validates both; the specs are ``scenario.faults``)."""
    scn = S.load(name_or_path, overrides, firmware_names=firmware_names)
    return scn, list(scn.faults)


# --------------------------------------------------------------------------- analysis (from the bus)


@dataclass
class BusView:
    """Decoded frames of a :class:`Tap` (numpy arrays, one row per frame)."""

    torque_tick: np.ndarray  # board_tx Set_Input_Torque
    torque_axis: np.ndarray
    torque_Nm: np.ndarray
    status_tick: np.ndarray  # board_tx Board_Status
    status_state: np.ndarray
    status_fault: np.ndarray
    status_tec: np.ndarray
    status_rec: np.ndarray
    idle_tick: np.ndarray  # board_tx Set_Axis_State(IDLE) (either axis)
    estop_tick: np.ndarray  # board_tx Estop (either axis)
    clear_tick: np.ndarray  # board_tx Clear_Errors
    clear_ax: np.ndarray
    hb_tick: np.ndarray  # board_rx heartbeats
    hb_axis: np.ndarray
    hb_error: np.ndarray
    hb_state: np.ndarray

    @classmethod
    def from_tap(cls, tap: Tap) -> BusView:
        tq: list[tuple[int, int, float]] = []
        st: list[tuple[int, int, int, int, int]] = []
        idle: list[int] = []
        estop: list[int] = []
        clear: list[int] = []
        clear_ax: list[int] = []
        for i, fid, data in tap.board_tx:
            if fid in TORQUE_IDS:
                tq.append((i, TORQUE_IDS[fid], _F32.unpack(data)[0] if len(data) == 4 else math.nan))
            elif fid == P.BOARD_STATUS_ID and len(data) == 8:
                st.append((i, data[0], data[1], data[6], data[7]))
            elif fid in AXIS_STATE_IDS and len(data) == 4 and _U32.unpack(data)[0] == P.IDLE:
                idle.append(i)
            elif fid in ESTOP_IDS:
                estop.append(i)
            elif fid in CLEAR_IDS:
                clear.append(i)
                clear_ax.append(CLEAR_IDS[fid])
        hb = [
            (i, HEARTBEAT_IDS[fid], *_HB.unpack(data)[:2])
            for i, fid, data in tap.board_rx
            if fid in HEARTBEAT_IDS and len(data) == 8
        ]
        tqa = np.array(tq, dtype=float).reshape(-1, 3)
        sta = np.array(st, dtype=np.int64).reshape(-1, 5)
        hba = np.array(hb, dtype=np.int64).reshape(-1, 4)
        return cls(
            torque_tick=tqa[:, 0].astype(np.int64),
            torque_axis=tqa[:, 1].astype(np.int64),
            torque_Nm=tqa[:, 2],
            status_tick=sta[:, 0],
            status_state=sta[:, 1],
            status_fault=sta[:, 2],
            status_tec=sta[:, 3],
            status_rec=sta[:, 4],
            idle_tick=np.array(idle, dtype=np.int64),
            estop_tick=np.array(estop, dtype=np.int64),
            clear_tick=np.array(clear, dtype=np.int64),
            clear_ax=np.array(clear_ax, dtype=np.int64),
            hb_tick=hba[:, 0],
            hb_axis=hba[:, 1],
            hb_error=hba[:, 2],
            hb_state=hba[:, 3],
        )


@dataclass
class Outcome:
    """What the bus (and the plant) show around one injected fault; ticks are ms from power-on."""

    onset_tick: int
    end_tick: int  # first tick after the fault's window(s)
    clear_tick: int | None  # the clear_faults action, if any
    detect_tick: int | None  # the fault tick: first Set_Axis_State(IDLE) after the onset, minus 1
    code: str  # Fault_Code of the first FAULT Board_Status after the onset ("NONE": none)
    status_fault_tick: int | None  # first Board_Status with Ctrl_State FAULT after the onset
    zero_tick: int | None  # detected faults: from here on every commanded torque is 0 (to the clear)
    last_torque_tick: int | None  # detected faults: last Set_Input_Torque before the clear
    max_tau_after_detect_Nm: float | None
    nonfinite_torques: int  # Set_Input_Torque frames with NaN/Inf (whole run)
    torque_frames: int
    zero_torque_ticks: int  # ticks in [onset, onset + 1 s) (to the clear) with both torques 0
    peak_tau_Nm: float  # max |commanded torque| from the onset to the detection (or 1 s)
    applied_off_tick: int | None  # detected: from here on the drives apply 0 N m (to the clear)
    drives_end: list[
        tuple[str, str]
    ]  # per drive: (Axis_State, Axis_Error) of its last heartbeat before the clear
    states: list[str]  # Board_Status Ctrl_State sequence from the onset (repeats collapsed)
    kept_tracking: bool  # every Board_Status from the onset on says TRACKING
    rms_mm: float | None  # true tracking error, RMS over [onset, onset + 1 s) (if tracking throughout)
    max_err_mm: float | None
    recovered: bool | None  # after the clear: WAIT_DRIVES, then TRACKING, no new FAULT
    retrack_ms: float | None  # clear -> first TRACKING Board_Status
    estops_sent: int
    max_tec: int  # Board_Status Can_Tx_Errors maximum from the onset

    def ms(self, tick: int | None) -> float | None:
        return None if tick is None else float(tick - self.onset_tick)


def analyze(res: L.LockstepResult, inj: Injector, onset_tick: int | None = None) -> Outcome:
    """Measure an injected run from the frames on the bus (see :class:`Outcome`).

    :param onset_tick: default: the first tick of the earliest fault.
    """
    bv = BusView.from_tap(inj.tap)
    faults = [s for s in inj.specs if s.type != "clear_faults"]
    clears = [s.start_tick for s in inj.specs if s.type == "clear_faults"]
    n = res.t_s.size
    onset = onset_tick if onset_tick is not None else min((s.start_tick for s in faults), default=0)
    end = max((s.end_tick for s in faults), default=onset)
    clear = min((c for c in clears if c >= onset), default=None)
    ep_end = clear if clear is not None else n  # the fault episode: [onset, ep_end)

    idle_after = bv.idle_tick[(bv.idle_tick > onset) & (bv.idle_tick < ep_end)]
    detect = int(idle_after[0]) - 1 if idle_after.size else None
    sf = (bv.status_tick >= onset) & (bv.status_state == STATE_FAULT)
    status_fault_tick = int(bv.status_tick[sf][0]) if sf.any() else None
    code = fault_name(int(bv.status_fault[sf][0])) if sf.any() else "NONE"

    ep = (bv.torque_tick >= onset) & (bv.torque_tick < ep_end)
    tq_t, tq_v = bv.torque_tick[ep], bv.torque_Nm[ep]
    zero_tick = last_tq = max_after = applied_off = None
    if detect is not None:
        nz = tq_t[tq_v != 0.0]
        zero_tick = int(nz[-1]) + 1 if nz.size else onset
        last_tq = int(tq_t[-1]) if tq_t.size else None
        after = tq_v[tq_t >= detect]
        max_after = float(np.max(np.abs(after))) if after.size else 0.0
        app = np.abs(res.tau_Nm[onset:ep_end]).max(axis=1) != 0.0
        nzi = np.nonzero(app)[0]
        applied_off = onset + int(nzi[-1]) + 1 if nzi.size else onset
    # ticks with both commanded torques zero, over the second after the onset
    w_end = min(onset + 1000, ep_end)
    zt = 0
    win = (bv.torque_tick >= onset) & (bv.torque_tick < w_end)
    if win.any():
        ticks = np.unique(bv.torque_tick[win])
        nzt = np.unique(bv.torque_tick[win & (bv.torque_Nm != 0.0)])
        zt = int(ticks.size - nzt.size)
    nonfinite = int(np.count_nonzero(~np.isfinite(bv.torque_Nm)))
    pk_end = detect if detect is not None else w_end
    pk = (bv.torque_tick >= onset) & (bv.torque_tick < max(pk_end, onset + 1))
    peak = float(np.max(np.abs(bv.torque_Nm[pk]))) if pk.any() else 0.0

    drives_end: list[tuple[str, str]] = []
    for ax in P.AXES:
        sel = (bv.hb_axis == ax) & (bv.hb_tick < ep_end)
        if sel.any():
            j = np.nonzero(sel)[0][-1]
            drives_end.append((axis_state_name(int(bv.hb_state[j])), axis_error_names(int(bv.hb_error[j]))))
        else:
            drives_end.append(("-", "-"))

    after = bv.status_tick >= onset
    seq: list[str] = []
    for s in bv.status_state[after]:
        name = state_name(int(s))
        if not seq or seq[-1] != name:
            seq.append(name)
    kept = bool(after.any()) and bool(np.all(bv.status_state[after] == STATE_TRACKING))

    rms = mx = None
    w1 = min(onset + 1000, n)
    if w1 > onset and bool(np.all(res.tracking[onset:w1])) and bool(np.all(np.isfinite(res.xd_m[onset:w1]))):
        e = M.error_norm_m(M.ee_position(res.q_rad[onset:w1], L.arm_params(res.scenario)), res.xd_m[onset:w1])
        rms, mx = M.rms(e) * 1e3, float(np.max(e)) * 1e3

    recovered = retrack = None
    if clear is not None:
        # Recovery path on the bus: Clear_Errors to both drives (sent only on leaving FAULT for
        # WAIT_DRIVES), then Board_Status leaves FAULT for WAIT_DRIVES / ENABLING (either may fall
        # between two 10 ms status frames), APPROACH .. TRACKING, and no FAULT again.
        sel = bv.status_tick >= clear
        states, ticks = bv.status_state[sel], bv.status_tick[sel]
        cleared = np.unique(bv.clear_ax[bv.clear_tick >= clear]).size == 2
        recovered = False
        first = np.nonzero(states != STATE_FAULT)[0]
        if cleared and first.size:
            rest = states[first[0] :]
            order = [int(x) for x in rest]
            tr = np.nonzero(rest == STATE_TRACKING)[0]
            if (
                order[0] in (1, 2)
                and 3 in order
                and tr.size
                and order.index(3) < int(tr[0])
                and not np.any(rest == STATE_FAULT)
            ):
                recovered = True
                retrack = float(ticks[first[0] + tr[0]] - clear)
    est = int(np.count_nonzero((bv.estop_tick >= onset) & (bv.estop_tick < ep_end)))
    tec = bv.status_tec[after]
    return Outcome(
        onset_tick=onset,
        end_tick=end,
        clear_tick=clear,
        detect_tick=detect,
        code=code,
        status_fault_tick=status_fault_tick,
        zero_tick=zero_tick,
        last_torque_tick=last_tq,
        max_tau_after_detect_Nm=max_after,
        nonfinite_torques=nonfinite,
        torque_frames=int(bv.torque_Nm.size),
        zero_torque_ticks=zt,
        peak_tau_Nm=peak,
        applied_off_tick=applied_off,
        drives_end=drives_end,
        states=seq,
        kept_tracking=kept,
        rms_mm=rms,
        max_err_mm=mx,
        recovered=recovered,
        retrack_ms=retrack,
        estops_sent=est,
        max_tec=int(tec.max()) if tec.size else 0,
    )


# --------------------------------------------------------------------------- a scenario run with [[faults]]


def tracking_segments(tracking: np.ndarray) -> list[tuple[int, int]]:
    """``[start, end)`` tick ranges of the runs of ``True`` in a tracking mask."""
    m = np.concatenate(([False], np.asarray(tracking, dtype=bool), [False])).astype(np.int8)
    edges = np.nonzero(np.diff(m))[0]
    return [(int(a), int(b)) for a, b in edges.reshape(-1, 2)]


def segment_reference(res: L.LockstepResult) -> np.ndarray:
    """``X_d(t)`` restarted at every tracking segment, NaN outside tracking.

    After a recovery the firmware approaches the path's start again and its reference restarts
    there (checked against its own Delta X); the harness's ``xd_m`` runs on from the first start.
    """
    xd = np.full((res.t_s.size, 2), np.nan)
    for a, b in tracking_segments(res.tracking):
        xd[a:b] = M.PAPER_CIRCLE.eval(res.t_s[a:b] - res.t_s[a])[0]
    return xd


def outcome_summary(o: Outcome) -> dict[str, Any]:
    """The fault outcome for metrics.json and the console: times in ms after the first fault."""
    return {
        "onset_s": o.onset_tick * TICK_S,
        "code": o.code,
        "detect_ms": o.ms(o.detect_tick),
        "zero_torque_from_ms": o.ms(o.zero_tick),
        "drives_apply_zero_from_ms": o.ms(o.applied_off_tick),
        "zero_torque_ticks_1s": o.zero_torque_ticks,
        "nonfinite_torques": o.nonfinite_torques,
        "kept_tracking": o.kept_tracking,
        "states": list(o.states),
        "cleared_at_s": None if o.clear_tick is None else o.clear_tick * TICK_S,
        "recovered": o.recovered,
        "retrack_ms": o.retrack_ms,
        "rms_1s_after_mm": o.rms_mm,
    }


#: Metrics of the tracking segment after a recovery (``metrics["after_recovery"]``).
_AFTER_KEYS = (
    "tracking_start_s",
    "tracking_s",
    "rms_track_mm",
    "rms_window_mm",
    "max_window_mm",
    "settle_1mm_s",
    "peak_torque_Nm",
    "tv_ratio",
)


def fault_checks(scn: S.Scenario, m: Mapping[str, Any]) -> list[dict[str, Any]]:
    """The ``[thresholds]`` that judge the injected faults, from the metrics of :func:`run_scenario`
    (``m["fault"]``: :func:`outcome_summary`; ``m["after_recovery"]``): ``expect_fault``,
    ``zero_torque_ms``, ``require_recovery``, ``recovery_rms_window_mm``, and always: no NaN/Inf
    torque commanded."""
    th = scn.values["thresholds"]
    f = m["fault"]

    def check(name: str, value: Any, limit: Any, ok: bool) -> dict[str, Any]:
        return {"name": name, "value": value, "limit": limit, "ok": bool(ok)}

    out = [check("no_nonfinite_torque", f["nonfinite_torques"], 0, f["nonfinite_torques"] == 0)]
    if th["expect_fault"] is not None:
        out.append(check("fault_code", f["code"], th["expect_fault"], f["code"] == th["expect_fault"]))
    lim = th["zero_torque_ms"]
    if lim is not None:
        v = f["zero_torque_from_ms"]
        out.append(check("zero_torque_ms", v, lim, v is not None and v <= lim))
    if th["require_recovery"]:
        out.append(check("recovered", f["recovered"], True, bool(f["recovered"])))
    lim = th["recovery_rms_window_mm"]
    if lim is not None:
        v = (m.get("after_recovery") or {}).get("rms_window_mm")
        out.append(check("recovery_rms_window_mm", v, lim, v is not None and v <= lim))
    return out


def run_scenario(
    scn: S.Scenario,
    variant: str = "float",
    out_dir: Path | None = None,
    plots: bool = True,
    trace: bool = True,
    progress: L.ProgressFn | None = None,
    lib: SilLib | None = None,
    seed: int = 0,
) -> L.RunReport:
    """:func:`host.lockstep.run_scenario` for a scenario with ``[[faults]]``: the same outputs
    (``trace.log``, ``metrics.json``, the PNGs) from a run with the :class:`Injector`, plus the
    fault outcome measured on the bus (:func:`analyze`).

    ``metrics`` are those of a good run over the first tracking segment (the whole run if the
    arm kept TRACKING; up to the fault if one latched), ``metrics["fault"]`` the outcome
    (:func:`outcome_summary`) and, after a recovery, ``metrics["after_recovery"]`` the metrics
    of the last tracking segment (from its own start). The plots show every segment, each
    against the reference restarted at its start (:func:`segment_reference`).
    """
    if out_dir is None:
        out_dir = L.OUT_ROOT / (scn.name if variant == "float" else f"{scn.name}-{variant}")
    out_dir.mkdir(parents=True, exist_ok=True)
    trace_path = out_dir / "trace.log" if trace else None
    inj = Injector(scn.faults, seed=seed)
    res = L.run_lockstep(scn, variant, trace_path=trace_path, lib=lib, progress=progress, injector=inj)
    full = replace(res, xd_m=segment_reference(res))
    o = analyze(full, inj)
    segs = tracking_segments(full.tracking)
    first = full
    if len(segs) > 1:
        a, b = segs[0]
        mask = np.zeros_like(full.tracking)
        mask[a:b] = True
        first = replace(full, tracking=mask)
    m = first.metrics()
    m["tracking_segments"] = len(segs)
    m["fault"] = outcome_summary(o)
    if len(segs) > 1:
        a, b = segs[-1]
        mask = np.zeros_like(full.tracking)
        mask[a:b] = True
        after = replace(full, tracking=mask).metrics()
        m["after_recovery"] = {k: after.get(k) for k in _AFTER_KEYS}
    checks = L.check_thresholds(scn, m) + fault_checks(scn, m)
    files: list[Path] = [trace_path] if trace_path is not None else []
    oc = asdict(o)
    doc = {
        **L.run_document(scn, res, m, checks),
        "fault_outcome": oc,
        "fault_frames": inj.affected(),
        "fault_events": [{"tick": i, "spec": k, "what": w} for i, k, w in inj.events],
    }
    mpath = out_dir / "metrics.json"
    mpath.write_text(json.dumps(doc, indent=2, sort_keys=False) + "\n")
    files.append(mpath)
    if plots:
        from host import plots as PL

        files.extend(PL.plot_run(full, out_dir))
    return L.RunReport(result=full, metrics=m, checks=checks, out_dir=out_dir, files=files)


# --------------------------------------------------------------------------- the matrix


#: Base of the matrix: the paper's 90% experiment (tuned NSMC, est_scale 0.1), 4.3 s from power-on
#: (TRACKING from 0.71 s; the faults start at 3 s; a latched fault is cleared 50 ms after its window,
#: and the app is back in TRACKING about 0.75 s later).
MATRIX_SCENARIO = "tuned-90-minus"
MATRIX_DURATION_S = 4.3
ONSET_S = 3.0
CLEAR_AFTER_S = 0.05


#: Cases the firmware does not detect and that degrade tracking (no RMS bound; see docs/faults.md).
DEGRADED = ("delay-1tick-sustained", "delay-2ticks-sustained")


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
        (_f("delay", duration_s=1.0, ticks=1),),
        "NONE",
        rule="every frame 1 ms later each way for 1 s: loop delay 3 ms instead of 1, not detectable",
    ),
    Case(
        "delay-2ticks-sustained",
        (_f("delay", duration_s=0.5, ticks=2, target="all.encoder"),),
        "NONE",
        rule="encoder stream 2 ms late for 0.5 s: stale samples used as fresh, not detectable",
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
        0,
        0,
        _NOW + "; off the bus, the drives stop on their 10 ms watchdog",
    ),
    Case("tick-overrun", (_f("overrun"),), "TICK_OVERRUN", 0, 0, _NOW),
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
    result: L.LockstepResult
    injector: Injector
    outcome: Outcome
    wall_s: float


def matrix_scenario(name: str = MATRIX_SCENARIO, duration_s: float = MATRIX_DURATION_S) -> S.Scenario:
    return S.load(name, [f"run.duration_s={duration_s}"])


def run_case(
    c: Case | str,
    variant: str = "float",
    scenario: S.Scenario | None = None,
    lib: SilLib | None = None,
    trace_path: Path | None = None,
) -> CaseRun:
    """One matrix row: the scenario with the case's faults (and the clear), analysed."""
    c = case(c) if isinstance(c, str) else c
    scn = scenario or matrix_scenario()
    inj = Injector(c.specs())
    t0 = time.perf_counter()
    res = L.run_lockstep(scn, variant, trace_path=trace_path, lib=lib, injector=inj)
    onset = None if c.faults else round(ONSET_S / TICK_S)
    return CaseRun(c, variant, res, inj, analyze(res, inj, onset), time.perf_counter() - t0)


def _num(v: float | None, nd: int = 0) -> str:
    if v is None:
        return "-"
    return f"{v:.{nd}f}"


MATRIX_HEADER = (
    (
        "| fault | injected (from t = 3 s) | expected | detected | fault tick (ms) | zero torque from (ms) "
        "| max \\|tau\\| cmd after detection (N m) | peak \\|tau\\| cmd until detection or 1 s (N m) | NaN/Inf commanded "
        "| drives apply 0 from (ms) | drives at clear | recovered | RMS 1 s after (mm) |"
    ),
    "|---|---|---|---|---|---|---|---|---|---|---|---|---|",
)


def matrix_row(r: CaseRun) -> str:
    o, c = r.outcome, r.case
    spec = "; ".join(f.label() for f in c.faults) or "nothing (reference)"
    if c.latched:
        drives = ", ".join(f"{s}{'' if e == 'NONE' else ' ' + e}" for s, e in o.drives_end)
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


# --------------------------------------------------------------------------- command line


def _cmd_matrix(a: argparse.Namespace) -> int:
    names = [n.strip() for n in a.cases.split(",") if n.strip()] if a.cases else None
    if names is None and a.variant == "fixed" and not a.all:
        names = list(FIXED_CASES)
    t0 = time.perf_counter()
    runs = run_matrix(a.variant, names, a.scenario, progress=not a.quiet)
    print(
        f"Fault matrix, {a.scenario} ({a.variant} build), {MATRIX_DURATION_S:g} s runs; times in ms after the "
        f"injection at t = {ONSET_S:g} s; `python -m host.faults matrix --variant {a.variant}`\n"
    )
    print(matrix_markdown(runs))
    bad = [r.case.name for r in runs if r.outcome.code != r.case.expect or r.outcome.nonfinite_torques]
    print(
        f"\n{len(runs)} cases in {time.perf_counter() - t0:.1f} s wall"
        + (f"; NOT as expected: {', '.join(bad)}" if bad else "; all as expected")
    )
    return 1 if bad else 0


def _cmd_types(a: argparse.Namespace) -> int:
    for t, opts in FAULT_TYPES.items():
        o = ", ".join(f"{k}={v!r}" for k, v in opts.items())
        print(f"{t:14s} {FAULT_HELP[t]}\n{'':14s} options: {o or '-'}")
    return 0


def main(argv: Sequence[str] | None = None) -> int:
    args = list(sys.argv[1:] if argv is None else argv)
    if args[:1] == ["run"]:  # one run command: nsm-sil run (trace, metrics.json, plots, exit status)
        from host import sil

        return sil.main(args)
    ap = argparse.ArgumentParser(
        prog="python -m host.faults", description="SIL fault injection (docs/faults.md)"
    )
    sub = ap.add_subparsers(dest="cmd", required=True)
    p = sub.add_parser("matrix", help="run the fault matrix and print it as Markdown")
    p.add_argument("--variant", choices=("float", "fixed"), default="float")
    p.add_argument("--scenario", default=MATRIX_SCENARIO)
    p.add_argument("--cases", help=f"comma-separated subset of: {', '.join(CASE_NAMES)}")
    p.add_argument(
        "--all",
        action="store_true",
        help="with --variant fixed: every case (default: the representative ones)",
    )
    p.add_argument("--quiet", action="store_true", help="no progress on stderr")
    p.set_defaults(fn=_cmd_matrix)
    sub.add_parser(
        "run",
        help="= nsm-sil run: a scenario with [[faults]] tables -> trace.log, metrics.json (with the fault "
        "outcome), plots (`run --help` for the options)",
    )
    p = sub.add_parser("types", help="list the fault types and their options")
    p.set_defaults(fn=_cmd_types)
    a = ap.parse_args(args)
    try:
        return int(a.fn(a))
    except (S.ScenarioError, FaultSpecError, KeyError) as e:
        print(f"error: {e}", file=sys.stderr)
        return 2


if __name__ == "__main__":
    sys.exit(main())
