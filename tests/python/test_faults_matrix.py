"""The SIL fault matrix (host/faults.py, docs/sil.md): every fault type injected in the paper's
90% scenario (tuned NSMC, est_scale 0.1) after TRACKING is reached (t = 3 s), 5 s runs.

Everything is judged from the frames on the bus (the injector's tap: the board's Set_Input_Torque,
Set_Axis_State, Estop, Clear_Errors and Board_Status frames, the drives' heartbeats), except the
tracking error (the plant's true position). Float build: every case; fixed build: the
representative ones (host.faults.FIXED_CASES).

(a) torque commands are zero from the fault tick on and stop after the documented 2 ticks, and the
    fault tick is within the documented bound of the injection (feedback timeout: 3 ticks);
(b) no NaN/Inf torque is ever commanded;
(c) the expected Fault_Code is in Board_Status (none for the faults that clear themselves);
(d) self-clearing faults: the arm keeps TRACKING, RMS error < 1 mm over the second after the onset;
    latched faults: FAULT, both drives IDLE in their heartbeats, and after nsm_sil_clear_faults the
    app goes back through WAIT_DRIVES to APPROACH and TRACKING.
(e) safe-state frames arrive: with the drives' watchdog off, a flooded bus that loses the board's first
    IDLE frames and a drive that ignores the first IDLE still end with both drives IDLE (re-sent until
    each heartbeat confirms it).
"""

from __future__ import annotations

from dataclasses import replace
from functools import cache

import numpy as np
import pytest

from host import faults as F
from host import metrics as M
from host import scenario as S
from host.plant_config import arm_params

pytestmark = pytest.mark.usefixtures("sil_libraries")


@cache
def _scenario() -> S.Scenario:
    return F.matrix_scenario()


@cache
def run(name: str, variant: str) -> F.CaseRun:
    """One run per (case, variant) in this session; every test below reads it."""
    return F.run_case(name, variant, _scenario())


def _params(pred) -> list:  # type: ignore[no-untyped-def]
    out = [pytest.param(c.name, "float", id=c.name) for c in F.CASES if pred(c)]
    out += [pytest.param(n, "fixed", id=f"fixed-{n}") for n in F.FIXED_CASES if pred(F.case(n))]
    return out


ALL = _params(lambda c: True)
LATCHED = _params(lambda c: c.latched)
SELF_CLEARING = _params(lambda c: c.self_clearing)
DEGRADED = _params(lambda c: c.name in F.DEGRADED)
#: The drives stop on their own command watchdog when the board's frames cannot reach them.
BOARD_CUT_OFF = ("silence-bus", "silence-board", "bus-off")
DRIVE_WATCHDOG_TICKS = (
    11  # watchdog_ms = 10: expires on the first step more than 10 ms after the last command
)
#: The board's frames are refused while bus-off (nsm_hal.h): the fault shows on the bus once it is back.
OFF_THE_BUS = ("bus-off",)
#: Heartbeat period of the emulated drives, ticks; IDLE goes again NSM_SAFE_HB_LAG_TICKS (2) after a send
#: at the earliest, on a heartbeat that still reports closed loop (nsm_safe.h).
HEARTBEAT_TICKS = 10
SAFE_HB_LAG_TICKS = 2


def test_every_fault_type_is_in_the_matrix() -> None:
    used = {f.type for c in F.CASES for f in c.faults}
    assert used | {"clear_faults"} == set(F.FAULT_TYPES), set(F.FAULT_TYPES) - used


@pytest.mark.parametrize(("name", "variant"), ALL)
def test_b_no_nonfinite_torque_is_ever_commanded(name: str, variant: str) -> None:
    o = run(name, variant).outcome
    assert o.torque_frames > 3000, "too few Set_Input_Torque frames decoded"
    assert o.nonfinite_torques == 0


@pytest.mark.parametrize(("name", "variant"), ALL)
def test_c_fault_code_in_board_status_is_the_expected_one(name: str, variant: str) -> None:
    r = run(name, variant)
    o, c = r.outcome, r.case
    assert o.code == c.expect, (
        f"{name}: Board_Status says {o.code} ({' > '.join(o.states)}); expected {c.expect}"
    )
    if c.latched:
        # the status frames agree with the fault tick seen on the bus (Set_Axis_State IDLE)
        assert o.detect_tick is not None and o.status_fault_tick is not None
        assert 0 <= o.status_fault_tick - o.detect_tick < 10, (o.status_fault_tick, o.detect_tick)
        # and with the firmware's own state (the analysis reads the bus correctly)
        st = r.result.state
        if name in OFF_THE_BUS:
            # latched at once; nsm_hal_can_send refuses every frame while bus-off, so the bus sees it later
            assert st[o.onset_tick] == F.STATE_FAULT and st[o.onset_tick - 1] != F.STATE_FAULT
            assert st[o.detect_tick] == F.STATE_FAULT
        else:
            assert st[o.detect_tick] == F.STATE_FAULT and st[o.detect_tick - 1] != F.STATE_FAULT
    else:
        assert o.detect_tick is None and "FAULT" not in o.states


