"""nsm-board against a board that restarts: set a gain, save, restart, read it back, clear a latched fault,
start a user path; on the SIL library and on ``nsm_linux`` (slcan-pty, ``--clock virtual``), both in lockstep.

The bus nsm-board talks to is :class:`LockstepBus`: each ``recv`` advances the board by simulated 1 ms ticks
until it has sent a frame (at most ``timeout`` s of simulated time), so the replies never depend on the
machine's load; the wall-clock timeouts only catch a hang. The store is a file (``nsm_sil_store_file``,
``nsm_linux --config-store``): a restart is a new ``nsm_sil_init`` over the default parameters, or a new
``nsm_linux`` process.
"""

from __future__ import annotations

import collections
from collections.abc import Callable, Iterator
from pathlib import Path
from typing import Any

import can
import pytest

from hil import standin as SI
from hil.standin import StandIn
from host import board as B
from host import vocab as V
from host.sil_lib import SilLib

TIMEOUT = "30"  # s per reply, wall clock: only to catch a hang (the board answers in simulated ticks)

# the segment of scenarios/tuned-90-line.toml, at 0.08 m/s^2: on the default board (k = 1, kd1 12.5) a line's
# un-learned inertia bound is about 0.09 m/s^2 (docs/design.md, "The speed envelope of a path")
LINE = {"path_ax": 0.55, "path_ay": -0.05, "path_bx": 0.45, "path_by": 0.08, "path_v_max": 0.2,
        "path_a_max": 0.08}


class LockstepBus(can.BusABC):
    """A python-can bus on a board in lockstep: ``recv(timeout)`` runs up to timeout x 1000 board ticks until
    the board has sent something; ``send`` hands the frame to the board before its next tick."""

    def __init__(self, tick: Callable[[], list[can.Message]], send: Callable[[can.Message], None]) -> None:
        super().__init__(channel="lockstep")
        self._tick = tick
        self._send = send
        self._rx: collections.deque[can.Message] = collections.deque()
        self.ticks = 0

    def send(self, msg: can.Message, timeout: float | None = None) -> None:
        del timeout
        self._send(msg)

    def _recv_internal(self, timeout: float | None) -> tuple[can.Message | None, bool]:
        for _ in range(max(1, round((timeout or 0.0) * 1000))):
            if self._rx:
                break
            self._rx.extend(self._tick())
            self.ticks += 1
        return (self._rx.popleft() if self._rx else None), False

    def status(self) -> dict[str, Any]:
        """The next Board_Status (within 100 ticks)."""
        return B.BoardClient(self, 0.1).status()


class SilBoard:
    """The SIL library as a board with a store file; :meth:`restart` is a power cycle (default parameters)."""

    def __init__(self, store: Path) -> None:
        self.lib = SilLib("float")
        self.store = store
        self.t_us = 0
        self.restart()
        self.bus = LockstepBus(self._tick, self._send)

    def restart(self) -> None:
        self.lib.store_file(self.store)  # the store as the file holds it (read again, as at power-up)
        self.lib.params_reset()
        self.lib.param_set("autostart", 0)
        self.lib.init()

    def _send(self, m: can.Message) -> None:
        self.lib.rx_push(m.arbitration_id, len(m.data), bytes(m.data))

    def _tick(self) -> list[can.Message]:
        self.t_us += 1000
        self.lib.set_time_us(self.t_us)
        self.lib.tick()
        return [can.Message(arbitration_id=f, data=d, is_extended_id=False) for f, d in self.lib.pop_all()]

    def close(self) -> None:
        self.lib.store_file(None)
        self.bus.shutdown()


class LinuxBoard:
    """nsm_linux on slcan-pty with --clock virtual and --config-store; :meth:`restart` starts a new process."""

    def __init__(self, store: Path) -> None:
        self.store = store
        self.standin: StandIn | None = None
        self.raw: can.BusABC | None = None
        self.clocked: SI.ClockedBus | None = None
        self.bus = LockstepBus(self._tick, self._send)
        self.restart()

    def restart(self) -> None:
        self.close()
        self.standin = StandIn({"autostart": 0}, clock="virtual", extra_args=["--config-store", str(self.store)])
        self.standin.start()
        self.raw = can.Bus(interface="slcan", channel=self.standin.channel, bitrate=1_000_000)
        while self.raw.recv(0.05) is not None:
            pass  # (frames of the adapter session set-up, if any)
        self.clocked = SI.ClockedBus(self.raw, timeout_s=30.0)

    def _send(self, m: can.Message) -> None:
        assert self.clocked is not None
        self.clocked.send(m)

    def _tick(self) -> list[can.Message]:
        assert self.clocked is not None
        self.clocked.tick()
        out = []
        while (m := self.clocked.recv()) is not None:
            out.append(m)
        return out

    def close(self) -> None:
        self.bus.shutdown()
        if self.raw is not None:
            self.raw.shutdown()
            self.raw = None
        if self.standin is not None:
            self.standin.stop()
            self.standin = None


@pytest.fixture(params=["sil", "linux"])
def board(request: pytest.FixtureRequest, tmp_path: Path) -> Iterator[Any]:
    if request.param == "sil":
        request.getfixturevalue("sil_libraries")
        b: Any = SilBoard(tmp_path / "store.bin")
    else:
        request.getfixturevalue("nsm_linux")
        b = LinuxBoard(tmp_path / "store.bin")
    try:
        yield b
    finally:
        b.close()


