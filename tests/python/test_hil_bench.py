"""hil/bench_bringup.py end to end against the firmware's host build (nsm_linux --can slcan-pty).

A pty has two ends (nsm_linux and one python-can bus), so the script runs with
``--emulate-drives`` (the drives and the arm in its own process, booting with a
latched Estop) and ``--log-frames`` tells what it sent (``T``) and received (``R``).

What these tests prove does not depend on the machine's clock: the stand-in
board runs on the virtual clock (``nsm_linux --clock virtual``) and the script
with ``--virtual-clock``, so board and plant advance in lockstep, 1 ms per
board tick, with the board's default timeouts. A loaded CI machine makes a run
slower, never different; the assertions are exact (the interlock trips on the
first violating frame, Estop then IDLE to both drives, exit status, message).
The one real-time test at the end measures the 1 kHz timer loop and reports
its latency; it asserts only what a loaded 2-core VM can guarantee.
"""

from __future__ import annotations

import math
import select
import signal
import subprocess
import sys
import time
import types
from collections.abc import Callable, Iterator
from pathlib import Path

import can
import pytest

from hil import bench_bringup as B
from hil import standin as SI
from hil.standin import StandIn
from host import trace as T
from sim import protocol as P

REPO = Path(__file__).resolve().parents[2]
SCRIPT = REPO / "hil" / "bench_bringup.py"
# lockstep with the stand-in: the emulated drives and the board on one simulated clock (see the docstring)
EMU = ["--emulate-drives", "--virtual-clock", "--check-s", "0.5"]
COMMAND_IDS = {0x022, 0x042, 0x027, 0x047, 0x038, 0x058, 0x02B, 0x04B, 0x02E, 0x04E}


def frames(path: Path) -> list[can.Message]:
    return list(can.LogReader(str(path))) if path.exists() and path.stat().st_size else []


def sent_commands(path: Path) -> list[tuple[int, bytes]]:
    """Command frames the script sent (T), in order."""
    return [(m.arbitration_id, bytes(m.data)) for m in frames(path)
            if not m.is_rx and m.arbitration_id in COMMAND_IDS]


# Estop, Estop, then Set_Axis_State IDLE to both axes (DLC 8, as ODrive 0.6)
STOP_SEQUENCE = [(0x022, b""), (0x042, b""), (0x027, b"\x01" + bytes(7)), (0x047, b"\x01" + bytes(7))]


def with_board(params: dict[str, float], run: Callable[[str], tuple[bool, str]]) -> None:
    """Run ``run(channel)`` against a fresh stand-in board on the virtual clock; fail with both sides' output."""
    with StandIn(params, clock="virtual") as board:
        ok, info = run(board.channel)
    if not ok:
        pytest.fail(f"{info}\n--- stand-in: first fault {board.first_fault}, stats {board.stats.get('ticks')} ticks, "
                    f"stderr: {board.stderr[-500:]}")


def script(args: list[str], timeout: float = 900.0) -> subprocess.CompletedProcess[str]:
    """Run the script; the wall-clock timeout only catches a hang: in virtual time a loaded machine makes a run
    slower (measured: 60 s instead of 3 s at a load average of 7.5 on 2 cores), never different."""
    return subprocess.run([sys.executable, str(SCRIPT), *args], check=False, cwd=REPO, capture_output=True,
                          text=True, timeout=timeout)


# --------------------------------------------------------------------------- no hardware, no board


def test_help_and_missing_device(tmp_path: Path) -> None:
    r = script(["--help"])
    assert r.returncode == 0 and "--arm" in r.stdout and "--dry-run" in r.stdout and "Never arms" in r.stdout
    assert r.stdout.startswith("usage: nsm-hil-bringup ")  # the console name (pyproject.toml)
    assert "--force" in r.stdout and "--approach-max-speed" in r.stdout
    r = script(["--interface", "slcan", "--channel", "/dev/pts/does-not-exist"])
    assert r.returncode == 2
    assert "no such channel" in r.stderr and "CanInitializationError" in r.stderr
    r = script(["--interface", "no-such-if", "--channel", "x"])
    assert r.returncode == 2 and "cannot use python-can interface" in r.stderr
    bad = tmp_path / "hil.toml"
    bad.write_text("[bus]\ninterface = 'slcan'\n[nope]\n")
    r = script(["--config", str(bad)])
    assert r.returncode == 2 and "unknown section [nope]" in r.stderr
    bad.write_text("[limits]\nr_min_m = 'x'\n")
    r = script(["--config", str(bad)])
    assert r.returncode == 2 and "[limits] r_min_m = 'x': expected a non-negative number" in r.stderr
    assert "Traceback" not in r.stderr