@pytest.mark.parametrize(("name", "variant"), LATCHED)
def test_a_torque_is_zero_within_the_documented_bound(name: str, variant: str) -> None:
    r = run(name, variant)
    o, c = r.outcome, r.case
    assert o.detect_tick is not None and c.detect_ms is not None and c.zero_ms is not None
    detect_ms = o.detect_tick - o.onset_tick
    assert detect_ms <= c.detect_ms, (
        f"fault tick {detect_ms} ms after the injection, bound {c.detect_ms} ({c.rule})"
    )
    assert o.zero_tick is not None
    assert o.zero_tick - o.onset_tick <= c.zero_ms, (
        f"zero torque from {o.zero_tick - o.onset_tick} ms, bound {c.zero_ms}"
    )
    assert o.zero_tick <= o.detect_tick, "a non-zero torque was commanded on or after the fault tick"
    assert o.max_tau_after_detect_Nm == 0.0
    # zero torque on the fault tick and the next one (NSM_APP_FAULT_ZERO_TORQUE_TICKS), then none
    if name in OFF_THE_BUS:
        assert o.last_torque_tick is None  # every frame refused while bus-off: none commanded after the onset
    else:
        assert o.last_torque_tick is not None and o.last_torque_tick <= o.detect_tick + 1
    # what the drives apply (plant): zero one step after the board's zero torque, or on their
    # own watchdog when the board's frames cannot reach them
    bound = o.detect_tick + 1
    # a case that delays the board's frames towards the drives delays its zero torque as much
    to_drives = [f for f in c.faults if f.type == "delay" and (f.direction or "both") in ("both", "to_drives")]
    bound += max((int(f.ticks or 0) for f in to_drives), default=0)
    if name in BOARD_CUT_OFF:
        bound = max(bound, o.onset_tick + DRIVE_WATCHDOG_TICKS)
    # a flood loses the board's frames: the drives (without watchdog) stop on the first IDLE after it, sent on
    # the next heartbeat that still says closed loop
    for f in c.faults:
        if f.type == "flood":
            bound = max(bound, f.end_tick + HEARTBEAT_TICKS + SAFE_HB_LAG_TICKS + 1)
    assert o.applied_off_tick is not None and o.applied_off_tick <= bound, (o.applied_off_tick, bound)


@pytest.mark.parametrize(("name", "variant"), LATCHED)
def test_d_latched_fault_idles_the_drives_and_recovers_after_clear(name: str, variant: str) -> None:
    r = run(name, variant)
    o = r.outcome
    assert "FAULT" in o.states
    assert [s for s, _ in o.drives_end] == ["IDLE", "IDLE"], o.drives_end
    if r.case.expect == "ESTOP":
        # one to each drive; re-sent with each IDLE while a flood loses them (flood-after-estop: 3 each)
        assert o.estops_sent == (6 if name == "flood-after-estop" else 2)
        assert all("ESTOP_REQUESTED" in e for _, e in o.drives_end), o.drives_end
    if name in BOARD_CUT_OFF:
        assert all("WATCHDOG_TIMER_EXPIRED" in e for _, e in o.drives_end), o.drives_end
    assert o.recovered, f"no recovery after clear_faults: {' > '.join(o.states)}"
    assert o.retrack_ms is not None and o.retrack_ms < 1600  # measured 1420 ms: enabling, return, approach, hold
    assert r.result.final_state == "TRACKING"


