"""host/results.py: the generated results page from the runs' CSV / JSON (a fake out/ tree with known rows)."""

from __future__ import annotations

import csv
import json
from pathlib import Path

import pytest

from host import results as R


def _envelope_csv(path: Path) -> None:
    path.parent.mkdir(parents=True)
    cols = ["cell", "k", "case", "firmware.preset", "variant", "outcome", "meets_targets", "rms_last_mm", "replay"]
    rows = [
        ["0", "0.1", "baseline", "envelope", "float", "tracking", "True", "0.0306", "nsm-sil run a"],
        ["1", "0.1", "baseline", "envelope", "fixed", "tracking", "True", "0.0266", "nsm-sil run b"],
        ["2", "0.1", "baseline", "tuned", "float", "fault:OSCILLATION", "False", "0.41", "nsm-sil run c"],
        ["3", "0.1", "baseline", "tuned", "fixed", "limit-cycle", "False", "1.8", "nsm-sil run d"],
        ["4", "1.9", "vertical", "envelope", "float", "chatter", "False", "0.7", "nsm-sil run e"],
    ]
    with path.open("w", newline="") as f:
        w = csv.writer(f)
        w.writerow(cols)
        w.writerows(rows)


def test_the_page_and_the_readme_block_come_from_the_runs(tmp_path: Path) -> None:
    root = tmp_path / "out"
    _envelope_csv(root / "sweeps" / "envelope" / "sweep.csv")
    (root / "sweeps" / "montecarlo").mkdir(parents=True)
    (root / "sweeps" / "montecarlo" / "summary.json").write_text(json.dumps({
        "cells": 200, "outcomes": {"tracking": 190, "fault:TORQUE_SATURATION": 10}, "meets_targets": 185,
        "limit_cycles": 0, "faults": 10, "complete": True,
        "worst": [{"outcome": "fault:TORQUE_SATURATION", "rms_last_mm": None, "replay": "nsm-sil run x"}]}))
    readme = tmp_path / "README.md"
    readme.write_text(f"# t\nbefore\n{R.BEGIN}\nold figures\n{R.END}\nafter\n")
    page = tmp_path / "results.md"
    assert R.main(["--root", str(root), "--out", str(page), "--readme", str(readme)]) == 0
    text = page.read_text()
    assert "| 0.1 | baseline | **0.031 mm** | **0.027 mm** | FAULT OSCILLATION | 1.800 mm (limit-cycle) |" in text
    assert "| 1.9 | vertical | 0.700 mm (chatter) | - | - | - |" in text
    assert "`envelope`: 2 of 3 cells meet every target; 0 end in a fault; 0 run on" in text
    assert "`tuned`: 0 of 2 cells meet every target; 1 end in a fault; 1 run on in a limit cycle" in text
    assert "| fault:TORQUE_SATURATION | 10 | 5.0 % |" in text and "185 of 200 runs (92.5 %)" in text
    assert "Not run yet: `make sil`" in text  # a missing section names its command
    r = readme.read_text()
    assert r.startswith("# t\nbefore\n") and r.endswith("\nafter\n") and "old figures" not in r
    assert "Envelope, preset `envelope`: 2 of 3 cells meet every target" in r
    assert "Monte Carlo, envelope preset: 185 of 200 runs" in r


def test_a_missing_root_is_a_clear_error(tmp_path: Path, capsys) -> None:
    assert R.main(["--root", str(tmp_path / "nope"), "--out", str(tmp_path / "r.md"), "--readme", ""]) == 2
    assert "no such folder" in capsys.readouterr().err
    assert not (tmp_path / "r.md").exists()


