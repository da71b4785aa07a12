"""The harness's buses: :class:`LockstepBus`, :class:`TapBus` (a bus's view with hooks), and for the real-time
plant :class:`NonBlockingSlcanBus` (SLCAN whose reads and writes never wait for the kernel).

:class:`LockstepBus` is the in-process python-can bus of the lockstep SIL (host/lockstep.py): two
ends of one wire in one thread. :class:`TapBus` is shared by the real-time SIL (host/realtime.py:
the trace) and the HIL scripts (hil/: supervisors, frame logs, the emulated drives on a real adapter).
"""

from __future__ import annotations

import collections
import fcntl
import os
import sys
import termios
import time
from collections.abc import Callable
from typing import Any, Protocol

import can
from can.interfaces import slcan

Hook = Callable[[can.Message, bool], None]


class LockstepBus(can.BusABC):
    """A python-can bus for a lockstep loop in one thread: :meth:`pair` gives the two ends of one wire.

    A frame sent on one end is queued, in order, for every other end of the wire (never for the
    sender, as on a real bus) and :meth:`recv` returns it. Unlike python-can's ``virtual`` bus it
    neither copies nor re-stamps the frame: the receiver gets the sender's :class:`can.Message` with
    its timestamp (so a sender must not change a frame it has sent), and it never blocks (nothing can
    arrive while the only thread waits): :meth:`recv` returns ``None`` at once when nothing is queued.
    Filters (``can_filters``, :meth:`set_filters`) work as on any python-can bus.
    """

    def __init__(self, channel: str = "lockstep", can_filters: can.typechecking.CanFilters | None = None,
                 **kwargs: object) -> None:
        self._rx: collections.deque[can.Message] = collections.deque()
        self._wire: list[LockstepBus] = [self]
        #: the queues of the other ends of the wire (what :meth:`send` appends to)
        self._peers: tuple[collections.deque[can.Message], ...] = ()
        self.channel_info = f"lockstep bus {channel!r}"
        super().__init__(channel=channel, can_filters=can_filters, **kwargs)

    @classmethod
    def pair(cls, channel: str = "lockstep") -> tuple[LockstepBus, LockstepBus]:
        """Two ends of a new wire (say, the board's and the drives')."""
        a, b = cls(channel), cls(channel)
        a.connect(b)
        return a, b

    def connect(self, other: LockstepBus) -> None:
        """Put ``other`` (and the ends already on its wire) on this end's wire."""
        wire = self._wire + [b for b in other._wire if b not in self._wire]
        for b in wire:
            b._wire = wire
        _set_peers(wire)

    def send(self, msg: can.Message, timeout: float | None = None) -> None:
        """Queue ``msg`` (the object itself) for every other end of the wire."""
        if self._is_shutdown:
            raise can.CanOperationError("the lockstep bus was shut down")
        for rx in self._peers:
            rx.append(msg)

    def recv(self, timeout: float | None = None) -> can.Message | None:
        """The oldest queued frame that passes the filters, or ``None`` (never waits, whatever ``timeout``)."""
        rx = self._rx
        if self._filters is None:
            return rx.popleft() if rx else None
        while rx:
            msg = rx.popleft()
            if self._matches_filters(msg):
                return msg
        return None

    def recv_all(self, limit: int | None = None) -> list[can.Message]:
        """Every queued frame that passes the filters, oldest first (:meth:`recv` until ``None``, in one call).

        ``limit``: at most that many (:meth:`recv` ``limit`` times at most; the rest stay queued).
        """
        rx = self._rx
        if self._filters is None and (limit is None or len(rx) <= limit):
            out = list(rx)
            rx.clear()
            return out
        out = []
        while rx and (limit is None or len(out) < limit):
            msg = rx.popleft()
            if self._filters is None or self._matches_filters(msg):
                out.append(msg)
        return out

    def _recv_internal(self, timeout: float | None) -> tuple[can.Message | None, bool]:
        return (self._rx.popleft() if self._rx else None), False

    def shutdown(self) -> None:
        """Leave the wire; frames still queued here are dropped."""
        if self._is_shutdown:
            return
        rest = [x for x in self._wire if x is not self]
        for b in rest:
            b._wire = rest
        _set_peers(rest)
        self._wire = [self]
        self._peers = ()
        self._rx.clear()
        super().shutdown()


def _set_peers(wire: list[LockstepBus]) -> None:
    """Each end's queues of the others on ``wire``."""
    for b in wire:
        b._peers = tuple(x._rx for x in wire if x is not b)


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


