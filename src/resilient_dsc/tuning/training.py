"""Training and validation sets: fixed draws of the uncertainty set.

Every trial runs the *same* training profiles (common random numbers: trials differ only by
their gains), drawn once from ``uncertainty.seed`` in the fixed order of sweep specs
(:func:`resilient_dsc.sweeps.plan.draw_samples`: sample by sample, each axis in spec order,
``phi_phase`` one value per subsystem). The validation set is drawn the same way from
``validation.seed`` (which must differ) and checked disjoint from the training set.
"""

from __future__ import annotations

from ..errors import InputError
from ..sweeps.plan import draw_samples
from ..sweeps.spec import SweepSpec
from .spec import TuneSpec


def draws(spec: TuneSpec, N: int, *, samples: int, seed: int) -> list[dict[str, float]]:
    """``samples`` draws of the uncertainty axes from ``seed`` (one dict of axis values each)."""
    sweep = SweepSpec(
        name=spec.name,
        scenario=spec.scenario,
        controllers=(spec.controller,),
        horizon=spec.horizon,
        stable_bound=1.0 if spec.stable_bound is None else spec.stable_bound,  # unused by draws
        random=spec.axes,
        samples=samples,
        seed=seed,
    )
    return draw_samples(sweep, N)


def variation(draw: dict[str, float], N: int) -> dict:
    """The ``simulate_batch`` variation of one draw (phi_i = 1 + a sin(w t + p_i), x0 scale)."""
    var: dict = {}
    if "phi_amplitude" in draw:
        var["phi_sine"] = {
            "amplitude": draw["phi_amplitude"],
            "frequency": draw["phi_frequency"],
            "phase": [draw.get(f"phi_phase_{i}", 0.0) for i in range(1, N + 1)],
        }
    if "x0_scale" in draw:
        var["x0_scale"] = draw["x0_scale"]
    return var


def training_draws(spec: TuneSpec, N: int) -> list[dict[str, float]]:
    return draws(spec, N, samples=spec.samples, seed=spec.training_seed)


def validation_draws(spec: TuneSpec, N: int) -> list[dict[str, float]]:
    """The held-out draws; raises InputError if one coincides with a training draw."""
    val = draws(spec, N, samples=spec.validation_samples, seed=spec.validation_seed)
    check_disjoint(training_draws(spec, N), val, spec.source)
    return val


def _key(draw: dict[str, float]) -> tuple:
    return tuple(sorted(draw.items()))


def check_disjoint(train: list[dict], val: list[dict], source: str = "<spec>") -> None:
    """Refuse a validation set sharing a profile with the training set."""
    seen = {_key(d) for d in train}
    shared = sum(_key(d) in seen for d in val)
    if shared:
        raise InputError(
            f"{source}: validation.seed: {shared} validation profile(s) equal training "
            "profiles; choose another seed"
        )
