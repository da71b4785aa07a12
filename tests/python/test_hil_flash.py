"""hil/flash.sh: --help, --dry-run (and DRY_RUN=1) print and run nothing, usage errors exit 2."""

from __future__ import annotations

import os
import shutil
import subprocess
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[2]
SCRIPT = REPO / "hil" / "flash.sh"


def flash(args: list[str], **env: str) -> subprocess.CompletedProcess[str]:
    e = {k: v for k, v in os.environ.items() if k not in ("DRY_RUN", "FLASH_TOOL", "OPENOCD_CFG", "PYOCD_TARGET")}
    e.update(env)
    # PATH without any flash tool: a dry run must not need one, a real run must say it is missing
    e["PATH"] = "/usr/bin:/bin"
    return subprocess.run(["bash", str(SCRIPT), *args], check=False, capture_output=True, text=True, env=e, timeout=30)


@pytest.fixture
def elf(tmp_path: Path) -> Path:
    p = tmp_path / "image.elf"
    p.write_bytes(b"\x7fELF")
    return p


@pytest.mark.parametrize("opt", ["--help", "-h"])
def test_help(opt: str) -> None:
    r = flash([opt])
    assert r.returncode == 0 and r.stdout.startswith("usage: hil/flash.sh [--dry-run] [--help] IMAGE.elf")
    assert "--dry-run" in r.stdout and "FLASH_TOOL" in r.stdout and "not found" not in r.stdout + r.stderr


@pytest.mark.parametrize("how", ["--dry-run", "-n", "env", "after"])
def test_dry_run_prints_the_command_and_runs_nothing(elf: Path, how: str) -> None:
    args = {"--dry-run": ["--dry-run", str(elf)], "-n": ["-n", str(elf)], "env": [str(elf)],
            "after": [str(elf), "--dry-run"]}[how]
    r = flash(args, **({"DRY_RUN": "1"} if how == "env" else {}))
    assert r.returncode == 0, r.stderr
    assert r.stdout.startswith("openocd -f interface/stlink.cfg -f target/stm32f4x.cfg -c program\\ ")
    assert f"{elf}\\ verify\\ reset\\ exit" in r.stdout


def test_dry_run_st_flash_writes_no_bin(elf: Path) -> None:
    r = flash(["--dry-run", str(elf)], FLASH_TOOL="st-flash")
    assert r.returncode == 0, r.stderr
    lines = r.stdout.splitlines()
    assert lines[0].startswith("arm-none-eabi-objcopy -O binary") and lines[1].startswith("st-flash --reset write")
    assert not elf.with_suffix(".bin").exists()


@pytest.mark.parametrize(("args", "env", "want"), [
    ([], {}, "usage: hil/flash.sh [--dry-run] IMAGE.elf"),
    (["--bogus"], {}, "unknown option '--bogus'"),
    (["missing.elf"], {}, "missing.elf not found"),
    (["ELF", "ELF"], {}, "one image only"),
    (["ELF"], {"FLASH_TOOL": "jlink"}, "FLASH_TOOL must be openocd, pyocd or st-flash"),
])
def test_usage_errors_exit_2(elf: Path, args: list[str], env: dict[str, str], want: str) -> None:
    r = flash([str(elf) if a == "ELF" else a for a in args], **env)
    assert r.returncode == 2 and want in r.stderr, r.stderr


def test_missing_tool_is_named(elf: Path) -> None:
    if shutil.which("openocd", path="/usr/bin:/bin"):
        pytest.skip("openocd is installed: a real run would try to flash a board")
    r = flash([str(elf)], FLASH_TOOL="openocd")
    assert r.returncode == 127 and "openocd not installed" in r.stderr
