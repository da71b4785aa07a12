#!/usr/bin/env python3
"""Print the one summary line CI reads: `Tests: N passed, M failed`.

Counts every Unity test (build/results/unity-*.txt, Unity's own
"N Tests M Failures K Ignored" line), every pytest test (JUnit XML) and each
build gate of `make test` (build/results/gates.txt: cross builds, sanitizers,
analysers, coverage, fuzzing) as one test.

Failures also counted (one each):
- a Unity binary that crashed before its summary line;
- an expected Unity result that is missing: one per test module
  (tests/unity/test_*.c, or --unity-tests DIR) and variant (--variants,
  default "float fixed"), named unity-host-VARIANT-MODULE.txt; a module that
  did not compile leaves no result;
- a missing or unreadable pytest.xml.

`make test` clears build/results first, so nothing from an earlier run is
counted. Exit status 1 if anything failed or nothing passed.

usage: test_summary.py [RESULTS_DIR] [--unity-tests DIR] [--variants "float fixed"]
"""

from __future__ import annotations

import argparse
import re
import sys
import xml.etree.ElementTree as ET
from pathlib import Path

REPO_ROOT = Path(__file__).resolve().parents[1]
UNITY_SUMMARY = re.compile(r"^(\d+) Tests (\d+) Failures (\d+) Ignored", re.MULTILINE)


def expected_unity_results(unity_tests: Path, variants: list[str]) -> list[str]:
    """File names the Unity run must leave: unity-host-VARIANT-test_X.txt per module and variant."""
    modules = sorted(p.stem for p in unity_tests.glob("test_*.c"))
    return [f"unity-host-{v}-{m}.txt" for v in variants for m in modules]


def summarise(results: Path, expected_unity: list[str]) -> tuple[int, int, int, list[str]]:
    """(passed, failed, skipped, messages) over the results directory."""
    passed = failed = skipped = 0
    msgs: list[str] = []
    for name in expected_unity:
        if not (results / name).exists():
            msgs.append(f"summary: {name} missing (the Unity test did not build or did not run)")
            failed += 1
    for f in sorted(results.glob("unity-*.txt")):
        m = UNITY_SUMMARY.search(f.read_text(errors="replace"))
        if not m:
            msgs.append(f"summary: {f.name}: no Unity summary (crashed?)")
            failed += 1
            continue
        n, fl, ig = map(int, m.groups())
        passed += n - fl - ig
        failed += fl
        skipped += ig
    gates = results / "gates.txt"  # build gates of `make test`: cross builds, sanitizers, analysers, ...
    if gates.exists():
        for line in gates.read_text().splitlines():
            verdict, _, name = line.partition(" ")
            if not verdict:
                continue
            if verdict == "PASS":
                passed += 1
            else:
                failed += 1
                msgs.append(f"summary: gate failed: {name}")
    junit = results / "pytest.xml"
    if junit.exists():
        try:
            root = ET.parse(junit).getroot()
        except ET.ParseError as e:
            msgs.append(f"summary: pytest.xml unreadable ({e})")
            failed += 1
        else:
            suites = [root] if root.tag == "testsuite" else list(root.iter("testsuite"))
            for s in suites:
                n = int(s.get("tests", 0))
                fl = int(s.get("failures", 0)) + int(s.get("errors", 0))
                sk = int(s.get("skipped", 0))
                passed += n - fl - sk
                failed += fl
                skipped += sk
    else:
        msgs.append("summary: no pytest results (pytest.xml missing)")
        failed += 1
    return passed, failed, skipped, msgs


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("results", nargs="?", default="build/results", type=Path)
    ap.add_argument("--unity-tests", type=Path, default=REPO_ROOT / "tests" / "unity",
                    help="directory of the Unity test modules (test_*.c)")
    ap.add_argument("--variants", default="float fixed", help="build variants, space or comma separated")
    a = ap.parse_args(argv)
    variants = [v for v in re.split(r"[\s,]+", a.variants) if v]
    expected = expected_unity_results(a.unity_tests, variants)
    if not expected:
        print(f"summary: no Unity test modules in {a.unity_tests}")
    passed, failed, skipped, msgs = summarise(a.results, expected)
    if not expected:
        failed += 1
    for m in msgs:
        print(m)
    if skipped:
        print(f"summary: {skipped} skipped (see the reasons above)")
    print(f"Tests: {passed} passed, {failed} failed")
    return 1 if failed or passed == 0 else 0


if __name__ == "__main__":
    sys.exit(main())
