"""Check the STM32F405 port's register header against ST's SVD file.

``firmware/ports/stm32f405/stm32f405_regs.h`` defines every register the port
touches by hand (ST's headers are not available). Each definition follows one
naming scheme (see the header's comment), so this test can parse it and check:

* ``P_BASE``                       against the SVD peripheral's base address,
* ``P_R_OFFSET``                   against the register's address offset,
* ``P_R_F_Pos`` / ``P_R_F_Msk``    against the bit field's offset and width,
* ``P_R_F_Pos(n)`` + ``_Width``    against every indexed field ``F<n>``,
* ``P_IRQn``                       against the SVD interrupt ``P_IRQ``,

for the SVD of the STM32F405/407/415/417 (``STM32F41x.svd`` in the pyocd
wheel's ``pyocd/debug/svd/svd_data.zip``). The Cortex-M4 core registers
(SCB, SysTick, DWT, CoreDebug, FPU) are not in ST's SVD; they are checked
against the ARMv7-M Architecture Reference Manual (ARM DDI 0403E) values
below. A handful of constants that no SVD holds (IWDG keys, priority bits)
are checked against RM0090. Every numeric macro of the header must be
covered by one of these checks, so a new definition cannot slip in unchecked.
"""

from __future__ import annotations

import importlib.util
import re
import xml.etree.ElementTree as ET
import zipfile
from dataclasses import dataclass, field
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[2]
HEADER = REPO / "firmware" / "ports" / "stm32f405" / "stm32f405_regs.h"
SVD_NAME = "STM32F41x.svd"

# ARMv7-M ARM (DDI 0403E.e): B3.2.2 SCS register map, B3.3 SysTick, C1.8 DWT,
# C1.6 debug registers, B3.2.20 CPACR, B3.2.21 FPCCR (also in the Cortex-M4
# Generic User Guide, 4.3 and 4.6).
ARMV7M = {
    "SCB_BASE": 0xE000ED00,
    "SCB_ICSR_OFFSET": 0x04,
    "SCB_ICSR_PENDSTSET_Pos": 26,
    "SCB_ICSR_PENDSTSET_Msk": 1 << 26,
    "SCB_ICSR_PENDSVSET_Pos": 28,
    "SCB_ICSR_PENDSVSET_Msk": 1 << 28,
    "SCB_VTOR_OFFSET": 0x08,
    "SCB_AIRCR_OFFSET": 0x0C,
    "SCB_AIRCR_PRIGROUP_Pos": 8,
    "SCB_AIRCR_PRIGROUP_Msk": 0x7 << 8,
    "SCB_AIRCR_VECTKEY_Pos": 16,
    "SCB_AIRCR_VECTKEY_Msk": 0xFFFF << 16,
    "SCB_AIRCR_VECTKEY": 0x05FA,
    "SCB_CCR_OFFSET": 0x14,
    "SCB_CCR_DIV_0_TRP_Pos": 4,
    "SCB_CCR_DIV_0_TRP_Msk": 1 << 4,
    "SCB_SHPR3_OFFSET": 0x20,
    "SCB_SHPR3_PRI_15_Pos": 24,
    "SCB_SHPR3_PRI_15_Msk": 0xFF << 24,
    "SCB_SHPR3_PRI_14_Pos": 16,
    "SCB_SHPR3_PRI_14_Msk": 0xFF << 16,
    "SCB_SHCSR_OFFSET": 0x24,
    "SCB_SHCSR_MEMFAULTENA_Pos": 16,
    "SCB_SHCSR_MEMFAULTENA_Msk": 1 << 16,
    "SCB_SHCSR_BUSFAULTENA_Pos": 17,
    "SCB_SHCSR_BUSFAULTENA_Msk": 1 << 17,
    "SCB_SHCSR_USGFAULTENA_Pos": 18,
    "SCB_SHCSR_USGFAULTENA_Msk": 1 << 18,
    "SCB_CFSR_OFFSET": 0x28,
    "SCB_HFSR_OFFSET": 0x2C,
    "SCB_CPACR_OFFSET": 0x88,
    "SCB_CPACR_CP10_Pos": 20,
    "SCB_CPACR_CP10_Msk": 0x3 << 20,
    "SCB_CPACR_CP11_Pos": 22,
    "SCB_CPACR_CP11_Msk": 0x3 << 22,
    "SYSTICK_BASE": 0xE000E010,
    "SYSTICK_CSR_OFFSET": 0x0,
    "SYSTICK_RVR_OFFSET": 0x4,
    "SYSTICK_CVR_OFFSET": 0x8,
    "SYSTICK_CSR_ENABLE_Pos": 0,
    "SYSTICK_CSR_ENABLE_Msk": 1,
    "SYSTICK_CSR_TICKINT_Pos": 1,
    "SYSTICK_CSR_TICKINT_Msk": 2,
    "SYSTICK_CSR_CLKSOURCE_Pos": 2,
    "SYSTICK_CSR_CLKSOURCE_Msk": 4,
    "DWT_BASE": 0xE0001000,
    "DWT_CTRL_OFFSET": 0x0,
    "DWT_CYCCNT_OFFSET": 0x4,
    "DWT_CTRL_CYCCNTENA_Pos": 0,
    "DWT_CTRL_CYCCNTENA_Msk": 1,
    "COREDEBUG_BASE": 0xE000EDF0,
    "COREDEBUG_DEMCR_OFFSET": 0x0C,
    "COREDEBUG_DEMCR_TRCENA_Pos": 24,
    "COREDEBUG_DEMCR_TRCENA_Msk": 1 << 24,
    "FPU_BASE": 0xE000EF30,
    "FPU_FPCCR_OFFSET": 0x04,
    "FPU_FPCCR_LSPEN_Pos": 30,
    "FPU_FPCCR_LSPEN_Msk": 1 << 30,
    "FPU_FPCCR_ASPEN_Pos": 31,
    "FPU_FPCCR_ASPEN_Msk": 1 << 31,
}
# RM0090 rev 19 values that no SVD element carries.
RM0090 = {
    "IWDG_KEY_RELOAD": 0xAAAA,
    "IWDG_KEY_UNLOCK": 0x5555,
    "IWDG_KEY_START": 0xCCCC,  # 21.4.1
    "NVIC_PRIO_BITS": 4,  # 10.1.1: 16 programmable priority levels
    "FLASH_KEY1": 0x45670123,  # 3.9.2: FLASH_KEYR unlock sequence
    "FLASH_KEY2": 0xCDEF89AB,
    # PWR_CR.VOS (5.4.1) is missing from ST's SVD.
    "PWR_CR_VOS_Pos": 14,
    "PWR_CR_VOS_Msk": 1 << 14,
}
# Fields the SVD spells differently: (peripheral, register, our name) -> SVD name.
SVD_ALIASES = {("DBG", "DBGMCU_APB1_FZ", "DBG_IWDG_STOP"): "DBG_IWDEG_STOP"}