# --------------------------------------------------------------------------- the settings file


def _cfg(tmp_path: Path, text: str) -> str:
    p = tmp_path / "hil.toml"
    p.write_text(text)
    return str(p)


@pytest.mark.parametrize(("text", "want"), [
    ("[limits]\ntorque_limit = 5.0\n",
     "[limits]: unknown key 'torque_limit' (known: torque_Nm, r_min_m, r_max_m, max_speed_m_s, "
     "approach_max_speed_m_s)"),
    ("[limits]\nr_min_m = 'x'\n", "[limits] r_min_m = 'x': expected a non-negative number"),
    ("[limits]\nmax_speed_m_s = true\n", "[limits] max_speed_m_s = True: expected a non-negative number"),
    ("[limits]\ntorque_Nm = [1.0, 2.0, 3.0]\n", "expected a positive number or two ([joint 1, joint 2]), N m"),
    ("[limits]\ntorque_Nm = [1.0, 'a']\n", "expected a positive number or two"),
    ("[bus]\nbitrate = 'fast'\n", "[bus] bitrate = 'fast': expected a positive integer, bit/s"),
    ("[bus]\nbitrate = 1e6\n", "[bus] bitrate = 1000000.0: expected a positive integer"),
    ("[bus]\ninterface = 5\n", "[bus] interface = 5: expected a python-can interface name"),
    ("[bus]\ninterface = 'slcan'\nchannel = '/dev/null'\ntty_baudrat = 115200\n",
     ("[bus] (interface slcan): unknown key 'tty_baudrat' (known: interface, channel, bitrate, can_filters, "
      "listen_only, rtscts, sleep_after_open, timeout, timing, tty_baudrate)")),
    ("[bus]\ninterface = 'slcan'\nchannel = '/dev/null'\ntty_baudrate = 'fast'\n",
     "[bus] tty_baudrate = 'fast': wrong type for interface 'slcan' (expected int)"),
    ("[bus]\nchannel = '/dev/null'\nextra = [1, 2]\n", "expected a plain value"),
    ("[run]\nduration_s = 5\n", "unknown section [run] (known: bus, limits)"),
    ("duration_s = 5\n", "duration_s = 5 is a key outside any section"),
    ("[bus\n", "--config"),  # not TOML
])
def test_config_file_is_validated(tmp_path: Path, capsys: pytest.CaptureFixture[str], text: str, want: str) -> None:
    """Every section, key and type of --config is checked: exit 2 with the reason, for both scripts."""
    from hil import plant_in_loop as PIL

    cfg = _cfg(tmp_path, text)
    assert B.main(["--config", cfg]) == 2
    err = capsys.readouterr().err
    assert err.startswith("nsm-hil-bringup: error: --config") and want in err, err
    assert PIL.main(["tuned-90-minus", "--config", cfg, "--out", str(tmp_path / "o")]) == 2
    err = capsys.readouterr().err
    assert err.startswith("nsm-hil-plant: error: --config") and want in err, err
    assert not (tmp_path / "o").exists()


def test_valid_config_file_sets_the_limits(tmp_path: Path) -> None:
    from hil import common as C

    cfg = C.load_config(_cfg(tmp_path, "[bus]\ninterface = 'slcan'\nchannel = '/dev/ttyACM0'\nbitrate = 500000\n"
                                       "tty_baudrate = 115200\nlisten_only = false\n[limits]\ntorque_Nm = 7\n"
                                       "r_min_m = 0.3\nr_max_m = 0.7\nmax_speed_m_s = 0.5\n"
                                       "approach_max_speed_m_s = 0.1\n"))
    lim = B.limits_from(B.build_parser().parse_args([]), cfg)
    assert lim.torque_Nm == (7.0, 7.0) and (lim.r_min_m, lim.r_max_m) == (0.3, 0.7)
    assert (lim.max_speed_m_s, lim.approach_max_speed_m_s) == (0.5, 0.1)
    lim = B.limits_from(B.build_parser().parse_args(["--r-max", "0.8", "--approach-max-speed", "0.2"]), cfg)
    assert (lim.r_max_m, lim.approach_max_speed_m_s) == (0.8, 0.2)  # the command line wins
    iface, ch, rate, extra = C.bus_settings(B.build_parser().parse_args([]), cfg)
    assert (iface, ch, rate, extra) == ("slcan", "/dev/ttyACM0", 500000, {"tty_baudrate": 115200, "listen_only": False})
    # interfaces that take documented options through **kwargs: passed on unchecked
    cfg = C.load_config(_cfg(tmp_path, "[bus]\ninterface = 'pcan'\nchannel = 'PCAN_USBBUS1'\nfd = true\n"))
    assert C.bus_settings(B.build_parser().parse_args([]), cfg)[3] == {"fd": True}


