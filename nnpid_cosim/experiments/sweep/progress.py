"""The progress meter of every campaign (``reproduce`` and ``sweep``): a bar with the rate
and the time left on a terminal, plain lines otherwise (:class:`Progress`)."""

from __future__ import annotations

import math
import sys
import time
from collections import Counter
from typing import Any

__all__ = ["Progress"]


def _hms(seconds: float) -> str:
    if not math.isfinite(seconds):
        return "--:--"
    seconds = int(round(seconds))
    h, rest = divmod(seconds, 3600)
    m, s = divmod(rest, 60)
    return f"{h}:{m:02d}:{s:02d}" if h else f"{m:02d}:{s:02d}"


class Progress:
    """A bar with the rate and time left on a terminal; plain lines (every ``interval`` s)
    otherwise.

    Parameters
    ----------
    total : int
        Runs to do.
    stream : file-like, optional
        Where it goes (default stderr).
    interval : float
        Seconds between two plain lines (s).
    """

    def __init__(self, total: int, stream: Any = None, interval: float = 10.0) -> None:
        self.total = total
        self.done = 0
        self.counts: Counter[str] = Counter()
        self.start = time.perf_counter()
        self.stream = stream if stream is not None else sys.stderr
        self.tty = bool(getattr(self.stream, "isatty", lambda: False)())
        self.interval = interval
        self.last = -math.inf

    def text(self) -> str:
        elapsed = time.perf_counter() - self.start
        rate = self.done / elapsed if elapsed > 0 else 0.0
        left = (self.total - self.done) / rate if rate > 0 else math.inf
        extra = ", ".join(f"{self.counts[k]} {k}" for k in ("diverged", "failed") if self.counts[k])
        return (
            f"{self.done}/{self.total} runs {100 * self.done / max(self.total, 1):5.1f}% "
            f"{rate:6.2f} runs/s, elapsed {_hms(elapsed)}, left {_hms(left)}"
            + (f" ({extra})" if extra else "")
        )

    def update(self, result: Any) -> None:
        self.done += 1
        self.counts[result.status] += 1
        now = time.perf_counter()
        if self.tty:
            width = 30
            filled = int(width * self.done / max(self.total, 1))
            bar = "#" * filled + "." * (width - filled)
            self.stream.write(f"\r[{bar}] {self.text()}"[:160].ljust(100))
            if self.done == self.total:
                self.stream.write("\n")
        elif self.done == self.total or now - self.last >= self.interval or self.done == 1:
            self.stream.write(self.text() + "\n")
            self.last = now
        self.stream.flush()

    def close(self) -> None:
        if self.tty and self.done != self.total:
            self.stream.write("\n")
            self.stream.flush()
