"""The interconnected plant (1) for any N and n_i >= 2, built from expression trees.

    dx_{i,j}/dt = x_{i,j+1} + psi_{i,j}(t, xbar_i, x_i, u_i)     j = 1..n_i-1
    dx_{i,n_i}/dt = u_i + psi_{i,n_i}(t, xbar_i, x_i, u_i)
    y_i = phi_i(t) x_{i,1}

State layout: the plant state is ``x = [x_1; ...; x_N]`` with ``x_i`` at
``offsets[i-1] : offsets[i-1] + n_i``. ``psi_{i,j}`` may use ``t``, every first state
``x{l}_1``, its own states ``x{i}_{j}`` and its own input ``u{i}`` (docs/method.md §1).
"""

from __future__ import annotations

import re
from collections import ChainMap
from collections.abc import Callable
from dataclasses import dataclass
from functools import cached_property

import numpy as np

from ..expr import EMIT_NAMESPACE, Expr, diff, emit

_STATE = re.compile(r"^x(\d+)_(\d+)$")
_INPUT = re.compile(r"^u(\d+)$")


def psi_variables(i: int, orders: tuple[int, ...]) -> frozenset[str]:
    """Names ``psi_{i,·}`` may use: ``t``, ``x{l}_1`` for all l, own ``x{i}_{j}``, own ``u{i}``."""
    names = {"t", f"u{i}"}
    names.update(f"x{l}_1" for l in range(1, len(orders) + 1))
    names.update(f"x{i}_{j}" for j in range(1, orders[i - 1] + 1))
    return frozenset(names)


def psi_hint(i: int, orders: tuple[int, ...]) -> Callable[[str], str | None]:
    """Explain why a name is refused in ``psi_{i,·}`` (another subsystem's state or input)."""

    def hint(name: str) -> str | None:
        m = _STATE.match(name)
        if m:
            l, j = int(m.group(1)), int(m.group(2))
            if not 1 <= l <= len(orders):
                return f"{name}: there is no subsystem {l} (N = {len(orders)})"
            if l != i:
                return (
                    f"{name} is subsystem {l}'s state x_{{{l},{j}}}; interconnections pass only "
                    f"through first states, so psi_{i} may use x{l}_1 but not {name} "
                    "(docs/method.md §1)"
                )
            return f"{name}: subsystem {i} has only {orders[i - 1]} states"
        m = _INPUT.match(name)
        if m and int(m.group(1)) != i:
            return f"{name} is another subsystem's input; psi_{i} may use only its own u{i}"
        return None

    return hint


@dataclass(frozen=True)
class SubsystemModel:
    """One subsystem of (1): its order, initial state, psi_{i,1..n} and phi_i(t)."""

    x0: tuple[float, ...]  #: x_i(0), length n_i >= 2
    psi: tuple[Expr, ...]  #: psi_{i,1..n_i} as safe expression trees
    sensitivity: Expr  #: phi_i(t), a function of t only

    @property
    def n(self) -> int:
        return len(self.x0)


