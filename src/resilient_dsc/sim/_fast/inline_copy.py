"""Numba's IR inliner, made to copy a callee's variable scope once per copy, not once per block.

The engine inlines its steppers, stages and right-hand side at the Numba IR level
(``inline="always"``). To inline a call, Numba's ``InlineWorker.inline_ir`` copies the
callee's IR block by block, each block with ``copy.deepcopy`` and a memo of its own. Every
block refers to the function's one scope, which holds every variable of the function, so
each block's copy copies the whole scope again: the work grows as blocks x variables, and
the variables grow with every inlining. In the engine's step loops this copying was about
half of the compile.

:func:`install` gives the inliner a ``deepcopy`` that copies the blocks of one IR with one
shared memo, so the scope is copied once per IR copy and every copied block refers to that
one copy, as the blocks of an IR Numba builds itself do. Nothing else changes: the inlined
IR, and so the machine code, are the same (the engine's saved arrays are bit-identical with
and without it, ``benchmarks/bitcheck.py``). A new block that was already copied, or whose
scope differs, starts a new memo, so two copies of one IR never share a block.
"""

from __future__ import annotations

import copy

from numba.core import inline_closurecall, ir


class _SharedScopeCopy:
    """``copy`` as ``inline_closurecall`` uses it (only ``deepcopy`` of an IR block)."""

    def __init__(self) -> None:
        self._scope: object | None = None
        self._memo: dict = {}

    def deepcopy(self, x, memo=None):
        if memo is not None or not isinstance(x, ir.Block):
            return copy.deepcopy(x, memo)
        if x.scope is not self._scope or id(x) in self._memo:
            # the first block of another IR copy: a memo of its own
            self._scope, self._memo = x.scope, {}
        return copy.deepcopy(x, self._memo)


def installed() -> bool:
    """Whether Numba's inliner copies through :class:`_SharedScopeCopy`."""
    return isinstance(getattr(inline_closurecall, "copy", None), _SharedScopeCopy)


def install() -> None:
    """Give Numba's inliner the shared-memo block copy (once per process; idempotent).

    Left alone when this Numba's inliner does not copy through a module-level ``copy``
    (another Numba layout): the compile is then as slow as before, never different.
    """
    if installed() or getattr(inline_closurecall, "copy", None) is not copy:
        return
    inline_closurecall.copy = _SharedScopeCopy()
