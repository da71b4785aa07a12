"""nsm-sil sweep (host/sweep.py) and the soak metrics (host/soak.py).

The soak metrics are checked against signals whose answer is known by construction; the sweep runs a
small real map of the 90% scenario's neighbourhood (the CI sweep): every cell present, the k = 1 cell
tracks, the vertical-plane cell at k = 1 is classified as a fault; it resumes from its cache, reruns
a changed firmware, stops cleanly on Ctrl-C and gives the same rows on a two-worker Dask cluster.
"""

from __future__ import annotations

import csv
import json
import math
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from host import soak as K
from host import sweep as W
from sim.model import TABLE1

REPO = Path(__file__).resolve().parents[2]


# --------------------------------------------------------------------------- axes and cells


def test_grid_and_random_axes_are_parsed() -> None:
    assert W.parse_grid_axis("firmware.law=nsmc,pd") == ("firmware.law", ["nsmc", "pd"])
    key, vals = W.parse_grid_axis("arm.payload_kg=0:2:5")
    assert key == "arm.payload_kg" and [float(v) for v in vals] == [0.0, 0.5, 1.0, 1.5, 2.0]
    assert W.parse_grid_axis("arm.start_m=[0.05, 0],[0.1, 0.0]")[1] == ["[0.05, 0]", "[0.1, 0.0]"]
    assert W.parse_grid_axis("path.offset_m=[0.05, 0];[0, 0.05]")[1] == ["[0.05, 0]", "[0, 0.05]"]
    r = W.parse_random_axis("jacobian.uncertainty_pct=0:90")
    assert (r.lo, r.hi, r.choices) == (0.0, 90.0, [])
    assert W.parse_random_axis("jacobian.direction=minus,plus").choices == ["minus", "plus"]
    for bad, msg in [("nokey", "give KEY="), ("a=0:nan:3", "not a finite number"), ("a=0:1:x", "whole number"),
                     ("a=0:1:0", "1 .. 10000"), ("=1,2", "give KEY=")]:
        with pytest.raises(W.SweepError, match=msg):
            W.parse_grid_axis(bad)
    with pytest.raises(W.SweepError, match="LO <= HI"):
        W.parse_random_axis("a=2:1")


def test_cells_are_the_product_and_monte_carlo_is_seeded() -> None:
    cells = W.make_cells("tuned-90-minus", [("a.x", ["1", "2", "3"]), ("b.y", ["p", "q"])], ["float", "fixed"])
    assert len(cells) == 12 and len(set(cells)) == 12
    assert cells[0].sets == ("a.x=1", "b.y=p") and cells[0].variant == "float" and cells[1].variant == "fixed"
    rnd = [W.parse_random_axis("arm.payload_kg=0:2")]
    one = W.make_cells("s", [], ["float"], random_axes=rnd, samples=50, seed=7)
    two = W.make_cells("s", [], ["float"], random_axes=rnd, samples=50, seed=7)
    other = W.make_cells("s", [], ["float"], random_axes=rnd, samples=50, seed=8)
    assert one == two and one != other and len(one) == 50
    vals = [float(c.sets[0].split("=")[1]) for c in one]
    assert all(0.0 <= v <= 2.0 for v in vals) and 0.6 < float(np.mean(vals)) < 1.4
    with pytest.raises(W.SweepError, match="needs --samples"):
        W.make_cells("s", [], ["float"], random_axes=rnd)
    with pytest.raises(W.SweepError, match="both a --grid and a --random axis"):
        W.make_cells("s", [("arm.payload_kg", ["1"])], ["float"], random_axes=rnd, samples=2)
    assert "--set 'a.x=1'" in cells[0].replay() and cells[0].replay().startswith("nsm-sil run tuned-90-minus")


# --------------------------------------------------------------------------- soak metrics on known signals


def _circle_run(err_fn, tau_fn, seconds: float = 20.0):
    """Arrays of a fake tracking run: the arm sits at X_d + err_fn(t) (radially) with torques tau_fn(t)."""
    from host import metrics as M

    t = np.arange(int(seconds * 1000)) * 1e-3
    xd = M.PAPER_CIRCLE.eval(t)[0]
    rad = xd / np.linalg.norm(xd, axis=1, keepdims=True)
    x = xd + rad * err_fn(t)[:, None]
    q = M.inverse_kinematics(x, TABLE1, 1)
    return t, q, tau_fn(t), xd, np.ones(t.size, dtype=bool)


