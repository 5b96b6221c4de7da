"""Zeros of ZOH-sampled plants (zerodyn.symbolic.sampled_zeros).

References, independent of the code under test:

* the Euler–Fröbenius polynomials' roots in closed form: −1 (r = 2), −2 ± √3 (r = 3),
  −1 and −5 ± 2√6 = −9.899, −0.101 (r = 4) (Åström, Hagander and Sternby 1984,
  Table 1);
* for the chain of integrators 1/s^r the ZOH zeros are those roots for every T
  (ibid., Sec. 3: the sampled numerator of 1/s^r is T^r B_r(z) / r!);
* ``control.zeros(control.c2d(sys, T))`` (python-control's ZOH and its own QZ);
* small-T behaviour: a sampling zero approaches its limit at first order in T (so
  halving T halves its distance, ratio 2 + O(T)), an intrinsic zero approaches e^{zT}
  at least at second order.

Zeros are compared as sets (minimum-distance assignment). Tolerances: 100 ε κ
(1 + |z|) from each zero's error estimate (see tests/test_zeros.py), or closed-form
truncation orders as stated.
"""

import math

import numpy as np
import pytest
import sympy as sp
from scipy.optimize import linear_sum_assignment

import zerodyn
from zerodyn.errors import InputError
from zerodyn.symbolic.sampled_zeros import (euler_frobenius_polynomial,
                                            euler_frobenius_roots, sampled_zeros)
from zerodyn.symbolic.systems import ControlAffineSystem

control = pytest.importorskip("control")
EPS = np.finfo(float).eps


def match(found, reference):
    """(found, reference) reordered by the least-total-distance assignment."""
    found, reference = np.asarray(found, complex), np.asarray(reference, complex)
    assert found.shape == reference.shape, (found, reference)
    rows, cols = linear_sum_assignment(np.abs(found[:, None] - reference[None, :]))
    return found[rows], reference[cols], rows


def control_zeros(ss):
    """``control.zeros`` without the infinite eigenvalues its QZ fallback keeps as
    α/β with β at rounding (|z| ≳ 1e14 ‖P‖, see tests/test_zeros.py)."""
    z = np.asarray(control.zeros(ss), complex)
    norm = np.linalg.norm(np.block([[ss.A, ss.B], [ss.C, ss.D]]), 2)
    return z[np.abs(z) <= norm / np.sqrt(EPS)]


def test_euler_frobenius_roots_are_the_closed_forms():
    # simple real roots of integer polynomials with coefficients <= 11: companion
    # eigenvalues of condition < 1e2, error below 1e2 * eps * 11 relative
    tol = 1e2 * EPS * 11
    assert euler_frobenius_roots(1).size == 0
    np.testing.assert_allclose(euler_frobenius_roots(2), [-1.0], rtol=tol)
    np.testing.assert_allclose(euler_frobenius_roots(3), [-2 - math.sqrt(3), -2 + math.sqrt(3)],
                               rtol=tol)
    np.testing.assert_allclose(euler_frobenius_roots(4),
                               [-5 - 2 * math.sqrt(6), -1.0, -5 + 2 * math.sqrt(6)], rtol=tol)
    assert euler_frobenius_polynomial(4).tolist() == [1, 11, 11, 1]
    # palindromic: the roots come in pairs z, 1/z; their sum of coefficients is r!
    for r in range(2, 8):
        z = euler_frobenius_roots(r)
        np.testing.assert_allclose(np.sort(1 / z), z, rtol=1e-10)
        assert sum(euler_frobenius_polynomial(r)) == math.factorial(r)


@pytest.mark.parametrize("r", [2, 3, 4])
@pytest.mark.parametrize("T", [0.05, 0.3, 1.0])
def test_integrator_chain_has_exactly_the_euler_frobenius_zeros(r, T):
    res = sampled_zeros(control.tf([1], [1] + [0] * r), T)
    assert res.kinds == ("sampling",) * (r - 1) and res.intrinsic_zeros.size == 0
    found, ref, rows = match(res.zeros, euler_frobenius_roots(r))
    tol = 100 * res.error_bounds[rows] * (1 + np.abs(ref))
    assert np.all(np.abs(found - ref) <= tol)
    np.testing.assert_allclose(res.limits[rows], ref)
    if r >= 3:                # -2 - sqrt 3 and -9.899 lie outside (r = 2: on the circle)
        assert not res.inverse_is_stable


@pytest.mark.parametrize("T", [0.5, 0.1, 0.01])
def test_sampled_zeros_match_python_control_c2d(T):
    rng = np.random.default_rng(5)
    plants = [control.ss(control.tf([1, 1], [1, 8, 24, 32, 16])),      # (s+1)/(s+2)^4
              control.ss(rng.normal(size=(5, 5)) - 3 * np.eye(5), rng.normal(size=(5, 2)),
                         rng.normal(size=(2, 5)), np.zeros((2, 2)))]
    for plant in plants:
        res = sampled_zeros(plant, T)
        ref = control_zeros(control.c2d(plant, T, method="zoh"))
        found, ref, rows = match(res.zeros, ref)
        tol = 100 * (res.error_bounds[rows] + np.max(res.error_bounds)) * (1 + np.abs(ref))
        assert np.all(np.abs(found - ref) <= tol), (found, ref, tol)
        assert res.discrete.dt == T


