"""Instructions per control tick on the Cortex-M4 (unicorn), closed over the emulated drives and arm.

Runs ``firmware/ports/stm32f405/bench_tick.py`` for 3 s of simulated time
(through ENABLING, APPROACH and HOLD into TRACKING) and bounds the worst tick.
Skipped without arm-none-eabi-gcc or unicorn.
"""

from __future__ import annotations

import importlib.util
import os
import re
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[2]
BUILD = Path(os.environ.get("BUILD", REPO / "build"))
BENCH = REPO / "firmware" / "ports" / "stm32f405" / "bench_tick.py"
#: Worst tick allowed, instructions (about 10 % of the 1 ms tick at 168 MHz and 1.5 cycles/instruction).
MAX_INSNS = {"float": 12_000, "fixed": 20_000}

pytestmark = pytest.mark.skipif(
    shutil.which("arm-none-eabi-gcc") is None or importlib.util.find_spec("unicorn") is None,
    reason="needs arm-none-eabi-gcc and unicorn (build/venv)",
)


@pytest.mark.parametrize("variant", ["float", "fixed"])
def test_tick_cost_reaches_tracking_within_budget(variant: str) -> None:
    subprocess.run(
        [
            "make",
            "--no-print-directory",
            "-f",
            "firmware/ports/stm32f405/port.mk",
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
            "--elf",
            str(BUILD / f"stm32-{variant}" / "bench" / "nsmc-bench.elf"),
        ],
        cwd=REPO,
        check=False,
        capture_output=True,
        text=True,
        timeout=300,
    )
    print(res.stdout)
    assert res.returncode == 0, res.stdout + res.stderr
    assert re.search(r"^\s+TRACKING\s+\d+", res.stdout, re.MULTILINE)
    worst = int(re.search(r"worst tick: (\d+) instructions", res.stdout).group(1))
    assert 500 < worst < MAX_INSNS[variant]