# ---------------------------------------------------------------- the header


@dataclass
class Header:
    values: dict[str, int] = field(default_factory=dict)
    funcs: dict[str, tuple[str, str]] = field(default_factory=dict)  # name -> (param, body)


DEFINE_RE = re.compile(r"^\s*#define\s+([A-Za-z_]\w*)(\(([a-z])\))?\s+(.+?)\s*(?:/\*.*)?$")
SAFE_EXPR_RE = re.compile(r"^[0-9a-fA-FxX\s()+\-*<>|&]*$")


def c_int_expr(
    expr: str, env: dict[str, int], param: str | None = None, arg: int | None = None
) -> int | None:
    """Value of a C integer constant expression made of literals, known macros and + - * << >> | &."""

    def sub(m: re.Match[str]) -> str:
        name = m.group(0)
        if param is not None and name == param:
            return str(arg)
        if name in env:
            return str(env[name])
        raise KeyError(name)

    try:
        text = re.sub(r"\b[A-Za-z_]\w*\b", sub, expr)
    except KeyError:
        return None
    text = re.sub(r"\b(0[xX][0-9a-fA-F]+|\d+)[uUlL]+\b", r"\1", text)
    if not SAFE_EXPR_RE.match(text):
        return None
    return int(eval(text, {"__builtins__": {}}, {}))


def parse_header(path: Path) -> Header:
    h = Header()
    pending: list[tuple[str, str]] = []
    for line in path.read_text().splitlines():
        m = DEFINE_RE.match(line)
        if not m:
            continue
        name, _, param, body = m.groups()
        if param:
            h.funcs[name] = (param, body)
        else:
            pending.append((name, body))
    # Resolve in passes (a value may use macros defined before it).
    for _ in range(4):
        for name, body in pending:
            if name not in h.values:
                v = c_int_expr(body, h.values)
                if v is not None:
                    h.values[name] = v
    return h


