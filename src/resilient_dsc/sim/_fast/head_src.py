"""The engine module's head (source text): its imports, the jit decorators and the twin maker.

The first of :data:`.modules.ENGINE_SOURCES`; :mod:`.modules` puts the key line and the
contract's constants (:func:`.contract.engine_header`) above it. Every later source names
what it uses of this one in its prelude (``from .head_src import _inline, np, ...``).
"""

import math
import types

import numba
import numpy as np  # noqa: F401
from numba import prange  # noqa: F401

# names for the later sources (their preludes import them from here)
from resilient_dsc.sim._fast.contract import (  # noqa: F401
    LsodaLayout,
    LsodaWork,
    Record,
    RKWork,
    RosenbrockWork,
    SampledRows,
)
from resilient_dsc.sim._fast.jitlaws import (  # noqa: F401
    domination_init,
    domination_rhs,
    dsc_init,
    dsc_rhs,
    fault_health,
)
from resilient_dsc.sim._fast.stepper import STEPPER_PARTS  # noqa: F401
from resilient_dsc.sim._fast.system import System  # noqa: F401

# ``nogil``: threads run the entry points side by side (the runs of a batch)
_jit = numba.njit(cache=True, error_model="numpy", nogil=True)
_jit_parallel = numba.njit(cache=True, error_model="numpy", nogil=True, parallel=True)
_inline = numba.njit(cache=True, error_model="numpy", inline="always")
# a function that allocates nothing, called once per RHS or per grid row: compiled without the
# runtime's reference counting (Numba's ``_nrt=False``). Every array it reads belongs to its
# caller for the whole call; with counting, the atomic increments and decrements of the
# arrays it is passed (the system ``S`` alone holds 16) cost as much as a grid row's
# arithmetic. It calls only other such functions and inlined ones (the functions it calls are
# compiled without counting too). A function that allocates (``np.empty``, ``.copy()``) fails
# to compile under it ("NRT required but not enabled"), so nothing is left uncounted
_jit_leaf = numba.njit(cache=True, error_model="numpy", nogil=True, _nrt=False)


def _twin(fn, name, jit, **callees):
    """``fn`` compiled again by ``jit`` under its own ``name`` (own cache entry), with the
    jitted ``callees`` it names swapped for others: its parallel twin (with ``_jit_parallel``
    the ``prange`` loops over subsystems it inlines run on every core), or a stepper of the
    one step loop ``_drive``."""
    py = getattr(fn, "py_func", fn)  # a jitted function or a plain one (the step loop)
    env = dict(py.__globals__)
    env.update(callees)
    twin = types.FunctionType(py.__code__, env, name, py.__defaults__)
    twin.__qualname__ = name
    return jit(twin)


@_inline
def _sign(v):
    return 1.0 if v > 0 else (-1.0 if v < 0 else 0.0)


@_inline
def _pow(a, b):
    return math.pow(a, b)
