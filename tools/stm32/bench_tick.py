#!/usr/bin/env python3
"""Instructions per control tick of the real application on a Cortex-M4, in unicorn.

Runs with the project's venv (unicorn, pyelftools, python-can, numpy)::

    build/venv/bin/python tools/stm32/bench_tick.py --variant float
    make stm32-bench STM32_VARIANT=fixed

The benchmark image (``firmware/ports/stm32f405/bench/bench_main.c`` linked with the same
``firmware/core`` objects as the board image, by ``mk/stm32.mk``) puts the core
behind a HAL of plain arrays. This script loads that ELF into unicorn
(``UC_MODE_THUMB | UC_MODE_MCLASS``, Cortex-M4, or Cortex-M3 for the
``fixed-m3`` build), runs its ``Reset_Handler``
(which enables the FPU through CPACR, copies .data, zeroes .bss and calls
``nsm_app_init``) up to its ``bkpt``, then closes the loop for ``--ticks``
milliseconds: the emulated drives and arm of ``sim.plant`` (python-can
``virtual`` bus) produce the drive frames of each millisecond, the script
writes them into ``bench_rx``, calls ``bench_tick()`` (= ``nsm_app_tick_control``, the
control part the board's TIM2 interrupt runs) and ``bench_housekeeping()`` (=
``nsm_app_tick_housekeeping``, the rest of the tick, PendSV on the board; counted on its own)
and hands the frames from ``bench_tx`` back to the drives. The app goes through
WAIT_DRIVES, ENABLING, APPROACH, HOLD and TRACKING like on the bench.

At every TRACKING tick the controller step is also counted alone (on a copy
of the controller, with the tick's measurement and reference), which splits
the tick into the step and the rest; after the run the step is counted over
``--sweep`` worst-case inputs (whole joint range, near the singularity guard,
10 rad/s, references 0.25 m off: torque saturation). The worst-case bound is
the largest rest-of-tick plus the largest step.

With ``--profile N`` the cycles of N TRACKING ticks are also split by function, each
instruction charged to its innermost (inlined) function, and by function with its callees
(a shadow call stack from BL/BLX, returns and tail calls).

Counted: every Thumb instruction executed inside ``bench_tick``, from
basic-block hooks (each block's instruction count is decoded once; checked
against a per-instruction hook on the first ticks). unicorn is not cycle
accurate: cycles depend on flash wait states (ART accelerator), load/store,
multiply and divide latencies; the table brackets the time at 1.0 and 1.5
cycles per instruction, at 168 MHz (STM32F405) or 72 MHz (Cortex-M3).
"""

# unicorn, pyelftools, numpy, python-can and sim/ are imported where they are used: `--help` and the
# error messages work without them (e.g. outside the venv).
# ruff: noqa: PLC0415

from __future__ import annotations

import argparse
import bisect
import dataclasses
import json
import statistics
import struct
import subprocess
import sys
import time
import uuid
from collections import defaultdict
from pathlib import Path
from typing import Any

REPO = Path(__file__).resolve().parents[2]
if str(REPO) not in sys.path:
    sys.path.insert(0, str(REPO))
if str(Path(__file__).resolve().parent) not in sys.path:
    sys.path.insert(0, str(Path(__file__).resolve().parent))  # cycles.py

STATE_NAMES = ["BOOT", "WAIT_DRIVES", "ENABLING", "APPROACH", "TRACKING", "HOLD", "FAULT", "STOPPED"]
FRAME = struct.Struct("<IB8s3x")  # nsm_can_frame: uint32 id, uint8 dlc, uint8 data[8], padding
MAGIC_RETURN = 0x080FFFF0  # in mapped flash, never code: emu_start's stop address


