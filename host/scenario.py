"""SIL scenarios: plain TOML files in ``scenarios/`` (one per experiment), validated.

Format (every key, its type, range and default: :data:`SCHEMA`; docs/sil.md)::

    description = "..."                 # required

    [firmware]                          # parameters of the firmware (nsm_sil_param_set)
    preset = "tuned"                    # paper-a | paper-b | tuned | robust (or 0..3); applied first
    law = "nsmc"                        # nsmc | adaptive | pd | jt_pd (or 0..3)
    # any other firmware parameter by its name, e.g. kd1 = 300.0, lambda = 220.0

    [jacobian]                          # the paper's "X% uncertainty" of the Jacobian
    uncertainty_pct = 90                # U
    direction = "minus"                 # minus: est_scale = 1 - U/100, plus: 1 + U/100
    # (or give firmware.est_scale directly; not both)

    [path]
    offset_m = [0.05, 0.0]              # approach target = circle start + offset (firmware offset_x/y)
    approach_s = 1.0
    hold_s = 0.2
    laps = 0                            # 0 = track until the end of the run

    [arm]
    start_m = [0.05, 0.0]               # start at rest at circle start + this (or start_q_rad = [q1, q2])
    elbow = "down"                      # down: q2 > 0, up: q2 < 0 (for start_m and the perfect tracker)
    payload_kg = 0.0
    gravity = false                     # false: horizontal plane (default), true: vertical, -y
    viscous_Nm_s_rad = [0.0, 0.0]
    coulomb_Nm = [0.0, 0.0]

    [drive]
    cpr = 1048576                       # encoder counts per turn (default 65536; 0 = ideal encoder)
    pll_bandwidth_rad_s = 1000.0        # velocity-estimate PLL (0 = report the true velocity)
    torque_limit_Nm = [60.0, 20.0]

    [run]
    duration_s = 6.0                    # simulated time from power-on
    window_s = 1.0                      # metric window: t >= this many seconds of tracking
    transport_delay_ms = 1.0            # 1: the plant's own step; < 1: diagnostic split step

    [thresholds]                        # pass/fail; each one optional
    rms_window_mm = 0.5
    ...
    expect_fault = "FEEDBACK_TIMEOUT"   # with [[faults]]: the Fault_Code the run must report
    require_recovery = true             # with [[faults]] and a clear_faults: back to TRACKING

    [[faults]]                          # fault injection (host/faults.py, docs/sil.md), one table each
    type = "silence"
    target = "drive1"
    start_s = 3.0
    duration_s = 0.02

Overrides: ``--set section.key=value`` (value in TOML syntax: ``1e-3``,
``[0.05, 0]``, ``"pd"``); a bare ``key=value`` works when the key exists in
one section only (``kd1=300`` is ``firmware.kd1``). ``faults=[]`` drops the
``[[faults]]`` (the same run without them); ``faults=[{type="estop", start_s=3.0}]``
replaces them.
"""

from __future__ import annotations

import copy
import difflib
import math
import tomllib
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from host.fault_spec import FaultSpec, FaultSpecError
from host.vocab import FAULT_NAMES, LAWS, PATH_START_M, PRESETS

SCENARIO_DIR: Path = Path(__file__).resolve().parent.parent / "scenarios"


class ScenarioError(ValueError):
    """A scenario file or override is invalid (message says where and why)."""


@dataclass(frozen=True)
class Key:
    """One scenario key: kind, default, range and a one-line help."""

    kind: str  # "float", "int", "bool", "str", "vec2", "choice"
    default: Any
    help: str
    lo: float | None = None
    hi: float | None = None
    choices: tuple[str, ...] = ()


_INF = math.inf

#: ``[path] type`` -> the firmware's ``path_type`` (nsm_path_type; "paper" = 0 sets no path_* parameter).
PATH_TYPE_CODES: dict[str, int] = {"paper": 0, "circle": 1, "line": 2, "p2p": 3, "hold": 4}
PATH_TYPES: tuple[str, ...] = tuple(PATH_TYPE_CODES)

