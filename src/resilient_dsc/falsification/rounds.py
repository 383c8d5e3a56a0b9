"""One falsifier round of ``tune``'s loop (``[falsify]``): the tune spec's box, constraints
and solver as a falsification problem (:class:`~resilient_dsc.tuning.loop` takes this
function as its ``falsifier``)."""

from __future__ import annotations

from pathlib import Path

from ..tuning.spec import TuneSpec
from .api import FalsifyResult, falsify
from .spec import FalsifySpec, Violation


def falsify_spec_of(spec: TuneSpec, r: int) -> FalsifySpec:
    """Round ``r``'s problem: the ``[uncertainty]`` box against the ``[constraints]``."""
    assert spec.falsify is not None
    return FalsifySpec(
        name=f"{spec.name}-falsify-{r}",
        scenario=spec.scenario,
        controller=spec.controller,
        horizon=spec.horizon,
        trials=spec.falsify.trials,
        seed=spec.seed + r,
        axes=spec.axes,
        violation=Violation(spec.stable_bound, spec.max_abs_u, getattr(spec, "stl", None)),
        sampler=spec.falsify.sampler,
        batch=max(2, spec.batch),
        solver=spec.solver,
        source=spec.source,
    )


def falsify_round(spec: TuneSpec, r: int, gains: list, out: Path, client) -> FalsifyResult:
    """Falsify ``gains`` (round ``r``) in ``out``; resumable like any falsify folder."""
    return falsify(
        falsify_spec_of(spec, r), out=out, client=client, gains=gains, progress=False, plots=False
    )