def test_soak_metrics_of_known_signals() -> None:
    lim = (50.0, 20.0)
    # a constant 0.3 mm error, smooth torques: tracking, flat laps, RMS 0.3 mm everywhere
    t, q, tau, xd, tr = _circle_run(lambda t: np.full(t.size, 3e-4),
                                    lambda t: np.column_stack((np.sin(2 * np.pi * 0.4 * t),
                                                               np.cos(2 * np.pi * 0.4 * t))))
    m = K.soak_metrics(t, q, tau, xd, tr, TABLE1, 1, lim)
    assert m["rms_last_mm"] == pytest.approx(0.3, rel=1e-3) and m["growth"] == pytest.approx(1.0, rel=1e-3)
    assert len(m["lap_rms_mm"]) == 8 and m["trend"] == "flat" and m["sat_duty"] == 0.0
    assert m["hf_frac"] < 1e-3 and m["outcome"] == "tracking" and m["meets_targets"]
    # an error that grows linearly: growing (last 10 s vs 5-15 s), growing laps
    t, q, tau, xd, tr = _circle_run(lambda t: 1e-4 * t, lambda t: np.zeros((t.size, 2)))
    m = K.soak_metrics(t, q, tau, xd, tr, TABLE1, 1, lim)
    want = math.sqrt(np.mean((1e-4 * t[t >= 10.0 - 1e-9]) ** 2)) * 1e3  # independent: the last 10 s
    assert m["rms_last_mm"] == pytest.approx(want, rel=1e-3) and m["growth"] > 1.2
    assert m["trend"] == "growing" and m["outcome"] == "growing" and not m["meets_targets"]
    # a 72 Hz oscillation on joint 2 at +-20 N m (its limit): limit cycle, the line found at 72 Hz
    t, q, tau, xd, tr = _circle_run(lambda t: np.full(t.size, 2e-4),
                                    lambda t: np.column_stack((np.zeros(t.size),
                                                               20.0 * np.sign(np.sin(2 * np.pi * 72 * t)))))
    m = K.soak_metrics(t, q, tau, xd, tr, TABLE1, 1, lim)
    assert m["hf_peak_hz"] == pytest.approx(72.0, abs=0.2) and m["hf_frac"] > 0.9
    assert m["sat_duty"] > 0.9 and m["outcome"] == "limit-cycle" and m["tv_ratio"] > 100
    # a fault wins over everything; no tracking at all
    assert K.outcome(m, "FEEDBACK_TIMEOUT", True) == "fault:FEEDBACK_TIMEOUT"
    m = K.soak_metrics(t, q, tau, xd, np.zeros(t.size, dtype=bool), TABLE1, 1, lim)
    assert m["outcome"] == "no-tracking" and m["rms_last_mm"] is None and not m["meets_targets"]


def test_lap_trend_rules() -> None:
    assert K.lap_trend([1.0, 0.5]) == "-"
    assert K.lap_trend([1.0, 0.5, 0.44]) == "converging"
    assert K.lap_trend([1.0, 0.41, 0.41, 0.412]) == "flat"
    assert K.lap_trend([1.0, 0.33, 0.35, 0.37, 0.45]) == "growing"
    assert K.lap_trend([1.0, 0.010, 0.013]) == "flat"  # 30 % worse but 0.003 mm: not growth


def test_perfect_tracker_tv_matches_a_long_window() -> None:
    """One period of the perfect tracker's torque gives the same TV per second as two periods."""
    from host import metrics as M

    tvp = K.perfect_tv_per_s(TABLE1, 1)
    t = np.arange(5001) * 1e-3
    tv2 = M.total_variation_per_s(t, M.perfect_tracker_torque(M.PAPER_CIRCLE, t, TABLE1, 1))
    assert np.allclose(tvp, tv2, rtol=2e-3) and (tvp > 0).all()


# --------------------------------------------------------------------------- the CI sweep (real runs)

CI_ARGS = ["tuned-90-minus", "--grid", "jacobian.uncertainty_pct=0,90", "--grid", "arm.gravity=false,true",
           "--set", "run.duration_s=2.5", "--jobs", "2", "--quiet"]


def _rows(out: Path) -> list[dict[str, str]]:
    with (out / "sweep.csv").open() as f:
        return list(csv.DictReader(f))