def _map_csv(path: Path) -> None:
    path.parent.mkdir(parents=True)
    cols = ["cell", "firmware.law", "firmware.est_scale", "arm.payload_kg", "outcome", "meets_targets", "rms_last_mm",
            "replay"]
    rows = []
    for law in ("nsmc", "pd"):
        for k in ("0.1", "1", "1.9"):
            for m in ("0", "2"):
                if law == "nsmc":
                    o, rms = ("fault:OSCILLATION", "") if (k, m) == ("1.9", "2") else ("tracking", "0.2")
                    if (k, m) == ("0.1", "0"):
                        o, rms = "chatter", "0.41"  # under 0.5 mm, but not plain tracking: counted, marked
                else:
                    o, rms = "tracking", ("0.4" if (k, m) == ("1", "0") else "3.1")
                rows.append([len(rows), law, k, m, o, "False", rms, "nsm-sil run x"])
    with path.open("w", newline="") as f:
        w = csv.writer(f)
        w.writerow(cols)
        w.writerows(rows)


def test_the_map_and_the_speed_sections(tmp_path: Path) -> None:
    root = tmp_path / "out"
    _map_csv(root / "sweeps" / "map" / "sweep.csv")
    (root / "bench-sil").mkdir(parents=True)
    split = {"plant_s": 10.0, "bus_s": 3.0, "firmware_s": 4.0, "trace_s": 2.0, "other_s": 1.0, "wall_s": 20.0}
    (root / "bench-sil" / "bench.json").write_text(json.dumps({
        "scenario": "tuned-90-plus", "variant": "float", "duration_s": 4.0, "repeat": 5, "machine": "x86_64",
        "cores": 2, "python": "3.11.7", "load_average": 1.5, "load_average_after": 2.5, "ratio_best": 50.0,
        "ratio_median": 36.0, "cpu_ratio_best": 52.0, "cpu_ratio_median": 48.0, "target_ratio": 40.0,
        "split_us_best": split, "split_us_median": {**split, "wall_s": 27.0}}))
    readme = tmp_path / "README.md"
    readme.write_text(f"{R.BEGIN}\n{R.END}\n")
    page = tmp_path / "results.md"
    assert R.main(["--root", str(root), "--out", str(page), "--readme", str(readme)]) == 0
    text = page.read_text()
    # NSMC under 0.5 mm everywhere but its fault at (1.9, 2 kg); PD only at k = 1 without payload
    assert "| NSMC (tuned) | 0.1-1.9 | 0.1-1 | 5 of 6 (1 not plain tracking) |" in text
    assert "| 0.1 | **0.410 (chatter)** | **0.200** |" in text
    assert "| PD | 1 | none | 1 of 6 |" in text
    assert "| 1.9 | **0.200** | FAULT OSCILLATION |" in text
    assert "| simulated / wall time | 50.0x | 36.0x |" in text
    assert "| against the 40x target (wall) | 1.25 | 0.90 |" in text
    assert "| against the 40x target (CPU time) | 1.30 | 1.20 |" in text
    assert "| plant (arm + drive logic) | 10.0 | 10.0 |" in text and "| total | 20.0 | 27.0 |" in text
    assert "Sweep throughput not run yet: `make bench-sweep`" in text
    assert "under 0.5 mm in 5 of 6 cells for NSMC (tuned) (1 of them chatter or grow), 1 of 6 cells for PD" \
        in readme.read_text()


def test_the_tick_cost_section_from_the_bench_json(tmp_path: Path) -> None:
    root = tmp_path / "out"
    assert "Not run yet: `make stm32-bench-all`" in "\n".join(R.tick_cost_section(root))
    (root / "stm32-bench").mkdir(parents=True)
    (root / "stm32-bench" / "fixed-m3.json").write_text(json.dumps({
        "variant": "fixed-m3", "clock_hz": 72e6, "model": "M3 timings, F103 flash", "tracking_insns_median": 6800,
        "tracking_cycles_median": 12400.0, "worst_insns": 7100, "worst_cycles": 12900, "worst_pct": 17.92,
        "target_pct": 10.0, "met": False, "tracking_parts": {"core": 9000, "operands": 300, "refill": 900,
                                                             "flash fetch": 2000, "flash data": 200},
        "profile": [{"function": "nsm_ctrl_step", "cycles": 2460.0, "insns": 1439.0}],
        "housekeeping": {"insns_max": 800, "cycles_max": 1500, "cycles_median": 1000.0},
        "tick_total_cycles_max": 14040,
        "profile_inclusive": [{"function": "nsm_ctrl_step", "cycles_mean": 6600.0, "cycles_max": 6720}]}))
    text = "\n".join(R.tick_cost_section(root))
    assert ("| fixed-m3, 72 MHz | M3 timings, F103 flash | 6800 / 12400 | 7100 / 12900 | 17.92 % | "
            "< 10 % = 7200 cycles: **missed** | 1500; 14040 = 19.50 % |") in text
    assert "`nsm_ctrl_step` 6600 / 6720" in text
    assert "| fixed-m3 | 9000 | 300 | 900 | 2000 | 200 |" in text
    assert "`nsm_ctrl_step` 2460 (1439 insns)" in text