class NonBlockingSlcanBus(slcan.slcanBus):
    """python-can's ``slcan`` bus for a real-time loop: :meth:`recv` with timeout 0 and :meth:`send` never wait.

    python-can's bus reads one byte per serial read (a ``select`` and a ``read`` per byte: the plant's
    thread was on a CPU 38% of the time at SCHED_FIFO, scripts/sched_sample.py) and its writes block when
    the peer's buffer is full. On a pty both wait for the kernel: a ``select`` or ``read`` that finds the
    line discipline empty waits for the tty's flip-buffer worker (a normal-priority kworker), and a write
    into a full buffer waits for the peer and that worker. On a loaded machine that worker waited in the
    run queue, and single plant steps were held from 50 ms to seconds in exactly these two calls (issue
    #15: sim.stall_probe's stacks; 98% of the time blocked, neither on a CPU nor runnable).

    Here a read takes only what the line discipline (pty: ``TIOCINQ``) or the socket already holds, in one
    call, and never asks the kernel to wait for its worker; what is not there yet comes with a later
    poll. A write goes out without waiting: what the peer cannot take stays in a buffer of at most
    ``tx_buffer_bytes`` (sent first on the next call), and a frame that does not fit is dropped and counted
    (``tx_overflow``; :meth:`io_stats`). A positive ``timeout`` to :meth:`recv` still waits as python-can's
    does. The frames and the SLCAN parsing are python-can's.
    """

    def __init__(self, *args: Any, tx_buffer_bytes: int = 65536, **kwargs: Any) -> None:
        self._out = bytearray()
        self._tx_buffer_bytes = tx_buffer_bytes
        self.tx_overflow = 0  # frames dropped: the peer had not taken tx_buffer_bytes
        self.tx_backlog_max = 0  # bytes waiting for the peer, high-water mark
        self.rx_reads = 0
        super().__init__(*args, **kwargs)

    def _port_io(self) -> tuple[int | None, Any]:
        port = self.serialPortOrig
        return getattr(port, "fd", None), getattr(port, "_socket", None)

    def _take(self) -> bytes:
        """What the port holds now, without waiting (b"" if nothing)."""
        fd, sock = self._port_io()
        try:
            if sock is not None:
                return bytes(sock.recv(65536))
            if fd is not None:
                buf = bytearray(4)
                fcntl.ioctl(fd, termios.TIOCINQ, buf)  # bytes in the line discipline: no wait for the worker
                n = int.from_bytes(buf, sys.byteorder)
                return os.read(fd, n) if n else b""
            port = self.serialPortOrig
            return bytes(port.read(port.in_waiting))
        except BlockingIOError:
            return b""

    def _read(self, timeout: float | None) -> str | None:
        end = None if timeout is None else time.monotonic() + timeout
        with can.exceptions.error_check("Could not read from serial device"):
            self._drain()
            while True:
                buf = self._buffer
                ends = [i for i in (buf.find(self._OK), buf.find(self._ERROR)) if i >= 0]
                if ends:
                    i = min(ends) + 1
                    line = bytes(buf[:i]).decode()
                    del buf[:i]
                    return line
                chunk = self._take()
                if chunk:
                    self.rx_reads += 1
                    buf.extend(chunk)
                    continue
                if end is not None and time.monotonic() >= end:
                    return None
                # a caller that asked to wait: python-can's own read (one byte, waits up to the port's timeout)
                one = self.serialPortOrig.read(1)
                if one:
                    buf.extend(one)

    def _drain(self) -> None:
        """Write what the peer takes now of the buffered output."""
        if not self._out:
            return
        fd, sock = self._port_io()
        try:
            if sock is not None:
                n = sock.send(self._out)
            elif fd is not None:
                n = os.write(fd, self._out)
            else:
                n = self.serialPortOrig.write(bytes(self._out)) or 0
        except BlockingIOError:
            n = 0
        del self._out[:n]

    def _write(self, string: str) -> None:
        line = string.encode() + self.LINE_TERMINATOR
        with can.exceptions.error_check("Could not write to serial device"):
            if len(self._out) + len(line) > self._tx_buffer_bytes:
                self.tx_overflow += 1
            else:
                self._out += line
                self.tx_backlog_max = max(self.tx_backlog_max, len(self._out))
            self._drain()

    def io_stats(self) -> dict[str, int]:
        """Frames dropped for a full output buffer, its high-water mark (bytes), the reads that got data."""
        return {"tx_overflow": self.tx_overflow, "tx_backlog_max_bytes": self.tx_backlog_max,
                "rx_reads": self.rx_reads, "tx_backlog_bytes": len(self._out)}
