"""hil/bench_bringup.py end to end against the firmware's host build (nsm_linux --can slcan-pty).

A pty has two ends (nsm_linux and one python-can bus), so the script runs with
``--emulate-drives`` (the drives and the arm in its own process, booting with a
latched Estop) and ``--log-frames`` tells what it sent (``T``) and received (``R``).
The board's timeouts are relaxed (feedback 50 ms, heartbeat 500 ms) and the
emulated drives' watchdog is 100 ms: a Python plant on a shared CI machine is
late now and then; the interlocks under test do not depend on that. A run in
which the stand-in latched TICK_OVERRUN (the machine stalled the 1 kHz process)
is repeated, up to three times, then skipped with that reason.
"""

from __future__ import annotations

import math
import select
import signal
import subprocess
import sys
import time
from collections.abc import Callable
from pathlib import Path

import can
import pytest

from hil import bench_bringup as B
from hil.standin import StandIn
from host import trace as T
from sim import protocol as P

REPO = Path(__file__).resolve().parents[2]
SCRIPT = REPO / "hil" / "bench_bringup.py"
# The stand-in tests the scripts' interlocks, not the board's timing: on a loaded 2-core runner its
# missed ticks are counted but do not latch TICK_OVERRUN (nsm_linux --overruns-tolerated).
TOLERANT = ["--overruns-tolerated", "1000000"]
RELAXED = {"feedback_timeout_ticks": 50, "heartbeat_timeout_ticks": 500}
EMU = ["--emulate-drives", "--set", "drive.watchdog_ms=100", "--check-s", "0.5"]
COMMAND_IDS = {0x022, 0x042, 0x027, 0x047, 0x038, 0x058, 0x02B, 0x04B, 0x02E, 0x04E}


def frames(path: Path) -> list[can.Message]:
    return list(can.LogReader(str(path))) if path.exists() and path.stat().st_size else []


def sent_commands(path: Path) -> list[tuple[int, bytes]]:
    """Command frames the script sent (T), in order."""
    return [(m.arbitration_id, bytes(m.data)) for m in frames(path)
            if not m.is_rx and m.arbitration_id in COMMAND_IDS]


STOP_SEQUENCE = [(0x022, b""), (0x042, b""), (0x027, b"\x01\x00\x00\x00"), (0x047, b"\x01\x00\x00\x00")]


def with_board(params: dict[str, float], run: Callable[[str], tuple[bool, str]], attempts: int = 3) -> None:
    """Run ``run(channel)`` against a fresh stand-in board; repeat a run spoiled by TICK_OVERRUN."""
    why = ""
    for _ in range(attempts):
        with StandIn({**RELAXED, **params}, extra_args=TOLERANT) as board:
            ok, info = run(board.channel)
        if ok:
            return
        if board.first_fault == "TICK_OVERRUN":
            why = f"the stand-in latched TICK_OVERRUN (missed ticks {board.stats.get('missed_ticks')}): {info[-300:]}"
            continue
        pytest.fail(f"{info}\n--- stand-in: first fault {board.first_fault}, stderr: {board.stderr[-500:]}")
    pytest.skip(f"machine too loaded for the 1 kHz stand-in in {attempts} attempts: {why}")


def script(args: list[str], timeout: float = 60.0) -> subprocess.CompletedProcess[str]:
    return subprocess.run([sys.executable, str(SCRIPT), *args], check=False, cwd=REPO, capture_output=True,
                          text=True, timeout=timeout)


# --------------------------------------------------------------------------- no hardware, no board


def test_help_and_missing_device(tmp_path: Path) -> None:
    r = script(["--help"])
    assert r.returncode == 0 and "--arm" in r.stdout and "--dry-run" in r.stdout and "Never arms" in r.stdout
    r = script(["--interface", "slcan", "--channel", "/dev/pts/does-not-exist"])
    assert r.returncode == 2
    assert "no such channel" in r.stderr and "CanInitializationError" in r.stderr
    r = script(["--interface", "no-such-if", "--channel", "x"])
    assert r.returncode == 2 and "cannot use python-can interface" in r.stderr
    bad = tmp_path / "hil.toml"
    bad.write_text("[bus]\ninterface = 'slcan'\n[nope]\n")
    r = script(["--config", str(bad)])
    assert r.returncode == 2 and "unknown section [nope]" in r.stderr


