"""Invariant zeros of linear systems of any shape (zerodyn.symbolic.zeros).

References, each independent of the reduction under test:

* square systems: ``control.zeros`` (without slycot, python-control's QZ of the full
  Rosenbrock pencil);
* non-square systems: closed forms — single-input transfer functions stacked with a
  common numerator factor (s + 1) have exactly that zero — and the test of
  Davison and Wang (1974): every zero of the tall system is a zero of the square
  system K C, K D for any K, and P(z) loses rank there;
* degenerate systems (normal rank below full): a SISO system with a doubled input and
  a doubled output has the SISO zeros.

Zeros are compared as sets (minimum-distance assignment). Tolerance: each computed
zero carries ε κ (κ the condition number of the eigenvalue of the deflated pencil);
the orthogonal reduction before it is backward stable with a constant of order the
dimension, hence 100 (ε κ) (1 + |z|) plus the same for the reference.
"""

import numpy as np
import pytest
from scipy.linalg import block_diag
from scipy.optimize import linear_sum_assignment

from zerodyn.errors import InputError
from zerodyn.symbolic.zeros import linear_zeros

control = pytest.importorskip("control")
EPS = np.finfo(float).eps


def assert_same_set(found, bounds, reference, ref_bound=0.0):
    found, reference = np.asarray(found, complex), np.asarray(reference, complex)
    assert found.shape == reference.shape, (found, reference)
    if not found.size:
        return
    cost = np.abs(found[:, None] - reference[None, :])
    rows, cols = linear_sum_assignment(cost)
    tol = 100 * (np.asarray(bounds)[rows] + ref_bound) * (1 + np.abs(reference[cols]))
    assert np.all(cost[rows, cols] <= tol), (found, reference, cost[rows, cols], tol)


def control_zeros(ss):
    """``control.zeros`` without its pencil's infinite eigenvalues: its QZ fallback keeps
    every eigenvalue that is not exactly inf, and an infinite one comes out as α/β with β
    at rounding, |z| ≳ ‖P‖/(n ε) ≈ 1e14 ‖P‖; anything beyond ‖P‖/√ε is one of those."""
    z = np.asarray(control.zeros(ss), complex)
    norm = np.linalg.norm(np.block([[ss.A, ss.B], [ss.C, ss.D]]), 2)
    return z[np.abs(z) <= norm / np.sqrt(EPS)]


def stacked(*tfs):
    ss = [control.ss(g) for g in tfs]
    return (block_diag(*[s.A for s in ss]), np.vstack([s.B for s in ss]),
            block_diag(*[s.C for s in ss]), np.vstack([s.D for s in ss]))


@pytest.mark.parametrize("n, m", [(4, 1), (5, 2), (6, 3), (7, 2)])
def test_square_random_systems_agree_with_python_control(n, m):
    rng = np.random.default_rng(10 * n + m)
    A, B, C = rng.normal(size=(n, n)), rng.normal(size=(n, m)), rng.normal(size=(m, n))
    ss = control.ss(A, B, C, np.zeros((m, m)))
    res = linear_zeros(ss)
    assert res.zeros.size == n - m and res.normal_rank == n + m
    assert set(res.kinds) == {"transmission"}
    assert_same_set(res.zeros, res.error_bounds, control_zeros(ss),
                    np.max(res.error_bounds))


def test_singular_cb_two_by_two_agrees_with_python_control():
    # C B of rank 1: no vector relative degree (1, 1), but the zeros exist
    rng = np.random.default_rng(3)
    A, B, C = rng.normal(size=(4, 4)), rng.normal(size=(4, 2)), rng.normal(size=(2, 4))
    u, s, vh = np.linalg.svd(C @ B)
    C = C - s[1] * np.outer(u[:, 1], vh[1]) @ np.linalg.pinv(B)
    assert np.linalg.svd(C @ B, compute_uv=False)[1] < 1e-14
    ss = control.ss(A, B, C, np.zeros((2, 2)))
    res = linear_zeros(ss)
    assert res.zeros.size == 1
    assert_same_set(res.zeros, res.error_bounds, control_zeros(ss), res.error_bounds[0])


@pytest.mark.parametrize("tfs", [
    ([1, 1], [1, 5, 6], [1, 1], [1, 9, 20]),              # strictly proper, 2 x 1
    ([1, 1], [1, 5, 6], [1, 1], [1, 4]),                  # one channel with D = 1
    ([1, 1], [1, 5, 6], [1, 1], [1, 9, 20], [1, 1], [1, 4]),   # 3 x 1
])
def test_tall_and_fat_systems_with_a_common_factor_have_that_zero(tfs):
    sys = stacked(*[control.tf(tfs[i], tfs[i + 1]) for i in range(0, len(tfs), 2)])
    A, B, C, D = sys
    for system in (sys, (A.T, C.T, B.T, D.T)):              # tall, then its dual (fat)
        res = linear_zeros(system)
        assert res.kinds == ("transmission",)
        assert_same_set(res.zeros, res.error_bounds, [-1.0])