def test_small_period_limits_and_orders_of_convergence():
    plant = control.tf([1, 1], [1, 8, 24, 32, 16])         # zero -1, relative degree 3
    errors = {}
    for T in (0.04, 0.02):
        res = sampled_zeros(plant, T)
        assert sorted(res.kinds) == ["intrinsic", "sampling", "sampling"]
        i = res.kinds.index("intrinsic")
        assert res.continuous_zeros[i] == pytest.approx(-1.0, rel=1e-12)
        assert res.limits[i] == pytest.approx(math.exp(-T), rel=1e-15)
        s = [j for j, k in enumerate(res.kinds) if k == "sampling"]
        np.testing.assert_allclose(np.sort(res.limits[s].real), euler_frobenius_roots(3))
        errors[T] = np.abs(res.zeros - res.limits)[[i, *s]]
    ratio = errors[0.04] / errors[0.02]
    assert ratio[0] >= 4.0                                 # intrinsic: at least O(T^2)
    assert np.all(np.abs(ratio[1:] - 2.0) <= 0.1)          # sampling: O(T), 2 + O(T)
    # a minimum-phase plant whose sampled inverse is unstable (-2 - sqrt 3 outside)
    res = sampled_zeros(plant, 0.01)
    assert np.all(res.continuous.zeros.real < 0) and not res.inverse_is_stable
    assert "the sampled inverse is unstable" in res.message


def test_mimo_limits_follow_the_relative_degree_of_each_output():
    # normal form with relative degree (2, 3) and one internal state, random coupling
    rng = np.random.default_rng(11)
    n = 6
    A = np.zeros((n, n))
    A[0, 1] = A[2, 3] = A[3, 4] = 1.0
    A[1], A[4], A[5] = rng.normal(size=(3, n))
    B = np.zeros((n, 2))
    B[1], B[4], B[5] = rng.normal(size=(3, 2))
    C = np.zeros((2, n))
    C[0, 0] = C[1, 2] = 1.0
    plant = control.ss(A, B, C, np.zeros((2, 2)))
    res = sampled_zeros(plant, 1e-3)
    assert res.orders == (2, 3) and res.has_vector_relative_degree
    assert sorted(res.kinds) == ["intrinsic"] + ["sampling"] * 3
    s = [j for j, k in enumerate(res.kinds) if k == "sampling"]
    limits = np.concatenate([euler_frobenius_roots(2), euler_frobenius_roots(3)])
    found, ref, _ = match(res.zeros[s], limits)
    # first order in T: |z - limit| <= c T with c of the size of the plant's rates
    # (|A| ~ 3 here); 1e-3 * 10 * (1 + |limit|) bounds it
    assert np.all(np.abs(found - ref) <= 1e-2 * (1 + np.abs(ref)))


def test_a_nonlinear_system_is_sampled_at_its_linearisation():
    x, th, xd, thd = sp.symbols("x theta x_dot theta_dot")
    M, m, l, g = 1.5, 0.2, 0.6, 9.81
    from zerodyn.symbolic.mechanical import MechanicalSystem
    mass = sp.Matrix([[M + m, m * l * sp.cos(th)], [m * l * sp.cos(th), m * l ** 2]])
    c = sp.Matrix([-m * l * thd ** 2 * sp.sin(th), -m * g * l * sp.sin(th)])
    cart = MechanicalSystem(mass, c, sp.Matrix([1, 0]), [x, th], [x], velocities=[xd, thd])
    T = 0.02
    res = zerodyn.sampled_zeros(cart, T, np.zeros(4))
    lin = sampled_zeros(cart.linearize(np.zeros(4)), T)
    found, ref, rows = match(res.zeros, lin.zeros)
    assert np.all(np.abs(found - ref) <= 100 * res.error_bounds[rows] * (1 + np.abs(ref)))
    assert res.discrete.state_labels == ["x", "theta", "x_dot", "theta_dot"]
    # intrinsic zeros e^{±sqrt(g/l) T} (cart-pole zeros ±sqrt(g/l)), one sampling zero
    w = math.sqrt(g / l)
    i = [j for j, k in enumerate(res.kinds) if k == "intrinsic"]
    found, ref, _ = match(res.zeros[i], np.exp([w * T, -w * T]))
    assert np.all(np.abs(found - ref) <= 1e-3 * T ** 2)
    assert res.kinds.count("sampling") == 1


@pytest.mark.parametrize("period", [0.0, -0.1, float("nan"), float("inf"), "0.1", True])
def test_bad_sampling_periods_are_refused(period):
    with pytest.raises(InputError, match="sampling_period must be a positive finite"):
        sampled_zeros(control.tf([1], [1, 1]), period)


def test_bad_plants_and_points_are_refused():
    with pytest.raises(InputError, match="continuous-time plant"):
        sampled_zeros(control.tf([1], [1, 0.5], 0.1), 0.1)
    with pytest.raises(InputError, match="a linear plant has no point"):
        sampled_zeros(control.tf([1], [1, 1]), 0.1, [0.0])
    x1, x2 = sp.symbols("x1 x2")
    sys = ControlAffineSystem([x2, -sp.sin(x1)], [[0], [1]], [x1], [x1, x2])
    with pytest.raises(InputError, match="give point"):
        sampled_zeros(sys, 0.1)
    with pytest.raises(InputError, match="point must have 2 entries"):
        sampled_zeros(sys, 0.1, [0.0])
