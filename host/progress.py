"""A small progress indicator for long runs (stderr; a one-line bar on a TTY, periodic lines otherwise)."""

from __future__ import annotations

import sys
import time
from typing import TextIO


class Progress:
    """Call with ``(done, total)`` (e.g. simulated seconds). Silent for the first ``delay_s`` of wall time.

    On a TTY it redraws one line (``\\r``); otherwise it prints a line every ``every_s`` seconds.
    """

    def __init__(
        self, label: str, stream: TextIO | None = None, delay_s: float = 2.0, every_s: float = 5.0
    ) -> None:
        self.label = label
        self.stream = stream if stream is not None else sys.stderr
        self.tty = bool(getattr(self.stream, "isatty", lambda: False)())
        self.delay_s = delay_s
        self.every_s = every_s
        self.t0 = time.monotonic()
        self.last = -1e9
        self.drawn = False

    def __call__(self, done: float, total: float) -> None:
        now = time.monotonic()
        el = now - self.t0
        if el < self.delay_s and done < total:
            return
        if not self.tty and now - self.last < self.every_s and done < total:
            return
        if done >= total and not self.drawn:
            return  # finished before anything was shown
        self.last = now
        frac = done / total if total > 0 else 1.0
        rate = done / el if el > 0 else 0.0
        eta = (total - done) / rate if rate > 0 else 0.0
        if self.tty:
            w = 30
            bar = "#" * int(frac * w) + "-" * (w - int(frac * w))
            self.stream.write(
                f"\r{self.label} [{bar}] {frac * 100:5.1f}% {done:.1f}/{total:.1f} s "
                f"({rate:.1f}x, {eta:.0f} s left) "
            )
            if done >= total:
                self.stream.write("\n")
        else:
            self.stream.write(
                f"{self.label}: {done:.1f}/{total:.1f} s simulated ({frac * 100:.0f}%, {rate:.1f}x)\n"
            )
        self.stream.flush()
        self.drawn = True
