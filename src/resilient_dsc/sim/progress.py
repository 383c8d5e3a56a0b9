"""Progress of one long run on stderr: simulated time / horizon, RHS calls, rate, ETA.

``simulate(..., progress=True)`` (and ``resilient-dsc run``) report through :func:`reporter`:
a tqdm bar on stderr that appears only once the run has taken :data:`DELAY_S` seconds, so
short runs stay silent; when stderr is not a terminal there is no bar, only one final line
for runs that took longer than the delay.
"""

from __future__ import annotations

import sys
import time
from collections.abc import Callable, Iterator
from contextlib import contextmanager

DELAY_S = 2.0  #: seconds before anything is shown
BAR = "{desc}: t = {n:.4g}/{total:.4g} s |{bar}| {postfix} [{elapsed}<{remaining}]"


class RunProgress:
    """Callable ``(t, t_end, nfev)`` that drives a tqdm bar in simulated seconds."""

    def __init__(self, stream=None, delay: float = DELAY_S, label: str = "simulate"):
        self.stream = stream if stream is not None else sys.stderr
        self.delay = delay
        self.label = label
        self.start = time.perf_counter()
        self.bar = None
        self.t = 0.0
        self.t_end = None
        self.nfev = 0
        self._last = 0.0
        self.interactive = bool(getattr(self.stream, "isatty", lambda: False)())

    def __call__(self, t: float, t_end: float, nfev: int) -> None:
        self.t, self.t_end, self.nfev = t, t_end, nfev
        now = time.perf_counter()
        if now - self._last < 0.1:  # the reference path calls this after every step
            return
        self._last = now
        if not self.interactive or now - self.start < self.delay:
            return
        if self.bar is None:
            from tqdm import tqdm

            self.bar = tqdm(
                total=float(t_end),
                desc=self.label,
                unit="s sim",
                file=self.stream,
                bar_format=BAR,
                leave=False,
            )
        self.bar.n = float(t)
        self.bar.set_postfix_str(self._counts(now), refresh=False)
        self.bar.refresh()

    def _counts(self, now: float) -> str:
        wall = max(now - self.start, 1e-9)
        return f"{self.nfev:,} RHS calls, {self.nfev / wall:,.0f}/s"

    def close(self) -> None:
        """Close the bar; print one final line for a run that was slow enough to report."""
        now = time.perf_counter()
        if self.bar is not None:
            self.bar.close()
        if now - self.start >= self.delay and self.t_end is not None:
            print(
                f"{self.label}: t = {self.t:.6g}/{self.t_end:.6g} s, {self._counts(now)}, "
                f"{now - self.start:.1f} s",
                file=self.stream,
                flush=True,
            )


@contextmanager
def reporter(progress) -> Iterator[Callable | None]:
    """``progress`` as the integrators take it: None/False -> None, True -> a
    :class:`RunProgress` on stderr (closed on exit), a callable -> itself."""
    if progress is None or progress is False:
        yield None
        return
    if progress is True:
        rp = RunProgress()
        try:
            yield rp
        finally:
            rp.close()
        return
    if not callable(progress):
        raise TypeError(f"progress must be a bool or a callable, got {progress!r}")
    yield progress
