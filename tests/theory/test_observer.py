"""P_s of (6), A_s, B_s and poles (docs/method.md §2) against hand computations."""

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from resilient_dsc.theory import A_s, B_s, P_s, observer_poles
from resilient_dsc.theory.observer import lyapunov_residual, spectral_norm

from ._hand import hand_norm, hand_P


@st.composite
def hurwitz_b(draw, re_range=(0.3, 2.0), im_max=1.5):
    """b of a random Hurwitz polynomial of order 2..6 (real roots and complex pairs)."""
    n = draw(st.integers(2, 6))
    roots = []
    while len(roots) < n:
        re = -draw(st.floats(*re_range))
        if n - len(roots) >= 2 and draw(st.booleans()):
            im = draw(st.floats(0.1, im_max))
            roots += [complex(re, im), complex(re, -im)]
        else:
            roots.append(complex(re, 0.0))
    return tuple(float(c) for c in np.real(np.poly(roots))[1:])


@settings(max_examples=60, deadline=None)
@given(hurwitz_b())
def test_P_s_residual_random_hurwitz(b):
    P = P_s(b)
    A = A_s(b)
    assert np.max(np.abs(A.T @ P + P @ A + np.eye(len(b)))) < 1e-10
    assert lyapunov_residual(b, P) < 1e-10
    np.testing.assert_array_equal(P, P.T)
    assert np.min(np.linalg.eigvalsh(P)) > 0


@settings(max_examples=60, deadline=None)
@given(hurwitz_b(re_range=(0.1, 5.0), im_max=4.0))
def test_P_s_relative_residual_wide_range(b):
    """Slow or fast poles: the residual is at rounding level relative to ||A|| ||P||."""
    P = P_s(b)
    A = A_s(b)
    res = np.max(np.abs(A.T @ P + P @ A + np.eye(len(b))))
    assert res < 1e-13 * max(1.0, np.linalg.norm(A, 2) * np.linalg.norm(P, 2))


@pytest.mark.parametrize("b", [(3.0, 3.0, 1.0), (2.0, 1.0), (1.4, 1.0), (4.0, 6.0, 4.0, 1.0)])
def test_P_s_matches_kronecker_solution(b):
    np.testing.assert_allclose(P_s(b), hand_P(b), rtol=1e-12, atol=1e-12)
    assert spectral_norm(P_s(b)) == pytest.approx(hand_norm(hand_P(b)), rel=1e-12)


def test_A_s_B_s_layout():
    np.testing.assert_array_equal(A_s((3, 3, 1)), [[-3, 1, 0], [-3, 0, 1], [-1, 0, 0]])
    np.testing.assert_array_equal(B_s((3, 3, 1)), [3, 3, 1])
    assert spectral_norm(B_s((3, 3, 1))) == pytest.approx(np.sqrt(19))


def test_poles_are_polynomial_roots():
    poles = observer_poles((2.0, 5.0))  # s^2 + 2 s + 5: -1 +- 2j
    np.testing.assert_allclose(sorted(poles, key=lambda z: z.imag), [-1 - 2j, -1 + 2j])


def test_non_hurwitz_refused():
    with pytest.raises(ValueError, match="not Hurwitz"):
        P_s((-1.0, 1.0))
