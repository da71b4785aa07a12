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
- :class:`TapBus`: the one python-can bus object of the script, seen by the
  emulated drives (``sim.drive.DrivePair`` polls it) and by the script's
  supervisor: every frame received and every frame sent passes its hooks;
  frames the script itself sends are also handed to the emulated drives (as
  on a real bus, where the drives would see them).
- :class:`FrameLog`: a candump ``.log`` (``--log-frames``) of everything the
  script received (``R``) and sent (``T``, its own commands and the emulated
  drives' frames), wall-clock timestamps.
- :func:`board_config` writes the firmware parameters of a scenario as an
  ``nsm_linux --config`` file (``key = value`` lines).
"""

from __future__ import annotations

import argparse
import collections
import contextlib
import gc
import os
import sys
import time
import tomllib
from collections.abc import Callable, Iterator
from pathlib import Path
from typing import Any

import can

REPO_ROOT = Path(__file__).resolve().parent.parent
if str(REPO_ROOT) not in sys.path:  # the scripts run as `python hil/xxx.py` too
    sys.path.insert(0, str(REPO_ROOT))

from host.monitor import BusOpenError, open_bus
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


Hook = Callable[[can.Message, bool], None]


class TapBus:
    """The script's view of the bus: ``recv``/``send`` like a python-can bus, with hooks.

    ``hooks`` are called as ``hook(msg, sent)`` for every frame received from
    the bus (``sent=False``) and every frame sent through :meth:`send`
    (``sent=True``). :meth:`send_command` sends a frame of the script itself:
    it goes to the bus and, as on a real bus, also reaches the emulated drives
    polling this object (they never see their own frames).
    """

    def __init__(self, bus: can.BusABC, hooks: list[Hook] | None = None, loopback: bool = False) -> None:
        self.bus = bus
        #: hand the script's own commands to the local (emulated) drives too
        self.loopback = loopback
        self.hooks: list[Hook] = list(hooks or [])
        self._local: collections.deque[can.Message] = collections.deque()
        self._serial = getattr(bus, "serialPortOrig", None)  # python-can slcan's pyserial port
        self.rx_frames = 0
        self.tx_frames = 0
        self.tx_errors = 0

    def _call(self, msg: can.Message, sent: bool) -> None:
        for h in self.hooks:
            h(msg, sent)

    def recv(self, timeout: float | None = None) -> can.Message | None:
        if self._local:
            return self._local.popleft()
        msg = self.bus.recv(timeout)
        if msg is None and self._serial is not None:
            # python-can's slcan returns None for an adapter's transmit acknowledgement ("z\r"); a poll
            # loop "until None" would stop early and let frames pile up: read past them.
            for _ in range(64):
                if not self._serial.in_waiting:
                    break
                msg = self.bus.recv(0.0)
                if msg is not None:
                    break
        if msg is not None:
            if not msg.timestamp:
                msg.timestamp = time.time()
            self.rx_frames += 1
            self._call(msg, False)
        return msg

    def send(self, msg: can.Message, timeout: float | None = None) -> None:
        if not msg.timestamp:
            msg.timestamp = time.time()
        self.bus.send(msg, timeout)
        self.tx_frames += 1
        self._call(msg, True)

    def send_command(self, msg: can.Message) -> None:
        """Send one of the script's own frames (also delivered to the emulated drives)."""
        msg.timestamp = time.time()
        try:
            self.send(msg, timeout=0.05)
        except can.CanError:
            self.tx_errors += 1
            raise
        if self.loopback:
            self._local.append(msg)

    def shutdown(self) -> None:
        self.bus.shutdown()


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


@contextlib.contextmanager
def realtime_process(prio: int = 40) -> Iterator[bool]:
    """SCHED_FIFO ``prio`` (if allowed) and no cyclic GC pauses inside the block; yields whether FIFO was granted."""
    got = False
    old: tuple[int, Any] | None = None
    if prio > 0 and hasattr(os, "sched_setscheduler"):
        try:
            old = (os.sched_getscheduler(0), os.sched_getparam(0))
            os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(prio))
            got = True
        except OSError:
            old = None
    was = gc.isenabled()
    gc.disable()
    try:
        yield got
    finally:
        if was:
            gc.enable()
        if old is not None:
            with contextlib.suppress(OSError):
                os.sched_setscheduler(0, old[0], old[1])


def board_config(params: list[tuple[str, float]]) -> str:
    """``nsm_linux --config`` text for ``(key, value)`` pairs (integers written as integers)."""
    lines = ["# firmware parameters of the scenario (hil/plant_in_loop.py --board-config)"]
    for k, v in params:
        fv = float(v)
        lines.append(f"{k} = {int(fv) if fv.is_integer() else repr(fv)}")
    return "\n".join(lines) + "\n"
