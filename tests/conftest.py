"""Suite-wide set-up: with pytest-xdist (``make test`` runs ``-n 2``) the compiled engine's
entry points, its parallel twins included, are compiled once, on both cores, before the
workers start (each worker would otherwise compile the same entry points at the same time)."""

from __future__ import annotations

import time


def pytest_sessionstart(session):
    config = session.config
    if hasattr(config, "workerinput") or not getattr(config.option, "numprocesses", None):
        return  # an xdist worker, or a plain run (it compiles what it calls)
    from resilient_dsc.warm import ALL_JOBS, warm_engine

    say = config.pluginmanager.get_plugin("terminalreporter")
    write = say.write_line if say is not None else print
    t0 = time.perf_counter()
    # the default jobs and the parallel twins (the large-loop tests run them)
    warm_engine(list(ALL_JOBS), processes=2, progress=write)
    write(f"engine: compiled or loaded in {time.perf_counter() - t0:.1f} s")