def _sup(**kw: float) -> B.Supervisor:
    s = B.Supervisor(B.Limits(**kw))  # type: ignore[arg-type]
    return s


def _msg(name: str, **sig: float) -> can.Message:
    m = P.load_db().get_message_by_name(name)
    return can.Message(arbitration_id=m.frame_id, data=m.encode(sig) if m.signals else b"", is_extended_id=False,
                       timestamp=time.time())


def _enc(q1: float, q2: float, v1: float = 0.0, v2: float = 0.0) -> list[can.Message]:
    return [_msg("Axis1_Get_Encoder_Estimates", Pos_Estimate=q1 / (2 * math.pi), Vel_Estimate=v1 / (2 * math.pi)),
            _msg("Axis2_Get_Encoder_Estimates", Pos_Estimate=q2 / (2 * math.pi), Vel_Estimate=v2 / (2 * math.pi))]


def test_supervisor_interlocks() -> None:
    from host import metrics as M

    q_ok = M.inverse_kinematics([[0.6, 0.0]])[0]
    q_far = M.inverse_kinematics([[0.70, 0.0]])[0]
    # not armed: nothing trips
    s = _sup(r_max_m=0.65)
    for m in _enc(*q_far) + [_msg("Axis1_Set_Input_Torque", Input_Torque=99.0)]:
        s.on_frame(m, False)
    assert s.trip_reason is None
    cases = [
        ({"r_max_m": 0.65}, _enc(*q_far), "outside the workspace"),
        ({"r_min_m": 0.61}, _enc(*q_ok), "outside the workspace"),
        ({}, _enc(*q_ok), None),
        ({"max_speed_m_s": 0.1}, _enc(q_ok[0], q_ok[1], 1.0, 0.0), "too fast"),
        ({"torque_Nm": (5.0, 1.0)}, [_msg("Axis2_Set_Input_Torque", Input_Torque=-1.5)], "joint 2: -1.500 N m"),
        ({"torque_Nm": (5.0, 1.0)}, [_msg("Axis1_Set_Input_Torque", Input_Torque=4.9)], None),
        ({}, [_msg("Board_Status", Ctrl_State=6, Fault_Code=9, Ctrl_Law=0, Drives_Alive=3, Torque_Saturated=0,
                       Tick_Overruns=0, Tick_Time_Max=0, Can_Tx_Errors=0, Can_Rx_Errors=0)], "WORKSPACE_LIMIT"),
    ]
    for kw, msgs, want in cases:
        s = _sup(**kw)
        s.armed = True
        s.armed_at = time.monotonic()
        for m in msgs:
            s.on_frame(m, False)
        if want is None:
            assert s.trip_reason is None, (kw, s.trip_reason)
        else:
            assert s.trip_reason is not None and want in s.trip_reason, (kw, s.trip_reason)
    # drive errors: tolerated until both drives cleared once, then any error trips; leaving closed loop trips
    s = _sup()
    s.armed = True
    hb = lambda a, e, st: _msg(f"Axis{a}_Heartbeat", Axis_Error=e, Axis_State=st, Procedure_Result=0,
                               Trajectory_Done_Flag=0)
    s.on_frame(hb(1, 0x4000, 1), False)
    assert s.trip_reason is None
    s.on_frame(hb(1, 0, 8), False)
    s.on_frame(hb(2, 0, 8), False)
    assert s.drives_cleared and s.trip_reason is None
    s.on_frame(hb(2, 0x800, 1), False)
    assert s.trip_reason is not None and "drive 2 error WATCHDOG_TIMER_EXPIRED" in s.trip_reason
    # lost streams
    s = _sup(enable_timeout_s=0.0)
    s.armed = True
    s.armed_at = time.monotonic() - 1.0
    s.check_timeouts()
    assert s.trip_reason is not None and "heartbeat lost" in s.trip_reason