def _compare_row(variant: str, dtau: float, tick: int | None, first: int | None, rms_pil: float) -> dict[str, object]:
    same = dtau == 0.0
    return {"variant": variant, "scenario": "tuned-90-minus", "duration_s": 6.0, "ticks": 6000, "torque_frames": 11996,
            "torque_frames_pil": 11996, "identical_frames": 11996 if same else 5000, "first_diff_tick": first,
            "max_dtau_Nm": dtau, "max_dtau_tick": tick, "max_dtau_rel": 2e-7 if dtau else 0.0, "rms_sil_mm": 0.4434,
            "rms_pil_mm": rms_pil, "rms_rel_diff": abs(rms_pil - 0.4434) / 0.4434, "max_derr_mm": 0.0,
            "final_sil": "TRACKING/NONE", "final_pil": "TRACKING/NONE", "pil_status_lag_ticks": 0, "wall_sil_s": 3.0,
            "wall_pil_s": 80.0, "notes": [], "bit_identical": same,
            "config": ["version: protocol 1 firmware 0.14 fixed", "stop: accepted", "defaults: accepted",
                       "set preset = 2", "set est_scale = 0.1", "set approach_s = 0.5 -> 0.5", "start: accepted"]}


def test_the_readme_shows_sil_vs_pil_and_the_cycle_estimate_from_the_runs(tmp_path: Path) -> None:
    """The README's PIL block: the comparison table, the largest torque difference with its cause, the
    configuration, and the cycle estimate with its model, all from the runs' JSON (what the page shows)."""
    root = tmp_path / "out"
    (root / "pil").mkdir(parents=True)
    (root / "pil" / "compare.json").write_text(json.dumps({
        "command": "python -m host.pil compare tuned-90-minus --variant both --duration 6", "qemu": "7.2.22",
        "rows": [_compare_row("float", 3.1e-6, 4321, 4000, 0.4436), _compare_row("fixed", 0.0, None, None, 0.4434)]}))
    (root / "stm32-bench").mkdir(parents=True)
    (root / "stm32-bench" / "float.json").write_text(json.dumps({
        "variant": "float", "clock_hz": 168e6, "model": "M4 timings, F405 flash, ART", "tracking_insns_median": 2900,
        "tracking_cycles_median": 5600.0, "worst_insns": 3300, "worst_cycles": 6500, "worst_pct": 3.87,
        "target_pct": 2.0, "met": False, "tracking_parts": {}, "profile": []}))
    out = {"code": "ESTOP", "detect_ms": 1.0, "zero_ms": 1.0, "applied_off_ms": 21.0,
           "drives_end": [["IDLE", "ESTOP_REQUESTED"]] * 2, "max_tau_after_detect_Nm": 0.0, "states": ["FAULT"]}
    image = {"status_tick_max_us": 7.0, "status_overruns": 0, "log_overruns": 0, "log_tick_max_us": 7,
             "log_rx_drop": 0, "flood_frames_per_tick": 7, "flood_link_bytes_per_tick": 154}
    (root / "pil" / "faults.json").write_text(json.dumps({
        "command": "python -m host.pil faults --cases flood-after-estop --variant fixed", "clear": True,
        "rows": [{"case": "flood-after-estop", "variant": "fixed", "expect": "ESTOP", "sil": out,
                  "pil": out | {"image": image}, "same": True},
                 {"case": "estop", "variant": "fixed", "expect": "ESTOP", "sil": out,
                  "pil": out | {"code": "NONE", "image": image}, "same": False}]}))
    readme = tmp_path / "README.md"
    readme.write_text(f"# t\n{R.BEGIN}\n{R.END}\nmid\n{R.PIL_BEGIN}\nold pil\n{R.PIL_END}\nafter\n")
    assert R.main(["--root", str(root), "--out", str(tmp_path / "results.md"), "--readme", str(readme)]) == 0
    r = readme.read_text()
    block = r[r.index(R.PIL_BEGIN):r.index(R.PIL_END)]
    # the fault run on the image: one line per case, the one that differs said so
    assert "1 of 2 with the SIL's outcome" in block
    assert "| flood-after-estop | fixed | ESTOP | ESTOP, 1, 1, 21 / ESTOP, 1, 1, 21 | 7, 0 | yes |" in block
    assert "| estop | fixed | ESTOP | ESTOP, 1, 1, 21 / NONE, 1, 1, 21 | 7, 0 | NO |" in block
    assert "old pil" not in block and r.endswith(f"{R.PIL_END}\nafter\n") and "\nmid\n" in r
    assert "| fixed | tuned-90-minus, 6 | 11996 / 11996 | yes | - | 0 | 0.4434 / 0.4434 | 0.000% |" in block
    assert "| float | tuned-90-minus, 6 | 11996 / 11996 | no (5000 equal) | 4000 | 3.1e-06 (t 4321, 2e-07) |" in block
    assert "float: largest |dtau| 3.1e-06 N m at tick 4321" in block and "libm" in block
    assert "fixed: every torque frame bit-identical" in block
    assert "3 parameters: preset = 2, est_scale = 0.1, approach_s = 0.5, start" in block
    assert ("| float, 168 MHz | M4 timings, F405 flash, ART | 2900 / 5600 | 3300 / 6500 | 3.87 % | "
            "< 2 % = 3360 cycles: **missed** |") in block
    page = (tmp_path / "results.md").read_text()
    assert "float: largest |dtau| 3.1e-06 N m at tick 4321" in page  # the same figures on the page


