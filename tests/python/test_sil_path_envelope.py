"""The speed envelope of the user paths at its edges, in the lockstep SIL, both builds (docs/design.md, "The speed
envelope of a path"; firmware/core/nsm_path.h).

For each path type a path just inside the envelope is tracked (its error against the Python path, numbers below), and
one just outside is refused at init with its reason; over CAN the board's reply to the ``path_type`` write that would
select it names the same reason (Board_Reply.Result PATH_<reason>, nothing changes). The edges, computed from the
statement (not from the SIL):

- circle r = 0.1 m at k = 0.1, tuned preset (the paper's law): 0.9 r w^2 < K_i tanh(lambda alpha e_max) = 0.650 m/s^2,
  T > 2.338 s: 2.40 s tracks, 2.30 s is ENVELOPE;
- the same circle, envelope preset (k^ learns the scale): 0.9 r w^2 < K_i = 0.92 m/s^2, T > 1.965 s: 2.0 s tracks,
  1.93 s is ENVELOPE;
- the same circle at k = 1 (no K_i condition): the nominal arm with 2 kg needs half of a torque limit at T = 0.886 s:
  0.92 s tracks, 0.86 s is TOO_FAST;
- line / p2p (0.55, -0.05) -> (0.45, 0.08) m at k = 0.1, tuned: both axes accelerate at once along u = (-0.610,
  0.793), so each axis gets the share |u_i| of e_max: 0.9 x 0.793 a < K_i tanh(lambda alpha e_max 0.793) = 0.555
  m/s^2: a < 0.778 m/s^2 (the per-axis bound allowed 0.911, where the error's norm is 0.58 mm): 0.75 tracks, 0.80 is
  ENVELOPE;
- line / p2p, the same segment at k = 1.9 with 2 kg, tuned: the move's inertia torque is not learned in one go; through
  K_d it is a velocity disturbance d = k J K_d^-1 H J^-1 Xddot_d that the loop bounds by G |jump of d| (the line's
  acceleration steps) or |d'| / (alpha K_i lambda) (the p2p's quintic), below e_max: line a < 0.050 m/s^2 (0.048
  tracks, 0.052 is ENVELOPE), p2p a < 0.268 (0.26 tracks, 0.28 is ENVELOPE); at k = 1 the bound is 2 - 4x
  conservative (the SIL tracks the line at 0.4, the p2p at 0.8 m/s^2 within 0.5 mm, 2 kg), at 1.9 it is tight;
- hold: the workspace less its margin, r_max - 0.06 = 0.76 m: 0.76 m holds, 0.77 m is WORKSPACE (accepted before: a
  hold at 0.78 - 0.81 m at k = 0.1 ended in a limit cycle near the torque limits, at 0.81 m in WORKSPACE_LIMIT).

The tracking figures (lockstep, so the same on any machine; float / fixed): circle tuned 0.459 / 0.454 mm RMS, 0.487 /
0.480 mm max over the last 2 laps (the statement's e_max is 0.5 mm at the edge); envelope 0.078 / 0.076 mm RMS; k = 1
0.363 / 0.360 mm RMS, 0.59 / 0.58 mm max over the last 2 laps (its first laps have a start transient); line 0.291 /
0.291 mm RMS, 0.507 / 0.501 mm max, p2p 0.327 / 0.327 mm RMS, 0.472 / 0.472 mm max over the whole move (a one-shot
move's metric, docs/design.md: RMS over the move <= 0.5 mm, largest error <= 0.55 mm; k = 1.9, 2 kg: line 0.237 /
0.241 mm RMS, 0.439 / 0.471 mm max, p2p 0.226 / 0.233 mm RMS, 0.482 / 0.502 mm max; before the settled start and
the norm condition: line at 0.88 m/s^2 0.634 / 0.602 mm RMS, 1.56 / 1.49 mm max). The circles are held to the 0.5 mm
target over their last laps.
"""

from __future__ import annotations

from functools import cache

import cantools
import numpy as np
import pytest

from host import lockstep as L
from host import metrics as M
from host import scenario as S
from host import vocab as V
from host.board import DBC_PATH, param_table
from host.plant_config import arm_params
from host.sil_lib import SilLib, SilLibraryError

pytestmark = pytest.mark.usefixtures("sil_libraries")

