"""The fast paths of the lockstep SIL give what their plain versions give, to the last bit.

The lockstep loop (host/lockstep.py) runs on a :class:`host.bus.LockstepBus`, one ``nsm_sil_step``
call per tick, the trace writer's own formatting, a PLL without int objects (sim/drive.py), the
arm's state from the native step's buffer and the garbage collector off during the ticks; each is
checked here against the slower code it replaced (python-can's CanutilsLogWriter, the per-frame
ctypes calls, ``math.floor``, the state read from the bodies). The plant's native step against the
Python plant: tests/python/test_sim_native.py. The arm's direct chipmunk calls: tests/python/test_sim_arm.py.
Speed itself is measured by ``make bench-sil``, never here.
"""

from __future__ import annotations

import gc
import json
import math
import random
from pathlib import Path

import can
import numpy as np
import pytest

from host import lockstep as L
from host import scenario as S
from host.bus import LockstepBus
from host.trace_io import TRACE_CHANNEL, TraceWriter
from sim.drive import Drive, DriveConfig

SHORT = ("run.duration_s=1.2", "path.approach_s=0.3", "path.hold_s=0.1")


# --------------------------------------------------------------------------- the bus


def test_lockstep_bus_delivers_the_frames_in_order_to_the_other_end_only() -> None:
    a, b = LockstepBus.pair()
    try:
        assert isinstance(a, can.BusABC)
        frames = [can.Message(arbitration_id=i, data=bytes([i]), is_extended_id=False) for i in (3, 1, 2)]
        for m in frames:
            a.send(m)
        assert a.recv(0.0) is None  # never its own frames
        got = [b.recv(0.0) for _ in range(3)]
        assert [m.arbitration_id for m in got if m] == [3, 1, 2]
        assert got[0] is frames[0]  # the object itself: no copy, timestamp kept
        assert b.recv(None) is None  # nothing queued: returns at once, whatever the timeout
        b.send(frames[1])
        assert a.recv() is frames[1]
    finally:
        a.shutdown()
        b.shutdown()


def test_lockstep_bus_filters_and_shutdown() -> None:
    a, b = LockstepBus.pair()
    b.set_filters([{"can_id": 0x21, "can_mask": 0x7FF, "extended": False}])
    for i in (0x20, 0x21, 0x22, 0x21):
        a.send(can.Message(arbitration_id=i, is_extended_id=False))
    assert [b.recv(0.0).arbitration_id, b.recv(0.0).arbitration_id] == [0x21, 0x21]  # type: ignore[union-attr]
    assert b.recv(0.0) is None
    for i in (0x21, 0x20, 0x21, 0x22, 0x21, 0x21):  # recv_all(limit): what limit recv() calls would give
        a.send(can.Message(arbitration_id=i, data=bytes([len(b._rx)]), is_extended_id=False))
    assert [m.data[0] for m in b.recv_all(2)] == [0, 2] and [m.data[0] for m in b.recv_all()] == [4, 5]
    b.set_filters(None)
    for i in range(5):
        a.send(can.Message(arbitration_id=i, is_extended_id=False))
    assert [m.arbitration_id for m in b.recv_all(3)] == [0, 1, 2]
    assert [m.arbitration_id for m in b.recv_all(9)] == [3, 4]
    assert b.recv_all() == []
    b.shutdown()
    a.send(can.Message(arbitration_id=1, is_extended_id=False))  # the other end has left: dropped
    a.shutdown()
    with pytest.raises(can.CanOperationError):
        a.send(can.Message(arbitration_id=1, is_extended_id=False))


# --------------------------------------------------------------------------- the trace writer