def test_ctrl_c_inside_a_bus_read_is_an_interrupt_not_a_bus_error() -> None:
    """A SIGINT that lands inside python-can's read (which wraps every Exception in CanOperationError,
    as the slcan interface does) must still stop the run as Ctrl-C. Regression: CI saw exit 1."""
    import os

    class ReadSignalledBus:
        def __init__(self) -> None:
            self.reads = 0

        def recv(self, _timeout: float | None = None) -> can.Message | None:
            self.reads += 1
            with can.exceptions.error_check("Could not read from serial device"):
                if self.reads == 3:
                    os.kill(os.getpid(), signal.SIGINT)  # delivered here, mid-read
                return None

    bus = ReadSignalledBus()
    bench = B.Bench(bus, _sup(), dry_run=True)  # type: ignore[arg-type]
    old = signal.getsignal(signal.SIGINT), signal.getsignal(signal.SIGTERM)
    try:
        B.install_stop_signals(bench)
        with pytest.raises(B.Interrupted, match="SIGINT"):
            bench.run(2.0)
    finally:
        signal.signal(signal.SIGINT, old[0])
        signal.signal(signal.SIGTERM, old[1])
    assert 3 <= bus.reads < 1000 and bench.pending_signal is None


# --------------------------------------------------------------------------- against the stand-in board


def test_refuses_without_arm_and_sends_nothing(nsm_linux: Path, tmp_path: Path) -> None:
    log = tmp_path / "frames.log"

    def run(ch: str) -> tuple[bool, str]:
        r = script(["-i", "slcan", "-c", ch, *EMU, "--log-frames", str(log)])
        ok = (r.returncode == 3 and "not armed: nothing was sent" in r.stdout and "--arm" in r.stdout
              and "checks passed" in r.stdout)
        return ok, f"exit {r.returncode}\n{r.stdout}\n{r.stderr}"

    with_board({}, run)
    fr = frames(log)
    assert any(m.arbitration_id == P.BOARD_STATUS_ID and m.is_rx for m in fr)  # it did hear the board
    assert sent_commands(log) == []


def _start(args: list[str]) -> subprocess.Popen[str]:
    return subprocess.Popen([sys.executable, "-u", str(SCRIPT), *args], cwd=REPO, stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True)


def _read_until(p: subprocess.Popen[str], text: str, timeout: float) -> tuple[bool, str]:
    assert p.stdout is not None
    out = ""
    end = time.monotonic() + timeout
    while time.monotonic() < end:
        r, _, _ = select.select([p.stdout], [], [], 0.1)
        if r:
            line = p.stdout.readline()
            if not line:
                break
            out += line
            if text in line:
                return True, out
        elif p.poll() is not None:
            break
    return False, out


def test_ctrl_c_sends_estop_then_idle(nsm_linux: Path, tmp_path: Path) -> None:
    log = tmp_path / "frames.log"

    def run(ch: str) -> tuple[bool, str]:
        p = _start(["-i", "slcan", "-c", ch, *EMU, "--arm", "--duration", "30", "--log-frames", str(log)])
        seen, out = _read_until(p, "board APPROACH", 20.0)
        if seen:
            time.sleep(0.3)
            p.send_signal(signal.SIGINT)
        try:
            rest, err = p.communicate(timeout=20)
        except subprocess.TimeoutExpired:
            p.kill()
            rest, err = p.communicate()
        out += rest
        ok = seen and p.returncode == 130 and "STOP (SIGINT (Ctrl-C))" in out
        return ok, f"exit {p.returncode}\n{out}\n{err}"

    with_board({}, run)
    cmds = sent_commands(log)
    assert cmds[:2] == [(0x038, b"\x00"), (0x058, b"\x00")]  # arming: Clear_Errors to both
    assert cmds[2:] == STOP_SEQUENCE  # then nothing but Estop, Estop, IDLE, IDLE
    # the emulated drives went idle with the estop latched (their heartbeats after the stop, as sent)
    hb = [m for m in frames(log) if m.arbitration_id == 0x021 and not m.is_rx]
    assert hb[-1].data[4] == P.AXIS_STATE_IDLE and int.from_bytes(hb[-1].data[:4], "little") & P.ESTOP_REQUESTED


