"""Cycle estimate of Thumb code executed in unicorn: Cortex-M3 / Cortex-M4(F) timings and flash wait states.

unicorn executes instructions, it does not time them. ``CycleModel`` classifies every instruction
that runs (capstone decodes each basic block once) and adds what the processor and its flash would
spend on it. The model (docs/ports.md, "Cycles per tick"):

* Core, from the Cortex-M3 (r2p1) / Cortex-M4 (r0p1) Technical Reference Manuals' instruction timing tables:
  ALU, MOV, shifts, MUL, IT, CLZ, saturation, bit fields: 1 cycle. Single loads LDR/LDRB/LDRH/LDRSB/LDRSH: 2,
  or 1 when pipelined after a single load/store (not after a register-offset STR, not when the address
  uses the register the previous load wrote). Stores with an immediate offset: 1 (the write buffer); with a
  register offset: 2 (1 when pipelined). LDRD/STRD: 3. LDM/STM/PUSH/POP: 1 + N registers. MLA/MLS: M3 2, M4 1.
  UMULL/SMULL: M4 1, M3 3..5 and UMLAL/SMLAL: M4 1, M3 4..7, by the operands (early termination when
  |operand| < 2^16: the two operands both small / one small / none: 3/4/5 and 4/5/7). UDIV/SDIV:
  2..12 by the operands: 2 + ceil(quotient bits / 3), quotient bits = clz(divisor) - clz(dividend) + 1
  (ARM documents the range and the early termination on leading zeros, not the formula: an assumption).
  FPU: VADD/VSUB/VMUL/VNMUL/VABS/VNEG/VCMP/VCVT/VMOV/VMRS 1, VMOV of two core registers 2,
  VMLA/VMLS/VNMLA/VNMLS/VFMA/VFMS/VFNMA/VFNMS 3, VDIV/VSQRT 14, VLDR/VSTR .32 2, .64 3, VLDM/VSTM/VPUSH/VPOP
  1 + N words. A taken branch (B, BL, BX, CBZ/CBNZ, TBB/TBH + 1, POP/LDM/LDR to PC) adds the pipeline refill
  P = 1, + 1 when the target is a 32-bit instruction that straddles a word, + 1 when the branch is
  indirect (BX, POP, LDR, TBB: the address is not known early), at most 3. Not taken conditional
  branches: 1. Instructions that fail their IT condition are charged as if they ran (an upper bound:
  they take 1 cycle).
* Flash, ``ArtFlash`` (STM32F405 at 168 MHz, 5 wait states, the ART accelerator: 128-bit lines, a
  prefetch of the next sequential line, a 64-line instruction cache and an 8-line data cache, both
  modelled fully associative with LRU replacement): a line fetch takes ws + 1 cycles. Entering a line
  sequentially that is not cached stalls max(0, ws + 1 - cycles spent in the line before it) (the
  prefetch started when that line was entered); a taken branch to a line that is not cached adds ws;
  a data read from flash (literal pools, constant tables) that misses the data cache adds ws.
  ``PrefetchFlash`` (an STM32F103-class part at 72 MHz, 2 wait states, a prefetch buffer of two 64-bit
  lines, no cache): the same sequential rule on 64-bit lines, a taken branch outside the current and the
  prefetched line adds ws, every data read from flash adds ws.

Not modelled: the bus matrix and DMA contention, the write buffer filling, M4 IT folding (counted 1),
interrupts during the tick; the exception entry and return (12 + 12 cycles at zero wait states) are
added by the caller. The result is an estimate, not a measurement: the board's ``Tick_Time_Max`` is.
"""

# ruff: noqa: PLC0415

from __future__ import annotations

import dataclasses
import math
from collections import OrderedDict
from typing import Any

FLASH_BASE = 0x08000000
FLASH_END = 0x080FFFFF
#: exception entry (8-word stack push, vector fetch) + return, zero wait states (M3/M4 TRMs)
EXCEPTION_ENTRY_RETURN = 12 + 12

LOAD_SINGLE = {"ldr", "ldrb", "ldrh", "ldrsb", "ldrsh", "ldrex", "ldrexb", "ldrexh", "ldrt", "ldrbt", "ldrht",
               "ldrsbt", "ldrsht"}