def _frames(rng: random.Random) -> list[can.Message]:
    """A run's kind of frames (classic, R and T, equal timestamps) and every odd kind between them."""
    out: list[can.Message] = []
    t = 5.0
    for _ in range(3000):
        if rng.random() < 0.6:
            t += rng.choice((0.0, 0.001, 0.0005, 1e-7, 123.456789))
        dlc = rng.randint(0, 8)
        kw: dict[str, object] = dict(
            timestamp=t, arbitration_id=rng.randint(0, 0x7FF), is_extended_id=False,
            data=bytes(rng.randint(0, 255) for _ in range(dlc)), is_rx=rng.random() < 0.5, channel=TRACE_CHANNEL,
        )
        odd = rng.random()
        if odd < 0.02:
            kw.update(is_remote_frame=True, data=b"", dlc=rng.randint(0, 8))
        elif odd < 0.04:
            kw.update(is_extended_id=True, arbitration_id=rng.randint(0, 0x1FFFFFFF))
        elif odd < 0.05:
            kw.update(is_error_frame=True)
        elif odd < 0.06:
            kw.update(is_fd=True, bitrate_switch=rng.random() < 0.5, data=bytes(range(12)))
        elif odd < 0.07:
            kw.update(channel=rng.choice((None, "can1", 3, "7")))
        out.append(can.Message(**kw))  # type: ignore[arg-type]
    return out


@pytest.mark.parametrize("chunk", [1, 7, 20000])
def test_trace_writer_writes_the_bytes_of_python_can(tmp_path: Path, chunk: int) -> None:
    frames = _frames(random.Random(13))
    ref = tmp_path / "ref.log"
    w = can.CanutilsLogWriter(str(ref), channel=TRACE_CHANNEL)
    for m in frames:
        w.on_message_received(m)
    w.stop()
    ours = tmp_path / "ours.log"
    tw = TraceWriter(ours, chunk=chunk)
    for m in frames:
        tw.add(m)
    tw.close()
    assert tw.count == len(frames)
    assert ours.read_bytes() == ref.read_bytes()
    assert ref.read_text().count("\n") == len(frames)


def test_trace_writer_keeps_and_counts_a_backward_timestamp(tmp_path: Path) -> None:
    # python-can's CanutilsLogWriter would write it as the first frame's time; the trace keeps it (issue #15)
    frames = [can.Message(timestamp=t, arbitration_id=0x21, data=b"\x01") for t in (5.0, 5.001, 4.5, 5.002)]
    tw = TraceWriter(tmp_path / "t.log", chunk=2)
    for m in frames:
        tw.add(m)
    tw.close()
    assert tw.backward == 1 and abs(tw.max_backward_s - 0.501) < 1e-9
    assert "(4.500000)" in (tmp_path / "t.log").read_text()


# --------------------------------------------------------------------------- one ctypes call per tick


@pytest.mark.parametrize("variant", ["float", "fixed"])
def test_one_call_per_tick_gives_the_run_of_the_per_frame_calls(tmp_path: Path, variant: str) -> None:
    """nsm_sil_step (frames packed into one buffer, one call) against rx_push / set_time / tick /
    tx_pop one by one (the path a fault injector takes; the base class injects nothing)."""
    scn = S.load("tuned-90-plus", list(SHORT))
    assert gc.isenabled()
    fast = L.run_lockstep(scn, variant, trace_path=tmp_path / "fast.log")
    assert gc.isenabled()  # the loop turns the collector off and back on
    gc.disable()
    try:  # with an injector: the arm's state read from the bodies (without: from the native step's buffer)
        slow = L.run_lockstep(scn, variant, trace_path=tmp_path / "slow.log", injector=L.FrameInjector())
        assert not gc.isenabled()  # ... only if it was on
    finally:
        gc.enable()
    assert (tmp_path / "fast.log").read_bytes() == (tmp_path / "slow.log").read_bytes()
    for name in ("q_rad", "tau_Nm", "state", "fw_dx_m"):
        np.testing.assert_array_equal(getattr(fast, name), getattr(slow, name), err_msg=name)
    assert fast.final_state == "TRACKING" and fast.frame_dlcs == slow.frame_dlcs
    assert np.count_nonzero(fast.fw_dx_m) > 1000  # the status fields came through