class Target:
    """The benchmark ELF in unicorn."""

    def __init__(self, elf_path: Path, cpu: str = "CORTEX_M4", flash: str = "f405") -> None:
        from elftools.elf.elffile import ELFFile
        from unicorn import UC_ARCH_ARM, UC_HOOK_BLOCK, UC_MODE_MCLASS, UC_MODE_THUMB, Uc, UcError, arm_const
        from unicorn.arm_const import UC_ARM_REG_LR, UC_ARM_REG_PC, UC_ARM_REG_R0, UC_ARM_REG_SP

        self.UcError = UcError
        self.R = {"LR": UC_ARM_REG_LR, "PC": UC_ARM_REG_PC, "R0": UC_ARM_REG_R0, "SP": UC_ARM_REG_SP}
        with open(elf_path, "rb") as fh:
            elf = ELFFile(fh)
            symbols = list(elf.get_section_by_name(".symtab").iter_symbols())
            self.sym = {s.name: (s["st_value"], s["st_size"]) for s in symbols}
            #: (start, end, name) of every function, for --profile
            self.funcs = sorted((s["st_value"] & ~1, (s["st_value"] & ~1) + s["st_size"], s.name)
                                for s in symbols if s["st_info"]["type"] == "STT_FUNC" and s["st_size"])
            segs = [
                (seg["p_paddr"], seg.data())
                for seg in elf.iter_segments()
                if seg["p_type"] == "PT_LOAD" and seg["p_filesz"]
            ]
        uc = Uc(UC_ARCH_ARM, UC_MODE_THUMB | UC_MODE_MCLASS)
        uc.ctl_set_cpu_model(getattr(arm_const, f"UC_CPU_ARM_{cpu}"))
        uc.mem_map(0x08000000, 1 << 20)  # flash
        uc.mem_map(0x20000000, 128 << 10)  # SRAM
        uc.mem_map(0xE000E000, 0x1000)  # system control space (CPACR at 0xE000ED88)
        for addr, data in segs:
            uc.mem_write(addr, data)
        self.uc = uc
        self.flash = bytes(uc.mem_read(0x08000000, 1 << 20))
        self.block_insns: dict[tuple[int, int], int] = {}
        self.it_covered: set[int] = set()
        self.coproc: set[int] = set()
        self.per_addr: dict[int, int] | None = None
        #: when not None: cycles of the current call by function, callees included (a shadow call stack)
        self.incl: dict[str, int] | None = None
        self._stack: list[tuple[str, int]] = []
        self._incl_last = 0
        self.func_starts = {lo: name for lo, _hi, name in self.funcs}
        self.count = 0
        uc.hook_add(UC_HOOK_BLOCK, self._on_block)
        self.counting = False
        sp, reset = struct.unpack_from("<II", self.flash, 0)
        self.sp = sp
        uc.reg_write(self.R["SP"], sp)
        try:
            uc.emu_start(reset, 0, count=50_000_000)
        except UcError:
            pass  # the startup ends on bkpt
        pc = uc.reg_read(self.R["PC"])
        if struct.unpack_from("<H", self.flash, pc - 0x08000000)[0] != 0xBE00:
            raise RuntimeError(f"startup did not reach its bkpt (pc {pc:#x})")
        if self.i32("bench_init_rc") != 0:
            raise RuntimeError(f"nsm_app_init returned {self.i32('bench_init_rc')}")
        from cycles import CycleModel, make_flash

        #: the cycle estimate of every counted call (tools/stm32/cycles.py)
        self.cm = CycleModel("m3" if cpu == "CORTEX_M3" else "m4", make_flash(flash), self.flash)
        self.cm.install(uc)
        self.cycles = 0

    def addr(self, name: str) -> int:
        return self.sym[name][0]

    def i32(self, name: str) -> int:
        return struct.unpack("<i", self.uc.mem_read(self.addr(name), 4))[0]

    def w32(self, name: str, v: int) -> None:
        self.uc.mem_write(self.addr(name), struct.pack("<I", v & 0xFFFFFFFF))

    def w64(self, name: str, v: int) -> None:
        self.uc.mem_write(self.addr(name), struct.pack("<Q", v))

    def _decode(self, addr: int, size: int) -> list[int]:
        """Addresses of the Thumb instructions in [addr, addr + size); notes IT-covered ones."""
        out, off, end = [], addr, addr + size
        it_left = 0
        while off < end:
            hw = self.flash[off - 0x08000000] | (self.flash[off - 0x08000000 + 1] << 8)
            out.append(off)
            if (hw & 0xEC00) == 0xEC00:  # coprocessor space: the FPU's instructions
                self.coproc.add(off)
            if it_left:
                self.it_covered.add(off)
                it_left -= 1
            if (hw & 0xFF00) == 0xBF00 and (hw & 0xF) != 0:  # IT{x{y{z}}}: 4 - ctz(mask) instructions
                mask = hw & 0xF
                it_left = 4 - ((mask & -mask).bit_length() - 1)
            off += 4 if (hw >> 11) in (0b11101, 0b11110, 0b11111) else 2
        return out

    def _it_covers(self, addr: int) -> bool:
        """True if an IT instruction just before ``addr`` covers it (a block may start inside an IT block)."""
        for back in (2, 4, 6, 8):
            off = addr - back - 0x08000000
            if off < 0:
                break
            hw = self.flash[off] | (self.flash[off + 1] << 8)
            if (hw & 0xFF00) != 0xBF00 or (hw & 0xF) == 0:
                continue
            mask = hw & 0xF
            a = addr - back + 2
            for _ in range(4 - ((mask & -mask).bit_length() - 1)):
                if a == addr:
                    return True
                h = self.flash[a - 0x08000000] | (self.flash[a - 0x08000000 + 1] << 8)
                a += 4 if (h >> 11) in (0b11101, 0b11110, 0b11111) else 2
        return False

    def _on_block(self, uc: object, addr: int, size: int, _ud: object) -> None:
        if self.counting:
            key = (addr, size)
            n = self.block_insns.get(key)
            if n is None:
                n = self.block_insns[key] = len(self._decode(addr, size))
            self.count += n
            if self.incl is not None:
                self._incl_block(addr, size)
            else:
                self.cm.on_block(addr, size)
            if self.per_addr is not None:
                for a in self._decode(addr, size):
                    self.per_addr[a] = self.per_addr.get(a, 0) + 1

    def _incl_charge(self) -> None:
        """Charge the cycles since the last charge to every function on the shadow stack (once each)."""
        assert self.incl is not None
        d = self.cm.cycles - self._incl_last
        self._incl_last = self.cm.cycles
        if d:
            for name in {f for f, _ in self._stack}:
                self.incl[name] = self.incl.get(name, 0) + d

    def _incl_block(self, addr: int, size: int) -> None:
        """One block with the shadow call stack: a BL/BLX pushes its target, reaching the return address pops,
        a B to a function's first instruction is a tail call (replaces the top)."""
        prev = self.cm._prev
        self._incl_charge()  # the previous block's data stalls and operand-timed rest: its context
        st = self._stack
        if st and addr == st[-1][1]:
            st.pop()
        elif prev is not None and prev.last in ("bl", "blx") and addr != prev.end:
            st.append((self.function_of(addr), prev.end))
        elif st and prev is not None and addr in self.func_starts and addr != prev.end:
            st[-1] = (self.func_starts[addr], st[-1][1])
        self.cm.on_block(addr, size)
        self._incl_charge()  # the refill into it, its static cycles and fetch stalls: this block's context

    def call(self, name: str, arg: int | None = None) -> tuple[int, int]:
        """Call function `name`; returns (r0, instructions executed); its cycle estimate in ``self.cycles``."""
        uc = self.uc
        uc.reg_write(self.R["SP"], self.sp)
        uc.reg_write(self.R["LR"], MAGIC_RETURN | 1)
        if arg is not None:
            uc.reg_write(self.R["R0"], arg)
        self.count = 0
        self.counting = True
        self.cm.begin()
        self._stack = [(name, MAGIC_RETURN)]
        self._incl_last = 0
        try:
            uc.emu_start(self.addr(name) | 1, MAGIC_RETURN, count=20_000_000)
        finally:
            self.counting = False
            self.cycles = self.cm.end()
            if self.incl is not None:
                self._incl_charge()
        if uc.reg_read(self.R["PC"]) != MAGIC_RETURN:
            raise RuntimeError(f"{name} did not return (pc {uc.reg_read(self.R['PC']):#x})")
        return uc.reg_read(self.R["R0"]), self.count

    def verify_call(self, name: str) -> tuple[int, int, int]:
        """Count one call both ways (block hook, per-instruction hook).

        unicorn's per-instruction hook skips instructions whose IT condition
        fails (the M4 still issues them, one cycle each) and is not called for
        FPU (coprocessor) instructions at all, so the block count is the one
        reported. Returns (block count, hook count, instructions the hook
        missed); raises if the counts differ anywhere else.
        """
        from unicorn import UC_HOOK_CODE

        hooked: dict[int, int] = {}

        def on_insn(_uc: object, a: int, _s: int, _u: object) -> None:
            hooked[a] = hooked.get(a, 0) + 1

        self.per_addr = {}
        h = self.uc.hook_add(UC_HOOK_CODE, on_insn)
        self.uc.ctl_flush_tb()  # blocks translated before the hook existed would not call it
        try:
            _, n = self.call(name)
        finally:
            self.uc.hook_del(h)
            self.uc.ctl_flush_tb()
            blocks, self.per_addr = self.per_addr, None
        skipped = 0
        for a in set(blocks) | set(hooked):
            d = blocks.get(a, 0) - hooked.get(a, 0)
            if d < 0 or (d > 0 and a not in self.it_covered and a not in self.coproc and not self._it_covers(a)):
                raise RuntimeError(
                    f"instruction counts differ at {a:#x}: blocks {blocks.get(a, 0)}, "
                    f"per-instruction {hooked.get(a, 0)}"
                )
            skipped += d
        return n, sum(hooked.values()), skipped

    def function_of(self, addr: int) -> str:
        """Name of the function holding ``addr`` (inlined code counts for its caller)."""
        i = bisect.bisect_right(self.funcs, (addr, float("inf"), "")) - 1
        return self.funcs[i][2] if i >= 0 and addr < self.funcs[i][1] else "?"

    def put_rx(self, frames: list[tuple[int, bytes]]) -> None:
        cap = self.sym["bench_rx"][1] // FRAME.size
        frames = frames[:cap]
        blob = b"".join(FRAME.pack(fid, len(d), d.ljust(8, b"\0")) for fid, d in frames)
        if blob:
            self.uc.mem_write(self.addr("bench_rx"), blob)
        self.w32("bench_rx_count", len(frames))
        self.w32("bench_rx_pos", 0)
        self.w32("bench_tx_count", 0)

    def get_tx(self) -> list[tuple[int, bytes]]:
        n = self.i32("bench_tx_count")
        raw = bytes(self.uc.mem_read(self.addr("bench_tx"), n * FRAME.size))
        out = []
        for i in range(n):
            fid, dlc, data = FRAME.unpack_from(raw, i * FRAME.size)
            out.append((fid, data[:dlc]))
        return out


