"""A2 check: a sampled lower bound on the smallest ``k_{i,m}`` with

    |psi_{i,m}| <= k_{i,m} (|x_{1,1}| + ... + |x_{N,1}| + |x_{i,2}| + ... + |x_{i,m}|)   (A2)

on a box of times, states and inputs (docs/method.md §1). The estimate is the largest ratio

    r = |psi_{i,m}| / max(den, DEN_FLOOR),   den = sum_l |x_{l,1}| + sum_{j=2..m} |x_{i,j}|

found by scrambled Sobol sampling (:mod:`scipy.stats.qmc`) followed by L-BFGS-B local
maximisation (:mod:`scipy.optimize`) from the worst samples. It is a *lower bound* on the true
constant over the box (sampling can miss a spike), never an upper bound.

Conventions (documented choices):

* ``DEN_FLOOR = 1e-6`` keeps the ratio finite at the origin. Since ``max(den, floor) >= den``,
  every sampled ratio is still a lower bound of ``sup |psi|/den``; a psi with
  ``psi(origin) != 0`` (A2 impossible) shows as an estimate of order ``|psi(0)| * 1e6``.
* Variables in the denominator that psi does not use are set to the box value of smallest
  magnitude (0 for a box containing 0): they only enlarge the denominator, so this loses
  nothing and shrinks the search space. Variables psi uses (including ``t``, ``u_i`` and own
  states ``x_{i,j}``, ``j > m``) are sampled over the box.
* ``psi`` not finite at a sampled point gives ``k_estimated = inf`` there.
* A given ``k`` is violated when the estimate exceeds it by more than ``REL_TOL`` (relative);
  the counterexample is re-evaluated with the scalar interpreter
  :func:`resilient_dsc.expr.evaluate`, independent of the vectorised path.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass
from functools import lru_cache

import numpy as np

from ..expr import Expr, evaluate, variables_of
from ..model.plant import psi_variables
from .vector import evaluate_array

DEN_FLOOR = 1e-6  #: floor on the A2 denominator (see module docstring)
REL_TOL = 1e-9  #: relative tolerance before a given k counts as violated
FD_STEP = 1e-7  #: central-difference step in the unit cube for the local maximisation
MAXITER = 50  #: L-BFGS-B iterations per start (the ratio has kinks: more rarely pays)
SEARCH_CACHE = 512  #: sampled maxima kept per process (one per psi_{i,m}, box and settings)

Box = Mapping[str, tuple[float, float]]  #: variable name -> (lo, hi)


def denominator_names(i: int, m: int, N: int) -> list[str]:
    """Variables of the A2 right-hand side of ``psi_{i,m}``: all ``x{l}_1``, own ``x{i}_{2..m}``."""
    return [f"x{l}_1" for l in range(1, N + 1)] + [f"x{i}_{j}" for j in range(2, m + 1)]


@dataclass(frozen=True)
class A2Estimate:
    """Result of :func:`estimate_k` for one ``psi_{i,m}``."""

    i: int
    m: int
    k_given: float | None  #: the scenario's k_{i,m} (None: controller has no k)
    k_estimated: float  #: sampled lower bound of sup |psi|/den over the box
    argmax: dict[str, float]  #: where the estimate was attained
    holds: bool | None  #: k_estimated <= k_given (1 + REL_TOL); None without k_given
    counterexample: dict | None  #: point, psi, denominator, bound when violated
    evaluations: int  #: psi evaluations the estimate took (a repeated check reuses it)

    def to_dict(self) -> dict:
        return {
            "i": self.i,
            "m": self.m,
            "k_given": self.k_given,
            "k_estimated": self.k_estimated,
            "argmax": self.argmax,
            "holds": self.holds,
            "counterexample": self.counterexample,
            "evaluations": self.evaluations,
        }


def _ratio(expr: Expr, env: dict[str, np.ndarray], den_names, size: int):
    psi = evaluate_array(expr, env, size)
    den = np.zeros(size)
    for name in den_names:
        den = den + np.abs(env[name])
    with np.errstate(all="ignore"):
        r = np.abs(psi) / np.maximum(den, DEN_FLOOR)
    r = np.where(np.isfinite(psi), r, np.inf)
    return r, psi, den


def estimate_k(
    expr: Expr,
    i: int,
    m: int,
    orders: tuple[int, ...],
    box: Box,
    *,
    k_given: float | None = None,
    samples: int = 4096,
    seed: int = 0,
    starts: int = 8,
) -> A2Estimate:
    """Sampled lower bound on the smallest A2 constant ``k_{i,m}`` of ``psi_{i,m}`` on ``box``.

    Parameters
    ----------
    expr : the tree of ``psi_{i,m}``
    i, m : 1-based subsystem and state index
    orders : ``(n_1, ..., n_N)``
    box : ``name -> (lo, hi)`` for every name ``psi_{i,.}`` may use (``t``, all ``x{l}_1``,
        own ``x{i}_{j}``, own ``u{i}``)
    k_given : the scenario's ``k_{i,m}``, compared with the estimate
    samples : Sobol points (rounded up to a power of two)
    seed : seed of the scrambled Sobol sequence
    starts : local maximisations started from the worst samples
    """
    names = sorted(psi_variables(i, orders))
    missing = [n for n in names if n not in box]
    if missing:
        raise ValueError(f"A2 box of psi_{i},{m} lacks {', '.join(missing)}")
    ranges = tuple((n, (float(box[n][0]), float(box[n][1]))) for n in names)
    best_r, argmax, evaluations = _search(expr, i, m, tuple(orders), ranges, samples, seed, starts)
    argmax = dict(argmax)
    den_names = denominator_names(i, m, len(orders))
    holds = None if k_given is None else bool(best_r <= k_given * (1.0 + REL_TOL))
    counter_ex = None
    if holds is False:
        counter_ex = _counterexample(expr, argmax, den_names, float(k_given))
    return A2Estimate(i, m, k_given, best_r, argmax, holds, counter_ex, evaluations)


@lru_cache(maxsize=SEARCH_CACHE)
def _search(
    expr: Expr,
    i: int,
    m: int,
    orders: tuple[int, ...],
    ranges: tuple[tuple[str, tuple[float, float]], ...],
    samples: int,
    seed: int,
    starts: int,
) -> tuple[float, tuple[tuple[str, float], ...], int]:
    """The sampled maximum of the A2 ratio of ``psi_{i,m}`` over the box ``ranges`` (its
    variables, sorted): ``(k_estimated, argmax, evaluations)``. Deterministic in its arguments
    (a seeded Sobol sequence, then L-BFGS-B), so kept: the design check of other gains for
    the same plant and box (``tune``'s validation, ``design``'s start and final checks)
    reuses it instead of sampling again."""
    # SciPy's optimiser and quasi-random sampler, imported here: ``scipy.stats`` alone is a
    # third of the package's import time, and only the design check needs it
    from scipy.optimize import minimize
    from scipy.stats import qmc

    box = dict(ranges)
    names = [n for n, _ in ranges]
    den_names = denominator_names(i, m, len(orders))
    used = variables_of(expr)
    free = [n for n in names if n in used]
    lo = np.array([box[n][0] for n in free], dtype=float)
    hi = np.array([box[n][1] for n in free], dtype=float)
    fixed = {n: float(np.clip(0.0, box[n][0], box[n][1])) for n in names if n not in used}
    d = len(free)

    def env_of(Z: np.ndarray) -> dict[str, np.ndarray]:
        size = Z.shape[0]
        X = lo + Z * (hi - lo)
        env = {n: np.full(size, v) for n, v in fixed.items()}
        env.update({n: X[:, c] for c, n in enumerate(free)})
        return env

    if d == 0:
        Z = np.zeros((1, 0))
    else:
        sobol = qmc.Sobol(d, scramble=True, seed=seed)
        Z = sobol.random_base2(max(0, math.ceil(math.log2(max(samples, 1)))))
    r, _, _ = _ratio(expr, env_of(Z), den_names, Z.shape[0])
    evaluations = Z.shape[0]
    best = int(np.argmax(r))
    best_r, best_z = float(r[best]), Z[best].copy()

    if d > 0 and math.isfinite(best_r):
        calls = [0]

        def neg_ratio_and_grad(z):
            """-r(z) and its central-difference gradient, from one vectorised evaluation."""
            pts = [z]
            for c in range(d):
                e = np.zeros(d)
                e[c] = FD_STEP
                pts += [np.clip(z + e, 0, 1), np.clip(z - e, 0, 1)]
            P = np.array(pts)
            rr, _, _ = _ratio(expr, env_of(P), den_names, P.shape[0])
            calls[0] += P.shape[0]
            if not np.all(np.isfinite(rr)):
                return (-float(rr[0]) if np.isfinite(rr[0]) else -1e300), np.zeros(d)
            grad = np.empty(d)
            for c in range(d):
                h = P[1 + 2 * c, c] - P[2 + 2 * c, c]
                grad[c] = (rr[1 + 2 * c] - rr[2 + 2 * c]) / h if h > 0 else 0.0
            return -float(rr[0]), -grad

        seen: list[np.ndarray] = []
        for idx in np.argsort(-r):
            if len(seen) >= starts:
                break
            z0 = Z[idx]
            if any(np.max(np.abs(z0 - s)) < 1e-3 for s in seen):
                continue  # a start too close to an earlier one
            seen.append(z0)
            res = minimize(
                neg_ratio_and_grad,
                z0,
                jac=True,
                method="L-BFGS-B",
                bounds=[(0.0, 1.0)] * d,
                options={"maxiter": MAXITER},
            )
            zf = np.clip(res.x, 0, 1)
            rf, _, _ = _ratio(expr, env_of(zf[None, :]), den_names, 1)
            if rf[0] > best_r:
                best_r, best_z = float(rf[0]), zf
        evaluations += calls[0]

    env = env_of(best_z[None, :])
    return best_r, tuple((n, float(env[n][0])) for n in names), evaluations


def _counterexample(expr: Expr, point: dict[str, float], den_names, k: float) -> dict:
    """The violating point re-evaluated with the scalar interpreter (both sides reported)."""
    den = float(sum(abs(point[n]) for n in den_names))
    try:
        psi = float(evaluate(expr, point))
    except (ValueError, ZeroDivisionError, OverflowError):
        psi = float(evaluate_array(expr, {n: np.array([v]) for n, v in point.items()}, 1)[0])
    return {
        "point": dict(point),
        "psi": psi,
        "abs_psi": abs(psi),
        "denominator": den,
        "bound": k * den,
    }
