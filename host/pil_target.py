"""Processor-in-the-loop target: the ARM image in QEMU as the lockstep harness's firmware (docs/pil.md).

:class:`PilTarget` starts ``qemu-system-arm -M netduinoplus2`` with the PIL image
(``build/stm32-<variant>/pil/nsmc-stm32f405-pil.elf``, ``make stm32-pil``: the board image with
``can.c`` swapped for ``can_pil.c``), connects python-can's ``slcan`` interface to its USART2
(QEMU's second ``-serial``, a TCP socket on 127.0.0.1) and offers the part of
:class:`host.sil_lib.SilLib`'s API that :func:`host.lockstep.run_lockstep` uses, so the same loop,
trace, metrics, plots and fault injector run against the ARM code:

- ``rx_push``: the drives' frames go out on the serial line;
- ``tick``: one clock frame (firmware/ports/common/sim_clock.h); the image runs exactly one
  TIM2 tick on the frames before it, sends that tick's frames and, at its next tick, the ack; the
  frames up to the ack are that tick's (``tx_pop`` hands them out);
- ``snapshot``: state, fault and tracking error decoded from the board's own Board_Status
  (every 10 ticks) and Board_Telemetry (every 2) frames, as a host on a real bus sees them.

Configuration: as on a bench, over the same link with nsm-board's client (:mod:`host.board`):
:meth:`PilTarget.init` sends VERSION (the image's variant checked), STOP, DEFAULTS, one SET_PARAM per
scenario parameter (its preset, law, Jacobian estimate, approach, path, ...) and START, one request
per firmware tick (:func:`configure_over_link`, on a :class:`TargetBus`), before the plant's first
millisecond. A refusal is a :class:`PilError` with nsm-board's one line. :class:`LinkConfiguredSil`
configures the SIL library with the same frames at the same ticks, so SIL vs PIL compares like with
like; the fault injector's estop and clear go over the link too (Board_Request ESTOP, CLEAR_FAULTS).
"""

from __future__ import annotations

import contextlib
import ctypes
import math
import os
import re
import shutil
import socket
import subprocess
import tempfile
import time
from collections import deque
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Protocol

import can

from host.board import BoardClient, BoardError
from host.sil_lib import (
    STEP_FRAME,
    STEP_FRAMES,
    STEP_IN,
    STEP_IO_SIZE,
    STEP_OUT,
    STEP_OUT_OFFSET,
    STEP_RX_OFFSET,
    STEP_TX_OFFSET,
    SilLib,
)
from host.sim_clock import ClockError, clock_tick
from host.vocab import BOARD_STATUS_ID, BOARD_TELEMETRY_ID

REPO_ROOT: Path = Path(__file__).resolve().parent.parent
QEMU = os.environ.get("QEMU", "qemu-system-arm")
#: QEMU's options: instruction-counted virtual time (1 ns per instruction), no sleeping when idle.
QEMU_ICOUNT = "shift=0,sleep=off"
#: Ticks a :class:`TargetBus` runs after a request without finding its reply (the board answers in
#: the request's tick, a write that brings a user path after its check, 34 ticks later (NSM_BOARD_SCAN_POINTS);
#: a busy TX budget defers a reply by a tick or two): then the client times out.
LINK_IDLE_TICKS = 60
#: Parameters without a field of their own (they rewrite others): a GET or SET reply carries 0.
NO_FIELD_PARAMS = ("preset", "est_scale")
#: Parameters sent after the others: the path type switches on the check of the path_* values.
LAST_PARAMS = ("path_type",)
#: Wall-clock limit of one board-protocol reply [s]: only to catch a hang (a PIL tick takes tens of ms).
LINK_TIMEOUT_S = 30.0


class PilError(RuntimeError):
    """QEMU or the image is missing, the image did not answer, or it cannot run the request."""


