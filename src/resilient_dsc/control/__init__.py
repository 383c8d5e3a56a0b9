"""What each subsystem runs: observer (3), adaptive DSC (15)-(35), baselines (docs/method.md §6)."""

from __future__ import annotations

from .base import LocalController
from .domination import DominationController
from .gains import DominationGains, GainError, Gains, ProposedGains, require_hurwitz
from .proposed import ProposedController

#: controller type name -> class (a registry, not an if-chain)
CONTROLLERS: dict[str, type] = {
    "proposed": ProposedController,
    "nonadaptive": ProposedController,
    "domination": DominationController,
}


def make_controller(gains: Gains) -> LocalController:
    """Instantiate the local controller that ``gains`` describe."""
    return CONTROLLERS[gains.kind](gains)


__all__ = [
    "CONTROLLERS",
    "DominationController",
    "DominationGains",
    "GainError",
    "Gains",
    "LocalController",
    "ProposedController",
    "ProposedGains",
    "make_controller",
    "require_hurwitz",
]