#: Every section and key a scenario may hold (besides the free-form [firmware] table).
SCHEMA: dict[str, dict[str, Key]] = {
    "jacobian": {
        "uncertainty_pct": Key("float", 0.0, "Jacobian uncertainty U in percent", 0.0, 99.0),
        "direction": Key(
            "choice", "minus", "est_scale = 1 - U/100 (minus) or 1 + U/100 (plus)", choices=("minus", "plus")
        ),
    },
    "path": {
        "offset_m": Key("vec2", [0.0, 0.0], "approach target = circle start + offset, m", -0.2, 0.2),
        "approach_s": Key("float", 1.0, "duration of the approach move, s", 0.001, 30.0),
        "hold_s": Key("float", 0.2, "hold at the approach target before tracking, s", 0.0, 30.0),
        "laps": Key("int", 0, "laps of the circle before STOPPED (0 = forever)", 0, 10000),
        # the user path (firmware/core/nsm_path.h); "paper" keeps the paper's circle (and the traces as they were)
        "type": Key(
            "choice",
            "paper",
            "paper (the paper's circle) | circle | line (trapezoidal speed) | p2p (quintic) | hold",
            choices=PATH_TYPES,
        ),
        "centre_m": Key("vec2", [0.5, 0.0], "circle: centre, m", -1.0, 1.0),
        "radius_m": Key("float", 0.1, "circle: radius, m", 0.0, 1.0),
        "period_s": Key("float", 2.5, "circle: time per lap; hold: its duration, s", 0.0, 3600.0),
        "phase0_rad": Key("float", 0.0, "circle: phase at the start (0 = +x of the centre), rad", -7.0, 7.0),
        "direction": Key("choice", "ccw", "circle: ccw | cw", choices=("ccw", "cw")),
        "from_m": Key("vec2", [0.45, -0.05], "line / p2p: start point; hold: the point, m", -1.0, 1.0),
        "to_m": Key("vec2", [0.55, 0.05], "line / p2p: end point, m", -1.0, 1.0),
        "v_max_m_s": Key("float", 0.1, "line / p2p: speed limit, m/s", 0.0, 10.0),
        "a_max_m_s2": Key("float", 0.5, "line / p2p: acceleration limit, m/s^2", 0.0, 100.0),
    },
    "arm": {
        "start_m": Key("vec2", [0.0, 0.0], "start at rest at circle start + this, m", -0.45, 0.45),
        "start_q_rad": Key(
            "vec2", None, "start at rest at these joint angles, rad (instead of start_m)", -math.pi, math.pi
        ),
        "elbow": Key("choice", "down", "elbow branch: down = q2 > 0, up = q2 < 0", choices=("down", "up")),
        "payload_kg": Key("float", 0.0, "point mass at the end effector, kg", 0.0, 20.0),
        "gravity": Key("bool", False, "true: vertical plane (gravity -y); false: horizontal plane"),
        "viscous_Nm_s_rad": Key("vec2", [0.0, 0.0], "viscous joint friction, N m s/rad", 0.0, 50.0),
        "coulomb_Nm": Key("vec2", [0.0, 0.0], "Coulomb joint friction, N m", 0.0, 5.0),
        "coulomb_eps_rad_s": Key(
            "float", 0.01, "velocity scale of the smooth Coulomb law, rad/s", 1e-4, 10.0
        ),
    },
    "drive": {
        "cpr": Key("int", 65536, "encoder counts per turn (0 = ideal encoder)", 0, 2**31 - 1),
        "pll_bandwidth_rad_s": Key(
            "float", 1000.0, "drive velocity-estimate PLL bandwidth (0 = true velocity)", 0.0, 4000.0
        ),
        "torque_limit_Nm": Key("vec2", [60.0, 20.0], "drive torque clamp per joint, N m", 0.0, 1000.0),
        "watchdog_ms": Key("float", 10.0, "drive command watchdog (0 = off), ms", 0.0, 1000.0),
    },
    "run": {
        "duration_s": Key("float", 6.0, "simulated time from power-on, s", 0.01, 3600.0),
        "window_s": Key("float", 1.0, "metric window: t >= this many seconds of tracking", 0.0, 3600.0),
        "transport_delay_ms": Key(
            "float",
            1.0,
            "encoder sample to torque applied, ms: 1 = the plant's own "
            "step (drives act at their next 1 ms step); below 1 the harness splits the "
            "arm step (diagnostic; 0 = no delay, as an analytic loop)",
            0.0,
            1.0,
        ),
    },
    "thresholds": {
        "rms_window_mm": Key("float", None, "max RMS error over the window, mm", 0.0, _INF),
        "rms_track_mm": Key("float", None, "max RMS error over the whole tracking phase, mm", 0.0, _INF),
        "max_window_mm": Key("float", None, "max error over the window, mm", 0.0, _INF),
        "settle_1mm_s": Key("float", None, "latest time to stay under 1 mm, s of tracking", 0.0, _INF),
        "peak_torque_Nm": Key("vec2", None, "max peak torque per joint, N m", 0.0, _INF),
        "tv_ratio": Key("float", None, "max TV/s over the perfect tracker's, either joint", 0.0, _INF),
        "require_tracking": Key("bool", True, "the run must reach TRACKING"),
        "allow_fault": Key("bool", False, "a FAULT does not fail the run"),
        # with [[faults]] only (host/faults.py judges them from the bus)
        "expect_fault": Key(
            "choice",
            None,
            "with [[faults]]: the Fault_Code the firmware must report after the first fault (NONE: none)",
            choices=tuple(FAULT_NAMES.values()),
        ),
        "zero_torque_ms": Key(
            "float",
            None,
            "with [[faults]]: zero torque commanded from at most this many ms after the first fault",
            0.0,
            _INF,
        ),
        "require_recovery": Key(
            "bool",
            False,
            "with [[faults]] and a clear_faults: the app goes back through WAIT_DRIVES to TRACKING",
        ),
        "recovery_rms_window_mm": Key(
            "float",
            None,
            "with [[faults]]: max RMS error over t >= window_s of the tracking segment after the recovery, mm",
            0.0,
            _INF,
        ),
    },
}
#: Threshold keys that only make sense with ``[[faults]]``.
FAULT_THRESHOLDS = ("expect_fault", "zero_torque_ms", "require_recovery", "recovery_rms_window_mm")