@pytest.mark.parametrize(
    ("name", "variant", "idles", "bound_ms"),
    [
        # the flood (20 ms) loses the zero torque and the first IDLEs; the heartbeats during it still say closed
        # loop, so IDLE goes again (lost) each time, and the first after the flood gets through
        ("flood-after-fault", "float", (3, 3), 20 + HEARTBEAT_TICKS + SAFE_HB_LAG_TICKS + 1),
        # the same after the operator's estop (IDLE and Estop each time): the flood case the PIL runs
        ("flood-after-estop", "float", (3, 3), 20 + HEARTBEAT_TICKS + SAFE_HB_LAG_TICKS + 1),
        ("flood-after-estop", "fixed", (3, 3), 20 + HEARTBEAT_TICKS + SAFE_HB_LAG_TICKS + 1),
        # drive 1 ignores the first IDLE: once more on its next heartbeat, drive 2 only once
        ("ignored-idle", "float", (2, 1), HEARTBEAT_TICKS + SAFE_HB_LAG_TICKS + 1),
    ],
)
def test_safe_state_frames_arrive_without_the_drive_watchdog(
    name: str, variant: str, idles: tuple[int, int], bound_ms: int
) -> None:
    """The drives run without their command watchdog (ODrive's default): only the board's IDLE stops them.
    IDLE is re-sent until each drive's heartbeat confirms it (nsm_safe.h), so both end IDLE with no error:
    the last IDLE within a heartbeat period (+ the lag) of the first one that could get through, confirmed
    by the next heartbeat, and nothing re-sent to a drive that confirmed."""
    r = run(name, variant)
    o = r.outcome
    assert o.code == r.case.expect and o.detect_tick == o.onset_tick
    want = "ESTOP_REQUESTED" if o.code == "ESTOP" else "NONE"
    assert o.drives_end == [("IDLE", want), ("IDLE", want)], o.drives_end
    assert o.idles_sent == idles, o.idles_sent
    if o.code == "ESTOP":
        assert o.estops_sent == sum(idles)  # an Estop with every IDLE
    assert o.idle_confirmed_tick is not None
    # the last IDLE by bound_ms; the heartbeat that shows it comes at most one period later
    assert o.idle_confirmed_tick - o.onset_tick <= bound_ms + HEARTBEAT_TICKS, o.idle_confirmed_tick - o.onset_tick
    assert o.applied_off_tick is not None and o.applied_off_tick - o.onset_tick <= bound_ms


@pytest.mark.parametrize(("name", "variant"), SELF_CLEARING)
def test_d_self_clearing_fault_keeps_tracking_within_1mm(name: str, variant: str) -> None:
    r = run(name, variant)
    o = r.outcome
    if r.case.faults:
        assert sum(r.injector.affected()) > 0 or r.case.faults[0].type == "error_passive", (
            "the fault did nothing"
        )
    assert o.kept_tracking, " > ".join(o.states)
    assert o.rms_mm is not None and o.rms_mm < 1.0, f"RMS over the second after the onset {o.rms_mm:.3f} mm"


@pytest.mark.parametrize(("name", "variant"), DEGRADED)
def test_undetected_faults_degrade_tracking_but_stay_bounded(name: str, variant: str) -> None:
    """A stream delayed as a whole is in order and each sample passes the plausibility checks (the
    protocol has no sequence counter or timestamp): no fault, the arm keeps TRACKING and the error
    returns once the delay stops."""
    r = run(name, variant)
    o = r.outcome
    assert o.kept_tracking and o.code == "NONE"
    assert o.rms_mm is not None and o.rms_mm < 2.0
    ref = run("none", variant).result
    from host import metrics as M

    params = arm_params(r.result.scenario)
    tail = slice(4100, 4300)  # 0.1 s after the longest window
    e = M.error_norm_m(M.ee_position(r.result.q_rad[tail], params), r.result.xd_m[tail])
    e0 = M.error_norm_m(M.ee_position(ref.q_rad[tail], params), ref.xd_m[tail])
    assert M.rms(e) < 1.5 * M.rms(e0) + 1e-4


@pytest.mark.parametrize("variant", ["float", "fixed"])
def test_late_duplicates_are_not_used(variant: str) -> None:
    """A copy of a sample arriving a tick later, after the fresh one, is behind it along the motion and
    is dropped (nsm_app.c, drain()): the peak torque stays that of the undisturbed run (before the
    order check a late copy replaced the fresh sample: 5.4 N m against 2.0)."""
    o = run("duplicate-late-5pct", variant).outcome
    ref = run("none", variant).outcome
    assert o.code == "NONE" and o.kept_tracking
    assert o.peak_tau_Nm < 1.2 * ref.peak_tau_Nm, (o.peak_tau_Nm, ref.peak_tau_Nm)


def test_error_passive_short_is_tolerated_long_latches() -> None:
    """CAN error-passive: 50 ms is tolerated (TEC in Board_Status), more than 100 ticks latches."""
    short = run("error-passive-50ms", "float").outcome
    assert short.code == "NONE" and short.kept_tracking
    assert short.max_tec == 130
    assert abs(short.rms_mm - run("none", "float").outcome.rms_mm) < 1e-6  # type: ignore[operator]
    long = run("error-passive", "float").outcome
    assert long.code == "CAN_ERROR_PASSIVE" and long.detect_tick == long.onset_tick + 100


def test_feedback_timeout_boundary_is_three_missing_samples() -> None:
    three, four = run("drop-encoder-3ms", "float").outcome, run("drop-encoder-4ms", "float").outcome
    assert three.code == "NONE" and three.zero_torque_ticks == 2  # ages 2 and 3: zero torque, age 1: held
    assert four.code == "FEEDBACK_TIMEOUT" and four.detect_tick == four.onset_tick + 3


