"""Where a real-time plant step went when it took too long: a measure-and-report probe (:func:`sim.plant.run_realtime`).

Per tick the loop calls :meth:`StallProbe.begin` before the step and :meth:`StallProbe.end` after it. Begin reads
the thread's scheduler accounting (``/proc/thread-self/schedstat``: ns on a CPU, ns runnable but waiting for
one) and its ``getrusage(RUSAGE_THREAD)`` (context switches, page faults): one ``pread`` and one syscall. A
step longer than ``threshold_s`` becomes a :class:`Stall` with its wall time split into **cpu** (the thread
ran), **runq** (runnable, no CPU given: higher-priority threads, the CPU stolen by the hypervisor, throttling)
and **blocked** (asleep in the kernel: a blocking read/write/poll, a lock, a page-in), the context switches and
faults in it, the machine's steal time over it (``/proc/stat``, sampled by the watchdog), and the Python stack
where the step was when it had lasted ``threshold_s`` (a watchdog thread samples ``sys._current_frames``; it
needs the GIL, which a thread blocked in a syscall has released). Linux only; elsewhere the split is None.
"""

from __future__ import annotations

import os
import resource
import sys
import threading
import time
import traceback
from collections import deque
from dataclasses import dataclass, field
from typing import Any

#: Stalls kept (the first ones; later ones are only counted): bounded memory over any run length.
MAX_STALLS = 200


@dataclass
class Stall:
    """One plant step longer than the probe's threshold (times in s)."""

    t_s: float  # plant (simulated) time at the step's start
    wall_s: float  # the step's wall time
    cpu_s: float | None  # on a CPU (schedstat)
    runq_s: float | None  # runnable, waiting for a CPU (schedstat)
    blocked_s: float | None  # neither: asleep in the kernel (wall - cpu - runq)
    voluntary_switches: int  # the thread gave the CPU up (blocked)
    involuntary_switches: int  # the CPU was taken from it (preempted)
    minor_faults: int
    major_faults: int  # page-ins from disk
    steal_s: float | None  # the machine's steal time over the step, all CPUs (/proc/stat, watchdog samples)
    stack: list[str] = field(default_factory=list)  # "file:line function", outermost first ([] if none taken)

    def as_dict(self) -> dict[str, Any]:
        """JSON-friendly, times in ms."""
        def ms(v: float | None) -> float | None:
            return None if v is None else round(v * 1e3, 3)

        return {"t_s": round(self.t_s, 3), "wall_ms": ms(self.wall_s), "cpu_ms": ms(self.cpu_s),
                "runq_ms": ms(self.runq_s), "blocked_ms": ms(self.blocked_s),
                "voluntary_switches": self.voluntary_switches, "involuntary_switches": self.involuntary_switches,
                "minor_faults": self.minor_faults, "major_faults": self.major_faults,
                "steal_ms": ms(self.steal_s), "stack": self.stack}


def _read_steal_s() -> float | None:
    """Total steal time of all CPUs since boot, s (the ``cpu`` line of /proc/stat, USER_HZ ticks)."""
    try:
        with open("/proc/stat", "rb") as f:
            fields = f.readline().split()
        return int(fields[8]) / os.sysconf("SC_CLK_TCK")
    except (OSError, ValueError, IndexError):
        return None