#: Firmware parameters (firmware/core/nsm_param_table.c, the keys of `nsm_linux --param`) with their
#: accepted ranges, so a scenario is checked without loading the library; the library checks again.
#: A key outside this table is accepted if the loaded SIL library knows it.
FIRMWARE_KEYS: dict[str, tuple[float, float]] = {
    "kd1": (0.0, 1e4),
    "kd2": (0.0, 1e4),
    "alpha1": (0.0, 1e3),
    "alpha2": (0.0, 1e3),
    "ki1": (0.0, 1e3),
    "ki2": (0.0, 1e3),
    "kappa": (0.0, 1e3),
    "gamma": (0.0, 1e4),
    "lambda": (0.0, 1e4),
    "gamma_norm": (0.0, 1e4),
    "sigma_smooth": (0, 1),
    "est_scale": (0.0, 10.0),
    "l1_est": (0.0, 10.0),
    "l2_est": (0.0, 10.0),
    "tau_max1": (0.0, 1000.0),
    "tau_max2": (0.0, 1000.0),
    "sin_q2_min": (0.0, 0.99),
    "w_max": (0.0, 3e4),
    "sigma_max": (0.0, 3e4),
    "gamma_theta": (0.0, 1e4),
    "theta_max": (0.0, 3e4),
    "kp_jt1": (0.0, 3e4),
    "kp_jt2": (0.0, 3e4),
    "kv_jt1": (0.0, 3e4),
    "kv_jt2": (0.0, 3e4),
    "reset_weights": (0, 1),
    "feedback_timeout_ticks": (1, 1e6),
    "feedback_hold_ticks": (0, 1e6),
    "heartbeat_timeout_ticks": (1, 1e6),
    "enable_timeout_ticks": (1, 1e6),
    "status_period_ticks": (1, 1e6),
    "telemetry_period_ticks": (1, 1e6),
    "q1_min": (-10.0, 10.0),
    "q1_max": (-10.0, 10.0),
    "q2_min": (-10.0, 10.0),
    "q2_max": (-10.0, 10.0),
    "r_min": (0.0, 2.0),
    "r_max": (0.0, 2.0),
    "max_jump": (0.0, 1.0),
    "qd_max": (0.0, 1000.0),
    "track_err_max": (0.0, 10.0),
    "track_err_ticks": (0, 1e6),
    "max_dqd": (0.0, 1000.0),
    "khat_rate": (0.0, 100.0),
    "khat_min": (0.0, 100.0),
    "khat_max": (0.0, 100.0),
    "learn_in_sat": (0, 1),
    "wa_max1": (0.0, 3e4),
    "wa_max2": (0.0, 3e4),
    "adaline_x0": (0, 1),
    "gamma_g": (0.0, 1e4),
    "g_max1": (0.0, 1e3),
    "g_max2": (0.0, 1e3),
    "settle_s": (0.0, 30.0),
    "settle_kp1": (0.0, 1e5),
    "settle_kp2": (0.0, 1e5),
    "settle_kv1": (0.0, 1e4),
    "settle_kv2": (0.0, 1e4),
    "settle_lambda": (0.0, 1e3),
    "settle_rate": (0.0, 1e5),
    "vel_lpf": (0.0, 500.0),
    "enc_cpr": (0, 2**31 - 1),
    "coarse_cpr": (0, 2**31 - 1),
    "coarse_scale": (0.0, 1.0),
    "coarse_vel_lpf": (0.0, 500.0),
    "coarse_pll_min": (0.0, 1e6),
    "ki_early": (0.0, 1.0),
    "ki_share": (0.0, 1.0),
    "ki_ramp_s": (0.0, 3600.0),
    "vel_bw": (0.0, 1e6),
    "mon_settle_ticks": (0, 1e7),
    "mon_tau": (0.0, 100.0),
    "sat_duty_max": (0.0, 1.0),
    "osc_hp_hz": (0.0, 499.0),
    "osc_max_frac": (0.0, 10.0),
    "div_ratio": (0.0, 1e4),
    "div_floor": (0.0, 10.0),
}
#: Firmware keys that the scenario sets from other sections (not allowed in [firmware]).
DERIVED_FIRMWARE_KEYS = (
    "offset_x",
    "offset_y",
    "approach_s",
    "hold_s",
    "laps",
    "path_type",
    "path_ax",
    "path_ay",
    "path_bx",
    "path_by",
    "path_radius",
    "path_phase0",
    "path_dir",
    "path_period_s",
    "path_v_max",
    "path_a_max",
)
#: Firmware keys a scenario may not set (the lockstep harness runs exactly 1 tick per simulated ms).
FORBIDDEN_FIRMWARE_KEYS = {
    "tick_us": "the lockstep SIL ticks every 1000 us",
    "autostart": "the harness runs the scenario from its start (nsm-board start on a board that waits)",
}


