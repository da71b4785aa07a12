"""The main job, ``host.sil compare`` (``make sil``), on a small subset of short scenarios: the table,
the output folders and the exit status; and host.progress.Progress, its progress lines."""

from __future__ import annotations

import io
import json
import subprocess
import sys
from pathlib import Path

import pytest

from host import progress as PR
from host import sil

REPO = Path(__file__).resolve().parents[2]
PAIR = "tuned-90-plus-ideal,tuned-0-pd"  # one with an RMS threshold, one comparison only
SHORT = ["--set", "run.duration_s=2.5"]  # 1.8 s of tracking, 0.8 s in the metric window
FILES = ("trace.log", "metrics.json", "errors.png", "path.png", "torques.png", "sx.png")


def table_rows(out: str) -> dict[str, list[str]]:
    """The compare table: scenario name -> its columns (split on 2+ spaces)."""
    import re

    lines = out.splitlines()
    k = next(i for i, x in enumerate(lines) if x.startswith("controller "))
    assert set(lines[k + 1]) == {"-"}
    rows = {}
    for x in lines[k + 2 :]:
        if not x or x.startswith("TV/TVmin"):
            break
        cols = re.split(r"\s{2,}", x.strip())
        rows[cols[1]] = cols
    return rows


@pytest.mark.usefixtures("sil_libraries")
def test_compare_prints_the_table_writes_every_folder_and_passes(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    rc = sil.main(["compare", "--scenarios", PAIR, *SHORT, "--out", str(tmp_path)])
    cap = capsys.readouterr()
    assert rc == 0, cap.out + cap.err
    out = cap.out
    assert out.splitlines()[0] == "compare: tuned-90-plus-ideal, tuned-0-pd"
    hdr = out.splitlines()[1].split()
    assert hdr[:4] == ["controller", "scenario", "var", "est"] and hdr[-1] == "pass"
    rows = table_rows(out)
    assert list(rows) == ["tuned-90-plus-ideal", "tuned-0-pd"]
    ideal, pd = rows["tuned-90-plus-ideal"], rows["tuned-0-pd"]
    assert ideal[0] == "NSMC tuned" and ideal[2:4] == ["float", "1.9"] and ideal[-1] == "yes"
    assert pd[0] == "PD tuned" and pd[2:4] == ["float", "1"] and pd[-1] == "yes"
    assert float(ideal[4]) < 0.5 < float(pd[4])  # RMS t >= 1 s, mm
    # one folder per scenario with the trace, the metrics and the plots, listed at the end
    for name in ("tuned-90-plus-ideal", "tuned-0-pd"):
        d = tmp_path / name
        for f in FILES:
            assert (d / f).stat().st_size > 0, (name, f)
        assert f"  {d}/" in out
        doc = json.loads((d / "metrics.json").read_text())
        assert doc["scenario"]["name"] == name and doc["duration_s"] == 2.5 and doc["passed"]
        assert doc["metrics"]["rms_window_mm"] == pytest.approx(float(rows[name][4]), rel=2e-3)
    assert out.rstrip().splitlines()[-1] == "PASS"
    # per-run lines on stderr
    assert "tuned-90-plus-ideal (float): TRACKING" in cap.err and "tuned-0-pd (float): TRACKING" in cap.err


@pytest.mark.usefixtures("sil_libraries")
def test_compare_exit_status_is_1_when_a_threshold_fails(tmp_path: Path) -> None:
    r = subprocess.run(
        [sys.executable, "-m", "host.sil", "compare", "--scenarios", PAIR, *SHORT,
         "--set", "thresholds.rms_window_mm=0.001", "--no-plots", "--out", str(tmp_path)],
        cwd=REPO,
        capture_output=True,
        text=True,
        timeout=120,
        check=False,
    )
    assert r.returncode == 1, r.stdout + r.stderr
    rows = table_rows(r.stdout)
    assert rows["tuned-90-plus-ideal"][-1] == "NO" and rows["tuned-0-pd"][-1] == "NO"
    assert r.stdout.rstrip().splitlines()[-1].startswith("FAIL: some scenario missed its thresholds")
    assert "(trace.log, metrics.json):" in r.stdout  # --no-plots
    d = tmp_path / "tuned-90-plus-ideal"
    assert (d / "trace.log").exists() and not (d / "errors.png").exists()
    assert not json.loads((d / "metrics.json").read_text())["passed"]


def test_compare_usage_errors_exit_2_before_any_run(capsys: pytest.CaptureFixture[str]) -> None:
    assert sil.main(["compare", "paper", "--scenarios", "tuned-0"]) == 2
    assert "not both" in capsys.readouterr().err
    assert sil.main(["compare", "--scenarios", "tuned-0,no-such-scenario"]) == 2
    err = capsys.readouterr().err
    assert "unknown scenario 'no-such-scenario'" in err and "tuned-0 (float)" not in err
    with pytest.raises(SystemExit):
        sil.main(["compare", "nosuchset"])
    assert "invalid choice: 'nosuchset'" in capsys.readouterr().err


# ------------------------------------------------------------------ host.progress


class Clock:
    def __init__(self) -> None:
        self.t = 100.0

    def __call__(self) -> float:
        return self.t


class Tty(io.StringIO):
    def isatty(self) -> bool:
        return True


@pytest.fixture
def clock(monkeypatch: pytest.MonkeyPatch) -> Clock:
    c = Clock()
    monkeypatch.setattr(PR.time, "monotonic", c)
    return c


def test_progress_is_silent_for_short_runs(clock: Clock) -> None:
    s = io.StringIO()
    p = PR.Progress("run", stream=s, delay_s=2.0)
    clock.t += 1.0
    p(0.5, 6.0)
    clock.t += 0.5
    p(6.0, 6.0)  # finished before anything was shown: no line at all
    assert s.getvalue() == ""


def test_progress_lines_when_not_a_terminal(clock: Clock) -> None:
    s = io.StringIO()
    p = PR.Progress("tuned-90-minus (float)", stream=s, delay_s=2.0, every_s=5.0)
    clock.t += 3.0
    p(1.5, 6.0)
    clock.t += 1.0
    p(2.0, 6.0)  # within every_s of the last line: nothing
    clock.t += 5.0
    p(4.5, 6.0)
    clock.t += 0.5
    p(6.0, 6.0)  # the end is always shown once something was
    assert s.getvalue().splitlines() == [
        "tuned-90-minus (float): 1.5/6.0 s simulated (25%, 0.5x)",
        "tuned-90-minus (float): 4.5/6.0 s simulated (75%, 0.5x)",
        "tuned-90-minus (float): 6.0/6.0 s simulated (100%, 0.6x)",
    ]


def test_progress_bar_on_a_terminal(clock: Clock) -> None:
    s = Tty()
    p = PR.Progress("run", stream=s, delay_s=0.0)
    assert p.tty
    clock.t += 2.0
    p(3.0, 6.0)
    clock.t += 2.0
    p(6.0, 6.0)
    text = s.getvalue()
    first, last = text.split("\r")[1:]
    assert first == f"run [{'#' * 15}{'-' * 15}]  50.0% 3.0/6.0 s (1.5x, 2 s left) "
    assert last == f"run [{'#' * 30}] 100.0% 6.0/6.0 s (1.5x, 0 s left) \n"
