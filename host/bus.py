"""The harness's view of a python-can bus: ``recv``/``send`` like a bus, with hooks.

Shared by the real-time SIL (host/realtime.py: the trace) and the HIL scripts
(hil/: supervisors, frame logs, the emulated drives on a real adapter).
"""

from __future__ import annotations

import collections
import time
from collections.abc import Callable
from typing import Protocol

import can

Hook = Callable[[can.Message, bool], None]


class FrameBus(Protocol):
    """What :class:`TapBus` needs of a bus: a python-can bus, or a stand-in with the same three calls."""

    def recv(self, timeout: float | None = None) -> can.Message | None: ...

    def send(self, msg: can.Message, timeout: float | None = None) -> None: ...

    def shutdown(self) -> None: ...


class TapBus:
    """The script's view of the bus: ``recv``/``send`` like a python-can bus, with hooks.

    ``hooks`` are called as ``hook(msg, sent)`` for every frame received from
    the bus (``sent=False``) and every frame sent through :meth:`send`
    (``sent=True``). :meth:`send_command` sends a frame of the script itself:
    it goes to the bus and, as on a real bus, also reaches the emulated drives
    polling this object (they never see their own frames).
    """

    def __init__(self, bus: FrameBus, hooks: list[Hook] | None = None, loopback: bool = False) -> None:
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