@dataclass
class Scenario:
    """A validated scenario: ``values[section][key]`` with every default filled in."""

    name: str
    description: str
    values: dict[str, dict[str, Any]]
    firmware: dict[str, float | int]
    source: Path | None = None
    overrides: list[str] = field(default_factory=list)
    #: ``[[faults]]``: :class:`host.faults.FaultSpec` objects, in file order (empty: no injection).
    faults: list[FaultSpec] = field(default_factory=list)

    # --- convenient views -------------------------------------------------------

    def get(self, section: str, key: str) -> Any:
        return self.values[section][key]

    @property
    def est_scale(self) -> float:
        """Jacobian estimate factor (link lengths of the estimated Jacobian = nominal * est_scale)."""
        if "est_scale" in self.firmware:
            return float(self.firmware["est_scale"])
        j = self.values["jacobian"]
        u = float(j["uncertainty_pct"]) / 100.0
        return 1.0 - u if j["direction"] == "minus" else 1.0 + u

    def firmware_params(self) -> list[tuple[str, float]]:
        """Ordered ``(key, value)`` for nsm_sil_param_set: preset, law, est_scale, the rest, the [path] keys."""
        fw = dict(self.firmware)
        out: list[tuple[str, float]] = []
        for k in ("preset", "law"):
            if k in fw:
                out.append((k, float(fw.pop(k))))
        fw.pop("est_scale", None)
        out.append(("est_scale", self.est_scale))  # before l1_est / l2_est, which refine it
        if "enc_cpr" not in fw:  # the board is configured with the encoder its drives have
            out.append(("enc_cpr", float(self.values["drive"]["cpr"] or 2**31 - 1)))  # 0: the ideal encoder
        if "vel_bw" not in fw:  # ... and with its drives' velocity-estimate bandwidth (0: the true velocity)
            out.append(("vel_bw", float(self.values["drive"]["pll_bandwidth_rad_s"]) or 1e6))
        out.extend((k, float(v)) for k, v in fw.items())
        p = self.values["path"]
        out.append(("offset_x", float(p["offset_m"][0])))
        out.append(("offset_y", float(p["offset_m"][1])))
        out.append(("approach_s", float(p["approach_s"])))
        out.append(("hold_s", float(p["hold_s"])))
        out.append(("laps", float(p["laps"])))
        out.extend(self.path_params())
        return out

    def path_params(self) -> list[tuple[str, float]]:
        """The user path's ``path_*`` parameters (none for the paper's circle: its traces stay as they were)."""
        p = self.values["path"]
        t = p["type"]
        if t == "paper":
            return []
        out: list[tuple[str, float]] = [("path_type", float(PATH_TYPE_CODES[t]))]
        if t == "circle":
            out += [
                ("path_ax", float(p["centre_m"][0])),
                ("path_ay", float(p["centre_m"][1])),
                ("path_radius", float(p["radius_m"])),
                ("path_period_s", float(p["period_s"])),
                ("path_phase0", float(p["phase0_rad"])),
                ("path_dir", -1.0 if p["direction"] == "cw" else 1.0),
            ]
        elif t in ("line", "p2p"):
            out += [
                ("path_ax", float(p["from_m"][0])),
                ("path_ay", float(p["from_m"][1])),
                ("path_bx", float(p["to_m"][0])),
                ("path_by", float(p["to_m"][1])),
                ("path_v_max", float(p["v_max_m_s"])),
                ("path_a_max", float(p["a_max_m_s2"])),
            ]
        else:  # hold
            out += [
                ("path_ax", float(p["from_m"][0])),
                ("path_ay", float(p["from_m"][1])),
                ("path_period_s", float(p["period_s"])),
            ]
        return out

    def as_dict(self) -> dict[str, Any]:
        """Resolved scenario for metrics.json."""
        return {
            "name": self.name,
            "description": self.description,
            "source": str(self.source) if self.source else None,
            "overrides": list(self.overrides),
            "est_scale": self.est_scale,
            "firmware": dict(self.firmware),
            **{s: copy.deepcopy(v) for s, v in self.values.items()},
            "faults": [f.as_dict() for f in self.faults],
        }


