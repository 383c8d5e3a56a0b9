"""Cost of one closed-loop RHS call of the compiled engine, per component.

Run: ``python benchmarks/bench_rhs.py [SCENARIO ...]`` (default: example2, example1,
benchmarks/data/user3x3.toml, ring:200). Prints ns per call of the whole RHS (``_rhs_call``),
of the outputs (phi, controllers, saturation: ``_outputs_call``), of phi_i(t) alone
(``_phi``), of the controllers alone (``_controllers``), of the plant's psi alone
(``psi_all``) and of the rest (the chain x_{i,j+1}, u_i and the saturation: whole - outputs
- psi), each the best of 5 repeats of a compiled loop of calls at X(0) (``t`` moves by 1e-9
per call, so the cache of phi_i(t) never hits). Each part is a real call with the system
``S`` as argument, a cost the integrators, which inline the RHS, do not pay.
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
DEFAULT = ["example2", "example1", str(HERE / "data" / "user3x3.toml"), "ring:200"]


def _loop(fn):
    @numba.njit
    def run(reps, t, X, dX, S, u, phi):
        acc = 0.0
        for r in range(reps):
            fn(t + r * 1e-9, X, dX, S, u, phi)
            acc += dX[0] + phi[0] + u[0]
        return acc

    return run


def _components(mod):
    """Compiled callables ``(t, X, dX, S, u, phi)`` of each part of the RHS, by name."""
    phi_fn, ctrl_fn, psi_fn = mod._phi, mod._controllers, mod.psi_all

    @numba.njit
    def phi_only(t, X, dX, S, u, phi):
        phi_fn(t, S, phi)

    @numba.njit
    def controllers_only(t, X, dX, S, u, phi):
        ctrl_fn(X, dX, S.layout, S.controller_params, u, phi)

    @numba.njit
    def psi_only(t, X, dX, S, u, phi):
        psi_fn(t, X, u, dX, S.psi_ints, S.psi_floats, S.psi_meta, S.stack)

    return {
        "rhs": mod._rhs_call,
        "outputs": mod._outputs_call,
        "phi": phi_only,
        "controllers": controllers_only,
        "psi": psi_only,
    }


def per_call_ns(mod, prep, fn, reps: int) -> float:
    S, x0 = prep.S, prep.x0
    X = mod.initial_state(S, x0, 0.0)
    dX = np.empty_like(X)
    N = prep.layout.sysint.shape[0]
    u = np.zeros(N)
    phi = np.zeros(N)
    mod._outputs_call(0.0, X, dX, S, u, phi)  # phi and u at X(0) for the parts that read them
    run = _loop(fn)
    run(10, 0.0, X, dX, S, u, phi)  # compile
    best = np.inf
    for _ in range(5):
        t0 = time.perf_counter()
        run(reps, 0.0, X, dX, S, u, phi)
        best = min(best, time.perf_counter() - t0)
    return best / reps * 1e9


def main(argv: list[str]) -> None:
    print(f"load average {' '.join(f'{v:.2f}' for v in __import__('os').getloadavg())}")
    for name in argv or DEFAULT:
        sc = load_scenario(name)
        prep = prepare(sc.plant, resolve_gains(sc, None))
        mod = prep.plant.module
        n = prep.layout.n_states
        reps = max(2_000, 200_000 * 18 // n)
        ns = {k: per_call_ns(mod, prep, fn, reps) for k, fn in _components(mod).items()}
        rest = ns["rhs"] - ns["outputs"] - ns["psi"]
        print(
            f"{sc.name:>12}: {n:5d} states  RHS {ns['rhs']:8.1f} ns  outputs {ns['outputs']:8.1f}"
            f" (phi {ns['phi']:7.1f}, controllers {ns['controllers']:7.1f})"
            f"  psi {ns['psi']:8.1f}  chain {rest:6.1f}"
        )


if __name__ == "__main__":
    main(sys.argv[1:])
