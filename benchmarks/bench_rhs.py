"""Cost of one closed-loop RHS call of the compiled engine, per component.

Run: ``python benchmarks/bench_rhs.py [SCENARIO ...]`` (default: example2, example1,
benchmarks/data/user3x3.toml). Prints ns per call of the whole RHS (``_rhs_call``), of the
outputs alone (phi, controllers, saturation: ``_outputs_call``) and of the plant's psi
(the difference), each the best of 5 repeats of a compiled loop of calls at X(0).
"""

from __future__ import annotations

import sys
import time
from pathlib import Path

import numba
import numpy as np

from resilient_dsc import load_scenario
from resilient_dsc.sim.compiled import prepare
from resilient_dsc.sim.simulate import resolve_gains

HERE = Path(__file__).parent


def _loop(fn):
    @numba.njit
    def run(reps, t, X, dX, S, u, phi):
        acc = 0.0
        for r in range(reps):
            fn(t + r * 1e-9, X, dX, S, u, phi)
            acc += dX[0]
        return acc

    return run


def per_call_ns(mod, prep, fn, reps=200_000) -> float:
    S, x0 = prep.S, prep.x0
    X = mod.initial_state(S, x0, 0.0)
    dX = np.empty_like(X)
    u = np.zeros(x0.size)
    phi = np.zeros(x0.size)
    run = _loop(fn)
    run(10, 0.0, X, dX, S, u, phi)  # compile
    best = np.inf
    for _ in range(5):
        t0 = time.perf_counter()
        run(reps, 0.0, X, dX, S, u, phi)
        best = min(best, time.perf_counter() - t0)
    return best / reps * 1e9


def main(argv: list[str]) -> None:
    names = argv or ["example2", "example1", str(HERE / "data" / "user3x3.toml")]
    for name in names:
        sc = load_scenario(name)
        prep = prepare(sc.plant, resolve_gains(sc, None))
        mod = prep.plant.module
        whole = per_call_ns(mod, prep, mod._rhs_call)
        outputs = per_call_ns(mod, prep, mod._outputs_call)
        n = prep.layout.n_states
        print(
            f"{sc.name:>12}: {n:3d} states  RHS {whole:7.1f} ns  outputs (phi, controllers) "
            f"{outputs:7.1f} ns  plant psi + chain {whole - outputs:6.1f} ns"
        )


if __name__ == "__main__":
    main(sys.argv[1:])
