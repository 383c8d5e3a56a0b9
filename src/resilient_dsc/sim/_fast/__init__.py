"""Private helpers of the compiled path (:mod:`resilient_dsc.sim.compiled`).

* :mod:`.codegen` — the plant's psi / phi as data: one postfix program per distinct
  expression *shape* (numbers lifted into parameter tables, neighbours into index tables),
  read by the one compiled evaluator of ``plant_eval_src.py``;
* ``plant_eval_src.py``, ``driver_src.py``, ``sampled_src.py``, ``rosenbrock_src.py``,
  ``multistep_src.py`` — the engine's source text: the evaluator, the closed-loop right-hand
  side, the integrators and the sampled-data loop (never imported on their own);
* :mod:`.modules` — writes the one engine module into the on-disk cache keyed by its hash and
  imports it (Numba ``cache=True`` keeps the machine code next to it);
* :mod:`.system` — packs a closed loop (plant tables, gains, initial state) into the
  engine's named tuple ``System``;
* :mod:`.sparsity` — the structural pattern of the closed-loop Jacobian and a colouring of its
  columns, so the stiff methods' finite differences take one call per colour.
"""