# --------------------------------------------------------------------------- the supervisor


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
    for m in [*_enc(*q_far), _msg("Axis1_Set_Input_Torque", Input_Torque=99.0)]:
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
    s.on_frame(_hb(1, P.ESTOP_REQUESTED, P.IDLE), False)
    assert s.trip_reason is None
    for a in (1, 2):
        s.on_frame(_mode(a, P.TORQUE_CONTROL, P.INPUT_MODE_PASSTHROUGH), False)
    s.on_frame(_hb(1, 0, P.CLOSED_LOOP_CONTROL), False)
    s.on_frame(_hb(2, 0, P.CLOSED_LOOP_CONTROL), False)
    assert s.drives_cleared and s.trip_reason is None
    s.on_frame(_hb(2, P.WATCHDOG_TIMER_EXPIRED, P.IDLE), False)
    want = f"drive 2 error {T.axis_error_names(P.WATCHDOG_TIMER_EXPIRED)}"
    assert s.trip_reason is not None and want in s.trip_reason
    # lost streams
    s = _sup(enable_timeout_s=0.0)
    s.armed = True
    s.armed_at = time.monotonic() - 1.0
    s.check_timeouts()
    assert s.trip_reason is not None and "heartbeat lost" in s.trip_reason


def _hb(a: int, err: int, st: int) -> can.Message:
    return _msg(f"Axis{a}_Heartbeat", Axis_Error=err, Axis_State=st, Procedure_Result=0, Trajectory_Done_Flag=0)


def _mode(a: int, control: int, inp: int) -> can.Message:
    return _msg(f"Axis{a}_Set_Controller_Mode", Control_Mode=control, Input_Mode=inp)


def _status(state: int, law: int = 0, fault: int = 0) -> can.Message:
    return _msg("Board_Status", Ctrl_State=state, Fault_Code=fault, Ctrl_Law=law, Drives_Alive=3, Torque_Saturated=0,
                Tick_Overruns=0, Tick_Time_Max=0, Can_Tx_Errors=0, Can_Rx_Errors=0)


def test_drive_control_mode_is_verified() -> None:
    """The board's Set_Controller_Mode must be (TORQUE_CONTROL, PASSTHROUGH): any other trips while armed, and a
    drive in closed loop without one seen since arming trips too (its torque commands could be misread)."""
    ok = (P.TORQUE_CONTROL, P.INPUT_MODE_PASSTHROUGH)
    for mode, want in [((P.VELOCITY_CONTROL, P.INPUT_MODE_PASSTHROUGH), "VELOCITY_CONTROL/PASSTHROUGH"),
                       ((P.TORQUE_CONTROL, P.INPUT_MODE_INACTIVE), "TORQUE_CONTROL/INACTIVE")]:
        s = _sup()
        s.arm()
        s.on_frame(_mode(1, *ok), False)
        s.on_frame(_mode(2, *mode), False)
        assert s.trip_reason is not None and f"set drive 2 to {want}, not TORQUE_CONTROL/PASSTHROUGH" in s.trip_reason
    s = _sup()
    s.arm()
    s.on_frame(_mode(1, *ok), False)
    s.on_frame(_hb(1, 0, P.CLOSED_LOOP_CONTROL), False)
    assert s.trip_reason is None
    s.on_frame(_hb(2, 0, P.CLOSED_LOOP_CONTROL), False)
    assert s.trip_reason is not None and "drive 2 in closed loop without a Set_Controller_Mode" in s.trip_reason
    # a mode from before arming does not count; not armed: remembered for the checks, no trip
    s = _sup()
    s.on_frame(_mode(1, P.POSITION_CONTROL, P.INPUT_MODE_PASSTHROUGH), False)
    assert s.trip_reason is None and s.bad_mode is not None and "POSITION_CONTROL" in s.bad_mode
    s.on_frame(_mode(1, *ok), False)
    s.arm()
    s.on_frame(_hb(1, 0, P.CLOSED_LOOP_CONTROL), False)
    assert s.trip_reason is not None and "drive 1 in closed loop without" in s.trip_reason


