"""Processor-in-the-loop: the ARM image in QEMU closes the loop (host/pil.py, host/pil_target.py, docs/pil.md).

CI runs the 90% scenario with its own parameters, sent to the image over its link as nsm-board does on
a bench: ``make pil``'s command on the float and the fixed image over the scenario's whole 6 s (its
thresholds: RMS < 0.5 mm over t >= 1 s of tracking), the SIL-vs-PIL comparison of both builds shortened
to 3 s (tracking from 0.71 s, RMS over t >= 1.5 s of tracking; fixed: every torque frame bit for bit;
float: RMS within 1%), nsm-board's refusals and writes on the image after the comparison (the same QEMU
boot), the drive-silence fault case with the operator's clear over the link, and the bus flood after an
estop (and the link flooded at 15x a USART's capacity) against the SIL's outcome. The time is virtual on
both sides (one clock frame per tick), so the load of the machine changes only the wall time; the
wall-clock limits are there to catch a hang.
"""

from __future__ import annotations

import contextlib
import io
import json
import re
import shutil
import subprocess
from pathlib import Path
from typing import Any

import pytest

from host import board as B
from host import pil as P
from host import vocab as V
from host.pil_target import LINK_IDLE_TICKS, LinkConfiguredSil, PilError, PilTarget, TargetBus, image_path
from host.scenario import load
from host.sil_lib import SilLib

REPO = Path(__file__).resolve().parents[2]
Comparisons = dict[str, tuple[P.Comparison, list[tuple[int, str, str]]]]
CI_SETS = ["run.window_s=1.5"]
CI_DURATION_S = 3.0
#: ``make pil``'s run: the scenario's own length
RUN_DURATION_S = 6.0
#: nsm-board's wait per reply on the image [s]: only to catch a hang (a PIL tick takes tens of ms)
BOARD_TIMEOUT = "30"

needs_qemu = pytest.mark.skipif(
    shutil.which("qemu-system-arm") is None or shutil.which("arm-none-eabi-gcc") is None,
    reason="needs qemu-system-arm and arm-none-eabi-gcc",
)


def build(variant: str) -> Path:
    subprocess.run(["make", "-s", "--no-print-directory", f"stm32-pil-{variant}", f"stm32-{variant}"], cwd=REPO,
                   check=True, capture_output=True, text=True, timeout=900)
    elf = image_path(variant)
    assert elf.exists()
    return elf


def nsm_board(target: Any, *argv: str) -> tuple[int, str, str]:
    """nsm-board's command line on a lockstep target's link: exit code, stdout, stderr."""
    out, err = io.StringIO(), io.StringIO()
    with TargetBus(target) as bus, contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
        rc = B.main(["--timeout", BOARD_TIMEOUT, *argv], bus=bus)
    return rc, out.getvalue(), err.getvalue()


