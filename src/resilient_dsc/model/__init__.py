"""What the world is: the interconnected plant (1) and sensitivities phi_i(t)."""

from .plant import Plant, SubsystemModel, psi_hint, psi_variables

__all__ = ["Plant", "SubsystemModel", "psi_hint", "psi_variables"]
