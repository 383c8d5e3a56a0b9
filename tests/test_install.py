"""The environment ``make`` installs loads its heavy imports from compiled bytecode.

Where ``PYTHONDONTWRITEBYTECODE`` is set (CI machines set it) Python never writes ``.pyc``
files, and an install without them makes every process (a CLI call, a test worker, a Dask
worker) compile NumPy, SciPy and Numba from source again: ``run example2`` as a process took
5.7 s without them and 2.3 s with them (docs/performance.md). The Makefile installs with
``--compile-bytecode`` and compiles the package's own sources per command.
"""

from __future__ import annotations

import importlib
import importlib.util
from pathlib import Path

import pytest

HEAVY = ("numpy", "scipy.integrate", "scipy.stats", "numba", "matplotlib", "resilient_dsc.sim")


@pytest.mark.parametrize("name", HEAVY)
def test_heavy_import_has_its_bytecode(name):
    source = importlib.import_module(name).__file__
    cached = Path(importlib.util.cache_from_source(source))
    assert cached.is_file(), (
        f"{name} has no compiled bytecode ({cached}): every process compiles it from source; "
        "install with `make` (uv pip install --compile-bytecode) or run "
        "`python -m compileall -q <site-packages> src`"
    )