def image_path(variant: str, build: Path | None = None) -> Path:
    """Where ``make stm32-pil-<variant>`` puts the PIL image."""
    root = build or Path(os.environ.get("BUILD", REPO_ROOT / "build"))
    if not root.is_absolute():
        root = REPO_ROOT / root
    return root / f"stm32-{variant}" / "pil" / "nsmc-stm32f405-pil.elf"


def build_image(variant: str, timeout_s: float = 900.0) -> Path:
    """``make stm32-pil-<variant>``; returns the ELF or raises :class:`PilError` with make's tail."""
    try:
        r = subprocess.run(["make", "-s", "--no-print-directory", f"stm32-pil-{variant}"], cwd=REPO_ROOT,
                           capture_output=True, text=True, timeout=timeout_s, check=False)
    except (OSError, subprocess.TimeoutExpired) as e:
        raise PilError(f"make stm32-pil-{variant}: {e}") from e
    elf = image_path(variant)
    if r.returncode != 0 or not elf.exists():
        raise PilError(f"make stm32-pil-{variant} failed: {(r.stdout + r.stderr)[-1500:]}")
    return elf


class LinkTarget(Protocol):
    """What :class:`TargetBus` needs of a lockstep target (:class:`PilTarget`, :class:`host.sil_lib.SilLib`)."""

    def rx_push(self, arb_id: int, dlc: int, data: bytes) -> int: ...

    def tick(self) -> int: ...

    def tx_pop(self, pid: Any, pdlc: Any, buf: Any) -> int: ...


class TargetBus(can.BusABC):
    """A python-can bus on a lockstep target, for nsm-board's client: a sent frame goes into the target's
    RX (``rx_push``); a receive that finds no frame queued runs one target tick and queues that tick's
    frames (``tx_pop``). After :data:`LINK_IDLE_TICKS` ticks without a send it runs no more ticks and
    waits out the receive timeout, so a missing reply costs a fixed number of ticks (reproducible)."""

    def __init__(self, target: LinkTarget, idle_ticks: int = LINK_IDLE_TICKS) -> None:
        super().__init__(channel="lockstep")
        self.target = target
        self.idle_ticks = idle_ticks
        #: ticks this bus ran
        self.ticks = 0
        self._idle = 0
        self._q: deque[can.Message] = deque()
        self._fid, self._fdlc, self._fbuf = ctypes.c_uint32(), ctypes.c_uint8(), (ctypes.c_uint8 * 8)()
        self._pid, self._pdlc = ctypes.pointer(self._fid), ctypes.pointer(self._fdlc)

    def send(self, msg: can.Message, timeout: float | None = None) -> None:
        del timeout
        self.target.rx_push(msg.arbitration_id, msg.dlc, bytes(msg.data).ljust(8, b"\0"))
        self._idle = 0

    def _recv_internal(self, timeout: float | None) -> tuple[can.Message | None, bool]:
        if not self._q:
            if self._idle >= self.idle_ticks:
                if timeout:
                    time.sleep(min(timeout, 0.05))
                return None, False
            self.target.tick()
            self.ticks += 1
            self._idle += 1
            while self.target.tx_pop(self._pid, self._pdlc, self._fbuf) == 1:
                d = self._fdlc.value
                self._q.append(can.Message(arbitration_id=self._fid.value, is_extended_id=False, dlc=d,
                                           data=bytes(self._fbuf[:d])))
        return (self._q.popleft(), False) if self._q else (None, False)

    def run_ticks(self, n: int) -> None:
        """Run n more target ticks, dropping their frames."""
        for _ in range(n):
            self.target.tick()
            self.ticks += 1
            while self.target.tx_pop(self._pid, self._pdlc, self._fbuf) == 1:
                pass
        self._q.clear()

    def shutdown(self) -> None:
        self._q.clear()
        super().shutdown()


