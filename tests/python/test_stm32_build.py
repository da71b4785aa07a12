"""Properties of the STM32F405 images that need no emulator: memory budget,
no floating point in the fixed-point image, a bounded interrupt stack.

Builds with ``make -f mk/stm32.mk stm32`` (incremental);
skipped without arm-none-eabi-gcc.
"""

from __future__ import annotations

import os
import re
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[2]
BUILD = Path(os.environ.get("BUILD", REPO / "build"))
PORT = REPO / "firmware" / "ports" / "stm32f405"
IMAGE = "nsmc-stm32f405.elf"

pytestmark = pytest.mark.skipif(
    shutil.which("arm-none-eabi-gcc") is None,
    reason="needs arm-none-eabi-gcc (apt-get install gcc-arm-none-eabi libnewlib-arm-none-eabi)",
)


@pytest.fixture(scope="module")
def images() -> dict[str, Path]:
    subprocess.run(
        ["make", "--no-print-directory", "-f", str(REPO / "mk" / "stm32.mk"), "stm32", f"BUILD={BUILD}"],
        cwd=REPO,
        check=True,
        capture_output=True,
        text=True,
    )
    return {v: BUILD / f"stm32-{v}" / IMAGE for v in ("float", "fixed")}


def sections(elf: Path) -> dict[str, int]:
    out = subprocess.run(
        ["arm-none-eabi-size", "-A", str(elf)], check=True, capture_output=True, text=True
    ).stdout
    return {m.group(1): int(m.group(2)) for m in re.finditer(r"^(\.\S+)\s+(\d+)\s+\d+", out, re.MULTILINE)}


@pytest.mark.parametrize("variant", ["float", "fixed"])
def test_image_fits_and_starts_with_its_vector_table(images: dict[str, Path], variant: str) -> None:
    s = sections(images[variant])
    flash = s[".isr_vector"] + s[".text"] + s.get(".data", 0) + s.get(".ARM.exidx", 0)
    ram = s.get(".data", 0) + s[".bss"] + s[".stack"]
    assert flash < 256 * 1024, f"flash {flash} B: more than a quarter of the 1 MiB"
    assert ram < 64 * 1024, f"SRAM {ram} B: more than half of the 128 KiB"
    assert s[".isr_vector"] == 4 * (1 + 15 + 82)
    head = subprocess.run(
        ["arm-none-eabi-objdump", "-h", str(images[variant])], check=True, capture_output=True, text=True
    ).stdout
    assert re.search(r"\.isr_vector\s+\S+\s+08000000", head), head


def test_fixed_image_has_no_floating_point(images: dict[str, Path]) -> None:
    elf = images["fixed"]
    nm = subprocess.run(["arm-none-eabi-nm", str(elf)], check=True, capture_output=True, text=True).stdout
    names = {line.split()[-1] for line in nm.splitlines() if line.strip()}
    libm = {"sinf", "cosf", "tanf", "tanhf", "expf", "logf", "sqrtf", "atan2f", "powf", "sin", "cos", "exp"}
    soft = sorted(
        n
        for n in names
        if n.startswith(("__aeabi_f", "__aeabi_d", "__aeabi_i2f", "__aeabi_ui2f", "__aeabi_l2f"))
        or re.fullmatch(r"__\w*[sd]f[23]", n)
        or n in libm
    )
    assert not soft, f"the fixed-point image links floating-point code: {soft}"
    dis = subprocess.run(
        ["arm-none-eabi-objdump", "-d", str(elf)], check=True, capture_output=True, text=True
    ).stdout
    vfp = re.findall(r"^\s+[0-9a-f]+:\s+(?:[0-9a-f]{4}\s?){1,2}\s+(v[a-z]+)", dis, re.MULTILINE)
    assert not vfp, f"FPU instructions in the fixed image: {sorted(set(vfp))[:10]}"


def test_float_image_uses_the_fpu(images: dict[str, Path]) -> None:
    dis = subprocess.run(
        ["arm-none-eabi-objdump", "-d", str(images["float"])], check=True, capture_output=True, text=True
    ).stdout
    assert re.search(r"\tvmul\.f32\t", dis)


@pytest.mark.parametrize("variant", ["float", "fixed"])
def test_interrupt_stack_is_bounded_and_fits(images: dict[str, Path], variant: str) -> None:
    res = subprocess.run(
        [
            sys.executable,
            str(REPO / "tools" / "stm32" / "stack_depth.py"),
            "--elf",
            str(images[variant]),
            "--su-dir",
            str(BUILD / f"stm32-{variant}" / "obj"),
            "--variant",
            variant,
        ],
        check=False,
        capture_output=True,
        text=True,
    )
    print(res.stdout)
    assert res.returncode == 0, res.stdout + res.stderr
    m = re.search(r"worst path from TIM2_IRQHandler: (\d+) B", res.stdout)
    assert m and 0 < int(m.group(1)) < 4096
    assert "TIM2_IRQHandler" in res.stdout and "nsm_app_tick" in res.stdout