# --------------------------------------------------------------------------- loading


def scenario_names(directory: Path = SCENARIO_DIR) -> list[str]:
    """Names of the scenario files in ``directory`` (without ``.toml``), sorted."""
    return sorted(p.stem for p in directory.glob("*.toml"))


def resolve_path(name_or_path: str, directory: Path = SCENARIO_DIR) -> Path:
    """A scenario name (``paper-90-B``) or a path to a ``.toml`` file."""
    if not name_or_path or "\0" in name_or_path:
        raise ScenarioError(f"bad scenario name {name_or_path!r}: give a name (`nsm-sil list`) or a .toml file")
    p = Path(name_or_path)
    if p.suffix == ".toml" and p.exists():
        if not p.is_file():
            raise ScenarioError(f"{p}: not a file (a scenario is a .toml file)")
        return p
    if p.is_dir():
        raise ScenarioError(f"{p}: a folder, not a scenario (give a name or a .toml file)")
    cand = directory / f"{name_or_path}.toml"
    if cand.is_file():
        return cand
    names = scenario_names(directory)
    close = difflib.get_close_matches(name_or_path, names, n=3)
    hint = f"; did you mean {', '.join(close)}?" if close else ""
    raise ScenarioError(
        f"unknown scenario {name_or_path!r}{hint}; known: {', '.join(names) or '(none)'} "
        f"(in {directory}); `python -m host.sil list` lists them"
    )


