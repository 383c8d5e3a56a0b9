"""C99 code generation of the sampled-data local controllers (``resilient-dsc export-c``)."""

from __future__ import annotations

from pathlib import Path

from .._atomic import write_text
from .generator import CController, generate_c

DEFAULT_SAMPLE_PERIOD = 0.001  #: s, when neither --sample-period nor the scenario gives one


def export_c(
    scenario,
    subsystem: int,
    out_dir: str | Path,
    *,
    sample_period: float | None = None,
    controller: str | None = None,
) -> list[Path]:
    """Write ``controller_<i>.h`` and ``controller_<i>.c`` for subsystem ``i`` into ``out_dir``.

    ``sample_period``: explicit, else the scenario's ``sample_period``, else 1 ms. The gains
    are the scenario's after the ``controller`` override (domination ``L`` by the gain rule).
    Returns the two paths.
    """
    from ..errors import InputError
    from ..realloop.options import realloop_spec
    from ..realloop.simulate import ideal_scenario
    from ..scenarios import Scenario, load_scenario
    from ..sim.simulate import resolve_gains

    if not isinstance(scenario, Scenario):
        scenario = load_scenario(scenario)
    if not 1 <= subsystem <= scenario.N:
        raise InputError(
            f"{scenario.source}: subsystem: {subsystem} is not a subsystem (1..{scenario.N})"
        )
    Ts = sample_period
    if Ts is None:
        Ts = realloop_spec(scenario).sample_period or DEFAULT_SAMPLE_PERIOD
    gains = resolve_gains(ideal_scenario(scenario), controller)[subsystem - 1]
    code = generate_c(gains, subsystem, float(Ts), scenario.name)
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    h_name, c_name = code.names
    paths = [out / h_name, out / c_name]
    write_text(paths[0], code.header)  # atomic: never a torn source file
    write_text(paths[1], code.source)
    return paths


__all__ = ["DEFAULT_SAMPLE_PERIOD", "CController", "export_c", "generate_c"]
