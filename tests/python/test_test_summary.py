"""scripts/test_summary.py: the `Tests: N passed, M failed` line of `make test`.

A Unity module that did not build (no result file) and a missing pytest.xml
must count as failures; results present are counted from Unity's and JUnit's
own totals.
"""

from __future__ import annotations

import importlib.util
import subprocess
import sys
from pathlib import Path

import pytest

REPO_ROOT = Path(__file__).resolve().parents[2]
SCRIPT = REPO_ROOT / "scripts" / "test_summary.py"

_spec = importlib.util.spec_from_file_location("test_summary_script", SCRIPT)
assert _spec is not None and _spec.loader is not None
ts = importlib.util.module_from_spec(_spec)
_spec.loader.exec_module(ts)

JUNIT = """<?xml version="1.0" encoding="utf-8"?>
<testsuites><testsuite name="pytest" errors="{e}" failures="{f}" skipped="{s}" tests="{n}"></testsuite></testsuites>
"""


def unity_text(n: int, failures: int = 0, ignored: int = 0) -> str:
    return f"x.c:1:t:PASS\n\n-----------------------\n{n} Tests {failures} Failures {ignored} Ignored \nOK\n"


@pytest.fixture
def layout(tmp_path: Path) -> tuple[Path, Path]:
    """A results dir and a Unity test dir with two modules; every expected result present, all passing."""
    unity = tmp_path / "unity"
    unity.mkdir()
    for m in ("test_a", "test_b"):
        (unity / f"{m}.c").write_text("/* test module */\n")
    (unity / "helper.c").write_text("/* not a test module */\n")
    res = tmp_path / "results"
    res.mkdir()
    for v in ("float", "fixed"):
        (res / f"unity-host-{v}-test_a.txt").write_text(unity_text(3))
        (res / f"unity-host-{v}-test_b.txt").write_text(unity_text(2))
    (res / "pytest.xml").write_text(JUNIT.format(n=10, f=0, e=0, s=1))
    (res / "gates.txt").write_text("PASS cross\nPASS analyse\n")
    return res, unity


def run(res: Path, unity: Path) -> tuple[int, int, int, list[str]]:
    return ts.summarise(res, ts.expected_unity_results(unity, ["float", "fixed"]))


def test_expected_results_are_every_module_in_both_variants(layout: tuple[Path, Path]) -> None:
    _, unity = layout
    assert ts.expected_unity_results(unity, ["float", "fixed"]) == [
        "unity-host-float-test_a.txt", "unity-host-float-test_b.txt",
        "unity-host-fixed-test_a.txt", "unity-host-fixed-test_b.txt",
    ]


def test_the_repository_modules_are_expected() -> None:
    names = ts.expected_unity_results(REPO_ROOT / "tests" / "unity", ["float", "fixed"])
    modules = sorted(REPO_ROOT.joinpath("tests", "unity").glob("test_*.c"))
    assert len(modules) >= 5
    assert len(names) == 2 * len(modules)
    assert "unity-host-fixed-test_ctrl.txt" in names and "unity-host-float-test_kin.txt" in names


def test_all_present_and_passing(layout: tuple[Path, Path]) -> None:
    res, unity = layout
    passed, failed, skipped, msgs = run(res, unity)
    assert (passed, failed, skipped) == (2 * (3 + 2) + 9 + 2, 0, 1)
    assert msgs == []


def test_missing_unity_module_counts_as_failure(layout: tuple[Path, Path]) -> None:
    res, unity = layout
    (res / "unity-host-fixed-test_b.txt").unlink()  # e.g. test_b did not compile in the fixed build
    passed, failed, _, msgs = run(res, unity)
    assert failed == 1
    assert passed == 3 + 2 + 3 + 9 + 2
    assert any("unity-host-fixed-test_b.txt missing" in m for m in msgs)


def test_no_unity_result_at_all_counts_every_module(layout: tuple[Path, Path]) -> None:
    res, unity = layout
    for f in res.glob("unity-*.txt"):
        f.unlink()
    _, failed, _, _ = run(res, unity)
    assert failed == 4


def test_missing_pytest_xml_counts_as_failure(layout: tuple[Path, Path]) -> None:
    res, unity = layout
    (res / "pytest.xml").unlink()
    _, failed, _, msgs = run(res, unity)
    assert failed == 1
    assert any("pytest.xml missing" in m for m in msgs)


def test_unreadable_pytest_xml_counts_as_failure(layout: tuple[Path, Path]) -> None:
    res, unity = layout
    (res / "pytest.xml").write_text("<testsuites><testsuite")  # pytest killed while writing
    _, failed, _, _ = run(res, unity)
    assert failed == 1


def test_crashed_unity_binary_and_failures_are_counted(layout: tuple[Path, Path]) -> None:
    res, unity = layout
    (res / "unity-host-float-test_a.txt").write_text("x.c:1:t:PASS\nSegmentation fault\n")
    (res / "unity-host-fixed-test_a.txt").write_text(unity_text(3, failures=2))
    (res / "pytest.xml").write_text(JUNIT.format(n=10, f=1, e=1, s=0))
    (res / "gates.txt").write_text("PASS cross\nFAIL analyse\n")
    passed, failed, _, msgs = run(res, unity)
    assert failed == 1 + 2 + 2 + 1
    assert passed == 2 + 1 + 2 + 8 + 1
    assert any("no Unity summary" in m for m in msgs) and any("gate failed: analyse" in m for m in msgs)


def test_command_line_prints_the_summary_line_and_exit_status(layout: tuple[Path, Path]) -> None:
    res, unity = layout
    cmd = [sys.executable, str(SCRIPT), str(res), "--unity-tests", str(unity), "--variants", "float fixed"]
    ok = subprocess.run(cmd, capture_output=True, text=True, check=False)
    assert ok.returncode == 0, ok.stdout + ok.stderr
    assert ok.stdout.splitlines()[-1] == "Tests: 21 passed, 0 failed"
    (res / "unity-host-float-test_a.txt").unlink()
    bad = subprocess.run(cmd, capture_output=True, text=True, check=False)
    assert bad.returncode == 1
    assert bad.stdout.splitlines()[-1] == "Tests: 18 passed, 1 failed"


def test_command_line_fails_when_nothing_ran(tmp_path: Path) -> None:
    unity = tmp_path / "unity"
    unity.mkdir()
    (unity / "test_a.c").write_text("")
    res = tmp_path / "results"
    res.mkdir()
    r = subprocess.run([sys.executable, str(SCRIPT), str(res), "--unity-tests", str(unity)],
                       capture_output=True, text=True, check=False)
    assert r.returncode == 1
    assert r.stdout.splitlines()[-1] == "Tests: 0 passed, 3 failed"