def load(
    name_or_path: str,
    overrides: Sequence[str] = (),
    directory: Path = SCENARIO_DIR,
    firmware_names: Iterable[str] | None = None,
) -> Scenario:
    """Load, override and validate a scenario. Raises :class:`ScenarioError` with a clear message.

    :param firmware_names: parameter names the SIL library accepts (if known),
        to accept firmware keys beyond :data:`FIRMWARE_KEYS`.
    """
    path = resolve_path(name_or_path, directory)
    try:
        with path.open("rb") as f:
            raw = tomllib.load(f)
    except tomllib.TOMLDecodeError as e:
        raise ScenarioError(f"{path}: not valid TOML: {e}") from e
    except UnicodeDecodeError as e:
        raise ScenarioError(f"{path}: not valid TOML: not UTF-8 text ({e.reason} at byte {e.start})") from e
    except OSError as e:
        raise ScenarioError(f"{path}: cannot read: {e.strerror or e}") from e
    for ov in overrides:
        apply_override(raw, ov)
    return validate(
        raw, name=path.stem, source=path, overrides=list(overrides), firmware_names=firmware_names
    )


def parse_override(text: str) -> tuple[list[str], Any]:
    """``'section.key=value'`` -> ``(['section', 'key'], value)``; value parsed as TOML."""
    if "=" not in text:
        raise ScenarioError(f"bad --set {text!r}: expected key=value (e.g. firmware.kd1=300)")
    key, _, val = text.partition("=")
    key, val = key.strip(), val.strip()
    if not key or not val:
        raise ScenarioError(f"bad --set {text!r}: expected key=value (e.g. firmware.kd1=300)")
    try:
        value = tomllib.loads(f"v = {val}")["v"]
    except tomllib.TOMLDecodeError:
        value = val  # a bare word: a string (e.g. law=pd)
    return key.split("."), value


def apply_override(raw: dict[str, Any], text: str) -> None:
    """Apply one ``--set`` to the raw TOML dict (validation follows in :func:`validate`)."""
    parts, value = parse_override(text)
    if len(parts) == 1:
        k = parts[0]
        if k == "description":
            raw[k] = value
            return
        if k == "faults":
            if not isinstance(value, list):
                raise ScenarioError(
                    f"bad --set {text!r}: faults takes a list of tables, e.g. faults=[] (none) or "
                    'faults=[{type="estop", start_s=3.0}]'
                )
            raw[k] = value
            return
        owners = [s for s, keys in SCHEMA.items() if k in keys]
        if k in FIRMWARE_KEYS or k in ("preset", "law") or k in raw.get("firmware", {}):
            owners.append("firmware")
        owners = sorted(set(owners))
        if len(owners) != 1:
            where = f"it is in {', '.join(owners)}" if owners else "no section has it"
            raise ScenarioError(f"bad --set {text!r}: give the section ({where}), e.g. firmware.{k}=...")
        parts = [owners[0], k]
    if len(parts) != 2:
        raise ScenarioError(f"bad --set {text!r}: keys are section.key (e.g. arm.payload_kg=1.0)")
    sec, k = parts
    if sec == "faults":
        raise ScenarioError(f"bad --set {text!r}: [[faults]] is a list; replace it whole (faults=[...])")
    if sec not in SCHEMA and sec != "firmware":
        raise ScenarioError(f"bad --set {text!r}: unknown section {sec!r} ({', '.join(_sections())})")
    raw.setdefault(sec, {})
    if not isinstance(raw[sec], dict):
        raise ScenarioError(f"bad --set {text!r}: {sec} is not a table in the scenario")
    # the two ways of giving the Jacobian estimate: an override of one replaces the other
    if sec == "firmware" and k == "est_scale" and isinstance(raw.get("jacobian"), dict):
        raw["jacobian"].pop("uncertainty_pct", None)
        raw["jacobian"].pop("direction", None)
    if sec == "jacobian" and isinstance(raw.get("firmware"), dict):
        raw["firmware"].pop("est_scale", None)
    if sec == "arm" and k in ("start_m", "start_q_rad"):
        raw["arm"].pop("start_q_rad" if k == "start_m" else "start_m", None)
    raw[sec][k] = value


def _sections() -> list[str]:
    return ["firmware", *SCHEMA, "faults"]


def _unknown(where: str, key: str, known: Iterable[str]) -> ScenarioError:
    known = sorted(known)
    close = difflib.get_close_matches(key, known, n=2)
    hint = f" (did you mean {' or '.join(close)}?)" if close else ""
    return ScenarioError(f"{where}: unknown key {key!r}{hint}; known: {', '.join(known)}")


