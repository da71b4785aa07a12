#!/usr/bin/env python3
"""Worst-case stack depth of the STM32F405 image's interrupt paths.

Inputs (both produced by mk/stm32.mk):
  * the GCC call-graph files (``-fcallgraph-info=su``, one ``.ci`` per object):
    every function of our code with its exact frame size from ``-fstack-usage``
    and its direct calls after optimisation (inlined calls are gone);
  * the linked ELF's disassembly (``arm-none-eabi-objdump -d``) for the code
    that has no ``.ci`` file: libgcc and newlib (``__aeabi_uldivmod``,
    ``sinf``, ...). Their frames are read from the prologue (``push``,
    ``vpush``, ``sub sp``) and their calls from ``bl``/tail ``b.w``.

Output: for every interrupt handler the deepest call chain and its bytes, the
worst path from the control tick (``TIM2_IRQHandler``) in detail, and the worst
case for the whole main stack: main's own deepest path plus, at each
preemption level, the deepest handler of that level and the hardware exception
frame (32 bytes; 104 + 4 alignment with the FPU context of the float build).
Exits 1 if a path cannot be bounded (recursion, indirect call, unknown size)
or the worst case does not fit the stack reserved by the linker script.

Standard library only (runs with any python3); objdump is the cross tool's.
"""

from __future__ import annotations

import argparse
import dataclasses
import pathlib
import re
import subprocess
import sys

#: Interrupt handlers by preemption level (numbers as in board_config.h,
#: lower = more urgent; faults and NMI are above every configurable level).
#: Handlers at the same level cannot nest, so one level adds its deepest.
LEVELS: list[tuple[str, list[str]]] = [
    ("UART (12)", ["USART1_IRQHandler"]),
    ("housekeeping (10)", ["PendSV_Handler"]),
    ("tick (6)", ["TIM2_IRQHandler"]),
    ("CAN RX (4)", ["CAN1_RX0_IRQHandler"]),
    ("SysTick (1)", ["SysTick_Handler"]),
    (
        "faults (-1)",
        [
            "HardFault_Handler",
            "MemManage_Handler",
            "BusFault_Handler",
            "UsageFault_Handler",
            "Default_Handler",
        ],
    ),
    ("NMI (-2)", ["NMI_Handler"]),
]
#: Naked fault trampolines branch (b) into the reporter without a frame.
NAKED_TAILS = {
    "HardFault_Handler": "board_fault_report",
    "MemManage_Handler": "board_fault_report",
    "BusFault_Handler": "board_fault_report",
    "UsageFault_Handler": "board_fault_report",
}
FRAME_BASIC = 32  # r0-r3, r12, lr, pc, xPSR
FRAME_FPU = 104 + 4  # + s0-s15, FPSCR, reserved; + 4 for the 8-byte alignment pad


@dataclasses.dataclass
class Func:
    name: str
    frame: int | None = None
    qualifier: str = ""
    calls: set[str] = dataclasses.field(default_factory=set)
    source: str = ""
    indirect: bool = False


NODE_RE = re.compile(r'node: \{ title: "([^"]+)" label: "([^"]*)"')
EDGE_RE = re.compile(r'edge: \{ sourcename: "([^"]+)" targetname: "([^"]+)"')
BYTES_RE = re.compile(r"\\n(\d+) bytes \(([^)]*)\)")


def parse_ci(files: list[pathlib.Path]) -> dict[str, Func]:
    """Functions with a frame from the .ci files, keyed by .ci title."""
    funcs: dict[str, Func] = {}
    edges: list[tuple[str, str]] = []
    for path in files:
        for line in path.read_text().splitlines():
            m = NODE_RE.search(line)
            if m:
                title, label = m.groups()
                b = BYTES_RE.search(label)
                if b:
                    f = funcs.setdefault(title, Func(title))
                    f.frame = int(b.group(1))
                    f.qualifier = b.group(2)
                    f.source = path.name
                continue
            m = EDGE_RE.search(line)
            if m:
                edges.append(m.groups())
    for src, dst in edges:
        if src in funcs:
            if dst == "__indirect_call":
                funcs[src].indirect = True
            else:
                funcs[src].calls.add(dst)
    return funcs