@pytest.mark.parametrize("variant", ["float", "fixed"])
def test_link_configuration_holds_the_scenarios_parameters(variant: str) -> None:
    """The board configured over the link (the PIL's requests, here on the SIL library) holds what the
    scenario's parameters give through the library's own parameter layer (double -> nsm_real): two
    paths to the same configuration. The 90% scenario: est_scale 0.1 (the estimated link lengths),
    approach 0.5 s, hold 0.2 s, 5 cm offset; a user path (tuned-90-line: a straight line)."""
    for name in ("tuned-90-minus", "tuned-90-line"):
        scn = load(name)
        sil = LinkConfiguredSil(variant)
        for k, v in scn.firmware_params():
            sil.param_set(k, v)
        sil.init()
        assert sil.link is not None
        assert sil.link.requests[1:3] == ["stop: accepted", "defaults: accepted"]
        assert sil.link.requests[-1] == "start: accepted"
        # version, stop, defaults, the parameters, 2 periods read, start; padded to whole status periods; the
        # line's path_type write is answered after its check, 67 points at 2 per tick (NSM_BOARD_SCAN_POINTS)
        scan = -(-67 // 2) - 1 if name == "tuned-90-line" else 0
        assert sil.link.ticks == 10 * -(-(len(scn.firmware_params()) + 6 + scan) // 10)
        ref = SilLib(variant)
        ref.params_reset()
        for k, v in scn.firmware_params():
            ref.param_set(k, v)
        with TargetBus(sil.lib) as bus:
            client = B.BoardClient(bus, timeout_s=5.0)
            checked = ["l1_est", "l2_est", "approach_s", "hold_s", "offset_x", "kd1", "ki1", "path_type", "path_ax"]
            for k in checked:
                # float32 on the wire; Q15.16 in the fixed build (the product 0.1 x 0.35 m rounded there)
                assert client.get(k) == pytest.approx(ref.param_get(k), rel=1e-6, abs=2 ** -15), (name, k)
            assert client.get("l1_est") == pytest.approx(0.05, abs=2 ** -15)
            assert client.get("approach_s") == 0.5
            assert V.state_name(int(client.status()["Ctrl_State"])) == "WAIT_DRIVES"  # started, no drives yet


def test_a_refused_parameter_stops_the_configuration_with_one_line() -> None:
    sil = LinkConfiguredSil("float")
    sil.param_set("approach_s", 0.5)
    sil.param_set("kd1", -1.0)
    with pytest.raises(PilError) as e:
        sil.init()
    assert str(e.value) == "configuring the board over the link: nsm-board: set kd1 = -1: OUT_OF_RANGE"


def test_the_link_runs_a_bounded_number_of_ticks_without_a_request() -> None:
    """A request without a reply costs LINK_IDLE_TICKS ticks, whatever the wall-clock timeout."""
    lib = SilLib("float")
    lib.params_reset()
    lib.init()
    with TargetBus(lib) as bus:
        frames = list(iter(lambda: bus.recv(0.01), None))
        assert bus.ticks == LINK_IDLE_TICKS
        assert any(m.arbitration_id == V.BOARD_STATUS_ID for m in frames)
        assert bus.recv(0.01) is None and bus.ticks == LINK_IDLE_TICKS


@needs_qemu
@pytest.mark.parametrize("variant", ["float", "fixed"])
def test_pil_image_is_the_board_image_with_can_swapped(variant: str) -> None:
    """Same objects as the flashed image (same flags: the same obj/ files), can.o replaced by the
    PIL transport and the SLCAN codec."""
    elf = build(variant)

    def objects(map_path: Path) -> set[str]:
        return {Path(m).name for m in re.findall(r"^LOAD (\S+\.o)$", map_path.read_text(), re.MULTILINE)}

    board = objects(REPO / "build" / f"stm32-{variant}" / "nsmc-stm32f405.map")
    pil = objects(elf.with_suffix(".map"))
    assert "can.o" in board and "can.o" not in pil
    assert pil - board == {"can_pil.o", "slcan.o"}
    assert board - pil == {"can.o"}


#: nsm-board's commands run on the image after the comparison (the same boot): (argv, exit code)
BOARD_SESSION: tuple[tuple[tuple[str, ...], int], ...] = (
    (("params", "set", "kd1", "20"), 1),  # the arm is tracking: refused
    (("stop",), 0),
    (("params", "set", "kd1", "-1"), 1),  # at rest, but out of range
    (("params", "set", "kd1", "20"), 0),
    (("params", "get", "kd1"), 0),
    (("version",), 0),
)


@pytest.fixture(scope="module")
def comparisons() -> dict[str, tuple[P.Comparison, list[tuple[int, str, str]]]]:
    """Per build: the SIL-vs-PIL comparison, then BOARD_SESSION on the same running image."""
    scn = P.pil_scenario("tuned-90-minus", CI_SETS, CI_DURATION_S)
    out = {}
    for v in ("float", "fixed"):
        build(v)
        with PilTarget(v) as target:
            c = P.compare_variant(scn, v, target=target)[0]
            session = [nsm_board(target, *argv) for argv, _ in BOARD_SESSION]
        out[v] = (c, session)
    return out


@needs_qemu
def test_fixed_image_torque_frames_bit_identical_to_the_host_fixed_build(comparisons: Comparisons) -> None:
    c = comparisons["fixed"][0]
    assert c.ticks == round(CI_DURATION_S * 1000)
    assert c.torque_frames >= 2 * (c.ticks - 20)  # both drives, every tick from ENABLING on
    assert c.bit_identical, (c.identical_frames, c.first_diff_tick)
    assert c.max_dtau_Nm == 0.0 and c.max_derr_mm == 0.0
    assert c.final_sil == c.final_pil == "TRACKING/NONE"
    assert "set est_scale = 0.1" in c.config and "set approach_s = 0.5 -> 0.5" in c.config


@needs_qemu
def test_float_image_tracks_as_the_sil(comparisons: Comparisons) -> None:
    c = comparisons["float"][0]
    assert c.final_sil == c.final_pil == "TRACKING/NONE"
    assert c.rms_sil_mm is not None and c.rms_pil_mm is not None
    assert c.rms_pil_mm < 0.5
    assert c.rms_rel_diff is not None and c.rms_rel_diff < 0.01
    # the image's own Board_Status (every 10 ticks) says TRACKING at most 10 ticks after the SIL's state
    assert c.pil_status_lag_ticks is not None and 0 <= c.pil_status_lag_ticks <= 10


@needs_qemu
@pytest.mark.parametrize("variant", ["float", "fixed"])
def test_pil_board_refuses_a_bad_parameter_and_accepts_a_good_one(comparisons: Comparisons, variant: str) -> None:
    """nsm-board on the image's link (the boot of the comparison, the arm still tracking): a write while
    tracking and an out-of-range value are refused with one line and exit 1; at rest a good value is
    taken, read back, and the image says which build it is."""
    session = comparisons[variant][1]
    assert [rc for rc, _, _ in session] == [want for _, want in BOARD_SESSION], session
    (_, _, e_tracking), (_, o_stop, _), (_, _, e_range), (_, o_set, _), (_, o_get, _), (_, o_ver, _) = session
    assert e_tracking == "nsm-board: set kd1 = 20: REFUSED_STATE\n"
    assert o_stop == "stop: accepted\n"
    assert e_range == "nsm-board: set kd1 = -1: OUT_OF_RANGE\n"
    assert o_set == "kd1 = 20 N*m*s/rad\n" and o_get == "kd1 = 20 N*m*s/rad\n"
    assert re.fullmatch(rf"protocol 1 firmware \d+\.\d+ variant {variant} build [0-9a-f]{{8}}\n", o_ver), o_ver


@needs_qemu
@pytest.mark.parametrize("variant", ["float", "fixed"])
def test_make_pil_run_writes_trace_metrics_and_plots(tmp_path: Path, variant: str) -> None:
    """What ``make pil`` runs (``python -m host.pil run``), the paper's 90% scenario over its 6 s on each image:
    the SIL's outputs, and the scenario's thresholds met."""
    build(variant)
    rc = P.main(["run", "--variant", variant, "--out", str(tmp_path)])
    assert rc == 0
    doc = json.loads((tmp_path / "metrics.json").read_text())
    assert doc["target"]["kind"] == "pil" and doc["target"]["ticks"] == round(RUN_DURATION_S * 1000)
    # configured from the scenario over the link: its 8 parameters, one request a tick
    assert doc["target"]["config_ticks"] == 20  # 14 requests, then to a whole status period
    assert "set est_scale = 0.1" in doc["target"]["config"] and doc["target"]["config"][-1] == "start: accepted"
    assert doc["passed"] and doc["metrics"]["overruns"] == 0
    assert doc["metrics"]["rms_window_mm"] < 0.5
    trace = (tmp_path / "trace.log").read_text().splitlines()
    assert len(trace) > 4 * round(RUN_DURATION_S * 1000)  # encoders, torques, status: about 4.8 a tick
    assert list(tmp_path.glob("*.png"))
    log = (tmp_path / "usart1.log").read_text()
    assert "can: ok (pil: slcan on usart2)" in log and "overruns=0" in log


@needs_qemu
def test_drive_silence_on_the_image_has_the_sil_outcome() -> None:
    """The fault, its safe state, and the operator's clear over the link back to TRACKING."""
    build("float")
    scn = P.pil_scenario("tuned-90-minus", (), P.FAULT_DURATION_S)
    r = P.fault_case_run("silence-drive1", "float", scn, P.FAULT_ONSET_S)
    assert r.pil["code"] == r.expect == "FEEDBACK_TIMEOUT"
    assert r.same, (r.sil, r.pil)
    assert r.pil["detect_ms"] is not None and r.pil["detect_ms"] <= 3
    assert r.pil["applied_off_ms"] is not None
    # Board_Status (every 10 ticks) from the onset: FAULT, then back to TRACKING after the clear
    states = r.pil["states"]
    assert "FAULT" in states and states[-1] == "TRACKING" and states.index("FAULT") < len(states) - 1, states


@needs_qemu
@pytest.mark.parametrize(("variant", "frames"), [("float", None), ("fixed", None), ("float", 64)])
def test_a_bus_flood_after_an_estop_on_the_image_has_the_sil_outcome(variant: str, frames: int | None) -> None:
    """flood-after-estop (the estop over the link, 20 ms in which every board frame is lost, the drives without
    their watchdog): the first IDLE after the flood stops them (21 ms), as in the SIL. With 64 foreign lines a tick
    (1408 bytes, 15x a 921600-baud USART's millisecond) the link itself is flooded: the image takes them before
    its tick, with the time base stopped, and drops the foreign ids (docs/pil.md): no overrun, no RX drop, the same
    reaction. The SIL library has no acceptance filter, so there its estop comes later: judged on the image."""
    build(variant)
    scn = P.pil_scenario("tuned-90-minus", (), 1.8)
    r = P.fault_case_run("flood-after-estop", variant, scn, P.FAULT_ONSET_S, clear=False, flood_frames=frames)
    im = r.pil["image"]
    assert r.pil["code"] == r.expect == "ESTOP"
    assert r.pil["detect_ms"] == r.pil["zero_ms"] == 1  # the request's tick (it arrives with the next clock frame)
    assert r.pil["applied_off_ms"] == 21  # the first IDLE after the 20 ms flood
    assert r.pil["drives_end"] == [["IDLE", "ESTOP_REQUESTED"], ["IDLE", "ESTOP_REQUESTED"]]
    assert im["flood_link_bytes_per_tick"] == 22 * (frames or 7)
    assert im["status_overruns"] == 0 and im["log_overruns"] == 0 and im["log_rx_drop"] == 0, im
    assert 0 < im["status_tick_max_us"] < 100, im  # the image's own tick (interrupt to return) stays small
    if frames is None:
        assert r.same, (r.sil, r.pil)
    else:
        assert r.sil["code"] == "ESTOP" and r.sil["detect_ms"] > r.pil["detect_ms"]  # 64 frames ahead of the request
