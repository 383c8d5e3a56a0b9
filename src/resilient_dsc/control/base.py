"""The local-controller protocol (decentralisation is structural).

A local controller is a value with its own state; the closed loop calls

    state0 = controller.init(y0)                       # y0 = y_i(0)
    u_i = controller.rhs(t, y_i, state, dstate)       # writes d state / dt into dstate

and hands it nothing but ``t``, its own measurement ``y_i`` and its own state slice. Nothing in
``control/`` imports the plant. To add a controller: write its law as plain array code in
:mod:`resilient_dsc.control.laws` (so the compiled path can compile it), a frozen gains
dataclass in :mod:`resilient_dsc.control.gains`, a class here implementing
:class:`LocalController`, and register it in :data:`resilient_dsc.control.CONTROLLERS`.
"""

from __future__ import annotations

from typing import Protocol

import numpy as np


class LocalController(Protocol):
    """What the closed loop needs from controller ``i``."""

    kind: str  #: registry name, e.g. "proposed"
    n: int  #: order n_i of the subsystem it controls
    n_states: int  #: length of its state vector

    def init(self, y0: float) -> np.ndarray:
        """Initial state, given the first measurement y_i(0)."""

    def rhs(self, t: float, y: float, state: np.ndarray, dstate: np.ndarray) -> float:
        """Return u_i; write d state/dt into ``dstate``. Sees only (t, y_i, own state)."""

    def state_names(self, i: int) -> list[str]:
        """1-based signal names of the state entries for subsystem ``i``."""
