"""The verdict of validation as a probability: failures on the held-out set, the one-sided
95% Clopper-Pearson upper bound on the failure rate, and the runs needed to bring it under 1%.

A held-out run *fails* when it breaks a constraint of the spec: not stable (did not reach the
horizon, or ultimate bound >= ``stable_bound``) or, with ``max_abs_u``, peak |u| above it.
The held-out profiles are independent draws of the uncertainty distribution that influenced
no choice, so with k failures in n runs the failure probability p over that distribution is
below ``beta.ppf(0.95, k + 1, n - k)`` with 95% confidence (1 when k = n; for k = 0 this is
1 - 0.05^(1/n), about 3/n).

With an STL formula (``[constraints] stl``) the rows carry the run's ``robustness`` and a run
fails iff it did not finish or its robustness is < 0: the verdict and the bound then use the
same formula as the training constraint (:mod:`resilient_dsc.requirements`).
"""

from __future__ import annotations

import math

CONFIDENCE = 0.95
TARGET = 0.01  #: the failure rate the runs-needed figure aims under


def failures(rows: list[dict], stable_bound: float | None, max_abs_u: float | None) -> int:
    """Held-out runs that break a constraint."""

    def bad(r: dict) -> bool:
        if "robustness" in r:  # the formula's verdict
            return r["status"] not in ("stable", "unstable") or float(r["robustness"]) < 0
        if r["status"] != "stable":
            return True
        return max_abs_u is not None and float(r["max_abs_u"]) > max_abs_u

    return sum(bad(r) for r in rows)


def upper_bound(k: int, n: int, confidence: float = CONFIDENCE) -> float:
    """One-sided Clopper-Pearson upper bound on the failure rate (k failures in n runs)."""
    from scipy.stats import beta

    if n <= 0:
        return 1.0
    if k >= n:
        return 1.0
    return float(beta.ppf(confidence, k + 1, n - k))


def runs_needed(k: int, target: float = TARGET, confidence: float = CONFIDENCE) -> int:
    """Fewest held-out runs in total, all but the ``k`` already failed passing, that bring
    the upper bound under ``target`` (k = 0: ceil(ln(1 - confidence) / ln(1 - target)))."""
    n = max(k + 1, math.ceil(math.log(1 - confidence) / math.log(1 - target)) - 1)
    while upper_bound(k, n, confidence) >= target:
        n += max(1, n // 50)
    while n > k + 1 and upper_bound(k, n - 1, confidence) < target:
        n -= 1
    return n


def verdict(rows: list[dict], stable_bound: float | None, max_abs_u: float | None) -> dict:
    """JSON-ready: runs, failures, the bound, the runs needed, passed (no failure)."""
    n, k = len(rows), failures(rows, stable_bound, max_abs_u)
    return {
        "runs": n,
        "failures": k,
        "passed": k == 0,
        "confidence": CONFIDENCE,
        "failure_rate_upper_bound": upper_bound(k, n),
        "target": TARGET,
        "runs_needed_for_target": runs_needed(k),
    }


def constraint_text(spec) -> str:
    """The constraints of a tune spec in words (report.md)."""
    if spec.stl is not None:
        extra = [f"ultimate bound < {spec.stable_bound:g}"] if spec.stable_bound else []
        extra += [f"peak |u| <= {spec.max_abs_u:g}"] if spec.max_abs_u else []
        tail = f" and {', '.join(extra)}" if extra else ""
        return f"every training run meets the STL formula `{spec.stl}` (robustness >= 0){tail}"
    return f"every training run stable (ultimate bound < {spec.stable_bound:g})" + (
        f", peak |u| <= {spec.max_abs_u:g}" if spec.max_abs_u else ""
    )
