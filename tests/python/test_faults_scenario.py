"""[[faults]] as a scenario section (host/scenario.py, host/faults.py run_scenario, nsm-sil run):
validation, the outputs of a faulted run (trace, metrics.json with the fault outcome, plots), its
thresholds and exit status, and the example scenarios/fault-silence-drive1.toml."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from host import faults as F
from host import lockstep as L
from host import metrics as M
from host import scenario as S
from host import sil
from host.runs import RunReport

REPO = Path(__file__).resolve().parents[2]
EXAMPLE = "fault-silence-drive1"
PNGS = ("errors.png", "path.png", "torques.png", "sx.png")


def write(tmp: Path, text: str, name: str = "x") -> Path:
    base = (REPO / "scenarios" / "tuned-90-minus.toml").read_text()
    p = tmp / f"{name}.toml"
    p.write_text(base + "\n" + text)
    return p


SILENCE = '[[faults]]\ntype = "silence"\ntarget = "drive1"\nstart_s = 3.0\nduration_s = 0.02\n'
CLEAR = '[[faults]]\ntype = "clear_faults"\nstart_s = 3.07\n'


# ------------------------------------------------------------------ loading (no SIL run)


def test_faults_are_a_scenario_section(tmp_path: Path) -> None:
    scn = S.load(str(write(tmp_path, SILENCE + "\n" + CLEAR)))
    assert [f.type for f in scn.faults] == ["silence", "clear_faults"]
    assert scn.faults[0].target == "drive1" and scn.faults[0].duration_s == 0.02
    assert scn.as_dict()["faults"][0] == {
        "type": "silence",
        "start_s": 3.0,
        "duration_s": 0.02,
        "target": "drive1",
    }
    assert S.load("tuned-90-minus").faults == [] and S.load("tuned-90-minus").as_dict()["faults"] == []
    # --set faults=[] drops them (the same run without the faults); a list replaces them
    assert S.load(str(write(tmp_path, SILENCE)), ["faults=[]"]).faults == []
    other = S.load(str(write(tmp_path, SILENCE)), ['faults=[{type="estop", start_s=3.5}]']).faults
    assert [(f.type, f.start_s) for f in other] == [("estop", 3.5)]


def test_the_example_scenario_is_valid_and_listed(capsys: pytest.CaptureFixture[str]) -> None:
    scn = S.load(EXAMPLE)
    assert scn.est_scale == pytest.approx(0.1) and scn.firmware["preset"] == S.PRESETS["tuned"]
    assert [(f.type, f.target, f.start_s, f.duration_s) for f in scn.faults] == [
        ("silence", "drive1", 3.0, 0.02),
        ("clear_faults", None, 3.07, 0.0),
    ]
    th = scn.values["thresholds"]
    assert th["expect_fault"] == "FEEDBACK_TIMEOUT" and th["require_recovery"] is True
    assert sil.main(["list"]) == 0
    line = next(x for x in capsys.readouterr().out.splitlines() if x.startswith(EXAMPLE + " "))
    assert "INVALID" not in line and "drive1 silent for 20 ms" in line


@pytest.mark.parametrize(
    "text, message",
    [
        ('[[faults]]\ntype = "drop"\nrat = 0.1\n', "x.toml [[faults]] #1: drop has no option 'rat'"),
        ('[[faults]]\ntype = "silense"\n', "unknown fault type 'silense' (did you mean silence?)"),
        ("faults = 3\n", "faults must be [[faults]] tables"),
    ],
)
def test_bad_fault_tables_give_clear_errors(tmp_path: Path, text: str, message: str) -> None:
    p = tmp_path / "x.toml"
    p.write_text('description = "t"\n' + text)
    with pytest.raises(S.ScenarioError) as ei:
        S.load(str(p))
    assert message in str(ei.value) and str(p) in str(ei.value)


def test_fault_thresholds_need_faults_and_recovery_needs_a_clear(tmp_path: Path) -> None:
    with pytest.raises(S.ScenarioError, match=r"thresholds\.expect_fault needs"):
        S.load("tuned-90-minus", ["thresholds.expect_fault=FEEDBACK_TIMEOUT"])
    with pytest.raises(S.ScenarioError, match='type = "clear_faults"'):
        S.load(str(write(tmp_path, SILENCE)), ["thresholds.require_recovery=true"])
    with pytest.raises(S.ScenarioError, match="expected one of NONE, FEEDBACK_TIMEOUT"):
        S.load(str(write(tmp_path, SILENCE)), ["thresholds.expect_fault=TIMEOUT"])
    with pytest.raises(S.ScenarioError, match="replace it whole"):
        S.load(EXAMPLE, ["faults.type=drop"])
    with pytest.raises(S.ScenarioError, match="faults takes a list"):
        S.load(EXAMPLE, ["faults=3"])


def test_tracking_segments() -> None:
    m = np.array([0, 1, 1, 0, 0, 1, 1, 1, 0, 1], dtype=bool)
    assert F.tracking_segments(m) == [(1, 3), (5, 8), (9, 10)]
    assert F.tracking_segments(np.zeros(4, dtype=bool)) == []


# ------------------------------------------------------------------ through the SIL


pytestmark = pytest.mark.usefixtures("sil_libraries")


@pytest.fixture(scope="module")
def example(tmp_path_factory: pytest.TempPathFactory) -> RunReport:
    """One run of the example scenario (6 s, with its outputs) for the tests below."""
    return F.run_scenario(S.load(EXAMPLE), "float", out_dir=tmp_path_factory.mktemp("example"))


def test_example_writes_the_outputs_of_any_run_plus_the_fault_outcome(example: RunReport) -> None:
    rep = example
    out = rep.out_dir
    assert rep.passed, rep.checks
    for f in ("trace.log", "metrics.json", *PNGS):
        assert (out / f).stat().st_size > 0 and out / f in rep.files, f
    doc = json.loads((out / "metrics.json").read_text())
    assert doc["passed"] and doc["scenario"]["faults"][0]["type"] == "silence"
    f = doc["metrics"]["fault"]
    assert f["code"] == "FEEDBACK_TIMEOUT" and f["onset_s"] == 3.0
    assert f["zero_torque_from_ms"] is not None and f["zero_torque_from_ms"] <= 3  # documented bound
    assert f["recovered"] is True and 1300 < f["retrack_ms"] < 1600  # measured 1420 ms (the return: 0.7 s)
    assert f["nonfinite_torques"] == 0
    assert f["states"][:3] == ["TRACKING", "FAULT", "WAIT_DRIVES"] and f["states"][-1] == "TRACKING"
    assert doc["fault_outcome"]["code"] == "FEEDBACK_TIMEOUT" and doc["fault_frames"][0] > 0
    m = doc["metrics"]
    # the metrics of a good run over the first tracking segment (to the fault), then the one after
    assert m["tracking_segments"] == 2
    assert m["rms_window_mm"] < 1.0 and m["final_state"] == "TRACKING"
    assert m["after_recovery"]["tracking_start_s"] > 3.7
    # it tracks again (measured 0.53 mm over the 1.2 s window, still converging like the first segment;
    # a 73 mm limit cycle before the approach started at the coasting arm's velocity)
    assert m["after_recovery"]["rms_window_mm"] is not None and m["after_recovery"]["rms_window_mm"] <= 1.0
    names = {c["name"]: c["ok"] for c in doc["checks"]}
    assert names == {
        "reached_tracking": True,
        "no_fault": True,
        "rms_window_mm": True,
        "no_nonfinite_torque": True,
        "fault_code": True,
        "zero_torque_ms": True,
        "recovered": True,
        "recovery_rms_window_mm": True,
    }


def test_recovery_rms_threshold_judges_the_segment_after_the_recovery(example: RunReport) -> None:
    m = example.metrics
    v = m["after_recovery"]["rms_window_mm"]
    for lim, ok in ((v + 1e-6, True), (v - 1e-6, False)):
        scn = S.load(EXAMPLE, [f"thresholds.recovery_rms_window_mm={lim!r}"])
        (c,) = [c for c in F.fault_checks(scn, m) if c["name"] == "recovery_rms_window_mm"]
        assert (c["value"], c["ok"]) == (v, ok)


def test_example_reference_restarts_with_each_tracking_segment(example: RunReport) -> None:
    """After the recovery the firmware tracks the circle from its start again: the reference of the
    outputs (metrics, plots) is the controller's own, tick for tick, in both segments."""
    r = example.result
    segs = F.tracking_segments(r.tracking)
    assert len(segs) == 2
    x = M.ee_position(r.q_rad, L.arm_params(r.scenario))
    for a, b in segs:
        d = (x[a:b] - r.xd_m[a:b]) - r.fw_dx_m[a:b]
        assert np.sqrt(np.mean(np.sum(d**2, axis=1))) < 1e-4, (a, b)
        assert np.hypot(*(r.xd_m[a] - np.array(M.PAPER_CIRCLE.start_m))) < 1e-12


