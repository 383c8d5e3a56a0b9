"""A plain text progress bar on stderr: done/total, already done, failures, rate, ETA."""

from __future__ import annotations

import sys
import time
from typing import TextIO

WIDTH = 30  #: characters of the bar
QUIET_INTERVAL = 5.0  #: seconds between lines when stderr is not a terminal


def format_eta(seconds: float | None) -> str:
    """``H:MM:SS`` (``--:--:--`` when unknown)."""
    if seconds is None or seconds != seconds or seconds == float("inf"):
        return "--:--:--"
    s = int(round(seconds))
    return f"{s // 3600}:{s % 3600 // 60:02d}:{s % 60:02d}"


class Progress:
    """Counts finished simulations (one per (run, controller) row); redraws in place on a terminal.

    Parameters
    ----------
    total : int
        Rows of the whole sweep.
    already : int
        Rows found in the output folder (resume); shown separately, not in the rate.
    """

    def __init__(
        self, total: int, already: int = 0, stream: TextIO | None = None, enabled: bool = True
    ):
        self.total, self.already = total, already
        self.done_now, self.failed = 0, 0
        self.stream = stream if stream is not None else sys.stderr
        self.enabled = enabled
        self.tty = bool(getattr(self.stream, "isatty", lambda: False)())
        self.t0 = time.perf_counter()
        self._last = -1e9

    @property
    def done(self) -> int:
        return self.already + self.done_now

    def rate(self) -> float:
        """Rows per second in this session."""
        dt = time.perf_counter() - self.t0
        return self.done_now / dt if dt > 0 else 0.0

    def line(self) -> str:
        frac = self.done / self.total if self.total else 1.0
        fill = int(round(WIDTH * frac))
        rate = self.rate()
        left = self.total - self.done
        eta = left / rate if rate > 0 else (0.0 if left == 0 else None)
        return (
            f"sweep [{'#' * fill}{'.' * (WIDTH - fill)}] {self.done}/{self.total} simulations "
            f"({self.already} already done) failed {self.failed} | {rate:.2f} sims/s | "
            f"ETA {format_eta(eta)}"
        )

    def start(self) -> None:
        self.draw(force=True)

    def update(self, rows: int, failed: int = 0) -> None:
        self.done_now += rows
        self.failed += failed
        self.draw()

    def draw(self, force: bool = False) -> None:
        if not self.enabled:
            return
        now = time.perf_counter()
        if self.tty:
            self.stream.write("\r" + self.line())
        elif force or now - self._last >= QUIET_INTERVAL or self.done == self.total:
            self.stream.write(self.line() + "\n")
            self._last = now
        else:
            return
        self.stream.flush()

    def close(self) -> None:
        if not self.enabled:
            return
        if self.tty:
            self.stream.write("\r" + self.line() + "\n")
        elif self.done != self.total or self.done_now == 0:
            self.stream.write(self.line() + "\n")
        self.stream.flush()