@pytest.mark.usefixtures("sil_libraries")
def test_ci_sweep_maps_resumes_and_reruns_a_changed_firmware(tmp_path: Path, monkeypatch: pytest.MonkeyPatch,
                                                             capsys: pytest.CaptureFixture[str]) -> None:
    out = tmp_path / "sw"
    assert W.main([*CI_ARGS, "--out", str(out), "--plot", "jacobian.uncertainty_pct,arm.gravity"]) == 0
    rows = _rows(out)
    assert len(rows) == 4
    cell = {(r["jacobian.uncertainty_pct"], r["arm.gravity"]): r for r in rows}
    assert set(cell) == {("0", "false"), ("0", "true"), ("90", "false"), ("90", "true")}
    k1 = cell[("0", "false")]  # k = 1, horizontal: tracks (sub-mm after the 5 cm approach)
    assert k1["outcome"] == "tracking" and float(k1["rms_window_mm"]) < 0.5 and k1["final_fault"] == "NONE"
    assert cell[("0", "true")]["outcome"].startswith("fault:")  # the tuned preset in a vertical plane at k = 1
    for name in ("map-rms_last_mm.png", "map-tv_ratio.png", "map-outcome.png", "summary.md", "summary.json"):
        assert (out / name).stat().st_size > 0, name
    summ = json.loads((out / "summary.json").read_text())
    assert summ["cells"] == 4 and summ["complete"] and summ["ran"] == 4 and sum(summ["outcomes"].values()) == 4
    assert summ["worst"][0]["outcome"].startswith("fault:") and summ["worst"][0]["replay"].startswith("nsm-sil run")
    # resume: every cell from the cache; one lost cell is run again
    capsys.readouterr()
    assert W.main([*CI_ARGS, "--out", str(out)]) == 0
    assert "(4 from the cache, 0 run)" in capsys.readouterr().out
    lost = sorted((out / "cells").glob("*.json"))[0]
    lost.unlink()
    assert W.main([*CI_ARGS, "--out", str(out)]) == 0
    assert "(3 from the cache, 1 run)" in capsys.readouterr().out
    def no_wall(rs: list[dict[str, str]]) -> list[dict[str, str]]:
        return [{k: v for k, v in r.items() if k != "wall_s"} for r in rs]

    assert no_wall(_rows(out)) == no_wall(rows)  # deterministic lockstep runs: the same table
    # a rebuilt firmware (another library digest) reruns every cell of that build
    monkeypatch.setattr(W, "library_digest", lambda v: "another-build")
    assert W.main([*CI_ARGS, "--out", str(out), "--jobs", "1"]) == 0
    assert "(0 from the cache, 4 run)" in capsys.readouterr().out


def test_usage_errors_are_clear_and_exit_2(capsys: pytest.CaptureFixture[str], tmp_path: Path) -> None:
    cases = [
        (["tuned-90-minus", "--grid", "nope.key=1,2"], "nope.key"),
        (["no-such-scenario"], "no-such-scenario"),
        (["tuned-90-minus", "--variant", "double"], "--variant 'double'"),
        (["tuned-90-minus", "--random", "arm.payload_kg=0:2"], "needs --samples"),
        (["tuned-90-minus", "--grid", "arm.payload_kg=0,1", "--plot", "arm.payload_kg,x"], "--plot"),
        (["tuned-90-minus", "--last-s", "nan"], "--last-s"),
        (["tuned-90-minus", "--samples", "-3"], "--samples"),
    ]
    for args, want in cases:
        assert W.main([*args, "--out", str(tmp_path / "o")]) == 2, args
        err = capsys.readouterr().err
        assert err.startswith("nsm-sil sweep: error:") and want in err and "Traceback" not in err, (args, err)
        assert want in err.splitlines()[0] or "known:" in err, err  # the reason on the first line (then a hint)