CIRCLE = ["path.type=circle", "path.centre_m=[0.5, 0.0]", "path.radius_m=0.1"]
#: k = 1.9 with the envelope's largest payload: the straight moves' un-learned inertia binds (the hold before them
#: settles slowly there: the move starts after the hold's 10 s bound, about 10.7 s in)
K19_2KG = ["jacobian.direction=plus", "arm.payload_kg=2.0"]

#: name -> (scenario, overrides inside, overrides outside, reason outside, window s, RMS max mm, max max mm or None)
EDGES: dict[str, tuple[str, list[str], list[str], str, float, float, float | None]] = {
    "circle-tuned-k0.1": (
        "tuned-90-minus",
        [*CIRCLE, "path.period_s=2.40", "run.duration_s=9"],
        [*CIRCLE, "path.period_s=2.30"],
        "ENVELOPE",
        4.8,
        0.5,
        0.6,
    ),
    "circle-envelope-k0.1": (
        "tuned-90-minus",
        # 14 s: the envelope preset's K_i schedule converges about 3 s later than the full K_i (docs/design.md, "The
        # early-learning margin"); last 4 s 0.059 / 0.055 mm RMS, 0.096 / 0.090 mm max (float / fixed)
        [*CIRCLE, "firmware.preset=envelope", "path.period_s=2.0", "run.duration_s=14"],
        [*CIRCLE, "firmware.preset=envelope", "path.period_s=1.93"],
        "ENVELOPE",
        4.0,
        0.15,
        0.25,
    ),
    "circle-tuned-k1": (
        "tuned-0",
        [*CIRCLE, "path.period_s=0.92", "run.duration_s=12"],
        [*CIRCLE, "path.period_s=0.86"],
        "TOO_FAST",
        1.84,
        0.5,
        0.75,
    ),
    "line-tuned-k0.1": (
        "tuned-90-line",
        ["path.a_max_m_s2=0.75", "run.duration_s=3.6"],
        ["path.a_max_m_s2=0.80"],
        "ENVELOPE",
        0.0,
        0.5,
        0.55,
    ),
    "p2p-tuned-k0.1": (
        "tuned-90-p2p",
        ["path.a_max_m_s2=0.75", "path.v_max_m_s=1.0", "run.duration_s=3.6"],
        ["path.a_max_m_s2=0.80", "path.v_max_m_s=1.0"],
        "ENVELOPE",
        0.0,
        0.5,
        0.55,
    ),
    "line-tuned-k1.9-2kg": (
        "tuned-90-line",
        [*K19_2KG, "path.a_max_m_s2=0.048", "run.duration_s=15"],
        [*K19_2KG, "path.a_max_m_s2=0.052"],
        "ENVELOPE",
        0.0,
        0.5,
        0.55,
    ),
    "p2p-tuned-k1.9-2kg": (
        "tuned-90-p2p",
        [*K19_2KG, "path.a_max_m_s2=0.26", "path.v_max_m_s=1.0", "run.duration_s=13.5"],
        [*K19_2KG, "path.a_max_m_s2=0.28", "path.v_max_m_s=1.0"],
        "ENVELOPE",
        0.0,
        0.5,
        0.55,
    ),
    "hold-tuned-k0.1": (
        "tuned-90-line",
        [
            "path.type=hold",
            "path.from_m=[0.76, 0.0]",
            "path.period_s=1.0",
            "arm.start_m=[-0.05, 0.0]",
            "run.duration_s=3",
        ],
        ["path.type=hold", "path.from_m=[0.77, 0.0]", "path.period_s=1.0"],
        "WORKSPACE",
        0.5,
        0.05,
        0.1,
    ),
}


@cache
def _inside(name: str, variant: str) -> L.LockstepResult:
    scn, inside, _, _, _, _, _ = EDGES[name]
    return L.run_lockstep(S.load(scn, inside), variant)


