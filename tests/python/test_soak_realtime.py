"""host/soak_realtime.py (the real-time soak, `make soak-realtime`): its error-over-time windows and their check,
the argument errors, and its figures on the results page. The soak itself runs minutes in real time: not here."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from host import metrics as M
from host import results as R
from host import soak_realtime as SR


def _two_clocks() -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """A soak's two clocks: board time B (its ticks; its path and its Board_Telemetry every 10 ms run on them)
    and plant time t. At t = 5 s the board misses 50 ms of ticks (B stops while t runs on); at B = 7 s the plant
    stalls 80 ms and resyncs (t stops while B runs on: the frames of those 80 ms arrive at one plant time); the
    frame of B = 6.00 s is lost. The plant's end point is 3 mm off the board's path in x throughout; the
    controller sees the same 3 mm. Tracking from t = 1 s (path start at B = 0.6 s).
    Returns plant t_s (1 kHz), x_true_m, tracking, and the received frames' t_s, err_m, B_s."""
    path = M.PAPER_CIRCLE
    b = np.arange(0, 1001) * 0.01  # board time of each frame sent
    t_of_b = np.where(b < 5.0, b, np.where(b < 7.0, b + 0.05, np.where(b < 7.08, 7.05, b - 0.03)))
    t = np.arange(0, 10_000) * 0.001
    b_of_t = np.where(t < 5.0, t, np.where(t < 5.05, 5.0, np.where(t < 7.05, t - 0.05, t + 0.03)))
    off = np.array([3e-3, 0.0])
    x_true = path.eval(b_of_t - 0.6)[0] + off
    keep = np.abs(b - 6.0) > 1e-9
    tm_t, tm_b = t_of_b[keep], b[keep]
    err = np.tile(off, (tm_t.size, 1))
    return t, x_true, t >= 1.0, tm_t, err, tm_b


def test_the_boards_clock_is_its_frames_count_with_the_lost_frames_found_on_the_path() -> None:
    t, x_true, _, tm_t, err, tm_b = _two_clocks()
    x_tm = np.column_stack([np.interp(tm_t, t, x_true[:, j]) for j in range(2)])
    tr = tm_t >= 1.0
    board, lost = SR.board_clock(err, x_tm, tr, 0.01)
    assert board[0] == 0.0 and np.all(lost[tm_b < 6.0] == 0) and np.all(lost[tm_b > 6.0] == 1)
    np.testing.assert_allclose(board, tm_b, atol=1e-9)  # neither clock slip moves it, the lost frame is found
    # the first 0.3 s of tracking 8 mm off (the reaching transient): it sets neither the reference nor the count
    err2 = err.copy()
    err2[(tm_t >= 1.0) & (tm_t < 1.3)] += [0.0, 8e-3]
    board2, lost2 = SR.board_clock(err2, x_tm, tr, 0.01)
    after = tm_t >= 1.6
    np.testing.assert_allclose(board2[after], tm_b[after], atol=1e-9)
    assert lost2.min() >= 0


def test_error_windows_follow_both_clock_slips_and_count_only_tracked_samples() -> None:
    """Per window the true error is the 3 mm (one start fitted on plant time would be off by the 50 ms of
    path the board fell behind, about 12 mm, and by the 80 ms of the resync after it); the lag of the board's
    clock behind the plant's and the lost frame are reported; untracked samples count for nothing."""
    t, x_true, tracking, tm_t, err, _ = _two_clocks()
    w, summ = SR.error_windows(t, x_true, tracking, tm_t, err, 0.01, 1.0, 10.0)
    assert [(x["t0_s"], x["t1_s"]) for x in w] == [(float(k), float(k + 1)) for k in range(10)]
    assert w[0]["tracked"] == 0.0 and w[0]["rms_mm"] is None and w[0]["clock_lag_ms"] is None
    for k in (1, 2, 3, 4, 5, 6, 8, 9):
        assert w[k]["tracked"] == 1.0
        assert w[k]["rms_mm"] == pytest.approx(3.0, abs=0.05) and w[k]["max_mm"] == pytest.approx(3.0, abs=0.1)
        assert w[k]["fw_rms_mm"] == pytest.approx(3.0)
    # the 80 ms stall: its frames all arrive at the plant's one instant, up to 80 ms of path (20 mm) off
    assert 15.0 < w[7]["max_mm"] < 25.0 and w[7]["rms_mm"] < 8.0
    assert [w[k]["clock_lag_ms"] for k in (1, 4, 5, 6, 9)] == pytest.approx([0, 0, 50, 50, -30], abs=0.5)
    assert [w[k]["lost_frames"] for k in (1, 5, 6, 9)] == [0, 0, 1, 1]
    assert summ["lost_frames"] == 1 and summ["clock_lag_ms"] == pytest.approx(-30.0, abs=0.5)
    assert summ["fw_rms_mm"] == pytest.approx(3.0)
    # the plant 2 mm further off in y than the controller sees: the true error shows it, the controller's not
    x_off = x_true + np.array([0.0, 2e-3])
    w, summ = SR.error_windows(t, x_off, tracking, tm_t, err, 0.01, 1.0, 10.0)
    assert w[3]["rms_mm"] == pytest.approx(np.hypot(3.0, 2.0), abs=0.6) and w[3]["fw_rms_mm"] == pytest.approx(3.0)
    short = SR.error_windows(t, x_true, tracking, tm_t, err, 0.01, 4.0, 10.0)[0]
    assert short[-1]["t0_s"] == 8.0 and short[-1]["t1_s"] == 10.0


