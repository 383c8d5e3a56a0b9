"""Controller parameters as frozen, validated dataclasses (docs/method.md §2, §3, §6)."""

from __future__ import annotations

import math
from dataclasses import dataclass
from functools import lru_cache

import numpy as np


class GainError(ValueError):
    """Invalid controller parameter; ``field`` names it, the message says how to fix it."""

    def __init__(self, field: str, message: str):
        super().__init__(f"{field}: {message}")
        self.field = field
        self.message = message


def hurwitz_roots(b) -> np.ndarray:
    """Roots of ``s^n + b_1 s^{n-1} + ... + b_n`` (the characteristic polynomial of A_s)."""
    return np.roots(np.concatenate([[1.0], np.asarray(b, dtype=float)]))


@lru_cache(maxsize=1024)
def _unstable_roots(b: tuple[float, ...]) -> tuple[complex, ...]:
    """Roots with Re >= 0 of the polynomial of ``b`` (cached: a ring of 10^4 subsystems
    shares a handful of gain vectors)."""
    return tuple(complex(r) for r in hurwitz_roots(b) if r.real >= 0)


def require_hurwitz(b, name: str = "b") -> None:
    """Raise :class:`GainError` unless every root of the polynomial of ``b`` has Re < 0 (§2)."""
    bad = list(_unstable_roots(tuple(float(v) for v in b)))
    if bad:
        r = max(bad, key=lambda z: z.real)
        raise GainError(
            name,
            f"{list(b)} is not Hurwitz: s^n + b_1 s^(n-1) + ... + b_n has the root "
            f"{r.real:.4g}{r.imag:+.4g}j with Re >= 0; choose b so all roots lie in Re < 0 "
            "(e.g. binomial coefficients of (s+1)^n)",
        )


def _tuple(name: str, values, n: int | None, *, positive: bool, nonneg: bool = False):
    try:
        out = tuple(float(v) for v in values)
    except (TypeError, ValueError):
        raise GainError(name, f"expected a list of numbers, got {values!r}") from None
    if n is not None and len(out) != n:
        raise GainError(name, f"expected {n} values (one per state), got {len(out)}")
    for j, v in enumerate(out, 1):
        if not math.isfinite(v):
            raise GainError(name, f"value {j} is not finite: {v}")
        if positive and not v > 0:
            raise GainError(name, f"value {j} must be > 0, got {v}")
        if nonneg and v < 0:
            raise GainError(name, f"value {j} must be >= 0, got {v}")
    return out


def _scalar(name: str, value, *, lo: float, strict: bool) -> float:
    try:
        v = float(value)
    except (TypeError, ValueError):
        raise GainError(name, f"expected a number, got {value!r}") from None
    if not math.isfinite(v) or (v <= lo if strict else v < lo):
        raise GainError(name, f"must be {'>' if strict else '>='} {lo:g}, got {value!r}")
    return v


def _order(n: int) -> int:
    if n < 2:
        raise GainError(
            "order",
            f"n_i = {n}: the method needs n_i >= 2 (a first-order subsystem has no dynamic "
            "surface; see docs/method.md §1)",
        )
    return n


