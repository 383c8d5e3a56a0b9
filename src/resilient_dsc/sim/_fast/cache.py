"""Where the compiled engine lives on disk (plain Python: no Numba import).

``$RESILIENT_DSC_CACHE/compiled``, else ``~/.cache/resilient-dsc/compiled``: the generated
engine module and Numba's cache files of its entry points (:mod:`.modules`). A cluster image
or a shared file system keeps this folder to skip the compile on every new host.
"""

from __future__ import annotations

import os
from pathlib import Path

CACHE_ENV = "RESILIENT_DSC_CACHE"


def cache_dir() -> Path:
    """Where generated modules and their Numba caches live."""
    base = os.environ.get(CACHE_ENV)
    root = Path(base) if base else Path.home() / ".cache" / "resilient-dsc"
    return root / "compiled"