STORE_SINGLE = {"str", "strb", "strh", "strex", "strexb", "strexh", "strt", "strbt", "strht"}
MULTI = {"ldm", "ldmdb", "stm", "stmdb", "push", "pop"}
BRANCH_DIRECT = {"b", "bl", "cbz", "cbnz"}
FP3 = {"vmla", "vmls", "vnmla", "vnmls", "vfma", "vfms", "vfnma", "vfnms"}
FP14 = {"vdiv", "vsqrt"}
LONG_MUL = {"umull", "smull"}
LONG_MLA = {"umlal", "smlal"}
DIV = {"udiv", "sdiv"}
#: what the cycles of a call are spent on: the instructions' own timings (operand-timed ones at their
#: minimum), the operand-dependent rest, pipeline refills of taken branches, instruction-fetch and data wait states
PARTS = ("core", "operands", "refill", "flash fetch", "flash data")
CORE_REGS = {f"r{i}" for i in range(13)} | {"sb", "sl", "fp", "ip", "sp", "lr"}


@dataclasses.dataclass
class Block:
    """One basic block as decoded: static cycles, the instruction-fetch lines it touches, how it ends."""

    insns: int
    cycles: int
    #: (line address, static cycles of the instructions starting in that line), in execution order
    lines: list[tuple[int, int]]
    #: per-instruction (address, static cycles), for the per-function split
    costs: list[tuple[int, int]]
    #: (address, name, register operands) of the operand-timed instructions (divides, M3 long multiplies)
    timed: list[tuple[int, str, str, str]]
    end: int                  # address after the block (the fall-through)
    branch: str | None        # None, "direct" or "indirect": how the last instruction leaves
    branch_addr: int          # the last instruction's address
    wide_unaligned_start: bool  # the first instruction is 32-bit and straddles a word (refill + 1)
    last: str = ""            # the last instruction's mnemonic (a call: bl / blx)


