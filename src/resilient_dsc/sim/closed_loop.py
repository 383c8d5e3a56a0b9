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
        self._u = np.zeros(plant.N)
        self._psi = np.zeros(nx)
        self._phi = np.zeros(plant.N)
        self._dphi = np.zeros(plant.N)
        self._slices = [
            slice(self.ctrl_offsets[i], self.ctrl_offsets[i + 1]) for i in range(plant.N)
        ]
        self._plant_fns = plant._functions  # generated once per plant
        off = plant.offsets
        chain = [k for i, n in enumerate(plant.orders) for k in range(off[i], off[i] + n - 1)]
        self._chain = np.asarray(chain, dtype=int)
        self._last = np.asarray([off[i] + n - 1 for i, n in enumerate(plant.orders)], dtype=int)
        # list views for the scalar hot path of rhs()
        self._chain_l = chain
        self._last_l = self._last.tolist()
        self._x1_l = self._x1.tolist()
        self._u_l = [0.0] * plant.N
        self._phi_l = [0.0] * plant.N
        self._dphi_l = [0.0] * plant.N
        self._bounds = [(self.ctrl_offsets[i], self.ctrl_offsets[i + 1]) for i in range(plant.N)]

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
        """``X(0)``: plant x0 and each controller initialised from its own y_i(0) (SPEC §3)."""
        X = np.zeros(self.n_states)
        x0 = self.plant.x0
        X[: self.plant.n_states] = x0
        phi, _ = self.plant.phi(t0)
        for i, c in enumerate(self.controllers):
            X[self._slices[i]] = c.init(phi[i] * x0[self._x1[i]])
        return X

    def measurements(self, t: float, X: np.ndarray) -> np.ndarray:
        """``y_i = phi_i(t) x_{i,1}`` for every subsystem (1)."""
        self._plant_fns["phi"](t, self._phi, self._dphi)
        return self._phi * X[self._x1]

    def rhs(self, t: float, X: np.ndarray) -> np.ndarray:
        """dX/dt of the closed loop.

        Works on Python lists internally (element access on lists is several times faster
        than on NumPy arrays for these small, scalar laws); the law functions are
        array-agnostic, so the same code runs here and under Numba.
        """
        Xl = X.tolist()
        dX = [0.0] * self.n_states
        phi, dphi = self._phi_l, self._dphi_l
        self._plant_fns["phi"](t, phi, dphi)
        u = self._u_l
        x1 = self._x1_l
        for i, c in enumerate(self.controllers):
            a, b = self._bounds[i]
            ds = [0.0] * (b - a)
            u[i] = c.rhs(t, phi[i] * Xl[x1[i]], Xl[a:b], ds)
            dX[a:b] = ds
        self._plant_fns["psi"](t, Xl, u, dX)  # writes psi_{i,j} into dX[:nx]
        for k in self._chain_l:
            dX[k] += Xl[k + 1]
        for i, k in enumerate(self._last_l):
            dX[k] += u[i]
        return np.array(dX)

    def outputs(self, t: float, X: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """``(u, y, phi)`` at one instant (for recording; does not change any state)."""
        y = self.measurements(t, X).copy()
        phi = self._phi.copy()
        u = np.empty(self.plant.N)
        scratch = np.empty(self.n_states)
        for i, c in enumerate(self.controllers):
            sl = self._slices[i]
            u[i] = c.rhs(t, y[i], X[sl], scratch[sl])
        return u, y, phi
