"""Shared pieces of the hardware-in-the-loop scripts (hil/plant_in_loop.py, hil/bench_bringup.py).

- bus settings from the command line and/or a TOML file (``--config hil.toml``)::

      [bus]
      interface = "slcan"            # any python-can interface
      channel = "/dev/ttyACM0"
      bitrate = 1000000
      # any other key is passed to can.Bus (e.g. tty_baudrate = 115200 for slcan)

      [limits]                       # bench_bringup.py only (plant_in_loop.py checks it, does not use it)
      torque_Nm = [50.0, 20.0]
      r_min_m = 0.2
      r_max_m = 0.82
      max_speed_m_s = 1.0
      approach_max_speed_m_s = 0.25

  The command line wins over the file. Every section, key and type is checked
  (:func:`load_config`, :func:`bus_settings`): an unknown one or a wrong type
  is a :class:`HilError` naming the known keys (exit status 2).
- :class:`host.bus.TapBus` (re-exported here): the one python-can bus object
  of the script, seen by the emulated drives and by the script's supervisor.
- :class:`FrameLog`: a candump ``.log`` (``--log-frames``) of everything the
  script received (``R``) and sent (``T``, its own commands and the emulated
  drives' frames), wall-clock timestamps.
- :func:`board_config` writes the firmware parameters of a scenario as an
  ``nsm_linux --config`` file (``key = value`` lines).
"""

from __future__ import annotations

import argparse
import importlib
import inspect
import math
import sys
import time
import tomllib
from pathlib import Path
from typing import Any

import can

REPO_ROOT = Path(__file__).resolve().parent.parent
if str(REPO_ROOT) not in sys.path:  # the scripts run as `python hil/xxx.py` too
    sys.path.insert(0, str(REPO_ROOT))

from host.bus import Hook, TapBus  # noqa: F401  (the scripts use C.TapBus)
from host.monitor import BusOpenError, open_bus
from host.realtime import realtime_process  # noqa: F401  (the scripts use C.realtime_process)
from host.trace import TRACE_CHANNEL
from sim import protocol as P

#: Exit statuses shared by the scripts.
EXIT_OK = 0
EXIT_STOPPED = 1  #: plant_in_loop: a threshold failed; bench_bringup: an interlock stopped the drives
EXIT_USAGE = 2  #: bad arguments, config, scenario, or the CAN device cannot be opened
EXIT_REFUSED = 3  #: a safety check refused to go on (not armed, checks failed, drives on the bus)
EXIT_ESTOP_FAILED = 4  #: bench_bringup: an Estop could not be sent: the drives may still be powered
EXIT_INTERRUPTED = 130  #: Ctrl-C / SIGTERM (the drives were stopped first)


class HilError(RuntimeError):
    """A user-facing error: printed without a traceback, exit status 2."""


def log(msg: str) -> None:
    """A timestamped progress line on stdout (flushed: the tests read it live)."""
    print(f"[{time.strftime('%H:%M:%S')}] {msg}", flush=True)


# --------------------------------------------------------------------------- configuration


def add_bus_arguments(ap: argparse.ArgumentParser) -> None:
    ap.add_argument("--interface", "-i", help="python-can interface (slcan, socketcan, pcan, gs_usb, kvaser, ...; "
                    "default slcan)")
    ap.add_argument("--channel", "-c", help="channel: /dev/ttyACM0, /dev/pts/N, socket://127.0.0.1:PORT (slcan), "
                    "can0 (socketcan), PCAN_USBBUS1 (pcan), ...")
    ap.add_argument("--bitrate", type=int, help="CAN bit rate, bit/s (default 1000000; the arm's bus runs at 1 Mbit/s)")
    ap.add_argument("--config", metavar="TOML", help="settings file ([bus], [limits]; see hil/README.md)")


#: Sections of the settings file.
CONFIG_SECTIONS = ("bus", "limits")
#: [bus] keys of this project (any other key goes to can.Bus, see :func:`bus_options`).
BUS_KEYS = {"interface": "python-can interface name", "channel": "adapter channel",
            "bitrate": "CAN bit rate, bit/s"}
#: [limits] keys (bench_bringup.py).
LIMIT_KEYS = {
    "torque_Nm": "host-side torque command limit, N m: a number or [joint 1, joint 2]",
    "r_min_m": "workspace: smallest |X|, m",
    "r_max_m": "workspace: largest |X|, m",
    "max_speed_m_s": "largest end-effector speed, m/s",
    "approach_max_speed_m_s": "largest end-effector speed while the board is in APPROACH / HOLD, m/s",
}
#: Interfaces whose constructor names every option it takes (the rest of their **kwargs go to
#: can.BusABC): an unknown [bus] key is an error for them. Other interfaces take documented options
#: through **kwargs (pcan: fd, f_clock, ...; kvaser: accept_virtual, ...): passed on unchecked.
STRICT_BUS_INTERFACES = ("slcan", "socketcan", "virtual")