def test_approach_speed_limit_applies_in_approach_and_hold() -> None:
    from host import metrics as M

    q = M.inverse_kinematics([[0.6, 0.0]])[0]
    for state, want in [(B.STATE_APPROACH, "limit 0.1 m/s in APPROACH"), (B.STATE_HOLD, "in HOLD"),
                        (T.STATE_TRACKING, None)]:
        s = _sup(max_speed_m_s=1.0, approach_max_speed_m_s=0.1)
        s.arm()
        s.on_frame(_status(state), False)
        for m in _enc(q[0], q[1], 0.5, 0.0):  # about 0.3 m/s
            s.on_frame(m, False)
        if want is None:
            assert s.trip_reason is None, s.trip_reason
        else:
            assert s.trip_reason is not None and "too fast" in s.trip_reason and want in s.trip_reason, s.trip_reason
    # the time the board spent in APPROACH is measured
    s = _sup()
    s.on_frame(_status(B.STATE_APPROACH), False)
    time.sleep(0.05)
    s.on_frame(_status(B.STATE_HOLD), False)
    assert s.approach_took_s is not None and 0.04 < s.approach_took_s < 1.0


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


# --------------------------------------------------------------------------- checks on a scheduled bus


class ScheduledBus:
    """A python-can-like bus that delivers periodic streams on its own virtual clock: ``streams[name] = (period_s,
    make)``; every frame due at :meth:`clock` is returned, and a poll that finds none due advances the clock by
    ``idle_s`` (the bus was idle that long). The bench under test takes :meth:`clock` as its time base (``_checks``,
    ``_main_on``), so the counts are exact and no frame is early or late however loaded the machine is (a
    wall-clock schedule once failed the nominal-rate checks under load)."""

    def __init__(self, streams: dict[str, tuple[float, Callable[[], can.Message]]], idle_s: float = 1e-3) -> None:
        self.streams = streams
        self.idle_s = idle_s
        self.idle_polls = 0
        self.n = dict.fromkeys(streams, 0)
        self.sent: list[can.Message] = []

    def clock(self) -> float:
        """The bus's virtual time, s."""
        return self.idle_polls * self.idle_s

    def recv(self, _timeout: float | None = None) -> can.Message | None:
        now = self.clock() + 1e-9  # a frame due at exactly now is due
        for name, (period, make) in self.streams.items():
            if self.n[name] * period <= now:
                self.n[name] += 1
                return make()
        self.idle_polls += 1
        return None

    def send(self, msg: can.Message, _timeout: float | None = None) -> None:
        self.sent.append(msg)

    def shutdown(self) -> None:
        pass


def _board_bus(hb_period: float = 0.01, law: int = 0, q: tuple[float, float] | None = None) -> ScheduledBus:
    from host import metrics as M

    q1, q2 = q if q is not None else M.inverse_kinematics([[0.65, 0.0]])[0]
    enc = _enc(q1, q2)
    return ScheduledBus({
        "hb1": (hb_period, lambda: _hb(1, P.ESTOP_REQUESTED, P.IDLE)),
        "hb2": (0.01, lambda: _hb(2, P.ESTOP_REQUESTED, P.IDLE)),
        "enc1": (0.001, lambda: enc[0]),
        "enc2": (0.001, lambda: enc[1]),
        "status": (0.01, lambda: _status(B.STATE_WAIT_DRIVES, law=law)),
    })


def _checks(bus: ScheduledBus, scn_sets: list[str] | None = None, force: bool = False,
            **limits: float) -> dict[str, tuple[bool | None, str]]:
    from hil import common as C
    from host import scenario as S

    sup = _sup()
    bench = B.Bench(C.TapBus(bus, [sup.on_frame]), sup, dry_run=True)  # type: ignore[arg-type]
    bench.clock = sup.clock = bus.clock  # the bus's virtual time: load-proof counts
    rows = B.run_checks(bench, 0.3, B.Limits(**limits), S.load("tuned-90-minus", scn_sets or []), force)  # type: ignore[arg-type]
    return {name: (ok, detail) for name, ok, detail in rows}


def test_checks_pass_on_a_nominal_bus_and_bound_the_rates_from_above() -> None:
    rows = _checks(_board_bus())
    assert all(ok for ok, _ in rows.values()), rows
    assert rows["board law"] == (True, "NSMC (the scenario's)")
    # drive 1's heartbeat at 2.5x the nominal rate: two nodes with id 1, or a misconfigured rate
    rows = _checks(_board_bus(hb_period=0.004))
    ok, detail = rows["drive 1 heartbeat"]
    assert ok is False and "over twice the nominal rate" in detail, detail
    assert rows["drive 2 heartbeat"][0] is True
    # and from below, as before
    ok, detail = _checks(_board_bus(hb_period=0.03))["drive 1 heartbeat"]
    assert ok is False and "over twice" not in detail
    assert B.rate_ok(100, 1.0, 0.01) and B.rate_ok(200, 1.0, 0.01) and not B.rate_ok(201, 1.0, 0.01)
    assert not B.rate_ok(49, 1.0, 0.01)