def test_the_window_check_needs_every_window_tracked_and_within_the_limit() -> None:
    def win(t0: float, rms: float | None, tracked: float = 1.0) -> dict[str, object]:
        return {"t0_s": t0, "t1_s": t0 + 30.0, "tracked": tracked, "rms_mm": rms, "max_mm": rms}

    good = [win(0.0, None, 0.5), win(30.0, 2.0), win(60.0, 3.0)]
    c = SR.window_check(good, 5.0, 30.0)
    assert c["ok"] and c["value"] == 3.0
    assert not SR.window_check([*good, win(90.0, 6.0)], 5.0, 30.0)["ok"]  # the error grew
    assert not SR.window_check([*good, win(90.0, 2.0, 0.4)], 5.0, 30.0)["ok"]  # tracking stopped (a fault)
    assert not SR.window_check([*good, win(90.0, None, 0.0)], 5.0, 30.0)["ok"]
    assert not SR.window_check([win(0.0, None, 0.0)], 5.0, 30.0)["ok"]  # nothing judged: no pass


def test_the_lost_frames_must_be_within_what_the_board_did_not_send() -> None:
    st = {"transport_stats": {"tx_dropped": 3}, "app": {"tx_deferred": 1}}
    assert SR.lost_frames_check(0, st)["ok"] and SR.lost_frames_check(4, st)["ok"]
    assert not SR.lost_frames_check(5, st)["ok"]  # more than the board lost: a measurement error taken for frames
    assert not SR.lost_frames_check(-1, st)["ok"] and not SR.lost_frames_check(None, st)["ok"]
    assert not SR.lost_frames_check(2, st, -3)["ok"]  # below 0 on the way: the same


@pytest.mark.parametrize("args, msg", [
    (["--duration", "nan"], "--duration"),
    (["--duration", "0.5"], "--duration"),
    (["--load", "-1"], "--load"),
    (["--load", "65"], "--load"),
    (["--duration", "60", "--window", "120"], "--window"),
    (["--overruns-tolerated", "-3"], "--overruns-tolerated"),
    (["--overruns-tolerated", "99999999999999999999"], "--overruns-tolerated"),
    (["--min-tracked", "inf"], "--min-tracked"),
    (["--duration", "60", "--min-tracked", "61"], "--min-tracked"),
    (["--rms-limit", "0"], "--rms-limit"),
    (["--out", ""], "--out"),
    (["--out", "/etc/hostname"], "--out"),
    (["--out", "/proc/nsm-no-such"], "--out"),
    (["--exe", "/etc/hostname"], "--exe"),
    (["--exe", "/bin"], "--exe"),
    (["--scenario", "no-such-scenario"], "no-such-scenario"),
])
def test_bad_arguments_are_one_line_errors_before_any_run(args: list[str], msg: str,
                                                          capsys: pytest.CaptureFixture[str]) -> None:
    try:
        rc = SR.main(args)
    except SystemExit as e:
        rc = e.code  # type: ignore[assignment]
    assert rc == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("soak_realtime: error: ") and msg in err[0], err


@pytest.mark.parametrize("args, msg", [
    (["--seconds", "nan"], "--seconds"),
    (["--seconds", "0.1"], "--seconds"),
    (["--exe", "/etc/hostname"], "--exe"),
    (["--exe", "/nonexistent/nsm_linux"], "--exe"),
    (["--out", "/tmp"], "--out"),
    (["--out", "/proc/nsm-no-such/flood.json"], "--out"),
])
def test_bad_flood_arguments_are_one_line_errors_before_any_run(args: list[str], msg: str,
                                                                capsys: pytest.CaptureFixture[str]) -> None:
    from host import bench_flood as BF

    try:
        rc = BF.main(args)
    except SystemExit as e:
        rc = e.code  # type: ignore[assignment]
    assert rc == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("bench_flood: error: ") and msg in err[0], err


