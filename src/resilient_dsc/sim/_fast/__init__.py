"""Private helpers of the compiled path (:mod:`resilient_dsc.sim.compiled`).

* :mod:`.codegen` — plant psi / phi from the safe expression trees, one generated loop per
  distinct expression *shape* (numbers lifted into parameter tables, neighbours into index
  tables), so N = 10^4 pendulums compile as one small function;
* :mod:`.driver_src` — the closed-loop right-hand side and the embedded Runge–Kutta driver,
  appended to each generated module (text, never imported on its own);
* :mod:`.modules` — writes the generated module into the on-disk cache keyed by its hash and
  imports it (Numba ``cache=True`` keeps the machine code next to it);
* :mod:`.system` — packs a closed loop (plant tables, gains, initial state) into arrays.
"""