@dataclass
class LinkConfig:
    """How a target was configured over the board protocol: the requests and what the board holds."""

    #: one line per request: ``set est_scale = 0.1 -> 0.1`` (the value the board now holds)
    requests: list[str]
    #: firmware ticks the configuration took (one request per tick)
    ticks: int
    #: Board_Version's signals
    version: dict[str, int]


def configure_over_link(target: LinkTarget, variant: str, params: Sequence[tuple[str, float]],
                        timeout_s: float = LINK_TIMEOUT_S) -> LinkConfig:
    """Configure the board of ``target`` as nsm-board does on a bench: VERSION (the build must be
    ``variant``), STOP (no run requested, so writes are allowed), DEFAULTS, SET_PARAM for each of
    ``params`` in order (:data:`LAST_PARAMS` last), START, then idle ticks to a whole number of the
    board's status and telemetry periods. Raises :class:`PilError` with nsm-board's
    one line on a refusal."""
    bus = TargetBus(target)
    client = BoardClient(bus, timeout_s)
    done: list[str] = []
    try:
        v = client.version()
        got = "fixed" if v["Variant"] else "float"
        if got != variant:
            raise PilError(f"the board says it is the {got} build, not {variant}")
        done.append(f"version: protocol {v['Protocol_Version']} firmware {v['Fw_Major']}.{v['Fw_Minor']} {got}")
        for what, op in (("stop", "STOP"), ("defaults", "DEFAULTS")):
            client.checked(what, op)
            done.append(f"{what}: accepted")
        # Each SET must leave a configuration the board accepts: a user path's points and limits go
        # while the path type still says the paper's circle (unchecked), the type last.
        ordered = [p for p in params if p[0] not in LAST_PARAMS] + [p for p in params if p[0] in LAST_PARAMS]
        for k, val in ordered:
            held = client.set(k, val)
            # preset and est_scale have no field of their own: the board replies 0 (nsm_param_table.h)
            done.append(f"set {k} = {val:.10g}" + ("" if k in NO_FIELD_PARAMS else f" -> {held:.7g}"))
        # the configuration takes whole status and telemetry periods: the board's periodic frames fall
        # on the same plant ticks as without it (the PIL's state per tick comes from Board_Status)
        period = math.lcm(int(client.get("status_period_ticks")), int(client.get("telemetry_period_ticks")))
        client.start()
        done.append("start: accepted")
        bus.run_ticks(-bus.ticks % period)
    except BoardError as e:
        raise PilError(f"configuring the board over the link: nsm-board: {e}") from e
    finally:
        bus.shutdown()
    return LinkConfig(done, bus.ticks, v)


def post_request(target: LinkTarget, op: str) -> None:
    """Put one Board_Request ``op`` (ESTOP, CLEAR_FAULTS, ...) into the target's RX for its next tick,
    without waiting for the reply (the reply goes out with that tick's frames)."""
    bus = TargetBus(target)
    c = BoardClient(bus)
    data = c.req.encode({"Op": c.ops[op], "Seq": 0, "Param_Id": 0, "Value": 0.0})
    bus.send(can.Message(arbitration_id=c.req.frame_id, data=data, is_extended_id=False))
    bus.shutdown()


@dataclass
class PilSnapshot:
    """The board's state as its frames report it (the fields of SilLib's status the loop reads)."""

    state: int = 0
    fault: int = 0
    overruns: int = 0
    dx_m: list[float] = field(default_factory=lambda: [0.0, 0.0])
    ticks: int = 0
    #: largest Board_Status.Tick_Time_Max so far [us] (the image's own measure of its tick, interrupt to return)
    tick_max_us: float = 0.0
    #: largest Board_Status.Tick_Overruns so far
    overruns_max: int = 0


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


