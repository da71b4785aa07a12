"""Instructions per control tick on the Cortex-M4 (unicorn), closed over the emulated drives and arm.

Runs ``tools/stm32/bench_tick.py`` for 3 s of simulated time
(through ENABLING, APPROACH and HOLD into TRACKING) and bounds the worst tick, in instructions and in
estimated cycles (tools/stm32/cycles.py; its rules: test_stm32_cycles.py).
Skipped without arm-none-eabi-gcc, unicorn or capstone.
"""

from __future__ import annotations

import importlib.util
import json
import os
import re
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[2]
BUILD = Path(os.environ.get("BUILD", REPO / "build"))
BENCH = REPO / "tools" / "stm32" / "bench_tick.py"
#: Worst tick allowed, instructions: the issue's targets at 1 cycle/instruction (float: 2 % of 1 ms at
#: 168 MHz; fixed point on the Cortex-M3: 10 % at 72 MHz); the M4 fixed build has no target of its own.
#: Instruction counts are deterministic: a regression past the target fails here, whatever the machine.
#: Worst-case instructions allowed, of the tick's control part (nsm_app_tick_control, the TIM2 interrupt; the
#: housekeeping is counted apart): a regression guard ~15 % above the figures of e158cab (`make stm32-bench-all`,
#: 5 s and 2000 worst-case inputs: float 2 436, fixed 5 431, fixed-m3 5 508), not the target (the targets are judged
#: on the cycle estimate since tools/stm32/cycles.py: MAX_CYCLES, docs/results.md).
MAX_INSNS = {"float": 2_800, "fixed": 6_200, "fixed-m3": 6_300}
#: Worst-case cycle estimate allowed: a regression guard ~15 % above e158cab's figures (float 4 476, fixed
#: 8 843, fixed-m3 9 434), not the targets (2 % of 1 ms at 168 MHz = 3 360 cycles, 10 % at 72 MHz = 7 200), which
#: the estimate misses.
MAX_CYCLES = {"float": 5_200, "fixed": 10_200, "fixed-m3": 10_900}
#: The housekeeping after each control part (PendSV on the board), cycles: ~30 % above e158cab's (float 1 246,
#: fixed 1 490, fixed-m3 1 566).
MAX_HOUSEKEEPING_CYCLES = {"float": 1_650, "fixed": 1_950, "fixed-m3": 2_050}

pytestmark = pytest.mark.skipif(
    shutil.which("arm-none-eabi-gcc") is None or importlib.util.find_spec("unicorn") is None
    or importlib.util.find_spec("capstone") is None,
    reason="needs arm-none-eabi-gcc, unicorn and capstone (build/venv)",
)


@pytest.mark.parametrize("variant", ["float", "fixed", "fixed-m3"])
def test_tick_cost_reaches_tracking_within_budget(variant: str, tmp_path: Path) -> None:
    subprocess.run(
        [
            "make",
            "--no-print-directory",
            "-f",
            "mk/stm32.mk",
            f"stm32-bench-elf-{variant}",
            f"BUILD={BUILD}",
        ],
        cwd=REPO,
        check=True,
        capture_output=True,
        text=True,
    )
    res = subprocess.run(
        [
            sys.executable,
            str(BENCH),
            "--variant",
            variant,
            "--ticks",
            "3000",
            "--profile",
            "10",
            "--sweep",
            "300",
            "--json",
            str(tmp_path / "bench.json"),
            "--elf",
            str(BUILD / f"stm32-{variant}" / "bench" / "nsmc-bench.elf"),
        ],
        cwd=REPO,
        check=False,
        capture_output=True,
        text=True,
        timeout=1800,  # a hang, not speed: the cycle model takes minutes on a loaded 2-core machine
    )
    print(res.stdout)
    assert res.returncode == 0, res.stdout + res.stderr
    assert re.search(r"^\s+TRACKING\s+\d+", res.stdout, re.MULTILINE)
    worst = int(re.search(r"worst tick: (\d+) instructions", res.stdout).group(1))
    assert 500 < worst < MAX_INSNS[variant]
    # the worst-case input sweep of the controller step and the bound built from it
    bound = int(re.search(r"worst-case TRACKING tick bound = .* = (\d+) instructions", res.stdout).group(1))
    assert worst // 2 < bound < MAX_INSNS[variant]
    assert re.search(r"controller step over \d+ worst-case inputs", res.stdout)
    # the per-function profile adds up to a TRACKING tick and names the controller step
    prof = re.search(r"profile of 10 TRACKING ticks.*: (\d+) instructions, \d+ cycles in all", res.stdout)
    assert prof and 500 < int(prof.group(1)) <= worst
    assert re.search(r"^\s+\d+\s+[\d.]+ %\s+\d+\s+[\d.]+\s+nsm_ctrl_step$", res.stdout, re.MULTILINE)
    # the cycle estimate: at least one cycle per instruction, at most the regression guard
    cyc = int(re.search(r"worst case \(any state\) (\d+) cycles", res.stdout).group(1))
    assert bound < cyc < MAX_CYCLES[variant]
    doc = json.loads((tmp_path / "bench.json").read_text(encoding="utf-8"))
    assert doc["worst_cycles"] == cyc and doc["ok"] and doc["tracking_cycles_median"] >= doc["tracking_insns_median"]
    parts = doc["tracking_parts"]
    assert parts["core"] >= doc["tracking_insns_median"] and sum(parts.values()) == pytest.approx(
        doc["tracking_cycles_median"], rel=0.05)
    if variant == "float":  # the M4 times its long multiplies in one cycle: only divides are operand-timed
        assert parts["operands"] < 100
    # the housekeeping, counted on its own: it ran (status, telemetry, the reference) and stays within its guard
    hk = doc["housekeeping"]
    assert 100 < hk["cycles_max"] < MAX_HOUSEKEEPING_CYCLES[variant]
    worst_control = int(re.search(r"worst estimate (\d+) cycles", res.stdout).group(1))  # the largest control part
    assert doc["tick_total_cycles_max"] > max(hk["cycles_max"], worst_control)
    assert re.search(r"housekeeping after each control part.*max (\d+) cycles", res.stdout)


def test_bench_reports_a_missing_or_broken_elf(tmp_path: Path) -> None:
    res = subprocess.run([sys.executable, str(BENCH), "--elf", str(tmp_path / "none.elf")], cwd=REPO,
                         capture_output=True, text=True, check=False)
    assert res.returncode == 2 and "no such file" in res.stderr and "make stm32-bench-elf-float" in res.stderr
    bad = tmp_path / "bad.elf"
    bad.write_text("not an ELF")
    res = subprocess.run([sys.executable, str(BENCH), "--elf", str(bad)], cwd=REPO, capture_output=True,
                         text=True, check=False)
    assert res.returncode == 2 and "bad.elf" in res.stderr and "Traceback" not in res.stderr