@pytest.mark.usefixtures("sil_libraries")
def test_ctrl_c_keeps_the_finished_cells_and_the_same_command_resumes(tmp_path: Path) -> None:
    out = tmp_path / "sw"
    # 12 cells: the Ctrl-C lands while most are still to run, however slowly a loaded machine runs them
    args = [sys.executable, "-m", "host.sweep", "tuned-90-minus", "--grid", "arm.payload_kg=0:1:12",
            "--set", "run.duration_s=1.5", "--jobs", "1", "--quiet", "--out", str(out)]
    p = subprocess.Popen(args, cwd=REPO, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    deadline = time.monotonic() + 120
    while time.monotonic() < deadline and not list((out / "cells").glob("*.json")):
        time.sleep(0.05)
    p.send_signal(signal.SIGINT)
    stdout, stderr = p.communicate(timeout=120)
    kept = len(list((out / "cells").glob("*.json")))
    assert p.returncode == 1 and "interrupted: run the same command to resume" in stderr, stdout + stderr
    assert "Traceback" not in stderr and 1 <= kept < 12
    assert len(_rows(out)) == kept  # the table holds what finished
    r = subprocess.run(args, cwd=REPO, capture_output=True, text=True, timeout=300, check=False)
    assert r.returncode == 0 and f"({kept} from the cache, {12 - kept} run)" in r.stdout, r.stdout + r.stderr
    assert len(_rows(out)) == 12


@pytest.mark.usefixtures("sil_libraries")
def test_the_same_cells_on_a_two_worker_dask_cluster(tmp_path: Path) -> None:
    pytest.importorskip("distributed", reason="the optional dask extra is not installed")
    cells = W.make_cells("tuned-90-minus", [("jacobian.uncertainty_pct", ["0", "90"])], ["float"],
                         ["run.duration_s=1.5"])
    local = W.sweep(cells, tmp_path / "local", ["jacobian.uncertainty_pct"], jobs=1, progress=False)
    dask = W.sweep(cells, tmp_path / "dask", ["jacobian.uncertainty_pct"], jobs=2, scheduler="local", progress=False)
    assert dask.complete and dask.ran == 2

    def strip(rows: list[dict[str, object]]) -> list[dict[str, object]]:
        return [{k: v for k, v in r.items() if k != "wall_s"} for r in rows]

    assert strip(dask.rows) == strip(local.rows)  # the cell function is the same, so are its rows
    with pytest.raises(W.SweepError, match="cannot reach the Dask scheduler"):
        W.run_dask(cells, "tcp://127.0.0.1:1", 1, lambda c, r: None)


# --------------------------------------------------------------------------- sweep files


def test_the_envelope_files_give_their_cells() -> None:
    sp = W.load_spec(REPO / "sweeps" / "envelope.toml")
    cells = W.make_cells(sp.scenario, sp.axes, sp.variants, sp.sets, sp.random, sp.samples, sp.seed, sp.last_s)
    assert len(cells) == 3 * 13 * 2 and len(set(cells)) == 78  # k x cases (10 one at a time, 3 corners) x builds
    c = next(c for c in cells if dict(c.labels) == {"k": "1.9", "case": "vertical"} and c.variant == "fixed")
    assert c.sets == ("run.duration_s=60", "jacobian.uncertainty_pct=90", "jacobian.direction=plus",
                      "arm.gravity=true")
    c = next(c for c in cells if dict(c.labels) == {"k": "0.1", "case": "vertical + 2 kg"} and c.variant == "float")
    assert c.sets[-2:] == ("arm.gravity=true", "arm.payload_kg=2.0")
    mc = W.load_spec(REPO / "sweeps" / "montecarlo.toml")
    cells = W.make_cells(mc.scenario, mc.axes, mc.variants, mc.sets, mc.random, mc.samples, mc.seed, mc.last_s)
    assert len(cells) == 500
    starts = [json.loads(dict(c.labels)["arm.start_m"]) for c in cells]
    assert all(math.hypot(*s) <= 0.15 + 1e-9 for s in starts) and max(math.hypot(*s) for s in starts) > 0.14
    assert {dict(c.labels)["case"] for c in cells} == set(mc.random[2].cases)
    # the envelope's corners are in the Monte Carlo's case list too
    assert {"vertical + coulomb 0.5", "2^16 + PLL 300", "vertical + 2 kg"} <= set(mc.random[2].cases)
    ks = [float(dict(c.labels)["firmware.est_scale"]) for c in cells]
    assert 0.1 <= min(ks) < 0.2 and 1.8 < max(ks) <= 1.9


def test_a_bad_sweep_file_is_a_clear_error(tmp_path: Path) -> None:
    p = tmp_path / "s.toml"
    for text, want in [("scenario = 1\n", "scenario = \"NAME\" is required"),
                       ("scenario = 'x'\nnope = 1\n", "unknown key 'nope'"),
                       ("scenario = 'x'\n[grid]\n'a.b' = []\n", "non-empty list"),
                       ("scenario = 'x'\n[axes.k]\n'0.1' = 'a=1'\n", "[axes.k] '0.1' must be a list"),
                       ("scenario = 'x'\n[random]\n'a.b' = [2, 1]\n", "LO <= HI"),
                       ("scenario = 'x'\nvariants = ['double']\n", "variants"),
                       ("scenario = \n", "--spec")]:
        p.write_text(text)
        with pytest.raises(W.SweepError, match=__import__("re").escape(want)):
            W.load_spec(p)
    p.write_bytes(b"\xff\xfe")
    with pytest.raises(W.SweepError, match="--spec"):
        W.load_spec(p)