class ArtFlash:
    """STM32F405's flash at 168 MHz behind the ART accelerator (see the module docstring)."""

    name = "STM32F405 flash, 5 wait states, ART (prefetch, 64-line I-cache, 8-line D-cache)"

    def __init__(self, ws: int = 5, line: int = 16, icache: int = 64, dcache: int = 8) -> None:
        self.ws, self.line, self.icache_n, self.dcache_n = ws, line, icache, dcache
        self.icache: OrderedDict[int, None] = OrderedDict()
        self.dcache: OrderedDict[int, None] = OrderedDict()

    def _touch(self, cache: OrderedDict[int, None], n: int, line: int) -> bool:
        if line in cache:
            cache.move_to_end(line)
            return True
        cache[line] = None
        if len(cache) > n:
            cache.popitem(last=False)
        return False

    def fetch_line(self, line: int, branch: bool, cur_line: int, cycles_in_prev: int) -> int:
        """Stall cycles entering ``line`` after a taken branch or sequentially from ``cur_line``, in which
        ``cycles_in_prev`` cycles were spent."""
        if self._touch(self.icache, self.icache_n, line):
            return 0
        if branch and line != cur_line + 1:  # not the line the prefetch is fetching
            return self.ws
        return max(0, self.ws + 1 - cycles_in_prev)

    def data_read(self, addr: int) -> int:
        """Stall cycles of a data read from flash at ``addr``."""
        return 0 if self._touch(self.dcache, self.dcache_n, addr // self.line) else self.ws


class PrefetchFlash:
    """An STM32F103-class flash at 72 MHz: 2 wait states, two 64-bit prefetch lines, no cache."""

    name = "STM32F103-class flash, 2 wait states, prefetch buffer (2 x 64 bit), no cache"

    def __init__(self, ws: int = 2, line: int = 8) -> None:
        self.ws, self.line = ws, line

    def fetch_line(self, line: int, branch: bool, cur_line: int, cycles_in_prev: int) -> int:
        if branch and line == cur_line:  # still in the buffer
            return 0
        if branch and line != cur_line + 1:  # not the line the prefetch is fetching
            return self.ws
        return max(0, self.ws + 1 - cycles_in_prev)

    def data_read(self, addr: int) -> int:
        del addr
        return self.ws


def make_flash(kind: str) -> ArtFlash | PrefetchFlash:
    """``f405`` (ART) or ``f103`` (prefetch only)."""
    return ArtFlash() if kind == "f405" else PrefetchFlash()


def div_cycles(dividend: int, divisor: int, signed: bool) -> int:
    """UDIV/SDIV cycles (2..12) for 32-bit register values (the model's early termination)."""
    def mag(v: int) -> int:
        v &= 0xFFFFFFFF
        if signed and v & 0x80000000:
            v = (-v) & 0xFFFFFFFF
        return v
    a, b = mag(dividend), mag(divisor)
    if b == 0:
        return 2
    qbits = max(0, (32 - b.bit_length()) - (32 - a.bit_length()) + 1) if a else 0
    return min(12, 2 + math.ceil(qbits / 3))


def mul_long_cycles(rn: int, rm: int, signed: bool, accumulate: bool) -> int:
    """Cortex-M3 UMULL/SMULL (3..5) and UMLAL/SMLAL (4..7) cycles for the operand values."""
    def small(v: int) -> bool:
        v &= 0xFFFFFFFF
        if signed and v & 0x80000000:
            v = (-v) & 0xFFFFFFFF
        return v < 0x10000
    n_small = small(rn) + small(rm)
    return (7, 5, 4)[n_small] if accumulate else (5, 4, 3)[n_small]


class CycleModel:
    """Cycles of the code unicorn runs: static costs per block, refills, flash stalls, operand-dependent ops.

    ``install(uc)`` adds a read hook on flash; the data-dependent instructions (UDIV/SDIV, the Cortex-M3's
    long multiplies) get a code hook each after the call that first runs them (that run: their worst case);
    ``on_block`` is called from the caller's block hook while counting; ``begin`` / ``end`` bracket one call,
    ``cycles`` (and ``parts``, by cause) is then its estimate.
    """

    def __init__(self, core: str, flash: ArtFlash | PrefetchFlash, code: bytes, base: int = FLASH_BASE) -> None:
        import capstone

        if core not in ("m3", "m4"):
            raise ValueError(f"core {core!r}: m3 or m4")
        self.core, self.flash, self.code, self.base = core, flash, code, base
        self.cs = capstone.Cs(capstone.CS_ARCH_ARM, capstone.CS_MODE_THUMB | capstone.CS_MODE_MCLASS)
        self.cs.detail = True
        self.blocks: dict[tuple[int, int], Block] = {}
        self.counting = False
        self.cycles = 0
        #: the last call's cycles by cause
        self.parts = dict.fromkeys(PARTS, 0)
        #: when not None: cycles per instruction address (static + dynamic), for the per-function split
        self.per_addr: dict[int, int] | None = None
        self._prev: Block | None = None
        self._cur_line = -1
        self._cycles_in_line = 0
        self._cycles_in_prev = 0
        self._uc: Any = None
        self._pc = 0
        self._regs: dict[str, int] = {}
        #: operand-timed instructions: their names, the sites hooked, the sites met and not hooked yet
        self.watch = set(DIV) | ((LONG_MUL | LONG_MLA) if core == "m3" else set())
        self.hooked: set[int] = set()
        self._pending: list[tuple[int, str, str, str]] = []

    # -- decoding -----------------------------------------------------------------------------------
    def _name(self, insn: Any) -> str:
        return str(self.cs.insn_name(insn.id))

    def _static(self, insn: Any, prev: tuple[str, Any] | None) -> tuple[int, str | None]:
        """(static cycles, branch kind) of one instruction; ``prev``: the previous one in the block."""
        import capstone.arm as A

        name = self._name(insn)
        ops = insn.operands
        writes = insn.regs_access()[1]
        writes_pc = A.ARM_REG_PC in writes
        if name in BRANCH_DIRECT:
            return 1, "direct"
        if name in ("bx", "blx"):
            return 1, "indirect"
        if name in ("tbb", "tbh"):
            return 2, "indirect"
        if name in MULTI:
            n = len(ops) - (1 if name.startswith(("ldm", "stm")) else 0)
            return 1 + n, "indirect" if writes_pc else None
        if name in LOAD_SINGLE or name in STORE_SINGLE:
            mem = next((o.mem for o in ops if o.type == A.ARM_OP_MEM), None)
            if writes_pc:
                return 2, "indirect"
            cost = 2
            if name in STORE_SINGLE and mem is not None and mem.index == 0:
                cost = 1  # immediate offset: the address phase only, the data goes to the write buffer
            elif prev is not None and mem is not None:
                pname, pinsn = prev
                if pname in LOAD_SINGLE or pname in STORE_SINGLE:
                    pmem = next((o.mem for o in pinsn.operands if o.type == A.ARM_OP_MEM), None)
                    reg_store = pname in STORE_SINGLE and pmem is not None and pmem.index != 0
                    dep = pname in LOAD_SINGLE and pinsn.operands[0].reg in (mem.base, mem.index)
                    if not reg_store and not dep:
                        cost = 1
            return cost, None
        if name in ("ldrd", "strd"):
            return 3, None
        if name in ("vldr", "vstr"):
            return (3 if self.cs.reg_name(ops[0].reg).startswith("d") else 2), None
        if name in ("vldmia", "vldmdb", "vstmia", "vstmdb", "vpush", "vpop", "vldm", "vstm"):
            regs = [o for o in ops if o.type == A.ARM_OP_REG]
            if name.startswith(("vldm", "vstm")):
                regs = regs[1:]
            words = sum(2 if self.cs.reg_name(o.reg).startswith("d") else 1 for o in regs)
            return 1 + words, None
        if name in FP14:
            return 14, None
        if name in FP3:
            return 3, None
        if name == "vmov":
            core_regs = sum(1 for o in ops if o.type == A.ARM_OP_REG and self.cs.reg_name(o.reg) in CORE_REGS)
            return (2 if core_regs >= 2 else 1), None
        if name in ("mla", "mls"):
            return (2 if self.core == "m3" else 1), None
        if name in LONG_MUL:
            return (3 if self.core == "m3" else 1), None  # M3: + the operand-dependent rest (hook)
        if name in LONG_MLA:
            return (4 if self.core == "m3" else 1), None
        if name in DIV:
            return 2, None  # + the operand-dependent rest (hook)
        if name in ("dsb", "dmb", "isb"):
            return 4, None
        if writes_pc:  # MOV pc / ADD pc
            return 1, "indirect"
        return 1, None

    def block(self, addr: int, size: int) -> Block:
        """The decoded block at ``addr`` (``size`` bytes), cached."""
        key = (addr, size)
        b = self.blocks.get(key)
        if b is not None:
            return b
        off = addr - self.base
        insns = list(self.cs.disasm(self.code[off : off + size], addr))
        if sum(i.size for i in insns) != size:
            raise RuntimeError(f"capstone decoded {sum(i.size for i in insns)} of the {size} bytes at {addr:#x}")
        lines: list[tuple[int, int]] = []
        costs: list[tuple[int, int]] = []
        prev: tuple[str, Any] | None = None
        timed: list[tuple[int, str, str, str]] = []
        total = 0
        kind: str | None = None
        for k, insn in enumerate(insns):
            c, kind = self._static(insn, prev)
            if kind is not None and k != len(insns) - 1:
                raise RuntimeError(f"branch at {insn.address:#x} inside a unicorn block")
            prev = (self._name(insn), insn)
            if prev[0] in self.watch:
                o = insn.operands
                rn, rm = (o[-2].reg, o[-1].reg) if prev[0] in DIV else (o[2].reg, o[3].reg)
                timed.append((insn.address, prev[0], self.cs.reg_name(rn), self.cs.reg_name(rm)))
            total += c
            costs.append((insn.address, c))
            ln = insn.address // self.flash.line
            if lines and lines[-1][0] == ln:
                lines[-1] = (ln, lines[-1][1] + c)
            else:
                lines.append((ln, c))
            # a 32-bit instruction crossing into the next line needs that line too
            end_ln = (insn.address + insn.size - 1) // self.flash.line
            if end_ln != ln:
                lines.append((end_ln, 0))
        first = insns[0]
        b = Block(insns=len(insns), cycles=total, lines=lines, costs=costs, timed=timed, end=addr + size, branch=kind,
                  branch_addr=insns[-1].address, wide_unaligned_start=first.size == 4 and first.address % 4 == 2,
                  last=self._name(insns[-1]))
        self.blocks[key] = b
        return b

    # -- hooks --------------------------------------------------------------------------------------
    def install(self, uc: Any) -> None:
        """Hook flash data reads; the operand-timed instructions get their code hooks as they are met."""
        from unicorn import UC_HOOK_MEM_READ
        from unicorn import arm_const as U

        self._uc = uc
        self._pc = U.UC_ARM_REG_PC
        self._regs = {f"r{i}": getattr(U, f"UC_ARM_REG_R{i}") for i in range(13)}
        self._regs.update({"sb": U.UC_ARM_REG_R9, "sl": U.UC_ARM_REG_R10, "fp": U.UC_ARM_REG_R11,
                           "ip": U.UC_ARM_REG_R12, "lr": U.UC_ARM_REG_LR, "sp": U.UC_ARM_REG_SP})
        uc.hook_add(UC_HOOK_MEM_READ, self._on_flash_read, None, FLASH_BASE, FLASH_END)

    def _hook_pending(self) -> None:
        """Add the code hooks of the operand-timed instructions met since the last call (one hook per site:
        a hook on every instruction would cost more than the emulation; unicorn checks them only where
        they are)."""
        from unicorn import UC_HOOK_CODE

        for addr, name, rn, rm in self._pending:
            self._uc.hook_add(UC_HOOK_CODE, self._on_dyn, (name, self._regs[rn], self._regs[rm]), addr, addr)
            self.hooked.add(addr)
        self._pending.clear()
        self._uc.ctl_flush_tb()  # blocks translated before a hook existed would not call it

    def _add(self, addr: int, c: int, part: str) -> None:
        self.cycles += c
        self.parts[part] += c
        if self.per_addr is not None:
            self.per_addr[addr] = self.per_addr.get(addr, 0) + c

    def _on_dyn(self, uc: Any, addr: int, _size: int, ud: tuple[str, int, int]) -> None:
        if not self.counting:
            return
        name, rn, rm = ud
        a, b = uc.reg_read(rn), uc.reg_read(rm)
        if name in DIV:
            extra = div_cycles(a, b, name == "sdiv") - 2
        else:
            acc = name in LONG_MLA
            extra = mul_long_cycles(a, b, name.startswith("s"), acc) - (4 if acc else 3)
        if extra:
            self._add(addr, extra, "operands")

    def _on_flash_read(self, uc: Any, _access: int, addr: int, _size: int, _value: int, _ud: object) -> None:
        if not self.counting:
            return
        c = self.flash.data_read(addr)
        if c:
            self._add(uc.reg_read(self._pc) if self.per_addr is not None else 0, c, "flash data")

    # -- one call -----------------------------------------------------------------------------------
    def begin(self) -> None:
        """Start one call: entered by a taken branch (a call, an interrupt), fresh counters."""
        self.cycles = 0
        self.parts = dict.fromkeys(PARTS, 0)
        self._prev = None
        self.counting = True

    def _refill(self, prev: Block, target: Block | None) -> int:
        p = 1 + (1 if prev.branch == "indirect" else 0) + (1 if target is not None and target.wide_unaligned_start
                                                          else 0)
        return min(3, p)

    def on_block(self, addr: int, size: int) -> None:
        """One executed block (call from the block hook while counting)."""
        b = self.block(addr, size)
        prev = self._prev
        taken = prev is None or addr != prev.end
        if prev is not None and taken and prev.branch is not None:
            self._add(prev.branch_addr, self._refill(prev, b), "refill")
        self._add_block(b, taken)
        self._prev = b

    def _add_block(self, b: Block, taken: bool) -> None:
        self.cycles += b.cycles
        self.parts["core"] += b.cycles
        if self.per_addr is not None:
            for a, c in b.costs:
                self.per_addr[a] = self.per_addr.get(a, 0) + c
        for site in b.timed:
            if site[0] not in self.hooked:  # not hooked yet: charged its worst case this time
                name = site[1]
                self._add(site[0], 10 if name in DIV else 3 if name in LONG_MLA else 2, "operands")
                if site not in self._pending:
                    self._pending.append(site)
        first = True
        fl = self.flash
        for ln, c in b.lines:
            if first and not taken and ln == self._cur_line:
                self._cycles_in_line += c
            else:
                stall = fl.fetch_line(ln, taken and first, self._cur_line, self._cycles_in_line)
                if stall:
                    self._add(max(ln * fl.line, b.costs[0][0]), stall, "flash fetch")
                self._cur_line, self._cycles_in_line = ln, c
            first = False

    def end(self) -> int:
        """Close the call (its return is a taken branch); returns its cycles."""
        prev = self._prev
        if prev is not None and prev.branch is not None:
            self._add(prev.branch_addr, self._refill(prev, None), "refill")
        self.counting = False
        if self._pending:
            self._hook_pending()
        return self.cycles