def _is_number(v: Any) -> bool:
    return isinstance(v, int | float) and not isinstance(v, bool) and math.isfinite(float(v))


def _unknown(where: str, key: str, known: Any) -> HilError:
    return HilError(f"{where}: unknown key {key!r} (known: {', '.join(known)})")


def load_config(path: str | None, sections: tuple[str, ...] = CONFIG_SECTIONS) -> dict[str, Any]:
    """The TOML settings file (empty without one), checked; :class:`HilError` if unreadable or invalid.

    Checks every section (``sections``), every key of [limits] (:data:`LIMIT_KEYS`: numbers, torque_Nm
    one or two) and the types of [bus]'s own keys (interface / channel strings, bitrate a positive
    integer); the other [bus] keys must be plain values (checked against the interface by
    :func:`bus_settings`).
    """
    if not path:
        return {}
    p = Path(path)
    try:
        with p.open("rb") as f:
            cfg = tomllib.load(f)
    except FileNotFoundError as e:
        raise HilError(f"--config {p}: no such file") from e
    except (OSError, tomllib.TOMLDecodeError) as e:
        raise HilError(f"--config {p}: {e}") from e
    where = f"--config {p}"
    for sec, body in cfg.items():
        if not isinstance(body, dict):
            raise HilError(f"{where}: {sec} = {body!r} is a key outside any section; "
                           f"keys go into a section ({', '.join(f'[{s}]' for s in sections)})")
        if sec not in sections:
            raise HilError(f"{where}: unknown section [{sec}] (known: {', '.join(sections)})")
    for key, v in cfg.get("bus", {}).items():
        w = f"{where}: [bus] {key} = {v!r}"
        if key == "interface" and not (isinstance(v, str) and v):
            raise HilError(f"{w}: expected a python-can interface name (a string, e.g. \"slcan\")")
        if key == "channel" and not ((isinstance(v, str) and v) or (isinstance(v, int) and not isinstance(v, bool))):
            raise HilError(f"{w}: expected a channel (a string, e.g. \"/dev/ttyACM0\", or an integer)")
        if key == "bitrate" and not (isinstance(v, int) and not isinstance(v, bool) and v > 0):
            raise HilError(f"{w}: expected a positive integer, bit/s (e.g. 1000000)")
        if key not in BUS_KEYS and not isinstance(v, str | int | float | bool):
            raise HilError(f"{w}: expected a plain value (string, number or boolean) for can.Bus")
    for key, v in cfg.get("limits", {}).items():
        w = f"{where}: [limits] {key} = {v!r}"
        if key not in LIMIT_KEYS:
            raise _unknown(f"{where}: [limits]", key, LIMIT_KEYS)
        if key == "torque_Nm":
            vals = v if isinstance(v, list) else [v]
            if not (1 <= len(vals) <= 2 and all(_is_number(x) and x > 0 for x in vals)):
                raise HilError(f"{w}: expected a positive number or two ([joint 1, joint 2]), N m")
        elif not (_is_number(v) and v >= 0):
            raise HilError(f"{w}: expected a non-negative number ({LIMIT_KEYS[key]})")
    return cfg


def bus_options(interface: str) -> dict[str, Any] | None:
    """The options (name -> annotation) the interface's bus class names, or ``None`` if it is not one of
    :data:`STRICT_BUS_INTERFACES` or cannot be imported (then nothing is checked)."""
    if interface not in STRICT_BUS_INTERFACES:
        return None
    from can.interfaces import BACKENDS

    try:
        mod, cls = BACKENDS[interface]
        bus_cls = getattr(importlib.import_module(mod), cls)
        params = dict(inspect.signature(bus_cls.__init__).parameters)
        params.update({k: v for k, v in inspect.signature(can.BusABC.__init__).parameters.items() if k not in params})
    except (KeyError, ImportError, AttributeError, ValueError, TypeError):
        return None
    return {k: v.annotation for k, v in params.items()
            if k not in ("self", "channel", "bitrate", "kwargs") and v.kind is not inspect.Parameter.VAR_KEYWORD}


def _matches(annotation: Any, v: Any) -> bool:
    """Whether TOML value ``v`` fits a simple annotation (int, float, bool, str, Optional[...]); others pass."""
    args = getattr(annotation, "__args__", None)
    if args is not None:  # Optional[int], Union[...]
        return any(_matches(a, v) for a in args if a is not type(None))
    if annotation is bool:
        return isinstance(v, bool)
    if annotation is int:
        return isinstance(v, int) and not isinstance(v, bool)
    if annotation is float:
        return _is_number(v)
    if annotation is str:
        return isinstance(v, str)
    return True