def build_bench(variant: str, build: Path) -> Path:
    subprocess.run(
        [
            "make",
            "--no-print-directory",
            "-f",
            str(REPO / "mk/stm32.mk"),
            f"stm32-bench-elf-{variant}",
            f"BUILD={build}",
        ],
        cwd=REPO,
        check=True,
    )
    return build / f"stm32-{variant}" / "bench" / "nsmc-bench.elf"


@dataclasses.dataclass(frozen=True)
class Variant:
    cpu: str          # unicorn CPU model name (unicorn.arm_const.UC_CPU_ARM_<cpu>)
    flash: str        # the flash in front of it (tools/stm32/cycles.py: f405 ART, f103 prefetch)
    clock_hz: float   # the clock the budget is taken at
    target_pct: float | None  # share of the 1 ms tick the issue asks for (None: reported only)
    what: str


VARIANTS = {
    "float": Variant("CORTEX_M4", "f405", 168e6, 2.0, "Cortex-M4F, hard float (STM32F405)"),
    "fixed": Variant("CORTEX_M4", "f405", 168e6, None, "Cortex-M4, fixed point, FPU unused (STM32F405)"),
    "fixed-m3": Variant("CORTEX_M3", "f103", 72e6, 10.0, "Cortex-M3, fixed point (an STM32F103-class MCU)"),
}
CPI = (1.0, 1.5)  # cycles per instruction bracket of the instruction counts (before the cycle estimate)


