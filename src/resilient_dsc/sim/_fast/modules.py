"""The compiled engine as one module on disk, keyed by the hash of its source (compile once).

The module text is: a fixed header (imports; the law functions of
:mod:`resilient_dsc.control.laws` compiled from their own code objects by :mod:`.jitlaws`, so
the compiled driver runs the very same functions as the reference path), the plant evaluator
of ``plant_eval_src.py`` (a plant is data: :mod:`.codegen` turns it into tables) and the
integrators (``driver_src.py``, ``sampled_src.py``, ``rosenbrock_src.py``). None of it depends
on a plant, so there is one module per version of the engine: its file name is
``rdsc_<sha256[:20]>.py`` of that text plus the Numba version and the hash of ``laws.py`` and
``jitlaws.py``, so a change of the law, an integrator or Numba gives a new module, while every
plant of every later run imports the same one and Numba's ``cache=True`` loads its machine
code from ``__pycache__`` beside it.

Directory: ``$RESILIENT_DSC_CACHE/compiled`` or ``~/.cache/resilient-dsc/compiled``.
"""

from __future__ import annotations

import hashlib
import importlib.util
import os
import sys
import tempfile
from functools import lru_cache
from pathlib import Path
from types import ModuleType

import numba

from ...control import laws

CACHE_ENV = "RESILIENT_DSC_CACHE"

_HEADER = '''"""The compiled engine of resilient_dsc.sim._fast (made from its sources)."""
# key: numba {numba}, laws.py + jitlaws.py {laws}
import math
import types

import numba
import numpy as np
from numba import prange

from resilient_dsc.sim._fast.jitlaws import dsc_init, dsc_rhs, domination_init, domination_rhs
from resilient_dsc.sim._fast.system import System

_jit = numba.njit(cache=True, error_model="numpy")
_jit_parallel = numba.njit(cache=True, error_model="numpy", parallel=True)
_inline = numba.njit(cache=True, error_model="numpy", inline="always")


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


'''


def cache_dir() -> Path:
    """Where generated modules and their Numba caches live."""
    base = os.environ.get(CACHE_ENV)
    root = Path(base) if base else Path.home() / ".cache" / "resilient-dsc"
    return root / "compiled"


def _digest(text: str) -> str:
    return hashlib.sha256(text.encode()).hexdigest()


#: source files of the engine, in module order (each uses the names of those before it;
#: a function is compiled when first called)
ENGINE_SOURCES = (
    "plant_eval_src.py",  # psi_all / phi_all from the plant's tables
    "driver_src.py",  # the closed-loop RHS, the explicit pairs, recording, checks, carry
    "sampled_src.py",  # the sampled-data real loop
    "rosenbrock_src.py",  # the stiff Rosenbrock-W integrator
    "multistep_src.py",  # LSODA: Adams / BDF with automatic switching
)


@lru_cache(maxsize=1)
def module_source() -> str:
    """Text of the engine module (header, plant evaluator, integrators)."""
    deps = Path(laws.__file__).read_text() + Path(__file__).with_name("jitlaws.py").read_text()
    laws_hash = _digest(deps)[:16]
    here = Path(__file__).parent
    body = "\n\n".join((here / name).read_text() for name in ENGINE_SOURCES)
    return _HEADER.format(numba=numba.__version__, laws=laws_hash) + body


def engine_module() -> ModuleType:
    """The compiled engine (written to the cache and imported once per process)."""
    return load_module(module_source())


def load_module(source: str) -> ModuleType:
    """Write ``source`` into the cache (once, atomically) and import it."""
    name = "rdsc_" + _digest(source)[:20]
    mod = sys.modules.get(name)
    if mod is not None:
        return mod
    folder = cache_dir()
    folder.mkdir(parents=True, exist_ok=True)
    path = folder / f"{name}.py"
    if not path.exists() or path.read_text() != source:
        fd, tmp = tempfile.mkstemp(dir=folder, suffix=".tmp")
        with os.fdopen(fd, "w") as fh:
            fh.write(source)
        os.replace(tmp, path)
    spec = importlib.util.spec_from_file_location(name, path)
    mod = importlib.util.module_from_spec(spec)
    sys.modules[name] = mod
    try:
        spec.loader.exec_module(mod)
    except BaseException:
        sys.modules.pop(name, None)
        raise
    return mod