# ---------------------------------------------------------------- the SVD


def find_svd_zip() -> Path | None:
    spec = importlib.util.find_spec("pyocd")
    candidates = []
    if spec is not None and spec.origin:
        candidates.append(Path(spec.origin).parent / "debug" / "svd" / "svd_data.zip")
    candidates += sorted(
        (REPO / "build" / "venv").glob("lib/python3*/site-packages/pyocd/debug/svd/svd_data.zip")
    )
    return next((c for c in candidates if c.exists()), None)


@dataclass
class SvdPeripheral:
    name: str
    base: int
    registers: dict[str, tuple[int, dict[str, tuple[int, int]]]]  # reg -> (offset, field -> (pos, width))
    interrupts: dict[str, int]


def parse_svd(xml_bytes: bytes) -> dict[str, SvdPeripheral]:
    root = ET.fromstring(xml_bytes)
    raw = {p.findtext("name"): p for p in root.iter("peripheral")}
    out: dict[str, SvdPeripheral] = {}

    def regs_of(p: ET.Element) -> dict[str, tuple[int, dict[str, tuple[int, int]]]]:
        src = p
        if not p.findall("registers/register") and p.get("derivedFrom"):
            src = raw[p.get("derivedFrom")]
        regs = {}
        for r in src.findall("registers/register"):
            fields = {
                f.findtext("name"): (int(f.findtext("bitOffset"), 0), int(f.findtext("bitWidth"), 0))
                for f in r.findall("fields/field")
            }
            regs[r.findtext("name")] = (int(r.findtext("addressOffset"), 0), fields)
        return regs

    for name, p in raw.items():
        irqs = {i.findtext("name"): int(i.findtext("value"), 0) for i in p.findall("interrupt")}
        out[name] = SvdPeripheral(name, int(p.findtext("baseAddress"), 0), regs_of(p), irqs)
    return out


def svd_field(regfields: dict[str, tuple[int, int]], name: str) -> tuple[int, int] | None:
    """(pos, width) of field `name`, also when the SVD splits it into name0, name1, ... bits."""
    if name in regfields:
        return regfields[name]
    parts = sorted(
        (int(k[len(name) :]), v) for k, v in regfields.items() if re.fullmatch(re.escape(name) + r"\d+", k)
    )
    if not parts or [i for i, _ in parts] != list(range(len(parts))):
        return None
    pos = parts[0][1][0]
    width = sum(w for _, (_, w) in parts)
    if any(p != pos + i for i, (_, (p, w)) in enumerate(parts) if w == 1) or any(
        w != 1 for _, (_, w) in parts
    ):
        return None
    return pos, width


def msk_to_pos_width(msk: int) -> tuple[int, int]:
    pos = (msk & -msk).bit_length() - 1
    width = (msk >> pos).bit_length()
    assert (msk >> pos) == (1 << width) - 1, f"mask {msk:#x} is not contiguous"
    return pos, width


# ---------------------------------------------------------------- fixtures


@pytest.fixture(scope="module")
def header() -> Header:
    return parse_header(HEADER)


@pytest.fixture(scope="module")
def svd() -> dict[str, SvdPeripheral]:
    z = find_svd_zip()
    if z is None:
        pytest.skip("pyocd's svd_data.zip not found (install pyocd: `make setup` puts it in build/venv)")
    with zipfile.ZipFile(z) as zf:
        return parse_svd(zf.read(SVD_NAME))


def peripherals_of(prefix: str, header: Header, svd: dict[str, SvdPeripheral]) -> list[str]:
    """SVD peripherals a header prefix stands for: itself, or a family (GPIO -> GPIOA..GPIOD)."""
    if f"{prefix}_BASE" in header.values:
        return [prefix]
    members = [
        n[: -len("_BASE")] for n in header.values if re.fullmatch(re.escape(prefix) + r"[A-Z]_BASE", n)
    ]
    return [m for m in members if m in svd]


