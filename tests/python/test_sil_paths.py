"""User paths in the lockstep SIL (firmware/core/nsm_path.h; a scenario's ``[path] type``): a straight line at a
trapezoidal speed and a point-to-point quintic move, tracked by the tuned NSMC at 90% Jacobian uncertainty
(scenarios tuned-90-line, tuned-90-p2p, 4 s runs: approach 0.5 s, a hold of at least 0.2 s that lasts until the arm
has settled, the path about 1.1 / 1.5 s).

- the firmware's reference is the path computed independently in Python (host.metrics.SegmentPath): the
  firmware's own error X - X_d (nominal kinematics of the encoder samples) agrees with true X minus the Python
  X_d within 10 um (float; measured 4 um) or 50 um (fixed: the end points and the line's s(t) in Q15.16,
  measured 25 um);
- the tracking error against it stays within a threshold (lockstep, float / fixed: line at 0.7 m/s^2 0.279 /
  0.279 mm RMS, 0.469 / 0.462 mm max; p2p 0.169 / 0.169 mm RMS, 0.242 / 0.243 mm max; before the settled start
  the line at 0.8 m/s^2 gave 0.64 / 0.61 mm RMS, 1.65 / 1.58 mm max), and the run ends STOPPED at the end point
  (within 0.05 mm);
- a one-shot move starts from a settled hold (NSM_APP_SETTLE_*: every |Delta X_i| below 0.05 mm for 0.1 s), not
  on the approach's transient (at k = 0.1 a 16 Hz oscillation of about 1 mm that takes about 1.5 s to decay);
- a path outside the workspace is refused at init with its reason, nothing is tracked.
"""

from __future__ import annotations

from functools import cache

import numpy as np
import pytest

from host import lockstep as L
from host import metrics as M
from host import scenario as S
from host import vocab as V
from host.plant_config import arm_params, path_model
from host.sil_lib import SilLibraryError

pytestmark = pytest.mark.usefixtures("sil_libraries")

#: (RMS, max) bounds of the tracking error over the path, mm
BOUNDS_MM = {"line": (0.35, 0.55), "p2p": (0.25, 0.35)}


@cache
def _run(kind: str, variant: str) -> L.LockstepResult:
    # the path ends at most 3.63 s in (the hold ends 1.97 / 2.09 s in, float / fixed; the p2p takes 1.54 s)
    return L.run_lockstep(S.load(f"tuned-90-{kind}", ["run.duration_s=4.0"]), variant)


@pytest.mark.parametrize(("kind", "variant"), [("line", "float"), ("p2p", "float"), ("line", "fixed")])
def test_user_path_is_tracked_and_ends_at_its_end_point(kind: str, variant: str) -> None:
    res = _run(kind, variant)
    scn = res.scenario
    model = path_model(scn)
    assert isinstance(model, M.SegmentPath) and model.profile == kind
    x = M.ee_position(res.q_rad, arm_params(scn))
    tr = res.tracking & np.all(np.isfinite(res.xd_m), axis=1)
    # the whole path was tracked (its duration in ticks, + the tick that enters STOPPED)
    assert abs(int(tr.sum()) - round(model.duration_s * 1e3)) <= 1, (int(tr.sum()), model.duration_s)
    assert res.final_state == "STOPPED" and res.final_fault == "NONE"
    # the firmware's reference is the Python path
    d = res.fw_dx_m[tr] - (x[tr] - res.xd_m[tr])
    assert float(np.abs(d).max()) < (10e-6 if variant == "float" else 50e-6), np.abs(d).max(axis=0)
    e = M.error_norm_m(x[tr], res.xd_m[tr])
    rms_max, max_max = BOUNDS_MM[kind]
    assert M.rms(e) * 1e3 < rms_max and float(e.max()) * 1e3 < max_max, (M.rms(e) * 1e3, float(e.max()) * 1e3)
    end = np.asarray(scn.values["path"]["to_m"], dtype=float)
    assert float(np.hypot(*(x[-1] - end))) < 5e-5


@pytest.mark.parametrize("variant", ["float", "fixed"])
def test_a_one_shot_move_starts_from_a_settled_hold(variant: str) -> None:
    """The hold before the line lasts past hold_s (0.2 s) until every |Delta X_i| has been below 0.05 mm for 0.1 s
    (firmware/core/nsm_app.h, NSM_APP_SETTLE_*); at k = 0.1 the approach leaves a 16 Hz oscillation of about 1 mm
    that a 0.2 s hold handed to the move."""
    res = _run("line", variant)
    names = np.array([V.state_name(int(s)) for s in res.state])
    hold = np.nonzero(names == "HOLD")[0]
    assert hold.size > 0 and names[hold[-1] + 1] == "TRACKING", "the move follows the hold"
    assert 1000 <= hold.size <= 3200, hold.size  # longer than hold_s, well inside hold_s + the 10 s bound
    dx = np.abs(res.fw_dx_m[hold])
    assert float(dx[-90:].max()) < 5e-5, dx[-90:].max(axis=0)  # settled for the last 0.1 s (the status lags a tick)
    assert float(dx[:200].max()) > 3e-4, dx[:200].max(axis=0)  # and it was not at the hold's start (0.2 s)


def test_python_line_profile_respects_its_limits() -> None:
    m = M.SegmentPath((0.55, -0.05), (0.45, 0.08), 0.2, 1.0, "line")
    t = np.arange(0.0, m.duration_s + 0.01, 1e-3)
    pos, vel, acc = m.eval(t)
    assert np.max(np.hypot(*vel.T)) <= 0.2 + 1e-12 and np.max(np.hypot(*acc.T)) <= 1.0 + 1e-12
    assert np.allclose(pos[-1], (0.45, 0.08)) and np.allclose(pos[0], (0.55, -0.05))
    # velocity is the derivative of position (central differences, off the ramp ends)
    fd = (pos[2:] - pos[:-2]) / 2e-3
    assert np.max(np.abs(fd - vel[1:-1])) < 2e-3


def test_a_path_outside_the_workspace_is_refused_with_its_reason() -> None:
    scn = S.load("tuned-90-line", ["path.to_m=[0.85, 0.0]", "run.duration_s=0.1"])
    with pytest.raises(SilLibraryError, match="path_type 2 refused: WORKSPACE"):
        L.run_lockstep(scn, "float")


def test_paper_path_sets_no_path_parameters() -> None:
    """The default keeps the paper's circle and the traces as they were: no path_* parameter at all."""
    scn = S.load("tuned-90-minus", [])
    assert not [k for k, _ in scn.firmware_params() if k.startswith("path_")]
    assert path_model(scn) is M.PAPER_CIRCLE
    line = S.load("tuned-90-line", [])
    assert dict(line.firmware_params())["path_type"] == 2.0