class PilTarget:
    """The PIL image in QEMU, driven one tick per call of :meth:`tick` (a context manager)."""

    def __init__(self, variant: str = "float", elf: Path | None = None, timeout_s: float = 60.0,
                 log_path: Path | None = None) -> None:
        if variant not in ("float", "fixed"):
            raise PilError(f"variant {variant!r}: float or fixed")
        self.variant = variant
        self.path = Path(elf) if elf is not None else image_path(variant)
        self.timeout_s = timeout_s
        self._tmp = tempfile.TemporaryDirectory(prefix="nsm-pil-")
        self.log_path = log_path or Path(self._tmp.name) / "usart1.log"
        self.proc: subprocess.Popen[str] | None = None
        self.bus: can.BusABC | None = None
        self.snapshot = PilSnapshot()
        self.ticks = 0
        self.wall_boot_s = 0.0
        self._tx: list[tuple[int, bytes]] = []
        #: the lockstep loop's step buffer (the layout of nsm_sil_step_io, host.sil_lib.STEP_*)
        self.step_io = bytearray(STEP_IO_SIZE)
        self._params: list[tuple[str, float]] = []
        #: the configuration over the link (:meth:`init`), None before
        self.link: LinkConfig | None = None

    # --- process ------------------------------------------------------------------

    def start(self) -> PilTarget:
        if shutil.which(QEMU) is None:
            raise PilError(f"{QEMU} not found (apt-get install qemu-system-arm)")
        if not self.path.exists():
            raise PilError(f"{self.path} not found: build it with `make stm32-pil`")
        t0 = time.monotonic()
        port = _free_port()
        cmd = [QEMU, "-M", "netduinoplus2", "-kernel", str(self.path), "-display", "none", "-monitor", "none",
               "-serial", f"file:{self.log_path}",
               "-serial", f"tcp:127.0.0.1:{port},server=on,wait=on,nodelay=on",
               "-icount", QEMU_ICOUNT]
        if shutil.which("setpriv"):
            # util-linux: QEMU gets SIGTERM when this process dies, so a killed run leaves no emulator
            cmd = ["setpriv", "--pdeathsig", "TERM", *cmd]
        self.proc = subprocess.Popen(cmd, stdin=subprocess.DEVNULL, stdout=subprocess.PIPE,
                                     stderr=subprocess.STDOUT, text=True)
        deadline = time.monotonic() + self.timeout_s
        bus: Any = None
        while bus is None:
            if self.proc.poll() is not None or time.monotonic() > deadline:
                self.close()
                raise PilError(f"QEMU did not open its serial port 127.0.0.1:{port}: {self._qemu_output()}")
            with contextlib.suppress(can.CanError, OSError):
                bus = can.Bus(interface="slcan", channel=f"socket://127.0.0.1:{port}", bitrate=1000000)
            if bus is None:
                time.sleep(0.05)
        self.bus = bus
        with contextlib.suppress(AttributeError, OSError):
            bus.serialPortOrig._socket.setsockopt(socket.IPPROTO_TCP, socket.TCP_NODELAY, 1)
        # The USART drops what arrives before the image enables it: ask for the version until the
        # adapter answers, then open the channel (again).
        while bus.get_version(0.2) == (None, None):
            if self.proc.poll() is not None or time.monotonic() > deadline:
                self.close()
                raise PilError(f"the PIL image did not answer on its SLCAN link within {self.timeout_s:g} s: "
                               f"{self.log_tail()}")
        bus.set_bitrate(1000000)
        self.wall_boot_s = time.monotonic() - t0
        return self

    def _alive(self) -> bool:
        return self.proc is not None and self.proc.poll() is None

    def _qemu_output(self) -> str:
        if self.proc is None or self.proc.stdout is None or self.proc.poll() is None:
            return ""
        return self.proc.stdout.read()[-500:].strip()

    def log_tail(self, n: int = 1500) -> str:
        """The end of the image's USART1 log (banner, status lines, FATAL)."""
        try:
            return self.log_path.read_text(errors="replace")[-n:]
        except OSError:
            return ""

    def log(self) -> str:
        try:
            return self.log_path.read_text(errors="replace")
        except OSError:
            return ""

    def log_status(self) -> dict[str, str]:
        """The ``key=value`` fields of the image's last status line on USART1 (one per 1000 ticks; {} before)."""
        lines = [ln for ln in self.log().splitlines() if ln.startswith("status ")]
        return dict(re.findall(r"(\w+)=(\S+)", lines[-1])) if lines else {}

    def close(self) -> None:
        if self.bus is not None:
            with contextlib.suppress(Exception):
                self.bus.shutdown()
            self.bus = None
        p = self.proc
        if p is not None:
            if p.poll() is None:
                p.terminate()
                try:
                    p.wait(timeout=10)
                except subprocess.TimeoutExpired:
                    p.kill()
                    p.wait(timeout=10)
            if p.stdout is not None:
                p.stdout.close()
            self.proc = None

    def __enter__(self) -> PilTarget:
        return self.start()

    def __exit__(self, *exc: object) -> None:
        self.close()

    # --- parameters: over the board protocol, as on a bench ------------------------------

    def params_reset(self) -> None:
        self._params = []

    def param_set(self, key: str, value: float) -> None:
        self._params.append((key, float(value)))

    def init(self) -> None:
        """Configure the running image with the parameters set since :meth:`params_reset`, over its
        link (:func:`configure_over_link`: version, stop, defaults, each parameter, start)."""
        if self.bus is None:
            raise PilError("the PIL image is not running: start it first (PilTarget is a context manager)")
        self.link = configure_over_link(self, self.variant, self._params, max(LINK_TIMEOUT_S, self.timeout_s))

    # --- the lockstep API ------------------------------------------------------------

    def set_time_us(self, t_us: int) -> None:
        """Ignored: the image counts its own ticks (one per clock frame)."""
        del t_us

    def rx_push(self, arb_id: int, dlc: int, data: bytes) -> int:
        assert self.bus is not None
        self.bus.send(can.Message(arbitration_id=arb_id, is_extended_id=False, dlc=dlc, data=data[:dlc]))
        return 0

    def tick(self) -> int:
        """One firmware tick: the clock frame, then the image's frames up to its ack."""
        bus = self.bus
        assert bus is not None
        want = self.ticks + 1

        def keep(m: can.Message) -> None:
            if not m.is_extended_id:
                data = bytes(m.data)
                self._tx.append((m.arbitration_id, data))
                self._observe(m.arbitration_id, data)

        # The image acks tick n at the start of tick n + 1 (its TIM2 interrupt, a virtual
        # millisecond later), after tick n's frames.
        try:
            clock_tick(bus, want, self.timeout_s, keep, alive=self._alive)
        except ClockError as e:
            if e.kind == "lost":
                raise PilError(f"the PIL image {e}") from e
            raise PilError(f"the PIL image did not ack tick {want} within {self.timeout_s:g} s "
                           f"(QEMU {'exited' if e.kind == 'gone' else 'running'}): {self.log_tail(400)}") from e
        self.ticks = want
        self.snapshot.ticks = want
        return 0

    def step(self) -> int:
        """``nsm_sil_step`` on :attr:`step_io`: its RX frames out on the link, one tick, the tick's
        frames (up to STEP_FRAMES; the rest through :meth:`tx_pop`) and the state back."""
        io = self.step_io
        _t_us, n_rx = STEP_IN.unpack_from(io, 0)
        off = STEP_RX_OFFSET
        for _ in range(n_rx):
            fid, dlc, data = STEP_FRAME.unpack_from(io, off)
            off += STEP_FRAME.size
            self.rx_push(fid, dlc, data)
        self.tick()
        n_tx = min(len(self._tx), STEP_FRAMES)
        off = STEP_TX_OFFSET
        for fid, data in self._tx[:n_tx]:
            STEP_FRAME.pack_into(io, off, fid, len(data), data)
            off += STEP_FRAME.size
        del self._tx[:n_tx]
        s = self.snapshot
        STEP_OUT.pack_into(io, STEP_OUT_OFFSET, n_tx, s.state, s.fault, 0, s.dx_m[0], s.dx_m[1])
        return 0

    def _observe(self, arb_id: int, data: bytes) -> None:
        s = self.snapshot
        if arb_id == BOARD_STATUS_ID and len(data) >= 4:
            s.state, s.fault, s.overruns = data[0], data[1], data[3]
            s.overruns_max = max(s.overruns_max, s.overruns)
            if len(data) >= 6:
                s.tick_max_us = max(s.tick_max_us, int.from_bytes(data[4:6], "little") * 0.1)
        elif arb_id == BOARD_TELEMETRY_ID and len(data) >= 8:
            s.dx_m = [int.from_bytes(data[4:6], "little", signed=True) * 1e-5,
                      int.from_bytes(data[6:8], "little", signed=True) * 1e-5]

    def tx_pop(self, pid: Any, pdlc: Any, buf: Any) -> int:
        """Pop one frame of the last tick into ``ctypes.pointer`` objects (``nsm_sil_tx_pop``'s contract)."""
        if not self._tx:
            return 0
        fid, data = self._tx.pop(0)
        pid.contents.value = fid
        pdlc.contents.value = len(data)
        ctypes.memmove(buf, data, len(data))
        return 1

    def refresh_status(self) -> None:
        """Nothing to do: :attr:`snapshot` follows the board's frames."""

    def status(self) -> PilSnapshot:
        return self.snapshot

    # --- the fault injector's hooks -------------------------------------------------------

    def set_health(self, tx_errors: int = 0, rx_errors: int = 0, bus_off: bool = False,
                   error_passive: bool = False) -> None:
        if tx_errors or rx_errors or bus_off or error_passive:
            raise PilError("bus-health faults need the bxCAN's error counters: not on the PIL's serial link")

    def request_estop(self) -> None:
        """Board_Request ESTOP for the next tick (the board latches ESTOP at the tick after)."""
        post_request(self, "ESTOP")

    def clear_faults(self) -> None:
        """Board_Request CLEAR_FAULTS for the next tick (the board acts on it at the tick after)."""
        post_request(self, "CLEAR_FAULTS")

    def report_overrun(self) -> None:
        raise PilError("an injected overrun needs the SIL library's hook: not on the PIL image")


