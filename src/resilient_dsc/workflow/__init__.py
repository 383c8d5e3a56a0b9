"""The ``design`` workflow: plant -> starting gains -> tune + falsify -> exports -> one HTML
report (docs/design-workflow.md). Above tune, falsify, sweep and the exports.

Modules: :mod:`.plant` (a plant file without controller tables), :mod:`.start` (the
starting-gain rule and the default uncertainty box), :mod:`.pipeline` (:func:`design`),
:mod:`.html` (``report.html`` of a design, tune, falsify or sweep folder).
"""

from .html import folder_page as folder_page
from .pipeline import BUDGETS as BUDGETS
from .pipeline import DesignResult as DesignResult
from .pipeline import design as design
from .plant import load_plant as load_plant
from .start import default_uncertainty as default_uncertainty
from .start import starting_gains as starting_gains

__all__ = [
    "BUDGETS",
    "DesignResult",
    "default_uncertainty",
    "design",
    "folder_page",
    "load_plant",
    "starting_gains",
]