FUNC_RE = re.compile(r"^([0-9a-f]+) <([^>]+)>:$")
INSN_RE = re.compile(r"^\s+[0-9a-f]+:\s+(?:[0-9a-f]{4}\s?){1,2}\s+(\S+)\s*(.*)$")
TARGET_RE = re.compile(r"<([^>+]+)(\+0x[0-9a-f]+)?>")


def reglist_bytes(ops: str) -> int:
    """Bytes pushed by a register list like {r4, r5, lr} or {d8-d9} / {s16-s17}."""
    inner = ops[ops.find("{") + 1 : ops.find("}")]
    total = 0
    for raw in inner.split(","):
        part = raw.strip()
        if not part:
            continue
        size = 8 if part.startswith("d") else 4
        if "-" in part:
            a, b = part.split("-")
            total += size * (int(re.sub(r"\D", "", b)) - int(re.sub(r"\D", "", a)) + 1)
        else:
            total += size
    return total


def parse_objdump(objdump: str, elf: pathlib.Path) -> dict[str, Func]:
    """Frames and calls of every function in the ELF, from its disassembly."""
    out = subprocess.run(
        [objdump, "-d", "--no-show-raw-insn", str(elf)], check=True, capture_output=True, text=True
    ).stdout
    funcs: dict[str, Func] = {}
    cur: Func | None = None
    for line in out.splitlines():
        m = FUNC_RE.match(line)
        if m:
            cur = funcs.setdefault(m.group(2), Func(m.group(2), frame=0, source="objdump"))
            continue
        if cur is None:
            continue
        parts = line.split("\t")
        if len(parts) < 2 or not re.match(r"^\s+[0-9a-f]+:$", parts[0]):
            continue
        mnem = parts[1].strip()
        ops = parts[2].strip() if len(parts) > 2 else ""
        base = mnem.split(".")[0]
        if base in ("push", "vpush") or (base == "stmdb" and ops.startswith("sp!")):
            cur.frame = (cur.frame or 0) + reglist_bytes(ops)
        elif base in ("sub", "subw") and re.match(r"sp,\s*(sp,\s*)?#", ops):
            cur.frame = (cur.frame or 0) + int(ops.split("#")[1].split()[0], 0)
        elif base in ("bl", "blx", "b"):
            t = TARGET_RE.search(ops)
            if t and not t.group(2) and t.group(1) != cur.name:
                cur.calls.add(t.group(1))
            elif base == "blx" and not t:
                cur.indirect = True
    return funcs