@dataclass(frozen=True)
class ProposedGains:
    """Observer (3) and adaptive DSC (15)-(35) of one subsystem of order ``n = len(b)``.

    ``adaptive=False`` is the ``nonadaptive`` ablation of docs/method.md §6 (rho = 0, Pihat = 0).
    """

    D: float  #: observer gain D_i >= 1 of (3)
    b: tuple[float, ...]  #: Hurwitz coefficients b_{i,1..n} of (3)
    alpha: tuple[float, ...]  #: control gains alpha_{i,1..n} of (25), (30), (35)
    kappa: tuple[float, ...]  #: filter time constants kappa_{i,2..n} of (16)
    delta: float  #: smoothing constant delta_i > 0 of (35)
    rho: float  #: adaptation gain rho_i > 0 of (26)
    sigma: float  #: sigma-modification sigma_i > 0 of (26)
    k: tuple[float, ...]  #: A2 bounds k_{i,1..n} >= 0, used in H_i of (35)
    xhat0: tuple[float, ...] | None = None  #: observer initial state (default 0)
    Pihat0: float = 0.0  #: Pihat_i(0) >= 0 of (26)
    adaptive: bool = True  #: False: ``nonadaptive`` controller (rho = 0, Pihat = 0)

    def __post_init__(self) -> None:
        n = _order(len(self.b))
        set_ = object.__setattr__
        set_(self, "b", _tuple("b", self.b, n, positive=True))
        require_hurwitz(self.b)
        set_(self, "D", _scalar("D", self.D, lo=1.0, strict=False))
        set_(self, "alpha", _tuple("alpha", self.alpha, n, positive=True))
        kappa = self.kappa
        if isinstance(kappa, int | float):
            kappa = (kappa,) * (n - 1)
        set_(self, "kappa", _tuple("kappa", kappa, n - 1, positive=True))
        set_(self, "delta", _scalar("delta", self.delta, lo=0.0, strict=True))
        if self.adaptive:
            set_(self, "rho", _scalar("rho", self.rho, lo=0.0, strict=True))
        else:
            set_(self, "rho", _scalar("rho", self.rho, lo=0.0, strict=False))
        set_(self, "sigma", _scalar("sigma", self.sigma, lo=0.0, strict=True))
        set_(self, "k", _tuple("k", self.k, n, positive=False, nonneg=True))
        xh0 = (0.0,) * n if self.xhat0 is None else self.xhat0
        set_(self, "xhat0", _tuple("xhat0", xh0, n, positive=False))
        set_(self, "Pihat0", _scalar("Pihat0", self.Pihat0, lo=0.0, strict=False))

    @property
    def n(self) -> int:
        return len(self.b)

    @property
    def kind(self) -> str:
        return "proposed" if self.adaptive else "nonadaptive"

    @property
    def kbar(self) -> tuple[float, ...]:
        """``kbar_m = sum_{j=m..n} k_{i,j}``, the weights of H_i in (35) (index m = 1..n)."""
        return tuple(float(sum(self.k[m:])) for m in range(self.n))


def binomial_row(n: int, shift: int) -> tuple[float, ...]:
    """``C(n, j + shift)`` for j = 1..n (docs/method.md §6 defaults: a: shift 0, c: shift -1)."""
    return tuple(float(math.comb(n, j + shift)) for j in range(1, n + 1))


@dataclass(frozen=True)
class DominationGains:
    """Linear high-gain observer + linear feedback of ref. [27] (docs/method.md §6).

    ``L = None`` means "choose L by the documented rule" (:mod:`resilient_dsc.sim.gain_rule`).
    """

    n: int  #: subsystem order n_i >= 2
    L: float | None = None  #: scaling gain L_i >= 1 (None: gain rule)
    a: tuple[float, ...] | None = None  #: observer coefficients a_{i,1..n}, default C(n, j)
    c: tuple[float, ...] | None = None  #: feedback coefficients c_{i,1..n}, default C(n, j-1)
    xhat0: tuple[float, ...] | None = None  #: observer initial state (default 0)

    def __post_init__(self) -> None:
        n = _order(int(self.n))
        set_ = object.__setattr__
        if self.L is not None:
            set_(self, "L", _scalar("L", self.L, lo=0.0, strict=True))
        a = binomial_row(n, 0) if self.a is None else self.a
        c = binomial_row(n, -1) if self.c is None else self.c
        set_(self, "a", _tuple("a", a, n, positive=True))
        require_hurwitz(self.a, "a")
        set_(self, "c", _tuple("c", c, n, positive=True))
        # feedback polynomial s^n + c_n s^{n-1} + ... + c_1 must be Hurwitz too
        require_hurwitz(tuple(reversed(self.c)), "c")
        xh0 = (0.0,) * n if self.xhat0 is None else self.xhat0
        set_(self, "xhat0", _tuple("xhat0", xh0, n, positive=False))

    @property
    def kind(self) -> str:
        return "domination"


Gains = ProposedGains | DominationGains

__all__ = [
    "DominationGains",
    "GainError",
    "Gains",
    "ProposedGains",
    "binomial_row",
    "hurwitz_roots",
    "require_hurwitz",
]