# --------------------------------------------------------------------------- the PLL


def _pll_reference(d: Drive, t0: float, t1: float, span_s: float) -> tuple[float, float]:
    """The PLL as first written (int floors): the new float-floor loop must give these bits."""
    n = max(1, round(span_s * d.config.pll_rate_hz))
    dt = span_s / n
    kp_dt, ki_dt = d._kp * dt, d._ki * dt
    pos, vel = d._pll_pos, d._pll_vel
    cpr = d._cpr
    assert cpr is not None
    snap = 0.5 * ki_dt
    c0, dc = t0 * cpr, (t1 - t0) * cpr / n
    for i in range(1, n + 1):
        pos += dt * vel
        delta = float(math.floor(c0 + i * dc) - math.floor(pos))
        pos += kp_dt * delta
        vel += ki_dt * delta
        if -snap < vel < snap:
            vel = 0.0
    return pos, vel


def test_pll_gives_the_bits_of_the_int_floor_version() -> None:
    rng = random.Random(5)
    d = Drive(1, None, DriveConfig(cpr=2**16))
    for k in range(4000):
        d._pll_pos = rng.choice((0.0, rng.uniform(-1e6, 1e6), float(rng.randint(-10**6, 10**6)), 2.0**60))
        d._pll_vel = rng.choice((0.0, rng.uniform(-3e5, 3e5)))
        t0 = rng.uniform(-20.0, 20.0) if k % 3 else d._pll_pos / 2**16
        t1 = t0 + rng.uniform(-0.3, 0.3) * rng.choice((1.0, 1e-3, 0.0))
        span = rng.choice((1e-3, 0.0010000000000000009, 0.0009999999999999998, 2e-3, 3.3e-4))
        want = _pll_reference(d, t0, t1, span)
        d._run_pll(t0, t1, span)
        assert (d._pll_pos, d._pll_vel) == want, k
    d._pll_pos = math.inf
    with pytest.raises(OverflowError):  # math.floor raised on it: update() turns it into MISSING_ESTIMATE
        d._run_pll(0.0, 0.1, 1e-3)


# --------------------------------------------------------------------------- the benchmark command


def test_bench_sil_prints_the_split_and_the_target_and_writes_json(tmp_path: Path,
                                                                   capsys: pytest.CaptureFixture[str]) -> None:
    """The command's output, not the speed (that is measured by `make bench-sil`, never asserted)."""
    from host import bench_sil as B

    p = tmp_path / "b.json"
    assert B.main(["--repeat", "1", "--duration", "1.2", "--json", str(p)]) == 0
    out = capsys.readouterr().out
    assert "target 40x real time" in out and "simulated / CPU time" in out and "trace writer" in out
    d = json.loads(p.read_text())
    assert d["target_ratio"] == 40.0 and d["repeat"] == 1 and d["ratio_best"] >= d["ratio_median"] > 0
    for k in ("plant_s", "bus_s", "firmware_s", "trace_s"):
        assert 0.0 < d["split_us_best"][k] < d["split_us_best"]["wall_s"], k
    with pytest.raises(SystemExit) as e:  # argparse's one-line error (host/cli_args.py)
        B.main(["--repeat", "0"])
    assert e.value.code == 2


def test_bench_sweep_counts_cells_per_minute_on_1_and_2_processes(tmp_path: Path) -> None:
    from host import bench_sil as B

    p = tmp_path / "t.json"
    assert B.main(["--throughput", "--cells", "2", "--duration", "1.2", "--repeat", "1", "--json", str(p)]) == 0
    d = json.loads(p.read_text())
    assert d["cells"] == 2 and set(d["cells_per_min"]) == {"1", "2"} and d["scaling_best"] > 0
    assert d["autogroup"] in (True, False, None)  # the session scheduling that decides a busy machine's ratio