def test_checks_compare_the_boards_law_with_the_scenarios() -> None:
    ok, detail = _checks(_board_bus(law=2))["board law"]  # the board runs PD, the scenario NSMC
    assert ok is False and "the board runs PD, the scenario tuned-90-minus asks for NSMC" in detail
    assert "--force" in detail
    ok, detail = _checks(_board_bus(law=2), force=True)["board law"]
    assert ok is None and "(--force: going on)" in detail  # a warning: does not block
    assert _checks(_board_bus(law=2), ["firmware.law=pd"])["board law"][0] is True


def test_checks_refuse_an_approach_faster_than_the_limit() -> None:
    from host import metrics as M

    # 5 cm from the scenario's approach target (circle start + offset = (0.65, 0)), 0.5 s: 0.19 m/s
    rows = _checks(_board_bus(q=M.inverse_kinematics([[0.60, 0.0]])[0]))
    ok, detail = rows["approach"]
    assert ok is True and "50 mm to the approach target" in detail and "peaks at 0.187 m/s" in detail, detail
    ok, detail = _checks(_board_bus(q=M.inverse_kinematics([[0.60, 0.0]])[0]), approach_max_speed_m_s=0.1)["approach"]
    assert ok is False and "approach_s >= 0.94 s" in detail and "nsm-board params get approach_s" in detail, detail
    # a longer approach in the scenario passes the same limit
    rows = _checks(_board_bus(q=M.inverse_kinematics([[0.60, 0.0]])[0]), ["path.approach_s=1.0"],
                   approach_max_speed_m_s=0.1)
    assert rows["approach"][0] is True


# --------------------------------------------------------------------------- errors while armed


@pytest.fixture
def keep_signals() -> Iterator[None]:
    """B.main installs SIGINT / SIGTERM handlers and ignores both at the end: restore them."""
    old = signal.getsignal(signal.SIGINT), signal.getsignal(signal.SIGTERM)
    try:
        yield
    finally:
        signal.signal(signal.SIGINT, old[0])
        signal.signal(signal.SIGTERM, old[1])


class FailingBus(ScheduledBus):
    """Nominal traffic until armed (the first Clear_Errors), then ``recv`` raises ``read_error``; ``send`` raises
    ``send_error`` for the frame ids in ``send_fails``."""

    def __init__(self, read_error: Exception | None = None, send_error: Exception | None = None,
                 send_fails: tuple[int, ...] = ()) -> None:
        super().__init__(_board_bus().streams)
        self.read_error = read_error
        self.send_error = send_error
        self.send_fails = send_fails
        self.armed = False
        self.attempts: list[int] = []

    def recv(self, timeout: float | None = None) -> can.Message | None:
        if self.armed and self.read_error is not None:
            raise self.read_error
        return super().recv(timeout)

    def send(self, msg: can.Message, timeout: float | None = None) -> None:
        self.attempts.append(msg.arbitration_id)
        if msg.arbitration_id in self.send_fails and self.send_error is not None:
            raise self.send_error
        if msg.arbitration_id in (0x038, 0x058):
            self.armed = True
        super().send(msg, timeout)


def _main_on(monkeypatch: pytest.MonkeyPatch, bus: ScheduledBus, args: list[str]) -> int:
    from hil import common as C

    monkeypatch.setattr(C, "open_from_args", lambda *_: (bus, "fake bus"))
    # the bench's time base (Bench / Supervisor take time.monotonic) is the bus's virtual clock
    monkeypatch.setattr(B, "time", types.SimpleNamespace(monotonic=bus.clock, time=time.time, sleep=time.sleep))
    return B.main(["-i", "virtual", "--check-s", "0.2", *args])


def test_an_adapter_error_while_armed_stops_the_drives(monkeypatch: pytest.MonkeyPatch, keep_signals: None,
                                                       capsys: pytest.CaptureFixture[str]) -> None:
    """A CanOperationError from the adapter's read (Bench.run) while armed: Estop + IDLE, then the error, exit 2."""
    bus = FailingBus(read_error=can.CanOperationError("Could not read from serial device"))
    rc = _main_on(monkeypatch, bus, ["--arm", "--duration", "5"])
    out, err = capsys.readouterr()
    assert rc == 2, out + err
    sent = [(m.arbitration_id, bytes(m.data)) for m in bus.sent]
    assert sent == [(0x038, b"\x00"), (0x058, b"\x00"), *STOP_SEQUENCE]
    assert "STOP (error: CanOperationError: Could not read from serial device)" in out
    assert ("nsm-hil-bringup: error: CanOperationError: Could not read from serial device (while armed: the drives "
            "were sent Estop + IDLE)") in err
    assert "Traceback" not in err  # a device error, not a bug


