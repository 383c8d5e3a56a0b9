"""Tiny tuning specs shared by the tune tests (example2, short horizons, loose tolerances)."""

from __future__ import annotations

from pathlib import Path

TINY = """\
scenario = "example2"
horizon = {horizon}
trials = {trials}
batch = {batch}
seed = {seed}
rtol = {rtol}
atol = {atol}
{extra}
[free]
D = {{low = 1.0, high = 10.0, log = true}}
rho = {{low = 0.1, high = 200.0, log = true}}
[uncertainty]
samples = {samples}
phi_amplitude = {{uniform = [0.0, 0.6]}}
phi_frequency = {{loguniform = [0.5, 20.0]}}
phi_phase = {{uniform = [0.0, 6.283185307179586]}}
x0_scale = {{uniform = [0.5, 1.5]}}
[objective]
minimize = {{max_abs_u = 1.0, iae_x1 = 10.0}}
risk = "worst"
[constraints]
stable_bound = 0.05
[validation]
samples = 4
seed = 1000
suggest = {suggest}
rtol = 1e-6
atol = 1e-9
"""


def write_spec(
    folder: Path,
    *,
    trials: int = 4,
    batch: int = 2,
    samples: int = 2,
    seed: int = 1,
    horizon: float = 8.0,
    extra: str = "",
    suggest: bool = False,
    rtol: float = 1e-4,
    name: str = "tiny.toml",
) -> Path:
    path = Path(folder) / name
    path.write_text(
        TINY.format(
            trials=trials,
            batch=batch,
            samples=samples,
            seed=seed,
            horizon=horizon,
            extra=extra,
            suggest=str(suggest).lower(),
            rtol=rtol,
            atol=rtol * 1e-3,
        )
    )
    return path


def spec_text(**kw) -> str:
    d = dict(
        trials=4,
        batch=2,
        samples=2,
        seed=1,
        horizon=8.0,
        extra="",
        suggest="false",
        rtol=1e-4,
        atol=1e-7,
    )
    d.update(kw)
    return TINY.format(**d)