class Graph:
    def __init__(self, ci: dict[str, Func], dis: dict[str, Func]) -> None:
        self.ci = ci
        self.dis = dis
        self.by_plain: dict[str, list[str]] = {}
        for title in ci:
            self.by_plain.setdefault(title.split(":")[-1], []).append(title)
        self.memo: dict[str, tuple[int, list[str]]] = {}
        self.problems: list[str] = []
        self.notes: list[str] = []

    def resolve(self, name: str) -> Func | None:
        if name in self.ci:
            return self.ci[name]
        titles = self.by_plain.get(name, [])
        if len(titles) == 1:
            return self.ci[titles[0]]
        if len(titles) > 1:  # same static name in several files: take the deepest (conservative)
            return max((self.ci[t] for t in titles), key=lambda f: f.frame or 0)
        return self.dis.get(name)

    def worst(self, name: str, stack: tuple[str, ...] = ()) -> tuple[int, list[str]]:
        """(bytes, chain) of the deepest path starting in function `name`."""
        if name in self.memo:
            return self.memo[name]
        if name in stack:
            self.problems.append("recursion: " + " -> ".join((*stack, name)))
            return 0, [name + " (RECURSION)"]
        f = self.resolve(name)
        plain = name.rsplit(":", 1)[-1]
        if f is not None and f.source != "objdump" and plain not in self.dis:
            # A .ci edge to a helper the final code does not call (GCC records
            # some libcalls before they are optimised away): not linked.
            return 0, []
        if f is None and plain not in self.dis:
            self.notes.append(f"{name}: in a .ci call list but not linked (never called)")
            return 0, []
        if f is None or f.frame is None:
            self.problems.append(f"no stack information for {name}")
            return 0, [name + " (UNKNOWN)"]
        if f.indirect:
            self.problems.append(f"indirect call in {name}: not bounded by this analysis")
        if "dynamic" in f.qualifier and "bounded" not in f.qualifier:
            self.problems.append(f"{name}: dynamic stack allocation")
        calls = set(f.calls)
        d = self.dis.get(plain)
        if f.source != "objdump" and d is not None:
            # The linked code is the truth for calls (tail calls included);
            # keep the .ci edges too (conservative union).
            calls |= d.calls
            if d.indirect:
                f.indirect = True
        if f.name in NAKED_TAILS:
            calls.add(NAKED_TAILS[f.name])
        best, chain = 0, []
        for c in sorted(calls):
            d, ch = self.worst(c, (*stack, name))
            if d > best:
                best, chain = d, ch
        label = f"{name} [{f.frame} B{', ' + f.source if f.source == 'objdump' else ''}]"
        res = (f.frame + best, [label, *chain])
        self.memo[name] = res
        return res


def stack_size(objdump: str, elf: pathlib.Path) -> int | None:
    out = subprocess.run([objdump, "-t", str(elf)], check=True, capture_output=True, text=True).stdout
    syms = {}
    for line in out.splitlines():
        parts = line.split()
        if len(parts) >= 2 and parts[-1] in ("_sstack", "_estack"):
            syms[parts[-1]] = int(parts[0], 16)
    if len(syms) == 2:
        return syms["_estack"] - syms["_sstack"]
    return None


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--elf", required=True, type=pathlib.Path)
    ap.add_argument("--su-dir", required=True, type=pathlib.Path, help="object folder with the .ci/.su files")
    ap.add_argument("--objdump", default="arm-none-eabi-objdump")
    ap.add_argument("--variant", default="float", choices=["float", "fixed"])
    ap.add_argument("--root", default="TIM2_IRQHandler", help="handler whose worst path is printed in full")
    args = ap.parse_args(argv)

    ci_files = sorted(args.su_dir.rglob("*.ci"))
    if not ci_files:
        print(f"no .ci files under {args.su_dir} (build with -fcallgraph-info=su)", file=sys.stderr)
        return 1
    g = Graph(parse_ci(ci_files), parse_objdump(args.objdump, args.elf))
    frame = FRAME_FPU if args.variant == "float" else FRAME_BASIC

    depth, chain = g.worst(args.root)
    print(f"worst path from {args.root}: {depth} B (+{frame} B exception frame = {depth + frame} B)")
    for i, step in enumerate(chain):
        print(f"  {'  ' * i}{step}")

    main_depth, main_chain = g.worst("Reset_Handler")
    total = main_depth
    print(
        f"thread (Reset_Handler -> main): {main_depth} B via {' -> '.join(s.split(' [')[0] for s in main_chain)}"
    )
    for level, handlers in LEVELS:
        best = max(((g.worst(h)[0], h) for h in handlers), default=(0, "-"))
        total += best[0] + frame
        print(f"  + {level:<12} {best[1]:<22} {best[0]:5d} B + frame {frame} B")
    size = stack_size(args.objdump, args.elf)
    print(f"worst case, every level nested: {total} B; main stack reserved: {size} B")
    for n in sorted(set(g.notes)):
        print(f"note: {n}")
    for p in sorted(set(g.problems)):
        print(f"PROBLEM: {p}")
    if g.problems:
        return 1
    if size is not None and total > size:
        print("PROBLEM: the worst case does not fit the stack")
        return 1
    return 0


if __name__ == "__main__":
    sys.exit(main())