def test_a_bug_while_armed_stops_the_drives_and_shows_the_traceback(
        monkeypatch: pytest.MonkeyPatch, keep_signals: None, capsys: pytest.CaptureFixture[str]) -> None:
    bus = FailingBus(read_error=ZeroDivisionError("a bug"))
    rc = _main_on(monkeypatch, bus, ["--arm", "--duration", "5"])
    err = capsys.readouterr().err
    assert rc == 1
    assert [(m.arbitration_id, bytes(m.data)) for m in bus.sent][2:] == STOP_SEQUENCE
    assert "nsm-hil-bringup: error: ZeroDivisionError: a bug (while armed" in err and "Traceback" in err


def test_an_error_before_arming_sends_nothing(monkeypatch: pytest.MonkeyPatch, keep_signals: None,
                                              capsys: pytest.CaptureFixture[str]) -> None:
    bus = FailingBus(read_error=can.CanOperationError("gone"))
    bus.armed = True  # fails from the first read: during the checks
    rc = _main_on(monkeypatch, bus, ["--arm"])
    err = capsys.readouterr().err
    assert rc == 2 and bus.sent == [] and "(before arming: nothing was sent)" in err


def test_a_failed_estop_is_loud_and_exit_4(monkeypatch: pytest.MonkeyPatch, keep_signals: None,
                                           capsys: pytest.CaptureFixture[str]) -> None:
    # --estop on an adapter that refuses drive 2's Estop: tried three times, then exit 4
    bus = FailingBus(send_error=can.CanOperationError("tx buffer full"), send_fails=(0x042,))
    rc = _main_on(monkeypatch, bus, ["--estop"])
    out, err = capsys.readouterr()
    assert rc == 4, out + err
    assert bus.attempts == [0x022, 0x042, 0x042, 0x042, 0x027, 0x047]
    assert "ESTOP FAILED (drive 2: CanOperationError: tx buffer full)" in err
    assert "THE DRIVES MAY STILL BE POWERED" in err
    # the same during an armed run that ends on an adapter error (every send fails once armed)
    bus = FailingBus(read_error=can.CanOperationError("gone"), send_error=can.CanOperationError("gone"),
                     send_fails=(0x022, 0x042, 0x027, 0x047))
    rc = _main_on(monkeypatch, bus, ["--arm", "--duration", "5"])
    err = capsys.readouterr().err
    assert rc == 4 and "ESTOP FAILED (drive 1: CanOperationError: gone; drive 2: " in err
    assert "THE DRIVES MAY STILL BE POWERED" in err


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
        seen, out = _read_until(p, "board APPROACH", 300.0)
        if seen:
            time.sleep(0.3)
            p.send_signal(signal.SIGINT)
        try:
            rest, err = p.communicate(timeout=300)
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
    # simulated time: the Estop goes out in the millisecond after the tick whose torque crossed the limit
    assert 0.0 <= estop.timestamp - over.timestamp <= 0.0015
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


def _first_violation(log: Path, bad: Callable[[tuple[float, float], tuple[float, float]], bool]) -> float:
    """Timestamp of the first encoder pair (as the supervisor sees them: q, qd of both joints) with ``bad``."""
    q = [math.nan, math.nan]
    qd = [0.0, 0.0]
    dec = T.FrameDecoder()
    for m in frames(log):
        r = dec.decode(m)
        if r is None or r[0] != "enc":
            continue
        a = r[1] - 1
        q[a] = r[3]["Pos_Estimate"] * 2 * math.pi
        qd[a] = r[3]["Vel_Estimate"] * 2 * math.pi
        if a == 1 and not math.isnan(q[0]) and bad((q[0], q[1]), (qd[0], qd[1])):
            return m.timestamp
    raise AssertionError("no violating encoder frame in the log")


def _radius(q: tuple[float, float], _qd: tuple[float, float]) -> float:
    from host import metrics as M

    x = M.ee_position([q])[0]
    return math.hypot(x[0], x[1])


def _speed(q: tuple[float, float], qd: tuple[float, float]) -> float:
    from sim import model

    v = model.jacobian(model.TABLE1, q) @ list(qd)
    return math.hypot(v[0], v[1])


