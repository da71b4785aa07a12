"""The reduced envelope CI holds (sweeps/envelope-ci.toml): the worst cells of `make envelope` in 20 s runs.

- The envelope preset meets every target of the envelope in every cell: last-window RMS <= 0.5 mm (measured
  0.06 - 0.22 mm), no torque saturation, torque TV <= 20x the perfect tracker's, no fault; in the vertical
  plane too (the gravity settle), where the tuned preset faults; with a 2^16-count encoder too (the coarse-encoder
  schedule: half the Cartesian velocity gains and a 60 rad/s velocity filter; measured 12x and 0.33 mm at 12 s,
  0.10 - 0.13 mm at 20 s).
- The paper's law with the tuned preset does not hold every cell, but it never fails silently: a cell either
  tracks or ends in a fault of the loop monitor (TORQUE_SATURATION / OSCILLATION / TRACKING_DIVERGED); the
  false BAD_MEASUREMENT of a 300 rad/s velocity estimate is gone (the order check allows for its lag).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from host import lockstep as L
from host import scenario as S
from host import sweep as W
from host.vocab import STATE_FAULT, STATE_STOPPED

REPO = Path(__file__).resolve().parents[2]
SPEC = REPO / "sweeps" / "envelope-ci.toml"
MONITOR_FAULTS = {"fault:TORQUE_SATURATION", "fault:OSCILLATION", "fault:TRACKING_DIVERGED"}
SUPERVISOR_FAULTS = MONITOR_FAULTS | {"fault:TRACKING_ERROR"}


def _run(tmp_path: Path, preset: str) -> dict[tuple[str, str], dict[str, object]]:
    sp = W.load_spec(SPEC)
    cells = W.make_cells(sp.scenario, sp.axes, sp.variants, [*sp.sets, f"firmware.preset={preset}"], sp.random,
                         sp.samples, sp.seed, sp.last_s)
    res = W.sweep(cells, tmp_path / preset, [a for a, _ in sp.axes], jobs=2, progress=False)
    assert res.complete and len(res.rows) == 14
    return {(str(r["axes"]["k"]), str(r["axes"]["case"])): r for r in res.rows}  # type: ignore[index]


@pytest.mark.usefixtures("sil_libraries")
def test_the_envelope_preset_meets_every_target_in_the_worst_cells(tmp_path: Path) -> None:
    rows = _run(tmp_path, "envelope")
    for cell, r in rows.items():
        assert r["outcome"] == "tracking" and r["final_fault"] == "NONE", (cell, r["outcome"])
        assert r["meets_targets"], (cell, r)
        assert isinstance(r["rms_last_mm"], float) and r["rms_last_mm"] <= 0.5, (cell, r["rms_last_mm"])
        assert r["sat_duty"] == 0.0 and isinstance(r["tv_ratio"], float) and r["tv_ratio"] <= 20.0, (cell, r)
    for k in ("0.1", "1.9"):  # the coarse encoder's schedule (enc_cpr from drive.cpr): was 150x, 0.035 mm
        r = rows[(k, "2^16 counts")]
        assert isinstance(r["tv_ratio"], float) and r["tv_ratio"] <= 16.0, (k, r["tv_ratio"])
        assert isinstance(r["rms_last_mm"], float) and r["rms_last_mm"] <= 0.4, (k, r["rms_last_mm"])


@pytest.mark.usefixtures("sil_libraries")
def test_the_papers_law_never_fails_silently(tmp_path: Path) -> None:
    rows = _run(tmp_path, "tuned")
    for cell, r in rows.items():
        o = str(r["outcome"])
        assert o in ("tracking", "chatter") or o in SUPERVISOR_FAULTS, (cell, o)  # never a silent limit cycle
        assert o != "fault:BAD_MEASUREMENT", cell  # the 300 rad/s estimate's reversal is legitimate motion
    assert rows[("0.1", "payload 1 kg")]["outcome"] in MONITOR_FAULTS  # the 2-5 Hz cycle at the limits
    assert rows[("0.1", "PLL 300 rad/s")]["outcome"] in MONITOR_FAULTS  # the 32 Hz mode at the clamp
    assert rows[("1.9", "baseline")]["outcome"] == "tracking"
    assert rows[("0.1", "vertical")]["outcome"] in SUPERVISOR_FAULTS  # the paper's law cannot hold gravity


@pytest.mark.usefixtures("sil_libraries")
def test_a_hold_after_the_path_that_oscillates_faults_within_half_a_second_of_arming() -> None:
    """The loop monitor covers STOPPED (the end point held after the laps), not only TRACKING.

    The tuned preset at k = 0.1 after 4 laps (10 s of learning): the stop, a step in the reference's velocity,
    excites the lightly damped 72 Hz joint-2 mode of the learned weights. On main before this check the hold ran
    silently at 52 / 40 N m peak to peak (joint 2 at its 20 N m clamp), 16 N m RMS above 20 Hz, ending STOPPED
    with no fault; the monitor now arms mon_settle_ticks (1 s) after the stop and latches OSCILLATION at once.
    """
    res = L.run_lockstep(S.load("tuned-90-minus", ["path.laps=4", "run.duration_s=12.5"]), "float")
    assert res.final_fault == "OSCILLATION", (res.final_state, res.final_fault)
    stop = int(np.argmax(res.state == STATE_STOPPED))
    fault = int(np.argmax(res.state == STATE_FAULT))
    assert res.state[stop] == STATE_STOPPED and fault > stop
    dt = float(res.t_s[fault] - res.t_s[stop])
    assert 1.0 <= dt <= 1.5, dt  # armed 1 s after the stop, then within half a second