def pct_cycles(cycles: float, clock_hz: float) -> float:
    """Share of the 1 ms tick, %, for ``cycles`` cycles."""
    return 100.0 * cycles / clock_hz / 1e-3


def pct(insns: float, clock_hz: float, cpi: float = 1.0) -> float:
    """Share of the 1 ms tick, %, for ``insns`` instructions at ``cpi`` cycles each."""
    return 100.0 * insns * cpi / clock_hz / 1e-3


def sweep_inputs(n: int, seed: int = 5) -> list[tuple[str, tuple[float, float], tuple[float, float], list[float]]]:
    """Worst-case controller inputs: (case, q rad, qd rad/s, [x, y, xd, yd, xdd, ydd] of the reference).

    The whole joint range (wide angles included), |sin q2| from just above the
    singularity guard (0.05) to 1, joint speeds to 10 rad/s, the reference
    anywhere on the circle and up to 0.25 m away from the arm (torque saturation).
    """
    import numpy as np

    rng = np.random.default_rng(seed)
    out = []
    cases = ["workspace", "near-singular", "fast", "far-reference", "wide-angle"]
    for k in range(n):
        case = cases[k % len(cases)]
        q1 = rng.uniform(-np.pi, np.pi)
        q2 = rng.choice([-1, 1]) * rng.uniform(0.06, np.pi - 0.06)
        qd = rng.uniform(-2.0, 2.0, 2)
        if case == "near-singular":
            q2 = rng.choice([-1, 1]) * (np.arcsin(0.05) + rng.uniform(1e-4, 0.03))
        elif case == "fast":
            qd = rng.uniform(-10.0, 10.0, 2)
        elif case == "wide-angle":
            q1 += 2 * np.pi * rng.integers(-500, 500)
        ph = rng.uniform(0, 2 * np.pi)
        w = 2 * np.pi / 2.5
        c = np.array([0.5, 0.0])
        x = c + 0.1 * np.array([np.cos(ph), np.sin(ph)])
        if case == "far-reference":
            x = x + rng.uniform(-0.25, 0.25, 2)
        xd = 0.1 * w * np.array([-np.sin(ph), np.cos(ph)])
        xdd = -0.1 * w * w * np.array([np.cos(ph), np.sin(ph)])
        out.append((case, (float(q1), float(q2)), (float(qd[0]), float(qd[1])), [*x, *xd, *xdd]))
    return out


