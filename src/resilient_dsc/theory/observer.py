"""Observer matrices of docs/method.md §2: ``A_s``, ``B_s`` and the Lyapunov matrix ``P_s`` of (6).

All functions take the Hurwitz coefficients ``b = (b_1, ..., b_n)`` of
``s^n + b_1 s^{n-1} + ... + b_n`` (the observer (3) of one subsystem) and are pure.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
from scipy.linalg import solve_continuous_lyapunov


def _b(b: Sequence[float]) -> np.ndarray:
    arr = np.asarray(b, dtype=float)
    if arr.ndim != 1 or arr.size < 2:
        raise ValueError(f"b must be a list of n >= 2 numbers, got {list(np.atleast_1d(arr))}")
    return arr


def A_s(b: Sequence[float]) -> np.ndarray:
    """Scaled observer-error matrix ``A_s`` of docs/method.md §2 (first column ``-b``, ones above).

    Parameters
    ----------
    b : sequence of float, length n >= 2

    Returns
    -------
    ndarray, shape (n, n)
    """
    arr = _b(b)
    n = arr.size
    A = np.zeros((n, n))
    A[:, 0] = -arr
    A[np.arange(n - 1), np.arange(1, n)] = 1.0
    return A


def B_s(b: Sequence[float]) -> np.ndarray:
    """``B_s = [b_1, ..., b_n]^T`` of docs/method.md §2, shape (n,)."""
    return _b(b).copy()


def P_s(b: Sequence[float]) -> np.ndarray:
    """Solution ``P`` of ``A_s^T P + P A_s = -I`` (6), symmetric positive definite.

    :func:`scipy.linalg.solve_continuous_lyapunov` solves ``a X + X a^H = q``; it is called
    with ``a = A_s^T`` and ``q = -I``, followed by one step of iterative refinement (solve
    for the correction from the residual), which matters for slow poles where ``||P_s||`` is
    large. The result is symmetrised (it is symmetric up to rounding). Raises ``ValueError``
    if ``A_s`` is not Hurwitz (then no such ``P`` exists).
    """
    A = A_s(b)
    poles = np.linalg.eigvals(A)
    if np.max(poles.real) >= 0:
        raise ValueError(f"b = {list(_b(b))}: A_s is not Hurwitz (poles {poles}); no P_s exists")
    eye = np.eye(A.shape[0])
    P = solve_continuous_lyapunov(A.T, -eye)
    P = 0.5 * (P + P.T)
    R = A.T @ P + P @ A + eye  # residual; the correction dP solves A^T dP + dP A = -R
    dP = solve_continuous_lyapunov(A.T, -R)
    P = P + 0.5 * (dP + dP.T)
    return P


def lyapunov_residual(b: Sequence[float], P: np.ndarray | None = None) -> float:
    """``max |A_s^T P + P A_s + I|`` (entrywise), the accuracy of :func:`P_s`."""
    A = A_s(b)
    P = P_s(b) if P is None else P
    return float(np.max(np.abs(A.T @ P + P @ A + np.eye(A.shape[0]))))


def observer_poles(b: Sequence[float]) -> np.ndarray:
    """Eigenvalues of ``A_s`` (roots of ``s^n + b_1 s^{n-1} + ... + b_n``), sorted.

    These are the poles of the scaled error ``s_i`` of (4) in units of ``D_i``: the observer
    error poles in 1/s are ``D_i`` times these. Sorted by real part, then imaginary part.
    """
    poles = np.linalg.eigvals(A_s(b))
    return np.array(sorted(poles, key=lambda z: (round(z.real, 12), round(z.imag, 12))))


def spectral_norm(M: np.ndarray) -> float:
    """Spectral norm ``||M||`` (largest singular value; Euclidean norm of a vector)."""
    M = np.asarray(M, dtype=float)
    return float(np.linalg.norm(M, 2) if M.ndim == 2 else np.linalg.norm(M))