def bus_settings(args: argparse.Namespace, cfg: dict[str, Any]) -> tuple[str, str | None, int, dict[str, Any]]:
    """``(interface, channel, bitrate, extra can.Bus kwargs)`` from the command line over the config.

    The extra [bus] keys are checked against the interface's own options (:func:`bus_options`).
    """
    b = dict(cfg.get("bus", {}))
    interface = args.interface or b.pop("interface", None) or "slcan"
    b.pop("interface", None)
    channel = args.channel or b.pop("channel", None)
    b.pop("channel", None)
    bitrate = int(args.bitrate or b.pop("bitrate", 1_000_000))
    b.pop("bitrate", None)
    if bitrate <= 0:
        raise HilError(f"--bitrate {bitrate}: must be positive (bit/s, e.g. 1000000)")
    opts = bus_options(interface)
    if opts is not None:
        for k, v in b.items():
            if k not in opts:
                raise _unknown(f"--config: [bus] (interface {interface})",
                               k, [*BUS_KEYS, *sorted(opts)])
            if not _matches(opts[k], v):
                raise HilError(f"--config: [bus] {k} = {v!r}: wrong type for interface {interface!r} "
                               f"(expected {getattr(opts[k], '__name__', opts[k])})")
    if channel is None and interface != "virtual":
        raise HilError("no CAN channel: give --channel (e.g. --interface slcan --channel /dev/ttyACM0) "
                       "or [bus] channel in --config")
    return interface, channel, bitrate, b


def open_from_args(args: argparse.Namespace, cfg: dict[str, Any]) -> tuple[can.BusABC, str]:
    """Open the bus; returns it and a one-line description. :class:`HilError` with a clear message on failure."""
    interface, channel, bitrate, extra = bus_settings(args, cfg)
    if interface == "slcan":
        # non-blocking serial reads: python-can's default 1 ms read timeout would stall every 1 ms poll
        extra.setdefault("timeout", 0)
    try:
        bus = open_bus(interface, channel, bitrate, **extra)
    except BusOpenError as e:
        raise HilError(str(e)) from e
    return bus, f"{interface} {channel} at {bitrate} bit/s"


# --------------------------------------------------------------------------- bus tap and frame log


class FrameLog:
    """candump ``.log`` of the frames the script received (``R``) and sent (``T``)."""

    def __init__(self, path: str | Path | None) -> None:
        self.path = Path(path) if path else None
        self._w = can.CanutilsLogWriter(str(self.path), channel=TRACE_CHANNEL) if self.path else None
        self.count = 0

    def add(self, msg: can.Message, sent: bool) -> None:
        if self._w is None:
            return
        m = can.Message(timestamp=msg.timestamp or time.time(), arbitration_id=msg.arbitration_id,
                        is_extended_id=msg.is_extended_id, is_remote_frame=msg.is_remote_frame,
                        is_error_frame=msg.is_error_frame, dlc=msg.dlc, data=bytes(msg.data), is_rx=not sent,
                        channel=TRACE_CHANNEL)
        self._w.on_message_received(m)
        self.count += 1
        if self.count % 2000 == 0:
            self._w.file.flush()

    def close(self) -> None:
        if self._w is not None:
            self._w.stop()
            self._w = None


def command_frame(axis: int, name: str, **signals: float) -> can.Message:
    """A command frame for drive ``axis`` (1 or 2), encoded from the DBC."""
    return P.axis_frame(axis, name, **signals)


def frame_text(msg: can.Message) -> str:
    """``'022#'  Axis1_Estop`` style description of a frame."""
    name = "?"
    try:
        name = P.load_db().get_message_by_frame_id(msg.arbitration_id).name
    except KeyError:
        pass
    return f"{msg.arbitration_id:03X}#{bytes(msg.data).hex().upper()} ({name})"


# --------------------------------------------------------------------------- board parameters


def board_config(params: list[tuple[str, float]]) -> str:
    """``nsm_linux --config`` text for ``(key, value)`` pairs (integers written as integers)."""
    lines = ["# firmware parameters of the scenario (hil/plant_in_loop.py --board-config)"]
    for k, v in params:
        fv = float(v)
        lines.append(f"{k} = {int(fv) if fv.is_integer() else repr(fv)}")
    return "\n".join(lines) + "\n"


def scenario_law(scn: Any) -> str | None:
    """The scenario's control law as Board_Status.Ctrl_Law names it (NSMC, ADAPTIVE, PD, JT_PD), or
    ``None`` if the scenario leaves it to the firmware's default."""
    from host import trace as T

    law = scn.firmware.get("law")
    if law is None:
        return None
    if isinstance(law, str):
        return law.upper()
    return T.LAW_NAMES.get(int(law), str(law))
