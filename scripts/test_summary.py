#!/usr/bin/env python3
"""Print the one summary line CI reads: `Tests: N passed, M failed`.

Counts every Unity test (build/results/unity-*.txt, Unity's own
"N Tests M Failures K Ignored" line), every pytest test (JUnit XML) and each
build gate of `make test` (build/results/gates.txt: cross builds, sanitizers,
analysers, coverage, fuzzing) as one test.
A Unity binary that crashed before its summary counts as one failure.
Exit status 1 if anything failed or nothing ran.
"""
import re
import sys
import xml.etree.ElementTree as ET
from pathlib import Path


def main(results: Path) -> int:
    passed = failed = skipped = 0
    for f in sorted(results.glob("unity-*.txt")):
        m = re.search(r"^(\d+) Tests (\d+) Failures (\d+) Ignored", f.read_text(errors="replace"), re.MULTILINE)
        if not m:
            print(f"summary: {f.name}: no Unity summary (crashed?)")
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
            if verdict == "PASS":
                passed += 1
            else:
                failed += 1
                print(f"summary: gate failed: {name}")
    junit = results / "pytest.xml"
    if junit.exists():
        root = ET.parse(junit).getroot()
        suites = [root] if root.tag == "testsuite" else list(root.iter("testsuite"))
        for s in suites:
            n = int(s.get("tests", 0))
            fl = int(s.get("failures", 0)) + int(s.get("errors", 0))
            sk = int(s.get("skipped", 0))
            passed += n - fl - sk
            failed += fl
            skipped += sk
    else:
        print("summary: no pytest results")
        failed += 1
    if skipped:
        print(f"summary: {skipped} skipped (see the reasons above)")
    print(f"Tests: {passed} passed, {failed} failed")
    return 1 if failed or passed == 0 else 0


if __name__ == "__main__":
    sys.exit(main(Path(sys.argv[1] if len(sys.argv) > 1 else "build/results")))