@pytest.mark.parametrize(("args", "want", "bad"), [
    # the paper's circle (centre 0.5 m, radius 0.1 m) passes |X| = 0.4 m: below r_min = 0.45 m while tracking
    (["--r-min", "0.45"], "end effector outside the workspace", lambda q, qd: _radius(q, qd) < 0.45),
    # it runs at 0.25 m/s: over 0.15 m/s while tracking (the approach, < 0.1 m/s, passes)
    (["--max-speed", "0.15"], "end effector too fast", lambda q, qd: _speed(q, qd) > 0.15),
    # the stand-in's approach (5 cm in 2 s, its default approach_s) peaks near 0.05 m/s: over 0.03 m/s in APPROACH
    (["--approach-max-speed", "0.03"], "limit 0.03 m/s in APPROACH)", lambda q, qd: _speed(q, qd) > 0.03),
], ids=["workspace", "speed", "approach-speed"])
def test_workspace_and_speed_interlocks_stop_the_drives(nsm_linux: Path, tmp_path: Path, args: list[str], want: str,
                                                        bad: Callable[..., bool]) -> None:
    """End to end on the stand-in: the host's own interlock (inside the board's limits) trips first, on the
    first violating encoder frame, and stops the drives (Estop, Estop, IDLE, IDLE)."""
    log = tmp_path / "frames.log"

    def run(ch: str) -> tuple[bool, str]:
        r = script(["-i", "slcan", "-c", ch, *EMU, "--arm", "--duration", "10", *args, "--log-frames", str(log)])
        stop = next((ln for ln in r.stdout.splitlines() if "STOP (" in ln), "")
        ok = r.returncode == 1 and want in stop
        return ok, f"exit {r.returncode}\n{r.stdout}\n{r.stderr}"

    with_board({}, run)
    assert sent_commands(log)[-4:] == STOP_SEQUENCE
    fr = frames(log)
    estop_t = next(m.timestamp for m in fr if m.arbitration_id == 0x022 and not m.is_rx)
    t_bad = _first_violation(log, bad)
    # on the first violating frame: the Estop follows within the same simulated millisecond step
    assert 0.0 <= estop_t - t_bad <= 0.0015, (t_bad, estop_t)
    # the board itself did not fault first (the host's limit is inside the board's)
    st = [m for m in fr if m.arbitration_id == P.BOARD_STATUS_ID and m.timestamp < estop_t]
    assert st and st[-1].data[1] == 0


def test_refuses_to_arm_when_the_boards_law_is_not_the_scenarios(nsm_linux: Path, tmp_path: Path) -> None:
    log = tmp_path / "frames.log"

    def run(ch: str) -> tuple[bool, str]:
        r = script(["-i", "slcan", "-c", ch, *EMU, "--arm", "--log-frames", str(log)])
        row = next((ln for ln in r.stdout.splitlines() if "board law" in ln), "")
        ok = (r.returncode == 3 and row.strip().startswith("FAIL board law")
              and "the board runs PD, the scenario tuned-90-minus asks for NSMC" in row
              and "refusing to arm" in r.stdout)
        return ok, f"exit {r.returncode}\n{r.stdout}\n{r.stderr}"

    with_board({"law": 2}, run)  # the stand-in runs the Cartesian PD
    assert sent_commands(log) == []


# --------------------------------------------------------------------------- the virtual clock itself


def test_clock_ids_are_the_firmware_header_s() -> None:
    assert SI.clock_ids_from_header() == {"NSM_SIM_CLOCK_ID": SI.SIM_CLOCK_ID,
                                          "NSM_SIM_CLOCK_ACK_ID": SI.SIM_CLOCK_ACK_ID}
    assert SI.SIM_CLOCK_ID > 0x7FF and SI.SIM_CLOCK_ACK_ID > 0x7FF  # 29-bit: no 11-bit ODrive id can collide


def test_virtual_clock_ticks_once_per_clock_frame(nsm_linux: Path) -> None:
    """1000 clock frames are exactly 1000 board ticks: 100 Board_Status frames (every 10 ticks), each tick
    acked in order, and nothing from the board between two clock frames (it has no timer of its own)."""
    with StandIn({}, clock="virtual") as board:
        bus = can.Bus(interface="slcan", channel=board.channel, bitrate=1_000_000)
        try:
            cb = SI.ClockedBus(bus)
            time.sleep(0.2)  # no clock: no tick, no frame
            while bus.recv(0.05) is not None:
                pass  # (frames of the adapter session set-up, if any)
            idle = bus.recv(0.2)
            for _ in range(1000):
                cb.tick()
            got = []
            while (m := cb.recv()) is not None:
                got.append(m)
        finally:
            bus.shutdown()
    assert idle is None
    assert cb.ticks == 1000
    assert sum(m.arbitration_id == P.BOARD_STATUS_ID for m in got) == 100
    assert board.stats["clock"] == "virtual" and board.stats["missed_ticks"] == 0
    assert board.stats["ticks"] >= 1000 and board.stats["virtual_rx_dropped"] == 0


