"""Tiny sweep specs shared by the sweep tests (example2, short horizons)."""

from __future__ import annotations

from pathlib import Path

TINY = """\
scenario = "example2"
controllers = ["proposed", "nonadaptive", "domination"]
horizon = 2.0
output_step = 0.05
stable_bound = 1.0
backend = "reference"
rtol = 1e-7
atol = 1e-9
{extra}
[grid]
phi_amplitude = {{values = [0.0, 0.6]}}
phi_frequency = {{values = [1.0, 8.0]}}
[random]
samples = 2
seed = 7
x0_scale = {{uniform = [0.5, 1.5]}}
phi_phase = {{uniform = [0.0, 6.283185307179586]}}
"""

#: 4 grid points x 2 samples = 8 runs, 24 simulations


def write_spec(folder: Path, extra: str = "", name: str = "tiny.toml", text: str = TINY) -> Path:
    path = Path(folder) / name
    path.write_text(text.format(extra=extra))
    return path


def wide(num: int) -> str:
    """A spec with ``num`` amplitudes x 2 frequencies, 1 sample, batch size 1 (slower)."""
    return f"""\
scenario = "example2"
controllers = ["proposed", "nonadaptive", "domination"]
horizon = 3.0
output_step = 0.05
stable_bound = 1.0
backend = "reference"
batch_size = 1
{{extra}}
[grid]
phi_amplitude = {{{{start = 0.0, stop = 0.9, num = {num}}}}}
phi_frequency = {{{{values = [1.0, 5.0]}}}}
"""