def test_board_fault_stops_the_drives(nsm_linux: Path, tmp_path: Path) -> None:
    log = tmp_path / "frames.log"

    def run(ch: str) -> tuple[bool, str]:
        r = script(["-i", "slcan", "-c", ch, *EMU, "--arm", "--duration", "10", "--log-frames", str(log)])
        ok = r.returncode == 1 and "STOP (board fault ENABLE_TIMEOUT" in r.stdout
        return ok, f"exit {r.returncode}\n{r.stdout}\n{r.stderr}"

    # the stand-in faults ENABLE_TIMEOUT one tick after it starts enabling (after the script's Clear_Errors)
    with_board({"enable_timeout_ticks": 1}, run)
    cmds = sent_commands(log)
    assert cmds[-4:] == STOP_SEQUENCE
    fr = frames(log)
    st = [m for m in fr if m.arbitration_id == P.BOARD_STATUS_ID and m.data[1] == 7]
    estop_t = next(m.timestamp for m in fr if m.arbitration_id == 0x022 and not m.is_rx)
    assert st and st[0].timestamp <= estop_t  # the fault came first, then the stop


def test_torque_limit_crossing_stops_the_drives(nsm_linux: Path, tmp_path: Path) -> None:
    log = tmp_path / "frames.log"

    def run(ch: str) -> tuple[bool, str]:
        r = script(["-i", "slcan", "-c", ch, *EMU, "--arm", "--duration", "10", "--torque-limit", "0.01",
                    "--log-frames", str(log)])
        ok = r.returncode == 1 and "exceeds the limit 0.01 N m" in r.stdout
        return ok, f"exit {r.returncode}\n{r.stdout}\n{r.stderr}"

    with_board({}, run)
    fr = frames(log)
    over = next(m for m in fr if m.arbitration_id in (0x02E, 0x04E) and m.is_rx
                and abs(T.FrameDecoder().decode(m)[3]["Input_Torque"]) > 0.01)  # type: ignore[index]
    estop = next(m for m in fr if m.arbitration_id == 0x022 and not m.is_rx)
    assert over.timestamp <= estop.timestamp < over.timestamp + 0.1
    assert sent_commands(log)[-4:] == STOP_SEQUENCE


def test_dry_run_prints_and_sends_nothing(nsm_linux: Path, tmp_path: Path) -> None:
    log = tmp_path / "frames.log"

    def run(ch: str) -> tuple[bool, str]:
        r = script(["-i", "slcan", "-c", ch, *EMU, "--arm", "--dry-run", "--duration", "1.0", "--log-frames",
                    str(log)])
        out = r.stdout
        want = ["[dry-run] would send 038#00 (Axis1_Clear_Errors)", "[dry-run] would send 058#00",
                "[dry-run] would send 022# (Axis1_Estop)", "[dry-run] would send 042#",
                "[dry-run] would send 027#01000000", "[dry-run] would send 047#01000000",
                "dry run: 0 command frames sent"]
        ok = r.returncode == 0 and all(w in out for w in want) and "board APPROACH" not in out
        return ok, f"exit {r.returncode}\n{out}\n{r.stderr}"

    with_board({}, run)
    assert sent_commands(log) == []
    # the board never enabled the drives (they stayed latched): no Set_Controller_Mode, no closed-loop request
    # (zero-torque frames may appear: the board's reaction to a fault such as a stalled tick)
    fr = frames(log)
    assert fr and not any(m.arbitration_id in (0x02B, 0x04B) for m in fr)
    assert not any(m.arbitration_id in (0x027, 0x047) and m.data[0] == P.AXIS_STATE_CLOSED_LOOP_CONTROL for m in fr)


def test_estop_only(nsm_linux: Path, tmp_path: Path) -> None:
    log = tmp_path / "frames.log"

    def run(ch: str) -> tuple[bool, str]:
        r = script(["-i", "slcan", "-c", ch, "--estop", "--log-frames", str(log)])
        return r.returncode == 0 and "STOP (--estop)" in r.stdout, f"exit {r.returncode}\n{r.stdout}\n{r.stderr}"

    with_board({}, run)
    assert sent_commands(log) == STOP_SEQUENCE