def cli(b: Any, *argv: str) -> int:
    return B.main(["--timeout", TIMEOUT, *argv], bus=b.bus)


def one_line(capsys: pytest.CaptureFixture[str]) -> str:
    err = capsys.readouterr().err
    assert err.count("\n") == 1, err
    return err.strip()


def test_set_save_restart_clear_and_start_a_user_path(board: Any, capsys: pytest.CaptureFixture[str],
                                                      tmp_path: Path) -> None:
    # nothing saved yet: LOAD has no record
    assert cli(board, "params", "load") == 1
    assert one_line(capsys) == "nsm-board: load: NO_RECORD"
    assert cli(board, "params", "set", "kd1", "12.5") == 0
    for k, v in LINE.items():
        assert cli(board, "params", "set", k, str(v)) == 0
    assert cli(board, "params", "set", "path_type", "2") == 0  # the line, checked against the workspace
    capsys.readouterr()
    assert cli(board, "params", "save") == 0
    assert capsys.readouterr().out.strip() == "save: record 1 written"
    assert (tmp_path / "store.bin").stat().st_size == 2 * 256 * 4

    board.restart()
    assert cli(board, "params", "get", "kd1") == 0
    assert capsys.readouterr().out.strip() == "kd1 = 12.5 N*m*s/rad"
    assert cli(board, "params", "get", "path_type") == 0
    assert "path_type = 2 1" in capsys.readouterr().out
    # a path outside the workspace: refused, one line, nothing changes
    assert cli(board, "params", "set", "path_bx", "0.95") == 1
    assert one_line(capsys) == "nsm-board: set path_bx = 0.95: PATH_WORKSPACE"
    # a latched fault: refused start, cleared, then the user path starts
    assert cli(board, "estop") == 0
    assert V.fault_name(board.bus.status()["Fault_Code"]) == "ESTOP"
    assert cli(board, "start") == 1
    assert one_line(capsys) == "nsm-board: start: REFUSED_STATE"
    assert cli(board, "clear") == 0
    for _ in range(50):
        if V.state_name(board.bus.status()["Ctrl_State"]) == "WAIT_DRIVES":
            break
    assert V.state_name(board.bus.status()["Ctrl_State"]) == "WAIT_DRIVES"
    assert cli(board, "start") == 0
    # running (waiting for drives this bus has not): SAVE and writes refused
    assert cli(board, "params", "save") == 1
    assert one_line(capsys) == "nsm-board: save: REFUSED_STATE"
    assert cli(board, "stop") == 0
    # the second save goes to the other copy
    assert cli(board, "params", "set", "kd1", "13") == 0
    assert cli(board, "params", "save") == 0
    assert "save: record 2 written" in capsys.readouterr().out
    board.restart()
    assert cli(board, "params", "get", "kd1") == 0
    assert capsys.readouterr().out.strip() == "kd1 = 13 N*m*s/rad"


def test_a_corrupt_store_is_config_lost_until_saved(board: Any, capsys: pytest.CaptureFixture[str],
                                                    tmp_path: Path) -> None:
    assert cli(board, "params", "set", "kd1", "12.5") == 0
    assert cli(board, "params", "save") == 0
    capsys.readouterr()
    store = tmp_path / "store.bin"
    raw = bytearray(store.read_bytes())
    raw[20] ^= 0x01  # a value word of copy A, the only record: its CRC fails
    store.write_bytes(bytes(raw))
    board.restart()
    s = board.bus.status()
    assert (V.state_name(s["Ctrl_State"]), V.fault_name(s["Fault_Code"])) == ("FAULT", "CONFIG_LOST")
    assert cli(board, "params", "get", "kd1") == 0
    assert capsys.readouterr().out.strip() == "kd1 = 18.4 N*m*s/rad"  # the defaults run
    assert cli(board, "clear") == 0
    assert V.fault_name(board.bus.status()["Fault_Code"]) == "CONFIG_LOST"  # a clear does not leave it
    assert cli(board, "start") == 1
    assert one_line(capsys) == "nsm-board: start: REFUSED_STATE"
    assert cli(board, "params", "save") == 0  # confirms the configuration in force
    capsys.readouterr()
    assert cli(board, "clear") == 0
    for _ in range(50):
        if V.state_name(board.bus.status()["Ctrl_State"]) == "WAIT_DRIVES":
            break
    assert V.fault_name(board.bus.status()["Fault_Code"]) == "NONE"


def test_no_store_and_a_bad_store_file(nsm_linux: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    import subprocess

    bad = tmp_path / "bad.bin"
    bad.write_bytes(b"not a store")
    r = subprocess.run([str(nsm_linux), "--can", "slcan-pty", "--config-store", str(bad)], capture_output=True,
                       text=True, check=False, timeout=30)
    assert r.returncode == 2
    assert r.stderr.strip() == f"nsm_linux: --config-store {bad}: not a config store (2048 bytes expected)"
    assert bad.read_bytes() == b"not a store"  # nothing lost
    # the SIL without a store: SAVE answers NO_STORE
    lib = SilLib("float")
    lib.store_file(None)
    b = SilBoard.__new__(SilBoard)
    b.lib, b.t_us = lib, 0
    lib.params_reset()
    lib.param_set("autostart", 0)  # at rest: SAVE is refused while a run waits for the drives
    lib.init()
    b.bus = LockstepBus(b._tick, b._send)
    try:
        assert cli(b, "params", "save") == 1
        assert one_line(capsys) == "nsm-board: save: NO_STORE"
    finally:
        b.bus.shutdown()
