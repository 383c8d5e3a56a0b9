"""Plain hand computations of docs/method.md §2 quantities, independent of resilient_dsc.design.

P_s comes from the Kronecker form of A^T P + P A = -I (not SciPy's Lyapunov solver), norms
from eigenvalues, omega_{i,1} (12) and omega_{i,2} (14) from loops written as in the paper.
"""

from __future__ import annotations

import numpy as np


def hand_A(b):
    n = len(b)
    A = [[0.0] * n for _ in range(n)]
    for r in range(n):
        A[r][0] = -float(b[r])
        if r + 1 < n:
            A[r][r + 1] = 1.0
    return np.array(A)


def hand_P(b):
    A = hand_A(b)
    n = A.shape[0]
    eye = np.eye(n)
    # vec(A^T P + P A) = (I kron A^T + A^T kron I) vec(P)   (column-major vec)
    K = np.kron(eye, A.T) + np.kron(A.T, eye)
    vecP = np.linalg.solve(K, -eye.flatten(order="F"))
    return vecP.reshape((n, n), order="F")


def hand_norm(M):
    M = np.atleast_2d(np.asarray(M, dtype=float))
    return float(np.sqrt(np.max(np.linalg.eigvalsh(M.T @ M))))


def hand_omega1(k, P_norm, N):
    n = len(k)
    total = 0.0
    for j in range(1, n + 1):  # sum_{j=1..n} k_j N ||P||^2
        total += k[j - 1] * N * P_norm**2
    for m in range(2, n + 1):  # sum_{m=2..n} sum_{j=m..n} k_j ||P||^2
        for j in range(m, n + 1):
            total += k[j - 1] * P_norm**2
    for m in range(2, n + 1):  # 2 sum_{m=2..n} sum_{j=m..n} k_j ||P||
        for j in range(m, n + 1):
            total += 2 * k[j - 1] * P_norm
    return total


def hand_omega2(D, P_norm, B_norm):
    return 2 * D * P_norm**2 * B_norm**2


def hand_subsystem(b, k, D, N):
    """(P_s_norm, B_s_norm, omega1, omega2, D_min_theorem) by hand."""
    Pn = hand_norm(hand_P(b))
    Bn = hand_norm(np.asarray(b, dtype=float)[:, None])
    w1 = hand_omega1(list(k), Pn, N)
    return Pn, Bn, w1, hand_omega2(D, Pn, Bn), 4 * w1
