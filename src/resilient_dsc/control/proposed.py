"""Proposed controller: local high-gain observer (3) + adaptive DSC (15)-(35)."""

from __future__ import annotations

import numpy as np

from .gains import ProposedGains
from .laws import dsc_init, dsc_rhs


class ProposedController:
    """Observer (3), filters (16), virtual laws (25), (30), law (35), adaptation (26).

    With ``gains.adaptive = False`` this is the ``nonadaptive`` ablation of docs/method.md §6:
    ``rho = 0`` and ``Pihat = 0`` throughout.
    """

    def __init__(self, gains: ProposedGains):
        self.gains = gains
        self.kind = gains.kind
        self.n = gains.n
        self.n_states = 2 * gains.n
        self._rho = gains.rho if gains.adaptive else 0.0
        self._pihat0 = gains.Pihat0 if gains.adaptive else 0.0
        g = gains
        self._args = (g.n, g.D, g.b, g.alpha, g.kappa, g.delta, self._rho, g.sigma, g.kbar)

    @property
    def law_arrays(self) -> tuple:
        """Arguments of :func:`~resilient_dsc.control.laws.dsc_rhs` before ``y``."""
        return self._args

    def init(self, y0: float) -> np.ndarray:
        g = self.gains
        state = np.zeros(self.n_states)
        dsc_init(g.n, g.D, g.b, g.alpha, float(y0), g.xhat0, self._pihat0, state)
        return state

    def rhs(self, t: float, y: float, state: np.ndarray, dstate: np.ndarray) -> float:
        return dsc_rhs(*self._args, y, state, dstate)

    def state_names(self, i: int) -> list[str]:
        n = self.n
        return (
            [f"xhat{i}_{j}" for j in range(1, n + 1)]
            + [f"nubar{i}_{j}" for j in range(2, n + 1)]
            + [f"Pihat{i}"]
        )
