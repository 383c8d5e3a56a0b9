"""Sampled-data local controller: ``step(t, y_i) -> u_i`` at a fixed period ``Ts``.

At each sample ``t_k = k Ts`` the controller reads ``y_i(t_k)``, returns

    u_k = law(state_k, y_k)                         (the value of (35) / docs/method.md §6 at t_k)

which the zero-order hold applies on ``[t_k, t_k + Ts)``, and then advances its own state
(observer (3), filters (16), Pihat (26)) over one period by **one classical RK4 step** of the
controller ODE ``d state/dt = F(state, y_k)`` with ``y`` held at ``y_k``::

    k1 = F(s, y),  k2 = F(s + Ts/2 k1, y),  k3 = F(s + Ts/2 k2, y),  k4 = F(s + Ts k3, y)
    s_{k+1} = s + Ts/6 (k1 + 2 k2 + 2 k3 + k4)

``F`` is the law's own right-hand side (:func:`~resilient_dsc.control.laws.dsc_rhs`,
:func:`~resilient_dsc.control.laws.domination_rhs`, unchanged: one source of the math), so
inside a period the observer's input term is the law's ``u`` at each RK4 stage, not the held
``u_k``. Why RK4 rather than the exact discretisation of the linear part: the proposed law
is nonlinear in the state (``Pihat z_1``, ``tanh^2``, ``H``), RK4 treats every controller the
same way, its local error ``O(Ts^5)`` is far below the ``O(Ts)`` error of the ZOH itself, and it
is what the exported C code (:mod:`resilient_dsc.export_c`) implements line by line. RK4 is
stable for the fastest controller mode ``lambda`` only if ``|lambda| Ts`` is below ~2.78 (the
filters have ``lambda = -1/kappa = -100 /s``: fine up to ``Ts`` ~ 27 ms).
"""

from __future__ import annotations

import numpy as np

from ..control import LocalController


class SampledController:
    """One subsystem's controller run at period ``Ts`` (see module docstring).

    Parameters
    ----------
    controller : LocalController
        From :func:`resilient_dsc.control.make_controller`.
    Ts : float
        Sample period, s.

    The first call of :meth:`step` initialises the state with ``controller.init(y0)``
    (docs/method.md §3); :meth:`reset` forgets it.
    """

    def __init__(self, controller: LocalController, Ts: float):
        if not Ts > 0:
            raise ValueError(f"Ts: the sample period must be > 0 s, got {Ts}")
        self.controller = controller
        self.Ts = float(Ts)
        self.state: np.ndarray | None = None
        self._n = controller.n_states

    @property
    def kind(self) -> str:
        return self.controller.kind

    def reset(self) -> None:
        self.state = None

    def init(self, y0: float) -> np.ndarray:
        """Initialise the state from the first measurement and return it."""
        self.state = np.asarray(self.controller.init(float(y0)), dtype=float).copy()
        return self.state

    def step(self, t: float, y: float) -> float:
        """Return ``u_k`` for the sample ``y = y_i(t_k)`` and advance the state to ``t_k + Ts``.

        ``t`` is passed to the law (which does not use it: the controllers are autonomous).
        """
        if self.state is None:
            self.init(y)
        u, self.state = rk4_step(self.controller, t, float(y), self.state, self.Ts)
        return u


def rk4_step(controller: LocalController, t: float, y: float, s: np.ndarray, Ts: float):
    """``(u(s, y), s_next)``: the law's output at ``s`` and one RK4 step of length ``Ts``.

    Works on Python lists (scalar laws); the arithmetic order is the one the C export uses.
    """
    rhs = controller.rhs
    n = s.size
    s0 = s.tolist()
    k1 = [0.0] * n
    u = rhs(t, y, s0, k1)
    h2 = 0.5 * Ts
    s1 = [s0[j] + h2 * k1[j] for j in range(n)]
    k2 = [0.0] * n
    rhs(t + h2, y, s1, k2)
    s2 = [s0[j] + h2 * k2[j] for j in range(n)]
    k3 = [0.0] * n
    rhs(t + h2, y, s2, k3)
    s3 = [s0[j] + Ts * k3[j] for j in range(n)]
    k4 = [0.0] * n
    rhs(t + Ts, y, s3, k4)
    h6 = Ts / 6.0
    out = np.array([s0[j] + h6 * (k1[j] + 2.0 * k2[j] + 2.0 * k3[j] + k4[j]) for j in range(n)])
    return float(u), out
