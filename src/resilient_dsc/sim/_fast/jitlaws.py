"""The control laws of :mod:`resilient_dsc.control.laws` (and the fault health of :mod:`.health`),
compiled by Numba.

Each compiled function is built from the *same code object* as the law the reference path
runs (``laws.dsc_rhs.__code__`` ...), with a globals table in which the helpers it calls
(``tanh2_over_z``, ``H_term``) are their compiled twins. Nothing is re-written, so the two
paths cannot drift (ARCHITECTURE: one source of truth); the generated modules import these
names, and their ``cache=True`` machine code embeds them.
"""

from __future__ import annotations

import types

import numba
import numpy as np

from ...control import laws
from . import health

#: IEEE inf/NaN instead of raising (the driver checks); inlined at Numba-IR level, which is
#: ~9x faster than a call per law (array-view arguments are not materialised)
_OPTIONS = {"error_model": "numpy", "inline": "always"}


def _compiled(fn, **callees):
    env = dict(fn.__globals__)
    env.update(callees)
    clone = types.FunctionType(fn.__code__, env, fn.__name__, fn.__defaults__)
    clone.__doc__ = fn.__doc__
    return numba.njit(**_OPTIONS)(clone)


tanh2_over_z = _compiled(laws.tanh2_over_z)
H_term = _compiled(laws.H_term)
dsc_rhs = _compiled(laws.dsc_rhs, tanh2_over_z=tanh2_over_z, H_term=H_term)
dsc_init = _compiled(laws.dsc_init)
domination_rhs = _compiled(laws.domination_rhs)
domination_init = _compiled(laws.domination_init)
#: the fault health factor of :mod:`.health` (NumPy's ``fmod``: Numba has no ``math.fmod``)
fault_health = _compiled(health.fault_health, fmod=np.fmod)

__all__ = [
    "H_term",
    "domination_init",
    "domination_rhs",
    "dsc_init",
    "dsc_rhs",
    "fault_health",
    "tanh2_over_z",
]