def test_cli_run_with_faults_exit_status_follows_the_fault_thresholds(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    # 3.2 s: the clear at 3.07 s comes, TRACKING (3.79 s) does not: not recovered -> exit 1
    out = tmp_path / "short"
    rc = sil.main(["run", EXAMPLE, "--set", "run.duration_s=3.2", "--no-plots", "--out", str(out)])
    text = capsys.readouterr().out
    assert rc == 1, text
    assert "fault outcome: reported FEEDBACK_TIMEOUT" in text and "FAIL recovered: False" in text
    assert "ok   fault_code: FEEDBACK_TIMEOUT" in text
    assert (out / "trace.log").stat().st_size > 0 and (out / "metrics.json").exists()
    assert not json.loads((out / "metrics.json").read_text())["passed"]
    # the other fault thresholds fail when the outcome differs
    rc = sil.main(
        [
            "run",
            EXAMPLE,
            "--set",
            "run.duration_s=3.2",
            "--set",
            "thresholds.expect_fault=ESTOP",
            "--set",
            "thresholds.require_recovery=false",
            "--no-plots",
            "--no-trace",
            "--out",
            str(out),
        ]
    )
    text = capsys.readouterr().out
    assert rc == 1 and "FAIL fault_code: FEEDBACK_TIMEOUT (limit ESTOP)" in text
    # python -m host.faults run is the same command
    rc = F.main(
        ["run", EXAMPLE, "--set", "run.duration_s=3.2", "--no-plots", "--no-trace", "--out", str(out)]
    )
    assert rc == 1 and "fault outcome: reported FEEDBACK_TIMEOUT" in capsys.readouterr().out


def test_console_scripts() -> None:
    import tomllib

    scripts = tomllib.loads((REPO / "pyproject.toml").read_text())["project"]["scripts"]
    assert scripts["nsm-sil"] == "host.sil:main" and scripts["nsm-faults"] == "host.faults:main"


def test_nsm_sil_faults_subcommands_and_the_nsm_faults_alias(capsys: pytest.CaptureFixture[str]) -> None:
    """`nsm-sil faults types|matrix` and `nsm-faults` (= `nsm-sil faults`): the same output and status."""
    assert sil.main(["faults", "types"]) == 0
    via_sil = capsys.readouterr().out
    assert F.main(["types"]) == 0
    assert capsys.readouterr().out == via_sil and "drop" in via_sil and "clear_faults" in via_sil
    assert F.main(["matrix", "--cases", "no-such-case"]) == 2
    assert "unknown case 'no-such-case'" in capsys.readouterr().err