class StallProbe:
    """Split long real-time steps into cpu / runq / blocked and say where they were (module docstring).

    Use from the stepping thread: :meth:`start`, then per tick :meth:`begin` / :meth:`end`, then :meth:`stop`.
    ``threshold_s``: a step longer than this is a stall; ``sample_s``: the watchdog's period."""

    def __init__(self, threshold_s: float = 20e-3, sample_s: float = 5e-3) -> None:
        self.threshold_s = threshold_s
        self.sample_s = sample_s
        self.stalls: list[Stall] = []
        self.count = 0  # every stall, also those past MAX_STALLS
        self.worst_wall_s = 0.0
        self._fd: int | None = None
        self._tid = 0
        self._t0 = 0.0
        self._pt_s = 0.0
        self._sched0: tuple[int, int] | None = None
        self._ru0: Any = None
        self._busy = False  # a step is running (read by the watchdog)
        self._step_id = 0
        self._stack: tuple[int, list[str]] | None = None  # (step id, stack) taken by the watchdog
        self._steal: deque[tuple[float, float]] = deque(maxlen=2048)  # (monotonic s, steal s): 10 s at 5 ms
        self._stop = threading.Event()
        self._thread: threading.Thread | None = None
        self._run0: tuple[tuple[int, int] | None, float] = (None, 0.0)
        #: the whole loop (start to stop): wall time, and the stepping thread's time on a CPU and runnable (s)
        self.loop_wall_s = 0.0
        self.loop_cpu_s: float | None = None
        self.loop_runq_s: float | None = None

    def _sched(self) -> tuple[int, int] | None:
        if self._fd is None:
            return None
        try:
            run, wait, _ = os.pread(self._fd, 128, 0).split()
            return int(run), int(wait)
        except (OSError, ValueError):
            return None

    def start(self) -> None:
        """Open this thread's schedstat and start the watchdog."""
        self._tid = threading.get_ident()
        try:
            self._fd = os.open("/proc/thread-self/schedstat", os.O_RDONLY)
        except OSError:
            self._fd = None
        self._run0 = self._sched(), time.monotonic()
        self._thread = threading.Thread(target=self._watch, name="stall-probe", daemon=True)
        self._thread.start()

    def stop(self) -> None:
        """Stop the watchdog and close the file."""
        self._stop.set()
        if self._thread is not None:
            self._thread.join(timeout=5.0)
        s1, s0 = self._sched(), self._run0[0]
        self.loop_wall_s = time.monotonic() - self._run0[1]
        if s1 is not None and s0 is not None:
            self.loop_cpu_s, self.loop_runq_s = (s1[0] - s0[0]) * 1e-9, (s1[1] - s0[1]) * 1e-9
        if self._fd is not None:
            os.close(self._fd)
            self._fd = None

    def _watch(self) -> None:
        taken = -1
        while not self._stop.wait(self.sample_s):
            now = time.monotonic()
            st = _read_steal_s()
            if st is not None:
                self._steal.append((now, st))
            sid = self._step_id
            if self._busy and sid != taken and now - self._t0 > self.threshold_s:
                frame = sys._current_frames().get(self._tid)
                if frame is not None and self._busy and self._step_id == sid:
                    self._stack = (sid, [f"{os.path.basename(fs.filename)}:{fs.lineno} {fs.name}"
                                         for fs in traceback.extract_stack(frame)][-12:])
                    taken = sid

    def begin(self, t_s: float) -> None:
        """Before a step at plant time ``t_s``."""
        self._sched0 = self._sched()
        self._ru0 = resource.getrusage(resource.RUSAGE_THREAD) if hasattr(resource, "RUSAGE_THREAD") else None
        self._pt_s = t_s
        self._step_id += 1
        self._t0 = time.monotonic()
        self._busy = True

    def end(self) -> float:
        """After the step; returns its wall time (s) and records a stall if it was longer than the threshold."""
        t1 = time.monotonic()
        self._busy = False
        wall = t1 - self._t0
        if wall <= self.threshold_s:
            return wall
        self.count += 1
        self.worst_wall_s = max(self.worst_wall_s, wall)
        if len(self.stalls) >= MAX_STALLS:
            return wall
        s1 = self._sched()
        cpu = runq = blocked = None
        if s1 is not None and self._sched0 is not None:
            cpu = (s1[0] - self._sched0[0]) * 1e-9
            runq = (s1[1] - self._sched0[1]) * 1e-9
            blocked = max(0.0, wall - cpu - runq)
        vol = inv = mnf = mjf = 0
        if self._ru0 is not None:
            ru = resource.getrusage(resource.RUSAGE_THREAD)
            vol, inv = ru.ru_nvcsw - self._ru0.ru_nvcsw, ru.ru_nivcsw - self._ru0.ru_nivcsw
            mnf, mjf = ru.ru_minflt - self._ru0.ru_minflt, ru.ru_majflt - self._ru0.ru_majflt
        steal = self._steal_between(self._t0, t1)
        stack = self._stack[1] if self._stack is not None and self._stack[0] == self._step_id else []
        self.stalls.append(Stall(self._pt_s, wall, cpu, runq, blocked, vol, inv, mnf, mjf, steal, stack))
        return wall

    def _steal_between(self, a: float, b: float) -> float | None:
        """Steal time between the watchdog's last sample before ``a`` and its first after ``b`` (None: no pair)."""
        st1 = _read_steal_s()
        samples = list(self._steal)
        before = [s for t, s in samples if t <= a]
        if not before or st1 is None:
            return None
        return st1 - before[-1]

    def summary(self) -> dict[str, Any]:
        """Counts and the kept stalls, JSON-friendly."""
        def share(v: float | None) -> float | None:
            return None if v is None or self.loop_wall_s <= 0 else round(v / self.loop_wall_s, 4)

        return {"loop_wall_s": round(self.loop_wall_s, 3), "loop_cpu_share": share(self.loop_cpu_s),
                "loop_runq_share": share(self.loop_runq_s),
                "threshold_ms": self.threshold_s * 1e3, "stalls": self.count,
                "worst_ms": round(self.worst_wall_s * 1e3, 3), "kept": [s.as_dict() for s in self.stalls]}
