"""Comparison controller of ref. [27] (docs/method.md §6).

A linear high-gain observer and linear feedback.
"""

from __future__ import annotations

import numpy as np

from .gains import DominationGains
from .laws import domination_init, domination_rhs


class DominationController:
    """Output-feedback domination design, built as if ``y_i`` were ``x_{i,1}``."""

    kind = "domination"

    def __init__(self, gains: DominationGains):
        if gains.L is None:
            raise ValueError(
                "DominationGains.L is None: choose L first (resilient_dsc.sim.gain_rule)"
            )
        self.gains = gains
        self.n = gains.n
        self.n_states = gains.n
        self._args = (gains.n, gains.L, gains.a, gains.c)

    @property
    def law_arrays(self) -> tuple:
        """Arguments of :func:`~resilient_dsc.control.laws.domination_rhs` before ``y``."""
        return self._args

    def init(self, y0: float) -> np.ndarray:
        state = np.zeros(self.n_states)
        domination_init(self.n, self.gains.xhat0, state)
        return state

    def rhs(self, t: float, y: float, state: np.ndarray, dstate: np.ndarray) -> float:
        return domination_rhs(*self._args, y, state, dstate)

    def state_names(self, i: int) -> list[str]:
        return [f"xhat{i}_{j}" for j in range(1, self.n + 1)]
