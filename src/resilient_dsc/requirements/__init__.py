"""Requirements as Signal Temporal Logic formulas, and the robustness of a run.

One module turns a formula (or a shorthand such as ``stable_bound``) into a robustness value;
``run --requirement``, ``falsify``, ``tune`` and ``sweep`` all ask it (see docs/requirements.md).
"""

from .batch import robustness_batch
from .requirement import (
    Requirement,
    as_requirement,
    combine,
    formula_field,
    loop_signal_names,
    parse_requirement,
    satisfied,
    shorthand,
    verdict_of,
    with_requirement,
)
from .syntax import FormulaError, parse

__all__ = [
    "FormulaError",
    "Requirement",
    "as_requirement",
    "combine",
    "formula_field",
    "loop_signal_names",
    "parse",
    "parse_requirement",
    "robustness_batch",
    "satisfied",
    "shorthand",
    "verdict_of",
    "with_requirement",
]