@dataclass(frozen=True)
class Plant:
    """The interconnected plant (1): subsystems plus generated numeric functions."""

    subsystems: tuple[SubsystemModel, ...]

    def __post_init__(self) -> None:
        for i, s in enumerate(self.subsystems, 1):
            if s.n < 2:
                raise ValueError(f"subsystem {i}: n_i = {s.n}; the method needs n_i >= 2")
            if len(s.psi) != s.n:
                raise ValueError(f"subsystem {i}: {len(s.psi)} psi functions for n_i = {s.n}")

    @property
    def N(self) -> int:
        return len(self.subsystems)

    @cached_property
    def orders(self) -> tuple[int, ...]:
        return tuple(s.n for s in self.subsystems)

    @cached_property
    def offsets(self) -> tuple[int, ...]:
        """Start of x_i in the plant state, and the total size last (length N + 1)."""
        return tuple(int(v) for v in np.concatenate([[0], np.cumsum(self.orders)]))

    @property
    def n_states(self) -> int:
        return self.offsets[-1]

    @property
    def x0(self) -> np.ndarray:
        return np.concatenate([np.asarray(s.x0, float) for s in self.subsystems])

    def state_names(self) -> list[str]:
        return [f"x{i}_{j}" for i, s in enumerate(self.subsystems, 1) for j in range(1, s.n + 1)]

    # ------------------------------------------------------------ generated code
    def psi_source(self, name: str = "psi_all") -> str:
        """Source of ``name(t, x, u, out)`` writing every psi_{i,j} into ``out`` (layout of x)."""
        off = self.offsets
        lines = [f"def {name}(t, x, u, out):"]
        first = {f"x{l}_1": f"x[{off[l - 1]}]" for l in range(1, self.N + 1)}  # once: O(N)
        for i, s in enumerate(self.subsystems, 1):
            own = {"t": "t", f"u{i}": f"u[{i - 1}]"}
            own.update({f"x{i}_{j}": f"x[{off[i - 1] + j - 1}]" for j in range(1, s.n + 1)})
            slots = ChainMap(own, first)
            for j, e in enumerate(s.psi):
                lines.append(f"    out[{off[i - 1] + j}] = {emit(e, slots)}")
        lines.append("    return out")
        return "\n".join(lines) + "\n"

    def phi_source(self, name: str = "phi_all") -> str:
        """Source of ``name(t, phi, dphi)`` writing phi_i(t) and d phi_i/dt (symbolic)."""
        lines = [f"def {name}(t, phi, dphi):"]
        for i, s in enumerate(self.subsystems):
            lines.append(f"    phi[{i}] = {emit(s.sensitivity, {'t': 't'})}")
            lines.append(f"    dphi[{i}] = {emit(diff(s.sensitivity, 't'), {'t': 't'})}")
        lines.append("    return phi")
        return "\n".join(lines) + "\n"

    @cached_property
    def _functions(self) -> dict[str, Callable]:
        # The source is generated from the validated trees by ``emit`` (numbers, slot
        # names, operators and whitelisted functions only); no user text is executed.
        namespace = dict(EMIT_NAMESPACE)
        code = compile(self.psi_source() + self.phi_source(), "<resilient_dsc.plant>", "exec")
        exec(code, namespace)  # noqa: S102 - generated from the safe tree, see above
        return {"psi": namespace["psi_all"], "phi": namespace["phi_all"]}

    @property
    def psi_into(self) -> Callable:
        """The generated ``psi_into(t, x, u, out)``: every psi_{i,j} into ``out``."""
        return self._functions["psi"]

    @property
    def phi_into(self) -> Callable:
        """The generated ``phi_into(t, phi, dphi)``: phi_i(t) and d phi_i/dt into the buffers."""
        return self._functions["phi"]

    @cached_property
    def _chain(self) -> tuple[list[int], list[int]]:
        off = self.offsets
        inner = [k for i, n in enumerate(self.orders) for k in range(off[i], off[i] + n - 1)]
        last = [off[i] + n - 1 for i, n in enumerate(self.orders)]
        return inner, last

    def rhs_into(self, t: float, x: list, u: list, out: list) -> None:
        """(1) on Python lists (the scalar hot path): ``out[:n_states] = dx/dt``."""
        self._functions["psi"](t, x, u, out)
        inner, last = self._chain
        for k in inner:
            out[k] += x[k + 1]
        for i, k in enumerate(last):
            out[k] += u[i]

    def psi(self, t: float, x: np.ndarray, u: np.ndarray, out: np.ndarray | None = None):
        """All psi_{i,j}(t, xbar_i, x_i, u_i) of (1) in the plant-state layout."""
        out = np.empty(self.n_states) if out is None else out
        return self._functions["psi"](t, x, u, out)

    def phi(self, t: float) -> tuple[np.ndarray, np.ndarray]:
        """phi_i(t) and d phi_i / dt for every subsystem."""
        phi, dphi = np.empty(self.N), np.empty(self.N)
        self._functions["phi"](t, phi, dphi)
        return phi, dphi

    def f(self, t: float, x: np.ndarray, u: np.ndarray) -> np.ndarray:
        """Right-hand side of (1): dx/dt for plant state ``x`` and inputs ``u``."""
        dx = self.psi(t, x, u)
        off = self.offsets
        for i, n in enumerate(self.orders):
            a = off[i]
            dx[a : a + n - 1] += x[a + 1 : a + n]
            dx[a + n - 1] += u[i]
        return dx