def test_tall_zeros_pass_the_davison_wang_test():
    # y = (G1; G2) u, both numerators with the factor (s - 0.5): that zero only
    # (distinct poles: the stacked realisation is minimal)
    g1 = control.tf(np.polymul([1, -0.5], [1, 4.0]), np.poly([-1.0, -2.0, -3.0]))
    g2 = control.tf(np.polymul([1, -0.5], [2, 1.0]), np.poly([-5.0, -6.0, -7.0]))
    A, B, C, D = stacked(g1, g2)
    res = linear_zeros((A, B, C, D))
    assert_same_set(res.zeros, res.error_bounds, [0.5])
    rng = np.random.default_rng(0)
    for _ in range(3):
        K = rng.normal(size=(1, 2))
        square = control_zeros(control.ss(A, B, K @ C, K @ D))
        assert np.min(np.abs(square - res.zeros[0])) <= 1e-10
    P = np.block([[A - res.zeros[0] * np.eye(A.shape[0]), B], [C, D]])
    s = np.linalg.svd(P, compute_uv=False)
    assert s[-1] <= 1e3 * EPS * s[0]


def test_degenerate_system_keeps_the_siso_zeros_and_says_so():
    siso = control.ss(control.tf([1, -1, -6], [1, 4, 6, 4, 1]))   # (s + 2)(s - 3)
    A, B, C = siso.A, siso.B, siso.C
    res = linear_zeros((A, np.hstack([B, 2 * B]), np.vstack([C, -C]), np.zeros((2, 2))))
    assert res.normal_rank == A.shape[0] + 1 and "degenerate" in res.message
    assert_same_set(res.zeros, res.error_bounds, [-2.0, 3.0])


def test_decoupling_zeros_are_labelled():
    A = np.diag([-1.0, -2.0, -3.0])
    B = np.array([[1.0], [1.0], [0.0]])           # the mode -3 is not controllable
    C = np.array([[1.0, 1.0, 1.0]])
    res = linear_zeros((A, B, C, np.zeros((1, 1))))
    # (s+2) + (s+1) over (s+1)(s+2): zero at -3/2; the mode -3 is an input decoupling zero
    kinds = dict(zip(np.round(res.zeros.real, 9), res.kinds))
    assert kinds == {-1.5: "transmission", -3.0: "input_decoupling"}
    np.testing.assert_allclose(res.transmission_zeros, [-1.5], rtol=1e-12)


def test_a_double_zero_has_a_large_error_estimate():
    res = linear_zeros(control.ss(control.tf([1, 2, 1], [1, 4, 6, 4, 1, 0.3])))
    assert res.zeros.size == 2
    # the copies of a double zero scatter by about sqrt(eps)
    assert np.all(np.abs(res.zeros + 1) <= 100 * np.sqrt(EPS))
    assert np.all(res.error_bounds > 1e6 * EPS)


@pytest.mark.parametrize("bad, message", [
    ((np.eye(2), np.ones((3, 1)), np.ones((1, 2)), np.zeros((1, 1))), "do not fit"),
    ((np.eye(2), np.ones((2, 1))), "a tuple must be"),
    ((np.array([[np.nan]]), [[1.0]], [[1.0]], [[0.0]]), "A has non-finite"),
    ("1/(s+1)", "expected a control.StateSpace"),
])
def test_bad_systems_are_refused_naming_the_argument(bad, message):
    with pytest.raises(InputError, match=message):
        linear_zeros(bad)


@pytest.mark.parametrize("n, m, p", [(5, 1, 2), (6, 2, 3), (6, 3, 2), (4, 2, 1)])
def test_generic_non_square_systems_have_no_zeros(n, m, p):
    # Davison and Wang (1974): a non-square system with random (A, B, C) has no
    # invariant zeros (p(s) = 0 for all m x m or p x p minors at once is not generic)
    rng = np.random.default_rng(n * 100 + m * 10 + p)
    A, B, C = rng.normal(size=(n, n)), rng.normal(size=(n, m)), rng.normal(size=(p, n))
    res = linear_zeros((A, B, C, np.zeros((p, m))))
    assert res.zeros.size == 0 and res.normal_rank == n + min(m, p)
