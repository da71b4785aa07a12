"""Shared pieces of the hardware-in-the-loop scripts (hil/plant_in_loop.py, hil/bench_bringup.py).

- bus settings from the command line and/or a TOML file (``--config hil.toml``)::

      [bus]
      interface = "slcan"            # any python-can interface
      channel = "/dev/ttyACM0"
      bitrate = 1000000
      # any other key is passed to can.Bus (e.g. tty_baudrate = 115200 for slcan)

      [limits]                       # bench_bringup.py only
      torque_Nm = [50.0, 20.0]
      r_min_m = 0.2
      r_max_m = 0.82
      max_speed_m_s = 1.0

  The command line wins over the file.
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


def load_config(path: str | None) -> dict[str, Any]:
    """The TOML settings file (empty without one); :class:`HilError` if unreadable."""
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
    for sec in cfg:
        if sec not in ("bus", "limits", "run"):
            raise HilError(f"--config {p}: unknown section [{sec}] (bus, limits, run)")
    return cfg


def bus_settings(args: argparse.Namespace, cfg: dict[str, Any]) -> tuple[str, str | None, int, dict[str, Any]]:
    """``(interface, channel, bitrate, extra can.Bus kwargs)`` from the command line over the config."""
    b = dict(cfg.get("bus", {}))
    interface = args.interface or b.pop("interface", None) or "slcan"
    b.pop("interface", None)
    channel = args.channel or b.pop("channel", None)
    b.pop("channel", None)
    bitrate = int(args.bitrate or b.pop("bitrate", 1_000_000))
    b.pop("bitrate", None)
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
