"""Robustness of many runs: the compiled batch, with trajectories only when needed.

A formula made of the fragments the compiled batch already reduces in compiled code while it
samples the grid (``always[T-5:T](abs(x{i}_1) < c)``: the ultimate bound;
``always(abs(u{i}) <= c)``: the peak |u|; and ``and``/``or``/``not`` of them, which covers
both shorthands) is evaluated from each run's metrics: one compiled batch over all
cores, no trajectory kept. Any other formula needs the signals it reads on the output grid:
its runs go through :func:`~resilient_dsc.sim.batch.simulate_batch` with
``return_trajectories=True`` (compiled, one run at a time, :data:`CHUNK` runs held at once),
and each run's trajectory is dropped once its robustness is known.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from typing import Any

from ..scenarios import Scenario, load_scenario
from .requirement import Requirement, loop_signal_names

CHUNK = 64  #: runs whose trajectories are held at once when a formula needs them


def robustness_batch(
    scenario: Scenario | str,
    variations: Sequence[Mapping[str, Any]],
    requirement: Requirement,
    *,
    controller: str | None = None,
    workers: int | None = None,
    **settings: Any,
) -> list[dict[str, Any]]:
    """:func:`~resilient_dsc.sim.batch.simulate_batch` runs, each with ``"robustness"``.

    ``settings``: the batch's ``horizon``, ``method``, ``rtol``, ... keywords. Robustness is
    -inf for a run that did not reach the horizon.
    """
    from ..sim.batch import simulate_batch

    if not isinstance(scenario, Scenario):
        scenario = load_scenario(scenario)
    kinds = [controller or s.controller.kind for s in scenario.subsystems]
    requirement.check_signals(loop_signal_names(scenario.orders, kinds))
    if requirement.from_metrics:
        runs = simulate_batch(
            scenario, variations, controller=controller, workers=workers, **settings
        )
        for r in runs:
            r["robustness"] = requirement.of_run(r)
        return runs
    out: list[dict[str, Any]] = []
    for a in range(0, len(variations), CHUNK):
        part = simulate_batch(
            scenario,
            variations[a : a + CHUNK],
            controller=controller,
            return_trajectories=True,
            **settings,
        )
        for r in part:
            r["robustness"] = requirement.of_run(r)
            r["run"] += a
            del r["result"]
        out.extend(part)
    return out