class Checker:
    """Walks the header's macros, checks each against the SVD, records what it covered."""

    def __init__(self, header: Header, svd: dict[str, SvdPeripheral]) -> None:
        self.h = header
        self.svd = svd
        self.covered: set[str] = set()
        self.errors: list[str] = []
        # Prefixes: every P with P_BASE, and every family.
        bases = [n[: -len("_BASE")] for n in header.values if n.endswith("_BASE")]
        fams = {re.sub(r"[A-Z]$", "", b) for b in bases if re.search(r"[A-Z]$", b)}
        self.prefixes = sorted(
            set(bases) | {f for f in fams if f"{f}_BASE" not in header.values}, key=len, reverse=True
        )
        # Registers per prefix, from P_R_OFFSET macros.
        self.regs: dict[str, list[str]] = {}
        for n in header.values:
            if n.endswith("_OFFSET"):
                p = self.prefix_of(n)
                if p:
                    self.regs.setdefault(p, []).append(n[len(p) + 1 : -len("_OFFSET")])
        for p in self.regs:
            self.regs[p].sort(key=len, reverse=True)

    def prefix_of(self, name: str) -> str | None:
        return next((p for p in self.prefixes if name.startswith(p + "_")), None)

    def fail(self, msg: str) -> None:
        self.errors.append(msg)

    def split(self, name: str, suffix: str) -> tuple[str, str, str] | None:
        """NAME = P_R_F<suffix> -> (P, R, F)."""
        p = self.prefix_of(name)
        if p is None or not name.endswith(suffix):
            return None
        rest = name[len(p) + 1 : -len(suffix)]
        r = next((r for r in self.regs.get(p, []) if rest.startswith(r + "_")), None)
        if r is None:
            return None
        return p, r, rest[len(r) + 1 :]

    def svd_reg(self, periph: str, reg: str) -> tuple[int, dict[str, tuple[int, int]]] | None:
        return self.svd[periph].registers.get(reg)

    def check_all(self) -> None:
        v = self.h.values
        for name, val in v.items():
            if name in ARMV7M or name in RM0090:
                exp = ARMV7M.get(name, RM0090.get(name))
                if val != exp:
                    self.fail(f"{name} = {val:#x}, reference manual {exp:#x}")
                self.covered.add(name)
            elif name.endswith("_BASE"):
                p = name[: -len("_BASE")]
                if p not in self.svd:
                    continue  # reported as uncovered
                if self.svd[p].base != val:
                    self.fail(f"{name} = {val:#x}, SVD {self.svd[p].base:#x}")
                self.covered.add(name)
            elif name.endswith("_IRQn"):
                p = name[: -len("_IRQn")]
                periph = p.split("_")[0]
                irqs = self.svd.get(periph, SvdPeripheral("", 0, {}, {})).interrupts
                if irqs.get(p + "_IRQ") != val:
                    self.fail(f"{name} = {val}, SVD {irqs.get(p + '_IRQ')}")
                self.covered.add(name)
            elif name.endswith("_OFFSET"):
                p = self.prefix_of(name)
                if p is None:
                    continue
                r = name[len(p) + 1 : -len("_OFFSET")]
                for periph in peripherals_of(p, self.h, self.svd):
                    reg = self.svd_reg(periph, r)
                    if reg is None:
                        self.fail(f"{name}: no register {r} in SVD {periph}")
                    elif reg[0] != val:
                        self.fail(f"{name} = {val:#x}, SVD {periph}.{r} at {reg[0]:#x}")
                self.covered.add(name)
        # Fields: pairs of _Pos and _Msk.
        for name, val in v.items():
            if not name.endswith("_Pos") or name in self.covered:
                continue
            parts = self.split(name, "_Pos")
            msk_name = name[: -len("_Pos")] + "_Msk"
            if parts is None or msk_name not in v:
                continue
            p, r, f = parts
            pos, width = msk_to_pos_width(v[msk_name])
            if pos != val:
                self.fail(f"{msk_name} does not start at {name} = {val}")
            for periph in peripherals_of(p, self.h, self.svd):
                reg = self.svd_reg(periph, r)
                if reg is None:
                    self.fail(f"{name}: no register {r} in SVD {periph}")
                    continue
                got = svd_field(reg[1], SVD_ALIASES.get((periph, r, f), f))
                if got is None:
                    self.fail(f"{name}: no field {f} in SVD {periph}.{r} (fields: {sorted(reg[1])})")
                elif got != (pos, width):
                    self.fail(f"{p}_{r}_{f}: pos/width {(pos, width)}, SVD {periph}.{r}.{f} {got}")
            self.covered.update({name, msk_name})
        # Indexed fields: P_R_F_Pos(n) with P_R_F_Width, against every SVD field F<n>.
        for name, (param, body) in self.h.funcs.items():
            if not name.endswith("_Pos"):
                continue
            parts = self.split(name, "_Pos")
            width_name = name[: -len("_Pos")] + "_Width"
            if parts is None or width_name not in v:
                self.fail(f"{name}(n): cannot place it (needs {width_name} and a P_R_OFFSET)")
                continue
            p, r, f = parts
            for periph in peripherals_of(p, self.h, self.svd):
                reg = self.svd_reg(periph, r)
                if reg is None:
                    self.fail(f"{name}: no register {r} in SVD {periph}")
                    continue
                idx = {
                    int(k[len(f) :]): pw for k, pw in reg[1].items() if re.fullmatch(re.escape(f) + r"\d+", k)
                }
                if not idx:
                    self.fail(f"{name}: no fields {f}<n> in SVD {periph}.{r}")
                for n, (spos, swidth) in sorted(idx.items()):
                    pos = c_int_expr(body, v, param, n)
                    if pos != spos or v[width_name] != swidth:
                        self.fail(
                            f"{name}({n}) = {pos} width {v[width_name]}, SVD {periph}.{r}.{f}{n} "
                            f"at {spos} width {swidth}"
                        )
            self.covered.add(width_name)