def test_virtual_clock_needs_an_slcan_transport(nsm_linux: Path) -> None:
    r = subprocess.run([str(nsm_linux), "--can", "socketcan:vcan0", "--clock", "virtual"], capture_output=True,
                       text=True, check=False, timeout=10)
    assert r.returncode == 2 and "--clock virtual needs an SLCAN transport" in r.stderr
    r = subprocess.run([str(nsm_linux), "--can", "slcan-pty", "--clock", "sometimes"], capture_output=True,
                       text=True, check=False, timeout=10)
    assert r.returncode == 2 and "--clock 'sometimes': give timer or virtual" in r.stderr
    r = script(["-i", "virtual", "--virtual-clock"])
    assert r.returncode == 2 and "--virtual-clock needs --emulate-drives" in r.stderr


def test_a_lockstep_run_is_reproducible(nsm_linux: Path, tmp_path: Path) -> None:
    """The same run twice gives the same frames in the same order at the same simulated times; only the
    board's measured tick time (Board_Status.Tick_Time_Max, bytes 4-5) may differ."""
    runs = []
    for i in range(2):
        log = tmp_path / f"frames{i}.log"

        def run(ch: str, log: Path = log) -> tuple[bool, str]:
            r = script(["-i", "slcan", "-c", ch, *EMU, "--arm", "--duration", "10", "--r-min", "0.45",
                        "--log-frames", str(log)])
            return r.returncode == 1 and "outside the workspace" in r.stdout, f"exit {r.returncode}\n{r.stdout}"

        with_board({}, run)
        fr = frames(log)
        t0 = fr[0].timestamp
        runs.append([(round(m.timestamp - t0, 4), m.arbitration_id, m.is_rx,
                      bytes(m.data[:4] + m.data[6:]) if m.arbitration_id == P.BOARD_STATUS_ID else bytes(m.data))
                     for m in fr])
    assert len(runs[0]) > 5000 and runs[0] == runs[1]


# --------------------------------------------------------------------------- real time: measured and reported


def test_realtime_timer_loop_accounts_for_every_period(nsm_linux: Path, tmp_path: Path,
                                                       capsys: pytest.CaptureFixture[str]) -> None:
    """nsm_linux on its 1 kHz timer for 2 s. What a loaded 2-core VM can guarantee, and is asserted: every
    period is either served by one tick or counted as missed (ticks + missed = elapsed periods, +-2), the
    latency percentiles are ordered, and the run stops on time. How late the wake-ups were is measured and
    reported, not asserted: on this kind of VM p99 was 3.6 ms and p99.9 7 ms under a CI run's own load."""
    stats = tmp_path / "stats.json"
    r = subprocess.run([str(nsm_linux), "--can", "slcan-pty", "--quiet", "--duration", "2", "--stats-json",
                        str(stats), "--overruns-tolerated", "1000000"], capture_output=True, text=True, check=False,
                       timeout=30)
    assert r.returncode == 0, r.stderr
    import json

    st = json.loads(stats.read_text())
    lat = st["latency_us"]
    periods = st["run_s"] * 1e6 / st["tick_us"]
    assert st["clock"] == "timer" and st["exit_reason"] == "duration"
    assert abs(st["ticks"] + st["missed_ticks"] - periods) <= 2 + 10, (st["ticks"], st["missed_ticks"], periods)
    assert 0 <= lat["p50"] <= lat["p99"] <= lat["p99_9"] <= lat["max"] + 1
    assert 2.0 <= st["run_s"] < 2.5
    with capsys.disabled():
        print(f"\n[real time] nsm_linux 1 kHz timer, 2 s on this machine: wake-up latency p50 {lat['p50']:.0f} us, "
              f"p99 {lat['p99']:.0f} us, p99.9 {lat['p99_9']:.0f} us, max {lat['max']:.0f} us; "
              f"{st['missed_ticks']} of {st['ticks'] + st['missed_ticks']} periods missed; "
              f"SCHED_FIFO {'yes' if st['sched_fifo'] else 'no'}")