def _check_value(where: str, k: Key, v: Any) -> Any:
    def num(x: Any) -> float:
        if isinstance(x, bool) or not isinstance(x, int | float):
            raise ScenarioError(f"{where}: expected a number, got {type(x).__name__} {x!r}")
        if not math.isfinite(float(x)):
            raise ScenarioError(f"{where}: must be finite, got {x!r}")
        return float(x)

    def rng(x: float) -> None:
        if (k.lo is not None and x < k.lo) or (k.hi is not None and x > k.hi):
            raise ScenarioError(f"{where}: {x!r} out of range [{k.lo:g}, {k.hi:g}]")

    if k.kind == "bool":
        if not isinstance(v, bool):
            raise ScenarioError(f"{where}: expected true or false, got {type(v).__name__} {v!r}")
        return v
    if k.kind == "str":
        if not isinstance(v, str):
            raise ScenarioError(f"{where}: expected a string, got {type(v).__name__} {v!r}")
        return v
    if k.kind == "choice":
        if v not in k.choices:
            raise ScenarioError(f"{where}: expected one of {', '.join(k.choices)}, got {v!r}")
        return v
    if k.kind == "int":
        if isinstance(v, bool) or not isinstance(v, int):
            if isinstance(v, float) and v.is_integer():
                v = int(v)
            else:
                raise ScenarioError(f"{where}: expected an integer, got {type(v).__name__} {v!r}")
        rng(float(v))
        return int(v)
    if k.kind == "float":
        x = num(v)
        rng(x)
        return x
    if k.kind == "vec2":
        if not isinstance(v, list) or len(v) != 2:
            raise ScenarioError(f"{where}: expected a list of two numbers, got {v!r}")
        xs = [num(x) for x in v]
        for x in xs:
            rng(x)
        return xs
    raise AssertionError(k.kind)


def _firmware_value(where: str, key: str, v: Any, firmware_names: set[str] | None) -> float | int:
    if key == "preset":
        if isinstance(v, str):
            if v not in PRESETS:
                raise ScenarioError(f"{where}: expected one of {', '.join(PRESETS)}, got {v!r}")
            return PRESETS[v]
        if isinstance(v, int) and not isinstance(v, bool) and v in PRESETS.values():
            return v
        raise ScenarioError(f"{where}: expected one of {', '.join(PRESETS)}, got {v!r}")
    if key == "law":
        if isinstance(v, str):
            if v not in LAWS:
                raise ScenarioError(f"{where}: expected one of {', '.join(LAWS)}, got {v!r}")
            return LAWS[v]
        if isinstance(v, int) and not isinstance(v, bool) and v in LAWS.values():
            return v
        raise ScenarioError(f"{where}: expected one of {', '.join(LAWS)}, got {v!r}")
    if key in DERIVED_FIRMWARE_KEYS:
        sec = "path.offset_m" if key.startswith("offset") else ("[path]" if key.startswith("path_") else f"path.{key}")
        raise ScenarioError(f"{where}: set by the scenario's {sec}; put it there")
    if key in FORBIDDEN_FIRMWARE_KEYS:
        raise ScenarioError(f"{where}: cannot be set in a scenario ({FORBIDDEN_FIRMWARE_KEYS[key]})")
    if key not in FIRMWARE_KEYS and (firmware_names is None or key not in firmware_names):
        known = set(FIRMWARE_KEYS) | {"preset", "law"} | (firmware_names or set())
        raise _unknown(
            f"{where.rsplit(':', 1)[0]} [firmware]",
            key,
            known - set(DERIVED_FIRMWARE_KEYS) - set(FORBIDDEN_FIRMWARE_KEYS),
        )
    if isinstance(v, bool) or not isinstance(v, int | float) or not math.isfinite(float(v)):
        raise ScenarioError(f"{where}: expected a finite number, got {type(v).__name__} {v!r}")
    if key in FIRMWARE_KEYS:
        lo, hi = FIRMWARE_KEYS[key]
        if not lo <= float(v) <= hi:
            raise ScenarioError(f"{where}: {v!r} out of range [{lo:g}, {hi:g}]")
    return v


