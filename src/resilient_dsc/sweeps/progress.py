"""Sweep progress on stderr with tqdm: done/total, already done, failures, rate, ETA.

On a terminal a tqdm bar redraws in place; elsewhere (a log file, a pipe, a test) nothing
is printed while the sweep runs and one final line says what was done.
"""

from __future__ import annotations

import sys
import time
from typing import TextIO

from tqdm import tqdm


def format_eta(seconds: float | None) -> str:
    """``H:MM:SS`` (``--:--:--`` when unknown)."""
    if seconds is None or seconds != seconds or seconds == float("inf"):
        return "--:--:--"
    s = int(round(seconds))
    return f"{s // 3600}:{s % 3600 // 60:02d}:{s % 60:02d}"


class Progress:
    """Counts finished simulations (one per (run, controller) row).

    Parameters
    ----------
    total : int
        Rows of the whole sweep.
    already : int
        Rows found in the output folder (resume); counted in done/total, not in the rate.
    stream : text stream, optional
        Default ``sys.stderr``; a bar only when it is a terminal.
    enabled : bool
        False: print nothing at all.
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
        self.bar: tqdm | None = None

    @property
    def done(self) -> int:
        return self.already + self.done_now

    def rate(self) -> float:
        """Rows per second in this session."""
        dt = time.perf_counter() - self.t0
        return self.done_now / dt if dt > 0 else 0.0

    def line(self) -> str:
        """The final line (and the text of the bar's counters)."""
        rate = self.rate()
        left = self.total - self.done
        eta = left / rate if rate > 0 else (0.0 if left == 0 else None)
        return (
            f"sweep: {self.done}/{self.total} simulations ({self.already} already done) "
            f"failed {self.failed} | {rate:.2f} sims/s | "
            f"{'ETA ' + format_eta(eta) if left else 'took ' + format_eta(self.elapsed())}"
        )

    def elapsed(self) -> float:
        return time.perf_counter() - self.t0

    def start(self) -> None:
        self.t0 = time.perf_counter()
        if self.enabled and self.tty:
            self.bar = tqdm(
                total=self.total,
                initial=self.already,
                file=self.stream,
                desc="sweep",
                unit="sim",
                dynamic_ncols=True,
                smoothing=0.1,
                bar_format="{desc} {percentage:3.0f}%|{bar}| {n_fmt}/{total_fmt} simulations "
                "[{elapsed}<{remaining}, {rate_fmt}]",
            )
            self._postfix()

    def _postfix(self) -> None:
        self.bar.set_description_str(
            f"sweep ({self.already} already done, failed {self.failed})", refresh=False
        )

    def update(self, rows: int, failed: int = 0) -> None:
        self.done_now += rows
        self.failed += failed
        if self.bar is not None:
            if failed:
                self._postfix()
            self.bar.update(rows)

    def close(self) -> None:
        if not self.enabled:
            return
        if self.bar is not None:
            self._postfix()
            self.bar.close()
            self.bar = None
        self.stream.write(self.line() + "\n")
        self.stream.flush()
