"""The real-time plant's I/O never waits (host.bus.NonBlockingSlcanBus), and long steps are explained (sim.stall_probe).

Issue #15: single plant steps of the real-time soak blocked for 50 ms to seconds in a pty write and in a ``select``
that waited for the kernel's tty worker. These tests use no wall-clock threshold: a pty whose other end never
reads (the write side), frames written in one burst (the read side), and a step that blocks until the probe has
seen it. ``signal.alarm`` only guards against a hang (a blocking call would otherwise never return).
"""

from __future__ import annotations

import os
import signal
import time
import tty
from collections.abc import Iterator

import can
import pytest

from host.bus import NonBlockingSlcanBus
from sim.stall_probe import StallProbe


@pytest.fixture
def hang_guard() -> Iterator[None]:
    """SIGALRM after 60 s: a call that blocks fails the test instead of hanging the suite."""

    def on_alarm(_signum: int, _frame: object) -> None:
        raise TimeoutError("a call blocked (hang guard)")

    old = signal.signal(signal.SIGALRM, on_alarm)
    signal.alarm(60)
    try:
        yield
    finally:
        signal.alarm(0)
        signal.signal(signal.SIGALRM, old)


@pytest.fixture
def pty_pair() -> Iterator[tuple[int, str]]:
    """A raw pty: (master fd, slave path); the master is non-blocking."""
    master, slave = os.openpty()
    tty.setraw(slave)
    path = os.ttyname(slave)
    os.close(slave)
    os.set_blocking(master, False)
    try:
        yield master, path
    finally:
        os.close(master)


def _drain_master(master: int) -> bytes:
    out = bytearray()
    while True:
        try:
            chunk = os.read(master, 65536)
        except BlockingIOError:
            return bytes(out)
        if not chunk:
            return bytes(out)
        out += chunk


def test_sends_never_block_on_a_peer_that_does_not_read_and_count_what_they_drop(
        pty_pair: tuple[int, str], hang_guard: None) -> None:
    master, path = pty_pair
    bus = NonBlockingSlcanBus(channel=path, bitrate=1_000_000, sleep_after_open=0, timeout=0,
                              tx_buffer_bytes=4096)
    try:
        _drain_master(master)  # the adapter set-up lines
        n = 20_000  # 440 kB of SLCAN lines: far more than the pty (and the 4 kB buffer) hold
        for i in range(n):
            bus.send(can.Message(arbitration_id=0x009 | (i % 2 + 1) << 5, data=i.to_bytes(4, "little") + b"\0" * 4,
                                 is_extended_id=False))
        st = bus.io_stats()
        # python-can's write would have blocked forever here; this one dropped what did not fit, and said so
        assert st["tx_overflow"] > 0 and st["tx_backlog_max_bytes"] <= 4096
        got = bytearray()
        for _ in range(1000):  # the peer now reads: the backlog goes out on the next calls
            got += _drain_master(master)
            bus.recv(0.0)
            if bus.io_stats()["tx_backlog_bytes"] == 0:
                break
        got += _drain_master(master)
    finally:
        bus.shutdown()
    lines = [ln for ln in bytes(got).split(b"\r") if ln]
    # every frame that was not counted as dropped arrived whole, in order: no torn line
    frames = [ln for ln in lines if ln.startswith(b"t")]
    assert len(frames) == n - st["tx_overflow"]
    seq = [int.from_bytes(bytes.fromhex(ln[5:13].decode()), "little") for ln in frames]
    assert seq == sorted(seq) and all(len(ln) == 21 for ln in frames)


def test_a_burst_of_lines_is_read_whole_and_an_empty_port_returns_at_once(
        pty_pair: tuple[int, str], hang_guard: None) -> None:
    master, path = pty_pair
    bus = NonBlockingSlcanBus(channel=path, bitrate=1_000_000, sleep_after_open=0, timeout=0)
    try:
        assert bus.recv(0.0) is None
        burst = b"".join(f"t{0x29 + k:03X}8{k:02X}00000000000000\r".encode() for k in range(50))
        os.write(master, burst[:440] + b"z\r" + burst[440:])  # an adapter's transmit ack after line 20
        got: list[can.Message] = []
        for _ in range(10_000):
            m = bus.recv(0.0)
            if m is not None:
                got.append(m)
            elif len(got) == 50:
                break
        reads = bus.io_stats()["rx_reads"]
    finally:
        bus.shutdown()
    assert [m.arbitration_id for m in got] == [0x29 + k for k in range(50)]
    assert [m.data[0] for m in got] == list(range(50))
    assert reads < 50  # in bulk, not a read per line (python-can's: two system calls per byte)


def _blocked_step(probe: StallProbe) -> None:
    """Sleeps (blocked, off the CPU) until the probe's watchdog has taken this step's stack (hang guard: 30 s)."""
    end = time.monotonic() + 30.0
    while time.monotonic() < end and (probe._stack is None or probe._stack[0] != probe._step_id):
        time.sleep(0.005)


def test_the_stall_probe_splits_a_blocked_step_and_says_where_it_was() -> None:
    probe = StallProbe(threshold_s=0.01)
    probe.start()
    try:
        probe.begin(1.5)
        probe.end()  # a step of nothing: no stall
        probe.begin(2.0)
        _blocked_step(probe)
        wall = probe.end()
    finally:
        probe.stop()
    s = probe.summary()
    assert s["stalls"] == 1 and len(s["kept"]) == 1
    k = s["kept"][0]
    assert k["t_s"] == 2.0 and k["wall_ms"] == pytest.approx(wall * 1e3, abs=1e-3) and wall > 0.01
    assert any("_blocked_step" in f for f in k["stack"]), k["stack"]
    if k["cpu_ms"] is not None:  # Linux: the step slept, so most of it was neither on a CPU nor runnable
        assert k["blocked_ms"] + k["runq_ms"] + k["cpu_ms"] == pytest.approx(k["wall_ms"], abs=0.01)
        assert k["voluntary_switches"] >= 1 and k["cpu_ms"] < k["wall_ms"]
        assert s["loop_cpu_share"] is not None and 0 <= s["loop_cpu_share"] <= 1
