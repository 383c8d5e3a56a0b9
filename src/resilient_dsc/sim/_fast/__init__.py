"""Private helpers of the compiled path (:mod:`resilient_dsc.sim.compiled`).

* :mod:`.contract` — the engine's contract, written once in plain Python: carry slots, status
  and fault codes, opcodes, the closed-loop and controller-parameter layouts, the tableau
  records; emitted into the engine text and imported by name on the Python side;
* :mod:`.codegen` — the plant's psi / phi as data: one postfix program per distinct
  expression *shape* (numbers lifted into parameter tables, neighbours into index tables),
  read by the one compiled evaluator of ``plant_eval_src.py``;
* the ``*_src.py`` files — the engine's source text, joined in the order of
  :data:`.modules.ENGINE_SOURCES` (never imported on their own): the head, the evaluator, the
  closed-loop right-hand side, the recording, the carry, the one step loop, the explicit
  pairs, the parallel twins, the sampled-data loop, ROS34PW2 and LSODA; each
  opens with a prelude naming what it uses of the earlier ones (:mod:`.stepper`: the
  protocol of a stepper);
* :mod:`.modules` — writes the one engine module into the on-disk cache keyed by its hash and
  imports it (Numba ``cache=True`` keeps the machine code next to it);
* :mod:`.jitlaws` — the control laws and the fault health (:mod:`.health`) compiled from
  their own code objects;
* :mod:`.system` — packs a closed loop (plant tables, gains, initial state) into the
  engine's named tuple ``System``;
* :mod:`.sparsity` — the structural pattern of the closed-loop Jacobian and a colouring of its
  columns, so the stiff methods' finite differences take one call per colour.
"""