def test_the_big_trace_section_lists_this_tree_and_before(tmp_path: Path) -> None:
    root = tmp_path / "out"
    (root / "bench").mkdir(parents=True)
    trace = {"bytes": 201_000_000, "frames": 5_600_000, "seconds": 1170.0, "seed": "s", "copies": 195}
    for name, label, wall in (("trace-tools.json", "this tree", 40.0), ("trace-tools-before.json", "before", 197.0)):
        (root / "bench" / name).write_text(json.dumps({
            "label": label, "trace": trace, "machine": "x86_64, 2 cores", "load_avg_1min": 1.5, "date": "d",
            "results": {"analyze": {"wall_s": wall, "cpu_s": wall / 2, "max_rss_mb": 400.0},
                        "plot": {"wall_s": wall + 1, "max_rss_mb": None}}}))
    page = tmp_path / "results.md"
    assert R.main(["--root", str(root), "--out", str(page), "--readme", ""]) == 0
    text = page.read_text()
    assert "on a 201 MB candump trace (5,600,000 frames" in text
    assert "| this tree | nsm-analyze | 40.0 s | 20.0 s | 400 MB |" in text
    assert "| before | nsm-plot | 198.0 s | - | - |" in text
    assert text.index("| this tree |") < text.index("| before |")


def test_figures_are_kept_verbatim_and_a_failed_or_missing_one_says_so(tmp_path: Path) -> None:
    from host import figures as F

    root = tmp_path / "out"
    fig_dir = root / "figures"
    fig_dir.mkdir(parents=True)
    ok, bad = F.FIGURES[0], F.FIGURES[1]
    for fig, rc, text in ((ok, 0, "k=0.100 rms>1s=0.4151mm\n"), (bad, 2, "make: *** [tune] Error 2\n")):
        (fig_dir / f"{fig.name}.txt").write_text(text)
        (fig_dir / f"{fig.name}.json").write_text(json.dumps({
            "command": " ".join(fig.argv), "exit_code": rc, "seconds": 1.0, "load_before": 1.5,
            "load_after": 2.0, "commit": "abc1234", "date": "2026-12-20 03:00 UTC"}))
    lines = R.figures_section(root)
    text = "\n".join(lines)
    assert "k=0.100 rms>1s=0.4151mm" in text and "exit 0, 1 s, load 1.5 -> 2, commit abc1234" in text
    assert "**FAILED, exit 2**" in text and "make: *** [tune] Error 2" in text
    missing = F.FIGURES[2]
    assert f"Not measured yet: `python -m host.figures --only {missing.name}`." in text
    assert text.count("### ") == len(F.FIGURES)