def pack_inputs(fixed: bool, q: tuple[float, float], qd: tuple[float, float], ref: list[float]) -> tuple[bytes, bytes]:
    """nsm_meas and nsm_traj_sample as the target lays them out."""
    if fixed:
        def q32(v: float) -> int:
            return round(v * 2**32)

        def q16(v: float) -> int:
            return round(v * 2**16)

        meas = struct.pack("<qqii", q32(q[0]), q32(q[1]), q16(qd[0]), q16(qd[1]))
        sample = struct.pack("<qqiiii", q32(ref[0]), q32(ref[1]), *(q16(v) for v in ref[2:]))
    else:
        meas = struct.pack("<4f", *q, *qd)
        sample = struct.pack("<6f", *ref)
    return meas, sample


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--variant", choices=sorted(VARIANTS), default="float")
    ap.add_argument("--build", type=Path, default=REPO / "build")
    ap.add_argument("--elf", type=Path, help="use this benchmark ELF instead of building it")
    ap.add_argument("--ticks", type=int, default=5000, help="control ticks (ms) to run")
    ap.add_argument(
        "--q0",
        type=float,
        nargs=2,
        default=(0.3, 1.2),
        metavar=("Q1", "Q2"),
        help="initial joint angles, rad",
    )
    ap.add_argument("--verify", type=int, default=3, help="ticks checked with a per-instruction hook")
    ap.add_argument("--sweep", type=int, default=2000, help="worst-case input samples for the controller step")
    ap.add_argument("--profile", type=int, default=0, metavar="N",
                    help="also print where the instructions and cycles of N TRACKING ticks go, per function "
                    "(inlined code counts for its caller)")
    ap.add_argument("--json", type=Path, metavar="PATH", help="also write the figures to PATH (JSON)")
    ap.add_argument("--dump-addr", type=Path, metavar="PATH",
                    help="with --profile: write the profiled ticks' cycles per instruction address to PATH (JSON; "
                    "for addr2line)")
    args = ap.parse_args(argv)
    if args.ticks < 1 or args.sweep < 0 or args.verify < 0 or args.profile < 0:
        ap.error("--ticks must be >= 1, --sweep, --verify and --profile >= 0")

    import can

    from sim import protocol
    from sim.model import TABLE1
    from sim.plant import Plant

    var = VARIANTS[args.variant]
    fixed = args.variant.startswith("fixed")
    telemetry = protocol.load_db().get_message_by_name("Board_Telemetry")
    err_m: list[float] = []

    if args.elf is not None and not args.elf.is_file():
        ap.error(f"--elf {args.elf}: no such file (build it with `make stm32-bench-elf-{args.variant}`)")
    try:
        elf = args.elf or build_bench(args.variant, args.build)
    except subprocess.CalledProcessError as e:
        print(f"bench_tick.py: building the {args.variant} benchmark image failed (exit {e.returncode})",
              file=sys.stderr)
        return 2
    from elftools.common.exceptions import ELFError

    try:
        t = Target(elf, var.cpu, var.flash)
    except (RuntimeError, OSError, ELFError) as e:
        print(f"bench_tick.py: {elf}: {e}", file=sys.stderr)
        return 2
    except ImportError as e:
        print(f"bench_tick.py: {e.name} is missing: run it with build/venv/bin/python (make setup)", file=sys.stderr)
        return 2
    print(f"bench_tick.py: {args.variant}: {args.ticks} closed-loop ticks, then {args.sweep} worst-case inputs "
          "(5-15 ms of wall time per tick with the cycle model) ...", file=sys.stderr, flush=True)
    channel = f"bench-{uuid.uuid4().hex}"
    board_bus = can.Bus(interface="virtual", channel=channel, receive_own_messages=False)
    plant_bus = can.Bus(interface="virtual", channel=channel, receive_own_messages=False)
    # the paper's experiment: a horizontal plane (the tuned preset is not tuned against gravity)
    plant = Plant(plant_bus, params=dataclasses.replace(TABLE1, gravity=False), q0_rad=tuple(args.q0))

    per_state: dict[str, list[int]] = defaultdict(list)
    cyc_state: dict[str, list[int]] = defaultdict(list)  # the cycle estimate of the same ticks
    step_in_tick: list[int] = []  # TRACKING: the controller step's share of the tick
    overhead: list[int] = []      # TRACKING: the rest of the tick (frames, checks, trajectory, state machine)
    step_cyc: list[int] = []
    overhead_cyc: list[int] = []
    worst_cyc = (0, 0, "")
    verified = []
    tx: list[tuple[int, bytes]] = []
    wall0 = time.perf_counter()
    worst = (0, 0, "")
    profile: dict[str, int] = defaultdict(int)
    profile_cyc: dict[str, int] = defaultdict(int)
    addr_cyc: dict[int, int] = defaultdict(int)  # --dump-addr
    parts_trk: dict[str, list[int]] = defaultdict(list)  # TRACKING ticks: cycles by cause
    hk_state: dict[str, list[tuple[int, int]]] = defaultdict(list)  # housekeeping: (instructions, cycles)
    total_cyc = 0  # the largest control part + housekeeping of one tick, cycles
    profiled = 0
    incl_ticks: list[dict[str, int]] = []  # the profiled ticks: cycles by function, callees included
    hk_incl_ticks: list[dict[str, int]] = []  # the same ticks' housekeeping
    profiled_now = False
    try:
        for k in range(args.ticks):
            for fid, data in tx:
                board_bus.send(can.Message(arbitration_id=fid, data=data, is_extended_id=False))
            plant.step_1ms()
            rx = []
            while (m := board_bus.recv(0.0)) is not None:
                rx.append((m.arbitration_id, bytes(m.data)))
            t.put_rx(rx)
            t.w64("bench_time_us", k * 1000)
            state = STATE_NAMES[t.call("bench_state")[0]]
            if k < args.verify:
                n, hooked, skipped = t.verify_call("bench_tick")
                verified.append((n, hooked, skipped))
            elif state == "TRACKING" and profiled < args.profile:
                t.per_addr, t.cm.per_addr, t.incl = {}, {}, {}
                _, n = t.call("bench_tick")
                incl_ticks.append(t.incl)
                t.incl = None
                profiled_now = True
                for a, c in t.per_addr.items():
                    profile[t.function_of(a)] += c
                for a, c in t.cm.per_addr.items():
                    profile_cyc[t.function_of(a)] += c
                    addr_cyc[a] += c
                t.per_addr = t.cm.per_addr = None
                profiled += 1
            else:
                _, n = t.call("bench_tick")
            cyc = t.cycles
            if state == "TRACKING":
                for part, c in t.cm.parts.items():
                    parts_trk[part].append(c)
            if profiled_now:
                t.incl = {}
            nh = t.call("bench_housekeeping")[1]
            if profiled_now:
                hk_incl_ticks.append(t.incl)
                t.incl, profiled_now = None, False
            hk_state[state].append((nh, t.cycles))
            total_cyc = max(total_cyc, cyc + t.cycles)
            per_state[state].append(n)
            cyc_state[state].append(cyc)
            if n > worst[0]:
                worst = (n, k, state)
            if cyc > worst_cyc[0]:
                worst_cyc = (cyc, k, state)
            tx = t.get_tx()
            if state == "TRACKING":
                t.call("bench_ctrl_copy", 1)
                ns = t.call("bench_ctrl_step")[1]
                step_in_tick.append(ns)
                overhead.append(n - ns)
                step_cyc.append(t.cycles)
                overhead_cyc.append(cyc - t.cycles)
                for fid, data in tx:
                    if fid == telemetry.frame_id:
                        sig = telemetry.decode(data)
                        err_m.append((sig["Err_X"] ** 2 + sig["Err_Y"] ** 2) ** 0.5)
    finally:
        board_bus.shutdown()
        plant_bus.shutdown()
    final_state = STATE_NAMES[t.call("bench_state")[0]]
    fault = t.call("bench_fault")[0]

    # the controller step over worst-case inputs, from the controller state the run ended with
    sweep: list[tuple[int, str, int]] = []
    sweep_cyc: list[int] = []
    meas_size, ref_size = t.sym["bench_meas"][1], t.sym["bench_ref"][1]
    for case, q, qd, ref in sweep_inputs(args.sweep):
        meas, sample = pack_inputs(fixed, q, qd, ref)
        if len(meas) != meas_size or len(sample) != ref_size:
            raise RuntimeError(f"nsm_meas/nsm_traj_sample layout: {len(meas)}/{len(sample)} bytes packed, "
                               f"target has {meas_size}/{ref_size}")
        t.uc.mem_write(t.addr("bench_meas"), meas)
        t.uc.mem_write(t.addr("bench_ref"), sample)
        t.call("bench_ctrl_copy", 0)
        ns = t.call("bench_ctrl_step")[1]
        sweep_cyc.append(t.cycles)
        sweep.append((ns, case, t.i32("bench_step_rc")))
    wall = time.perf_counter() - wall0

    mhz = var.clock_hz / 1e6
    from cycles import EXCEPTION_ENTRY_RETURN

    print(
        f"bench: {elf.relative_to(REPO) if elf.is_relative_to(REPO) else elf} ({args.variant}: {var.what}), "
        f"{args.ticks} ticks, q0 = {tuple(args.q0)} rad, {wall:.1f} s wall"
    )
    skipped = sum(v[2] for v in verified)
    print(
        f"  block counting checked against a per-instruction hook on {len(verified)} ticks "
        f"(the hook missed {skipped}: condition-failed IT and FPU instructions)"
    )
    print(f"  cycle model (tools/stm32/cycles.py): {t.cm.core.upper()} instruction timings, {t.cm.flash.name}; "
          f"{len(t.cm.hooked)} divide/multiply sites timed by their operands")
    print(f"  per tick, closed loop over the emulated drives and arm: instructions and estimated cycles; "
          f"% of 1 ms at {mhz:g} MHz from the cycles")
    print(f"  {'state':<12}{'ticks':>7}{'insn med':>10}{'insn max':>10}{'cyc med':>10}{'cyc max':>10}"
          f"{'cyc/insn':>10}{'med %':>8}{'max %':>8}")
    states: dict[str, Any] = {}
    for name in STATE_NAMES:
        v = per_state.get(name)
        if not v:
            continue
        c = cyc_state[name]
        md, mx, cmd, cmx = statistics.median(v), max(v), statistics.median(c), max(c)
        states[name] = {"ticks": len(v), "insns_median": md, "insns_max": mx, "cycles_median": cmd,
                        "cycles_max": cmx}
        print(f"  {name:<12}{len(v):>7}{md:>10.0f}{mx:>10}{cmd:>10.0f}{cmx:>10}{sum(c) / sum(v):>10.2f}"
              f"{pct_cycles(cmd, var.clock_hz):>8.2f}{pct_cycles(cmx, var.clock_hz):>8.2f}")
    hk_all = [v for vs in hk_state.values() for v in vs]
    hk_max_n, hk_max_c = max(n for n, _ in hk_all), max(c for _, c in hk_all)
    print(f"  housekeeping after each control part (board protocol, status / telemetry, the next reference, "
          f"watchdog; PendSV on the board): median {statistics.median(c for _, c in hk_all):.0f}, max {hk_max_c} "
          f"cycles ({hk_max_n} instructions); control part + housekeeping of one tick: max {total_cyc} cycles = "
          f"{pct_cycles(total_cyc, var.clock_hz):.2f} % of 1 ms")
    print(
        f"  worst tick: {worst[0]} instructions at tick {worst[1]} ({worst[2]}); worst estimate {worst_cyc[0]} "
        f"cycles at tick {worst_cyc[1]} ({worst_cyc[2]}); final state {final_state}, fault {fault}"
    )
    if parts_trk:
        print("  TRACKING tick cycles by cause (median): " + ", ".join(
            f"{p} {statistics.median(v):.0f}" for p, v in parts_trk.items()))
    bound = bound_cyc = None
    if step_in_tick:
        print(f"  TRACKING split: controller step median {statistics.median(step_in_tick):.0f} / max "
              f"{max(step_in_tick)} instructions, {statistics.median(step_cyc):.0f} / {max(step_cyc)} cycles; "
              f"rest of the tick (frames, checks, trajectory) median {statistics.median(overhead):.0f} / max "
              f"{max(overhead)} instructions, {statistics.median(overhead_cyc):.0f} / {max(overhead_cyc)} cycles")
    if sweep:
        ok = [s for s in sweep if s[2] == 0]
        w = max(sweep)
        by_case = defaultdict(list)
        for n, case, _rc in sweep:
            by_case[case].append(n)
        print(f"  controller step over {len(sweep)} worst-case inputs ({len(sweep) - len(ok)} singular, rejected): "
              f"median {statistics.median(n for n, _, _ in sweep):.0f}, max {w[0]} ({w[1]}) instructions, "
              f"max {max(sweep_cyc)} cycles; per case max: "
              + ", ".join(f"{c} {max(v)}" for c, v in by_case.items()))
        if overhead:
            step_max = max(w[0], *step_in_tick)
            bound = max(overhead) + step_max
            bound_cyc = max(overhead_cyc) + max(*sweep_cyc, *step_cyc)
            print(f"  worst-case TRACKING tick bound = max rest of tick {max(overhead)} + max step {step_max} "
                  f"(closed loop or sweep) = {bound} instructions")
            print(f"  worst-case TRACKING tick bound, cycles = max rest {max(overhead_cyc)} + max step "
                  f"{max(*sweep_cyc, *step_cyc)} = {bound_cyc} cycles")
    budget: dict[str, Any] = {}
    if per_state.get("TRACKING"):
        md = statistics.median(per_state["TRACKING"])
        cmd = statistics.median(cyc_state["TRACKING"])
        worst_n = max(bound or 0, worst[0])  # the bound, or a worse tick of any state
        worst_c = max(bound_cyc or 0, worst_cyc[0]) + EXCEPTION_ENTRY_RETURN
        worst_pct = pct_cycles(worst_c, var.clock_hz)
        verdict = ""
        met = None
        if var.target_pct is not None:
            target_cyc = round(var.target_pct / 100 * var.clock_hz * 1e-3)
            met = worst_pct < var.target_pct
            verdict = (f"; target < {var.target_pct:g} % = {target_cyc} cycles: "
                       + ("met" if met else f"MISSED by {worst_c - target_cyc} cycles"))
        print(f"  budget (instructions): TRACKING median {md:.0f}, worst case (any state) {worst_n} = "
              f"{pct(worst_n, var.clock_hz, CPI[0]):.2f} % of 1 ms at 1 cycle/instruction")
        print(f"  budget (cycle estimate): TRACKING median {cmd:.0f} = {pct_cycles(cmd, var.clock_hz):.2f} %, "
              f"worst case (any state) {worst_c} cycles (incl. {EXCEPTION_ENTRY_RETURN} of interrupt entry and "
              f"return) = {worst_pct:.2f} % of 1 ms at {mhz:g} MHz{verdict}")
        budget = {"tracking_insns_median": md, "worst_insns": worst_n, "tracking_cycles_median": cmd,
                  "worst_cycles": worst_c, "worst_pct": worst_pct, "target_pct": var.target_pct, "met": met}
    prof_rows = []
    if profiled:
        total = sum(profile.values())
        total_c = sum(profile_cyc.values())
        print(f"  profile of {profiled} TRACKING ticks by function (inlined code counts for its caller): "
              f"{total / profiled:.0f} instructions, {total_c / profiled:.0f} cycles in all")
        print(f"    {'cycles':>7} {'share':>7} {'insns':>7} {'cyc/insn':>8}  function")
        for name, c in sorted(profile_cyc.items(), key=lambda kv: -kv[1])[:15]:
            ni = profile.get(name, 0)
            prof_rows.append({"function": name, "cycles": c / profiled, "insns": ni / profiled})
            print(f"    {c / profiled:7.0f} {100 * c / total_c:5.1f} % {ni / profiled:7.0f} "
                  f"{c / ni if ni else 0:8.2f}  {name}")
    def inclusive(ticks: list[dict[str, int]], what: str, n: int) -> list[dict[str, Any]]:
        names = {f for d in ticks for f in d}
        rows = sorted(((statistics.mean(d.get(f, 0) for d in ticks), max(d.get(f, 0) for d in ticks), f)
                       for f in names), reverse=True)
        print(f"  {what} by function with its callees (a shadow call stack; inlined code counts for its caller): "
              "mean / max cycles")
        out = []
        for mean_c, max_c, f in rows[:n]:
            out.append({"function": f, "cycles_mean": mean_c, "cycles_max": max_c})
            print(f"    {mean_c:7.0f} {max_c:7d}  {f}")
        return out

    incl_rows: list[dict[str, Any]] = []
    hk_rows: list[dict[str, Any]] = []
    if incl_ticks:
        incl_rows = inclusive(incl_ticks, f"the same {profiled} ticks' control part", 40)
    if hk_incl_ticks:
        hk_rows = inclusive(hk_incl_ticks, "their housekeeping", 12)
    # the SET_PARAM path check (bench_main.c bench_path_*): nsm_app_reconfigure of an app at rest with a user path,
    # and a refusal's reason after it: what the board runs in the tick that receives the write
    path_rows = []
    for kind, name in ((1, "circle"), (2, "line"), (3, "p2p"), (4, "line-refused")):
        t.call("bench_path_setup", kind)
        _, n = t.call("bench_path_reconfigure")
        c = t.cycles
        rc, why = t.i32("bench_path_rc"), t.i32("bench_path_why")
        # the board's split check (nsm_board.c, NSM_BOARD_SCAN_POINTS per tick): its largest tick
        t.call("bench_path_setup", kind)
        t.call("bench_path_scan_setup")
        step_max, steps = 0, 0
        while True:
            done, _ = t.call("bench_path_scan_step")
            step_max, steps = max(step_max, t.cycles), steps + 1
            if done or steps > 200:
                break
        if rc == 0:
            t.call("bench_path_apply_scanned")
            step_max = max(step_max, t.cycles)
        path_rows.append({"case": name, "insns": n, "cycles": c, "pct": pct_cycles(c, var.clock_hz), "rc": rc,
                          "reason": why, "split_ticks": steps, "split_max_cycles": step_max,
                          "split_max_pct": pct_cycles(step_max, var.clock_hz)})
    print("  path check in one call (nsm_app_reconfigure at rest, + nsm_app_config_path_refusal if refused): "
          + ", ".join(f"{r['case']} {r['insns']} instructions, {r['cycles']} cycles = {r['pct']:.1f} % of 1 ms"
                      + (f" (refused, reason {r['reason']})" if r["rc"] != 0 else "") for r in path_rows))
    print("  SET_PARAM path check as the board runs it (nsm_path_scan_step per tick, then the reconfiguration): "
          + ", ".join(f"{r['case']} {r['split_ticks']} ticks, largest {r['split_max_cycles']} cycles = "
                      f"{r['split_max_pct']:.2f} % of 1 ms" for r in path_rows))
    if err_m:
        last = err_m[len(err_m) // 2 :]
        print(
            f"  tracking |X - X_d| from Board_Telemetry: max {1e3 * max(err_m):.2f} mm, "
            f"second half max {1e3 * max(last):.2f} mm (sanity check of the emulated arithmetic)"
        )
    if args.dump_addr is not None:
        args.dump_addr.write_text(json.dumps({f"{a:#x}": c for a, c in sorted(addr_cyc.items())}) + "\n",
                                  encoding="utf-8")
    ok_run = fault == 0 and final_state in ("TRACKING", "STOPPED")
    if args.json is not None:
        doc = {"variant": args.variant, "what": var.what, "clock_hz": var.clock_hz, "ticks": args.ticks,
               "sweep": args.sweep, "model": f"{t.cm.core.upper()} timings, {t.cm.flash.name}",
               "states": states, "tracking_parts": {p: statistics.median(v) for p, v in parts_trk.items()},
               "bound_insns": bound, "bound_cycles": bound_cyc, **budget,
               "housekeeping": {"insns_max": hk_max_n, "cycles_max": hk_max_c,
                                "cycles_median": statistics.median(c for _, c in hk_all)},
               "tick_total_cycles_max": total_cyc,
               "profile": prof_rows, "profile_inclusive": incl_rows,
               "profile_housekeeping": hk_rows, "path_check": path_rows, "final_state": final_state,
               "fault": fault,
               "ok": ok_run,
               "elf": str(elf.relative_to(REPO) if elf.is_relative_to(REPO) else elf)}
        args.json.parent.mkdir(parents=True, exist_ok=True)
        args.json.write_text(json.dumps(doc, indent=1) + "\n", encoding="utf-8")
    if not ok_run:
        print(
            "  the closed loop did not reach TRACKING without a fault: the counts above do not cover tracking"
        )
        return 1
    return 0


if __name__ == "__main__":
    sys.exit(main())
