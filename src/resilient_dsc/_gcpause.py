"""Python's cyclic garbage collector paused while a large loop is built.

Building the tables of a loop of many subsystems (a ``ring:10000``: 10^4 expression trees,
gain records, controllers and the compiled plant's programs) allocates millions of small
objects that hold no reference cycles. Each full collection the allocations trigger walks all
of them again: at N = 10^4 the collector took 1.2 to 1.7 s of the 2.5 s spent outside the
compiled kernel. Reference counting still frees everything at once; only cycles wait until the
block ends, when the collector is switched back on.

The pause is counted, so blocks may nest and threads may overlap: the collector is switched
back on when the last block ends, and only if it was on when the first began.
"""

from __future__ import annotations

import gc
import threading
from collections.abc import Iterator
from contextlib import contextmanager

_lock = threading.Lock()
_depth = 0
_was_enabled = False


@contextmanager
def gc_paused() -> Iterator[None]:
    """The cyclic collector off for the block (also a decorator: ``@gc_paused()``)."""
    global _depth, _was_enabled
    with _lock:
        if _depth == 0:
            _was_enabled = gc.isenabled()
            gc.disable()
        _depth += 1
    try:
        yield
    finally:
        with _lock:
            _depth -= 1
            if _depth == 0 and _was_enabled:
                gc.enable()


__all__ = ["gc_paused"]