def test_figures_runs_a_command_drops_build_lines_and_records_its_exit(tmp_path: Path, monkeypatch) -> None:
    from host import figures as F

    script = ("print('  CC      build/x.o'); print('\\x1b[1mfigure\\x1b[0m 42 us'); "
              f"print('outputs in {F.REPO}/out/x/'); raise SystemExit(3)")
    fig = F.Figure("probe", "A probe", ("python3", "-c", script), "a test figure")
    assert F.run_figure(fig, tmp_path) == 3
    assert (tmp_path / "probe.txt").read_text() == "figure 42 us\noutputs in out/x/\n"  # no machine path
    meta = json.loads((tmp_path / "probe.json").read_text())
    assert meta["exit_code"] == 3 and meta["command"].startswith("python3 -c") and meta["seconds"] >= 0


def test_figures_refuses_an_unknown_name(capsys) -> None:
    import pytest

    from host import figures as F

    with pytest.raises(SystemExit) as e:
        F.main(["--only", "tune-ideal,nope", "--list"])
    assert e.value.code == 2
    err = capsys.readouterr().err
    assert "unknown figure nope" in err and "tune-ideal" in err and len(err.strip().splitlines()) <= 2


def test_the_readme_block_carries_the_envelope_table() -> None:
    table = ["| k | case | envelope float |", "|---|---|---|", "| 0.1 | baseline | **0.031 mm** |"]
    block = R.readme_block({}, {}, None, None, table)
    assert block[0] == R.BEGIN and block[-1] == R.END
    i = block.index(table[0])
    assert block[i:i + 3] == table and "The envelope, every cell" in block[i - 2]
    assert R.readme_block({}, {}, None, None, None).count(table[0]) == 0


@pytest.mark.parametrize("autogroup", [True, False, None])
def test_the_throughput_on_a_busy_machine_says_why_its_ratio_says_little(tmp_path: Path,
                                                                        autogroup: bool | None) -> None:
    root = tmp_path / "out"
    (root / "bench-sil").mkdir(parents=True)
    (root / "bench-sil" / "throughput.json").write_text(json.dumps({
        "scenario": "tuned-90-plus", "cells": 8, "duration_s": 4.0, "repeat": 3, "cores": 2, "load_average": 10.7,
        "load_average_after": 11.6, "autogroup": autogroup, "target_scaling": 1.8, "scaling_best": 0.93,
        "scaling_median": 0.78, "cells_per_min": {"1": {"best": 67.4, "median": 66.7}, "2": {"best": 62.9,
                                                                                             "median": 52.0}}}))
    text = "\n".join(R.speed_section(root))
    assert "0.93x (best) / 0.78x (median) more cells per minute on 2 cores (target 1.8x)" in text
    assert ("autogroup" in text) == bool(autogroup) and "rerun `make bench-sweep` on a quiet machine" in text
