"""Two-process real-time SIL: nsm_linux (built with `make ports-linux` if missing) + the plant in real time.

Wall-clock runs on a shared 2-core machine: short (3 s), generous thresholds (10 mm RMS for a gentle PD
that tracks within 2 mm in lockstep), timing faults (TICK_OVERRUN / FEEDBACK_TIMEOUT after TRACKING
was reached) accepted, and up to three attempts; if all three lose ticks to a stalled machine before
TRACKING (TICK_OVERRUN with missed ticks), the test skips with that reason. What must hold: the two processes talk over the
transport, the board enables the drives and reaches TRACKING, the arm follows the circle.
"""

from __future__ import annotations

import os
from pathlib import Path

import pytest

from host import realtime as RT
from host import scenario as S

ATTEMPTS = 3


def run_with_retries(transport: str, out: Path) -> RT.RealtimeReport:
    scn = S.load("realtime-smoke")
    rep = None
    for i in range(ATTEMPTS):
        rep = RT.run_realtime(
            scn,
            "float",
            transport,
            duration_s=3.0,
            out_dir=out / f"attempt{i}",
            rms_limit_mm=10.0,
            allow_timing_faults=True,
        )
        if rep.passed:
            break
    assert rep is not None
    m = rep.metrics
    if not rep.passed and m.get("fault_before_stop") == "TICK_OVERRUN" and (m.get("fw_missed_ticks") or 0) > 0:
        # every attempt lost 1 kHz ticks to the machine (a stalled VM), before TRACKING: not a finding
        # about the firmware; the HIL tests still drive nsm_linux over the same transport end to end
        pytest.skip(f"the machine stalled the 1 kHz process in all {ATTEMPTS} attempts (last: "
                    f"{m.get('fw_missed_ticks')} missed ticks, wake-up max {m.get('fw_jitter_max_us')} us)")
    return rep


def test_realtime_over_slcan_pty_reaches_tracking_with_bounded_error(nsm_linux: Path, tmp_path: Path) -> None:
    rep = run_with_retries("slcan-pty", tmp_path)
    assert rep.passed, RT.format_report(rep)
    m = rep.metrics
    assert m["reached_tracking"]
    assert m["rms_window_mm"] is not None and m["rms_window_mm"] <= 10.0
    assert m["board_status_frames"] >= 100  # about 300 in 3 s; frames flowed both ways
    assert rep.stats.get("latency_us", {}).get("count", 0) > 2000
    assert m["fw_jitter_p999_us"] is not None
    assert (rep.out_dir / "trace.log").stat().st_size > 10_000
    assert (rep.out_dir / "nsm_linux-stats.json").exists()


def test_realtime_over_vcan(nsm_linux: Path, tmp_path: Path) -> None:
    ok, why = RT.vcan_available()
    if not ok:
        if os.environ.get("NSM_REQUIRE_VCAN"):  # `make test-vcan` (the GitHub Actions vcan job)
            pytest.fail(f"vcan0 required but not available: {why}")
        pytest.skip(f"vcan0 not available: {why}")
    rep = run_with_retries("vcan", tmp_path)
    assert rep.passed, RT.format_report(rep)


def test_realtime_reports_a_missing_executable(tmp_path: Path) -> None:
    with pytest.raises(RT.RealtimeError, match="make ports-host"):
        RT.run_realtime(S.load("realtime-smoke"), exe=str(tmp_path / "nsm_linux"), out_dir=tmp_path)