def test_the_soak_and_the_flood_figures_are_on_the_results_page(tmp_path: Path) -> None:
    root = tmp_path / "out"
    (root / "soak-realtime").mkdir(parents=True)
    doc = {
        "date_utc": "2026-12-20 00:00 UTC", "duration_s": 600.0, "load_processes": 2, "overruns_tolerated": 0,
        "scenario": "realtime-smoke", "variant": "float", "window_s": 30.0, "machine": "m", "passed": True,
        "fw": {"jitter_us": {"p50": 9.0, "p99": 31.0, "p99_9": 140.0, "max": 870.5}, "missed_ticks": 0,
               "wakeups": 630000, "work_max_us": 21.5},
        "transport": "slcan-pty", "loadavg": {"start_1min": 9.25, "end_1min": 12.5, "end_15min": 10.0},
        "plant": {"late_ticks": 12, "resyncs": 2, "skipped_ticks": 61, "p99_lateness_us": 412.0,
                  "max_lateness_us": 19000.0, "gc_off": True, "io": {"tx_overflow": 7, "tx_backlog_max_bytes": 65530},
                  "stalls": {"stalls": 3, "worst_ms": 250.4, "loop_cpu_share": 0.2312, "kept": [
                      {"wall_ms": 250.4, "blocked_ms": 240.0, "stack": ["a.py:1 f", "serialposix.py:640 write"]},
                      {"wall_ms": 30.0, "blocked_ms": 20.0, "stack": ["serialposix.py:640 write"]},
                      {"wall_ms": 21.6, "blocked_ms": 2.0, "stack": ["serialposix.py:565 read"]}]}},
        "clock": {"rms_mm": 1.75, "fw_rms_mm": 1.625, "clock_lag_ms": -20.0, "lost_frames": 1, "fw_tx_dropped": 3,
                  "fw_tx_deferred": 1},
        "tracking": {"tracked_s": 599.4, "tracked_needed_s": 599.3, "fault_before_stop": "NONE"},
        "checks": [{"name": "every_window_tracked_rms_mm", "value": 1.234, "ok": True}],
        "windows": [{"t0_s": 0.0, "t1_s": 30.0, "tracked": 0.98, "rms_mm": 1.5, "max_mm": 4.25, "fw_rms_mm": 1.25,
                     "clock_lag_ms": 12.0, "lost_frames": 0}],
    }
    (root / "soak-realtime" / "soak.json").write_text(json.dumps(doc))
    (root / "bench-flood").mkdir()
    (root / "bench-flood" / "flood.json").write_text(json.dumps({
        "seconds": 5, "date_utc": "d", "machine": "m",
        "runs": {"quiet host": {"poll max us": 1.5, "overflow (lost)": 0},
                 "flooding host": {"poll max us": 2.25, "overflow (lost)": 1234567}}}))
    page = tmp_path / "results.md"
    assert R.main(["--root", str(root), "--out", str(page), "--readme", ""]) == 0
    text = page.read_text()
    # blocked share: (240 + 20 + 2) / (250.4 + 30 + 21.6) of the kept stalls; the commonest call
    assert ("| slcan-pty | 2026-12-20 00:00 UTC | 600 | 2 / 9.2 -> 12.5 | 9.0 / 31.0 / 140.0 / 870.5 | "
            "0 of 630,000 (0) | 21.5 us | 12 / 2 | 3 (250 ms; 87%; `serialposix.py:640`) | 0.23 | 7 (65,530 B) | "
            "599.4 s of 599.3 s | NONE | 1.234 mm | PASS |") in text
    assert "| 0 - 30 s | 98% | 1.500 mm | 4.25 mm | 1.250 mm | 12 ms | 0 |" in text
    assert ("Whole run: true RMS 1.750 mm, controller's 1.625 mm; drift: the board's clock ended -20 ms behind the "
            "plant's (0 missed ticks, 61 ticks the plant skipped in 2 resyncs); telemetry frames lost 1 (board tx "
            "dropped 3, deferred 1); plant lateness p99 412 us, max 19,000 us; Python's garbage collector off "
            "during the loop.") in text
    assert "| poll max us | 1.5 | 2.2 |" in text and "| overflow (lost) | 0 | 1,234,567 |" in text