@pytest.mark.parametrize("variant", ["float", "fixed"])
@pytest.mark.parametrize("name", list(EDGES))
def test_a_path_just_inside_the_envelope_is_tracked(name: str, variant: str) -> None:
    _, _, _, _, window_s, rms_max_mm, max_max_mm = EDGES[name]
    res = _inside(name, variant)
    assert res.final_fault == "NONE" and res.final_state in ("TRACKING", "STOPPED"), (res.final_state, res.final_fault)
    x = M.ee_position(res.q_rad, arm_params(res.scenario))
    tr = res.tracking & np.all(np.isfinite(res.xd_m), axis=1)
    e = M.error_norm_m(x[tr], res.xd_m[tr])
    if window_s > 0:
        e = e[-round(window_s * 1e3) :]
    rms_mm, max_mm = M.rms(e) * 1e3, float(e.max()) * 1e3
    print(f"{name} {variant}: RMS {rms_mm:.3f} mm, max {max_mm:.3f} mm")
    assert rms_mm < rms_max_mm, (rms_mm, max_mm)
    if max_max_mm is not None:
        assert max_mm < max_max_mm, (rms_mm, max_mm)


@pytest.mark.parametrize("variant", ["float", "fixed"])
@pytest.mark.parametrize("name", list(EDGES))
def test_a_path_just_outside_the_envelope_is_refused_with_its_reason(name: str, variant: str) -> None:
    scn, _, outside, reason, _, _, _ = EDGES[name]
    with pytest.raises(SilLibraryError, match=f"refused: {reason}"):
        L.run_lockstep(S.load(scn, [*outside, "run.duration_s=2", "run.window_s=0"]), variant)


def _board_reply(
    lib: SilLib, db: cantools.database.can.Database, t_ms: int, op: int, param_id: int, value: float
) -> tuple[str, float]:
    """Send one Board_Request at t_ms; (Result name, Value) of its Board_Reply within 100 ticks."""
    req, rep = db.get_message_by_name("Board_Request"), db.get_message_by_name("Board_Reply")
    lib.rx_push(req.frame_id, 8, req.encode({"Op": op, "Seq": t_ms & 0xFF, "Param_Id": param_id, "Value": value}))
    for t in range(t_ms, t_ms + 100):  # a user path is checked over 34 ticks (NSM_BOARD_SCAN_POINTS)
        lib.set_time_us(t * 1000)
        lib.tick()
        for fid, data in lib.pop_all():
            if fid == rep.frame_id:
                r = rep.decode(data)
                assert isinstance(r, dict)
                return str(r["Result"]), float(r["Value"])
    raise AssertionError("no Board_Reply")


@pytest.mark.parametrize("variant", ["float", "fixed"])
@pytest.mark.parametrize("name", list(EDGES))
def test_the_board_reply_over_can_says_why_a_path_is_refused(name: str, variant: str) -> None:
    """The board holds the outside path's parameters with path_type 0 (the paper's circle, not checked); writing the
    path_type over CAN is refused with the reason, and the board keeps path_type 0."""
    scn, _, outside, reason, _, _, _ = EDGES[name]
    params = S.load(scn, outside).firmware_params()
    db = cantools.database.load_file(str(DBC_PATH))
    assert isinstance(db, cantools.database.can.Database)
    ids = {p.name: i for i, p in enumerate(param_table())}
    lib = SilLib(variant)
    lib.params_reset()
    path_type = 0.0
    for k, v in params:
        if k == "path_type":
            path_type = v
        else:
            lib.param_set(k, v)
    lib.param_set("autostart", 0)
    lib.init()
    assert _board_reply(lib, db, 1, 2, ids["path_type"], path_type)[0] == f"PATH_{reason}"  # SET_PARAM
    assert _board_reply(lib, db, 200, 1, ids["path_type"], 0.0) == ("ACCEPTED", 0.0)  # GET_PARAM: unchanged


@pytest.mark.parametrize("variant", ["float", "fixed"])
def test_an_arm_too_heavy_for_its_motors_is_stopped_after_the_settle(variant: str) -> None:
    """The corner vertical plane + 2 kg at k = 0.1: the settle learns theta_g (joint 1 then needs about 47 N m of its
    50 along the circle), GRAVITY_LIMIT latches at the end of the 1 s settle, before the approach moves, in place of
    the TORQUE_SATURATION 8 s later (before this check)."""
    sets = ["firmware.preset=envelope", "arm.gravity=true", "arm.payload_kg=2.0", "run.duration_s=3"]
    res = L.run_lockstep(S.load("tuned-90-minus", sets), variant)
    assert (res.final_state, res.final_fault) == ("FAULT", "GRAVITY_LIMIT")
    names = [V.state_name(int(s)) for s in res.state]
    approach, fault = names.index("APPROACH"), names.index("FAULT")
    assert 1000 <= fault - approach <= 1005, (approach, fault)
    assert not res.tracking.any()
