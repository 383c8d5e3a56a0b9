"""Small falsify specs shared by the falsify tests (Example 2, compiled batch, short budgets)."""

from __future__ import annotations

from pathlib import Path

#: Example 2 with the domination design (gain rule L = 3): slow deep variations break it
DOMINATION = """\
scenario = "example2"
controller = "domination"
horizon = 20.0
trials = {trials}
seed = {seed}
sampler = "{sampler}"
batch = 8
rtol = 1e-6
atol = 1e-9
{extra}
[uncertainty]
phi_amplitude = {{uniform = [0.0, 0.9]}}
phi_frequency = {{loguniform = [0.2, 20.0]}}
phi_phase = {{uniform = [0.0, 6.283185307179586]}}
x0_scale = {{uniform = [0.5, 1.5]}}
[violation]
stable_bound = 0.1
"""


def domination_spec(folder: Path, *, trials=24, seed=1, sampler="tpe", extra="") -> Path:
    path = folder / "falsify.toml"
    path.write_text(DOMINATION.format(trials=trials, seed=seed, sampler=sampler, extra=extra))
    return path