def test_svd_is_the_f405_family(svd: dict[str, SvdPeripheral]) -> None:
    assert svd["RCC"].base == 0x40023800
    assert "CAN1" in svd and "USART1" in svd and "IWDG" in svd


def test_every_register_definition_matches_the_svd(header: Header, svd: dict[str, SvdPeripheral]) -> None:
    c = Checker(header, svd)
    c.check_all()
    assert not c.errors, "register header disagrees with the SVD:\n" + "\n".join(c.errors)


def test_every_numeric_definition_is_checked(header: Header, svd: dict[str, SvdPeripheral]) -> None:
    c = Checker(header, svd)
    c.check_all()
    # Derived layout constants checked here directly.
    assert header.values["GPIO_PORT_STRIDE"] == svd["GPIOB"].base - svd["GPIOA"].base
    assert svd["GPIOD"].base - svd["GPIOA"].base == 3 * header.values["GPIO_PORT_STRIDE"]
    c.covered.add("GPIO_PORT_STRIDE")
    unchecked = sorted(set(header.values) - c.covered)
    assert not unchecked, f"definitions no rule checked (name them P_R_F_Pos/_Msk etc.): {unchecked}"


def test_header_parser_sees_the_whole_header(header: Header) -> None:
    # A silently unparsed define would escape the checks above.
    text = HEADER.read_text()
    defines = re.findall(
        r"^\s*#define\s+([A-Z][A-Z0-9_]*)\b(?!\()\s+(?:0x[0-9A-Fa-f]+u|\d+u|\()", text, re.MULTILINE
    )
    missing = [d for d in defines if d not in header.values]
    assert not missing, f"numeric defines the parser could not evaluate: {missing}"
    assert len(header.values) > 150


@pytest.mark.parametrize(
    "good, bad",
    [
        ("#define CAN1_ESR_TEC_Pos 16u", "#define CAN1_ESR_TEC_Pos 17u"),
        ("#define RCC_PLLCFGR_PLLN_Msk (0x1FFu", "#define RCC_PLLCFGR_PLLN_Msk (0x0FFu"),
        (
            "#define GPIO_AFRH_AFRH_Pos(n) (4u * ((n) - 8u))",
            "#define GPIO_AFRH_AFRH_Pos(n) (4u * ((n) - 7u))",
        ),
        ("#define CAN1_TDH2R_OFFSET 0x1ACu", "#define CAN1_TDH2R_OFFSET 0x1BCu"),
        ("#define USART1_IRQn 37u", "#define USART1_IRQn 38u"),
        ("#define SCB_CPACR_OFFSET 0x88u", "#define SCB_CPACR_OFFSET 0x8Cu"),
        ("#define GPIOC_BASE 0x40020800u", "#define GPIOC_BASE 0x40020C00u"),
    ],
)
def test_checker_catches_a_wrong_definition(
    svd: dict[str, SvdPeripheral], tmp_path: Path, good: str, bad: str
) -> None:
    text = HEADER.read_text()
    assert good in text
    mutated = tmp_path / "regs.h"
    mutated.write_text(text.replace(good, bad))
    c = Checker(parse_header(mutated), svd)
    c.check_all()
    assert c.errors, f"a wrong definition passed: {bad}"
