"""Processes of a run: stopping a child (``nsm_linux``) and real-time scheduling of this one.

Below the loops (:mod:`host.realtime`) and the HIL scripts (``hil.common`` re-exports
:func:`realtime_process`), with the standard library only.
"""

from __future__ import annotations

import contextlib
import gc
import os
import signal
import subprocess
from collections.abc import Iterator
from typing import Any


def stop_process(proc: subprocess.Popen[str], timeout_s: float = 5.0) -> tuple[int | None, str]:
    """SIGINT (nsm_linux estops and exits), wait ``timeout_s``, else kill; returns ``(exit code, stderr)``."""
    if proc.poll() is None:
        proc.send_signal(signal.SIGINT)
    try:
        _, err = proc.communicate(timeout=timeout_s)
    except subprocess.TimeoutExpired:
        proc.kill()
        _, err = proc.communicate(timeout=5)
    return proc.returncode, err or ""


@contextlib.contextmanager
def realtime_process(prio: int = 40) -> Iterator[bool]:
    """SCHED_FIFO ``prio`` (if allowed) and no cyclic GC pauses inside the block; yields whether FIFO was granted."""
    got = False
    old: tuple[int, Any] | None = None
    if prio > 0 and hasattr(os, "sched_setscheduler"):
        try:
            old = (os.sched_getscheduler(0), os.sched_getparam(0))
            os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(prio))
            got = True
        except OSError:
            old = None
    was = gc.isenabled()
    gc.disable()
    try:
        yield got
    finally:
        if was:
            gc.enable()
        if old is not None:
            with contextlib.suppress(OSError):
                os.sched_setscheduler(0, old[0], old[1])
