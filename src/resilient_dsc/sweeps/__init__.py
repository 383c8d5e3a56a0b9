"""Sweeps: many simulations over a parameter grid, locally or on a Dask cluster.

::

    from resilient_dsc.sweeps import sweep
    table = sweep("sweeps/example2_phi.toml", out="out/sweep-example2")  # pyarrow.Table
    df = table.to_pandas()  # optional pandas

See the README section "Robustness maps and sweeps" for the spec format, the result
columns and resuming.
"""

from .api import sweep
from .plan import Plan, make_plan, run_id
from .run import RunPoint, RunSettings, run_one
from .spec import AXES, GAIN_FIELDS, SweepSpec, load_spec, spec_from_dict
from .store import read_results

__all__ = [
    "AXES",
    "GAIN_FIELDS",
    "Plan",
    "RunPoint",
    "RunSettings",
    "SweepSpec",
    "load_spec",
    "make_plan",
    "read_results",
    "run_id",
    "run_one",
    "spec_from_dict",
    "sweep",
]