def test_fixed_and_float_builds_agree_on_the_outcome() -> None:
    for n in F.FIXED_CASES:
        a, b = run(n, "float").outcome, run(n, "fixed").outcome
        assert (a.code, a.detect_tick, a.zero_tick, a.recovered, a.kept_tracking) == (
            b.code,
            b.detect_tick,
            b.zero_tick,
            b.recovered,
            b.kept_tracking,
        ), n


def test_no_fault_commands_a_torque_after_its_bound() -> None:
    """Summary over the float matrix: after every detected fault the commanded torque is 0 from the
    fault tick and absent 2 ticks later (what the drives still apply is the watchdog's business)."""
    late = []
    for c in F.CASES:
        o = run(c.name, "float").outcome
        if o.detect_tick is None:
            continue
        if o.max_tau_after_detect_Nm or (o.last_torque_tick or 0) > o.detect_tick + 1:
            late.append(c.name)
    assert not late


def test_matrix_markdown_has_one_row_per_case() -> None:
    runs = [run(c.name, "float") for c in F.CASES]
    md = F.matrix_markdown(runs).splitlines()
    assert len(md) == 2 + len(F.CASES)
    cols = md[0].replace("\\|", "").count("|")
    assert md[0].startswith("| fault |") and all(
        line.replace("\\|", "").count("|") == cols for line in md[1:]
    )
    assert np.all(["never" in line for line in md[2:]])


@pytest.mark.parametrize("seed", range(8))
def test_random_encoder_bit_flips_end_safely(seed: int) -> None:
    """1 % of the encoder frames with one random payload bit flipped, for 1 s: whatever a seed leads
    to (nothing, BAD_MEASUREMENT, JOINT_LIMIT, WORKSPACE_LIMIT, SINGULARITY), a detected fault has the
    same reaction as every other: zero torque from the fault tick, none after 2 ticks, drives IDLE."""
    spec = F.FaultSpec("corrupt", start_s=3.0, duration_s=1.0, rate=0.01, target="all.encoder", seed=seed)
    o = F.run_case(F.Case(f"bits-{seed}", (spec,), "NONE"), "float", _scenario()).outcome
    assert o.nonfinite_torques == 0
    limits = {"BAD_MEASUREMENT", "JOINT_LIMIT", "WORKSPACE_LIMIT", "SINGULARITY", "NONFINITE_OUTPUT"}
    assert o.code in {"NONE"} | limits
    if o.code == "NONE":
        assert o.kept_tracking
        return
    assert o.detect_tick is not None and o.zero_tick is not None and o.last_torque_tick is not None
    assert o.zero_tick <= o.detect_tick and o.max_tau_after_detect_Nm == 0.0
    assert o.last_torque_tick <= o.detect_tick + 1
    assert o.applied_off_tick is not None and o.applied_off_tick <= o.detect_tick + 1
    assert [s for s, _ in o.drives_end] == ["IDLE", "IDLE"]


#: Onsets 0.5 and 0.8 s into tracking (TRACKING from 0.71 s): before the recovery's joint-space return the float
#: build's estop and silence-bus recoveries from there fell into the tuned preset's limit cycle at 0.1x
#: (OVERSPEED in HOLD; docs/design.md, "The recovery's return"); the matrix's 3 s onset happened to recover.
EARLY_ONSETS_S = (1.2, 1.5)


@pytest.mark.parametrize("variant", ["float", "fixed"])
@pytest.mark.parametrize("name", ["estop", "silence-bus"])
@pytest.mark.parametrize("onset_s", EARLY_ONSETS_S)
def test_a_fault_early_in_tracking_recovers(name: str, variant: str, onset_s: float) -> None:
    """The case moved to ``onset_s`` (the clear 50 ms after its window): back in TRACKING, no second fault, and
    tracking again: RMS < 1 mm over the last 0.5 s of a run 3 s past the onset (measured 0.52 .. 0.59 mm)."""
    c = F.case(name)
    c = replace(c, faults=tuple(replace(f, start_s=round(f.start_s - F.ONSET_S + onset_s, 6)) for f in c.faults))
    r = F.run_case(c, variant, F.matrix_scenario(duration_s=onset_s + 3.0))
    o = r.outcome
    assert o.code == c.expect and o.recovered, " > ".join(o.states)
    assert r.result.final_state == "TRACKING" and r.result.final_fault == "NONE", r.result.final_fault
    # the return, then the approach and hold as at power-on: 1.42 s from the clear (1.419 .. 1.420 measured)
    assert o.retrack_ms is not None and 1300 < o.retrack_ms < 1600
    x = np.asarray(r.result.q_rad)
    err = np.asarray(M.error_norm_m(M.ee_position(x, arm_params(r.result.scenario)), F.segment_reference(r.result)))
    tail = err[-500:]
    assert np.isfinite(tail).all()
    assert float(np.sqrt(np.mean(tail**2))) * 1e3 < 1.0