def validate(
    raw: Mapping[str, Any],
    name: str = "scenario",
    source: Path | None = None,
    overrides: list[str] | None = None,
    firmware_names: Iterable[str] | None = None,
) -> Scenario:
    """Check a raw TOML dict against :data:`SCHEMA`, fill defaults, return a :class:`Scenario`."""
    fname = str(source) if source else name
    fwn = set(firmware_names) if firmware_names is not None else None
    for top in raw:
        if top not in SCHEMA and top not in ("description", "firmware", "faults"):
            raise _unknown(fname, top, ["description", *_sections()])
    desc = raw.get("description")
    if not isinstance(desc, str) or not desc.strip():
        raise ScenarioError(f"{fname}: 'description' (a non-empty string) is required")
    values: dict[str, dict[str, Any]] = {}
    for sec, keys in SCHEMA.items():
        given = raw.get(sec, {})
        if not isinstance(given, dict):
            raise ScenarioError(f"{fname}: [{sec}] must be a table")
        for k in given:
            if k not in keys:
                raise _unknown(f"{fname} [{sec}]", k, keys)
        values[sec] = {
            k: _check_value(f"{fname}: {sec}.{k}", spec, given[k])
            if k in given
            else copy.deepcopy(spec.default)
            for k, spec in keys.items()
        }
    fw_raw = raw.get("firmware", {})
    if not isinstance(fw_raw, dict):
        raise ScenarioError(f"{fname}: [firmware] must be a table")
    firmware = {k: _firmware_value(f"{fname}: firmware.{k}", k, v, fwn) for k, v in fw_raw.items()}
    if "est_scale" in firmware and "uncertainty_pct" in raw.get("jacobian", {}):
        raise ScenarioError(f"{fname}: give either firmware.est_scale or jacobian.uncertainty_pct, not both")
    arm = values["arm"]
    if "start_q_rad" in raw.get("arm", {}) and "start_m" in raw.get("arm", {}):
        raise ScenarioError(f"{fname}: give either arm.start_m or arm.start_q_rad, not both")
    r = values["run"]
    if r["window_s"] >= r["duration_s"]:
        raise ScenarioError(f"{fname}: run.window_s ({r['window_s']}) must be below run.duration_s")
    if arm["start_q_rad"] is None:
        sx = PATH_START_M[0] + arm["start_m"][0]
        sy = PATH_START_M[1] + arm["start_m"][1]
        rr = math.hypot(sx, sy)
        if not 0.2 <= rr <= 0.8:
            raise ScenarioError(
                f"{fname}: arm.start_m puts the arm at |X| = {rr:.3f} m, outside 0.2 .. 0.8 m"
            )
    faults = _faults(fname, raw.get("faults", []))
    late = [k for k, f in enumerate(faults) if f.start_s >= r["duration_s"]]
    if late:
        raise ScenarioError(
            f"{fname}: [[faults]] #{late[0] + 1} starts at {faults[late[0]].start_s:g} s, at or after the run's end "
            f"(run.duration_s = {r['duration_s']:g} s): it would never be injected"
        )
    th_given = raw.get("thresholds", {})
    if not faults:
        given = [k for k in FAULT_THRESHOLDS if k in th_given]
        if given:
            raise ScenarioError(f"{fname}: thresholds.{given[0]} needs [[faults]] (there are none)")
    if values["thresholds"]["require_recovery"] and not any(f.type == "clear_faults" for f in faults):
        raise ScenarioError(
            f"{fname}: thresholds.require_recovery needs a [[faults]] table with type = "
            '"clear_faults" (the operator\'s reset) after the fault'
        )
    return Scenario(
        name=name,
        description=desc.strip(),
        values=values,
        firmware=firmware,
        source=source,
        overrides=list(overrides or []),
        faults=faults,
    )


def _faults(fname: str, raw: Any) -> list[FaultSpec]:
    """The ``[[faults]]`` tables as validated :class:`host.fault_spec.FaultSpec` objects."""
    if not isinstance(raw, list) or not all(isinstance(x, dict) for x in raw):
        raise ScenarioError(f"{fname}: faults must be [[faults]] tables (type = ..., start_s = ...)")
    if not raw:
        return []
    try:
        return [FaultSpec.from_dict(d, where=f"{fname} [[faults]] #{k + 1}") for k, d in enumerate(raw)]
    except FaultSpecError as e:
        raise ScenarioError(str(e)) from e
