"""Closed-loop assembly: plant (1) + one local controller per subsystem.

State layout ``X = [x (plant, Plant.offsets); c_1; ...; c_N]`` with controller i's state at
``ctrl_offsets[i-1] : ctrl_offsets[i]``. Controller i is called with ``(t, y_i, own state)``
only, ``y_i = phi_i(t) x_{i,1}`` (A1): decentralisation by construction.
"""

from __future__ import annotations

import numpy as np

from ..control import LocalController
from ..model import Plant


class ClosedLoop:
    """The interconnection of :class:`~resilient_dsc.model.Plant` and local controllers."""

    def __init__(self, plant: Plant, controllers: list[LocalController]):
        if len(controllers) != plant.N:
            raise ValueError(f"{len(controllers)} controllers for N = {plant.N} subsystems")
        for i, (c, n) in enumerate(zip(controllers, plant.orders, strict=True), 1):
            if c.n != n:
                raise ValueError(f"controller {i} is of order {c.n}, subsystem {i} of order {n}")
        self.plant = plant
        self.controllers = list(controllers)
        nx = plant.n_states
        sizes = [c.n_states for c in controllers]
        self.ctrl_offsets = tuple(int(v) for v in nx + np.concatenate([[0], np.cumsum(sizes)]))
        self.n_states = self.ctrl_offsets[-1]
        self._x1 = np.asarray(plant.offsets[:-1])
        self._x1_l = self._x1.tolist()
        self._slices = [
            slice(self.ctrl_offsets[i], self.ctrl_offsets[i + 1]) for i in range(plant.N)
        ]
        self._bounds = [(self.ctrl_offsets[i], self.ctrl_offsets[i + 1]) for i in range(plant.N)]
        self._phi_l = [0.0] * plant.N
        self._dphi_l = [0.0] * plant.N

    # ------------------------------------------------------------------ hooks
    # A loop with real devices (resilient_dsc.realloop) overrides these two; nothing else.
    def sensitivity_into(self, t: float, phi: list) -> None:
        """phi_i(t) into ``phi`` (override to model sensor faults)."""
        self.plant.phi_into(t, phi, self._dphi_l)

    def actuate(self, i: int, u: float) -> float:
        """The input subsystem i's plant receives for the commanded ``u`` (identity here)."""
        return u

    def controller_slice(self, i: int) -> slice:
        """Where controller ``i`` (0-based) keeps its state in ``X``."""
        return self._slices[i]

    def state_names(self) -> list[str]:
        names = self.plant.state_names()
        for i, c in enumerate(self.controllers, 1):
            names += c.state_names(i)
        return names

    def subsystem_of(self, index: int) -> int:
        """1-based subsystem that state entry ``index`` belongs to."""
        off = self.plant.offsets
        if index < off[-1]:
            return int(np.searchsorted(off, index, side="right"))
        return int(np.searchsorted(self.ctrl_offsets, index, side="right"))

    def initial_state(self, t0: float = 0.0) -> np.ndarray:
        """``X(0)``: plant x0, each controller initialised from its own y_i(0) (method §3)."""
        X = np.zeros(self.n_states)
        X[: self.plant.n_states] = self.plant.x0
        y = self.measurements(t0, X)
        for i, c in enumerate(self.controllers):
            X[self._slices[i]] = c.init(float(y[i]))
        return X

    def measurements(self, t: float, X: np.ndarray) -> np.ndarray:
        """``y_i = phi_i(t) x_{i,1}`` for every subsystem (1)."""
        phi = [0.0] * self.plant.N
        self.sensitivity_into(t, phi)
        return np.asarray(phi) * X[self._x1]

    def rhs(self, t: float, X: np.ndarray) -> np.ndarray:
        """dX/dt of the closed loop.

        Works on Python lists internally (element access on lists is several times faster
        than on NumPy arrays for these small, scalar laws); the law functions are
        array-agnostic, so the same code runs here and under Numba.
        """
        Xl = X.tolist()
        dX = [0.0] * self.n_states
        phi = self._phi_l
        self.sensitivity_into(t, phi)
        u = [0.0] * self.plant.N
        x1 = self._x1_l
        for i, c in enumerate(self.controllers):
            a, b = self._bounds[i]
            ds = [0.0] * (b - a)
            u[i] = self.actuate(i, c.rhs(t, phi[i] * Xl[x1[i]], Xl[a:b], ds))
            dX[a:b] = ds
        self.plant.rhs_into(t, Xl, u, dX)  # (1): writes dx/dt into dX[:nx]
        return np.array(dX)

    def locate_error(self, t: float, X: np.ndarray) -> int | None:
        """Index of the first state whose derivative cannot be evaluated (diagnostics only).

        Controllers first (their state entries), then each psi_{i,j} through the expression
        interpreter, so a math error (``log(0)``, division by zero) is pinned to one signal.
        """
        from ..expr import evaluate

        y = self.measurements(t, X)
        u = np.zeros(self.plant.N)
        scratch = np.empty(self.n_states)
        for i, c in enumerate(self.controllers):
            sl = self._slices[i]
            try:
                u[i] = c.rhs(t, float(y[i]), X[sl], scratch[sl])
            except (ArithmeticError, ValueError):
                return sl.start
            if not (np.isfinite(u[i]) and np.isfinite(scratch[sl]).all()):
                return sl.start
        off = self.plant.offsets
        for i, sub in enumerate(self.plant.subsystems):
            env = {"t": t, f"u{i + 1}": u[i]}
            env.update({f"x{l + 1}_1": X[off[l]] for l in range(self.plant.N)})
            env.update({f"x{i + 1}_{j + 1}": X[off[i] + j] for j in range(sub.n)})
            for j, e in enumerate(sub.psi):
                try:
                    v = evaluate(e, env)
                except (ArithmeticError, ValueError):
                    return off[i] + j
                if not np.isfinite(v):
                    return off[i] + j
        return None

    def commanded(self, t: float, X: np.ndarray) -> np.ndarray:
        """The controllers' commanded ``u_i`` at one instant (does not change any state)."""
        y = self.measurements(t, X)
        u = np.empty(self.plant.N)
        scratch = np.empty(self.n_states)
        for i, c in enumerate(self.controllers):
            sl = self._slices[i]
            u[i] = c.rhs(t, float(y[i]), X[sl], scratch[sl])
        return u

    def outputs(self, t: float, X: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """``(u, y, phi)`` at one instant, ``u`` as applied to the plant (for recording)."""
        phi = [0.0] * self.plant.N
        self.sensitivity_into(t, phi)
        phi = np.asarray(phi)
        y = phi * X[self._x1]
        ucmd = self.commanded(t, X)
        u = np.array([self.actuate(i, float(v)) for i, v in enumerate(ucmd)])
        return u, y, phi