def qemu_version() -> str:
    """``qemu-system-arm --version``'s first line ('' if absent)."""
    try:
        r = subprocess.run([QEMU, "--version"], capture_output=True, text=True, timeout=30, check=False)
    except (OSError, subprocess.TimeoutExpired):
        return ""
    m = re.search(r"version\s+(\S+)", r.stdout)
    return m.group(1) if m else r.stdout.strip()


class LinkConfiguredSil:
    """The SIL library configured as the PIL image is (:func:`configure_over_link`: the same requests at
    the same ticks after init at the defaults), and its estop / clear sent as Board_Requests, so a SIL
    run and a PIL run of a scenario give the firmware the same frames on the same ticks. Everything
    else is the :class:`host.sil_lib.SilLib`'s."""

    def __init__(self, variant: str) -> None:
        self.lib = SilLib(variant)
        self._params: list[tuple[str, float]] = []
        self.link: LinkConfig | None = None

    def __getattr__(self, name: str) -> Any:
        return getattr(self.lib, name)

    def params_reset(self) -> None:
        self._params = []

    def param_set(self, key: str, value: float) -> None:
        self._params.append((key, float(value)))

    def init(self) -> None:
        self.lib.params_reset()
        self.lib.init()
        self.link = configure_over_link(self.lib, self.lib.variant, self._params)

    def request_estop(self) -> None:
        post_request(self.lib, "ESTOP")

    def clear_faults(self) -> None:
        post_request(self.lib, "CLEAR_FAULTS")
