"""Tests for :mod:`zerodyn.constraints` (a line, a circle, an inclined line: values, E,
its derivatives and E⁻ᵀ against finite differences).

Finite-difference tolerances
----------------------------
A central difference ``(g(t+h) - g(t-h)) / 2h`` approximates ``g'(t)`` with truncation
error at most ``h**2 / 6 * max|g'''|`` and a rounding error of about
``eps * max|g| / h``.  Every comparison below uses

    tol = SAFETY * (h**2 / 6 * M3 + ROUND * eps * M0 / h)

with ``M3``, ``M0`` bounds on the magnitudes of the differenced quantity's third
derivative and of the quantity itself (computed exactly where the function is known,
estimated generously otherwise), so the tolerance follows the step size rather than a
bare number of decimals.  The second difference ``(g(t+h) - 2 g(t) + g(t-h)) / h**2``
is used likewise with ``h**2 / 12 * M4 + 4 eps M0 / h**2``.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from zerodyn.constraints import Constraint, inv_T_derivatives

EPS = np.finfo(float).eps
SAFETY = 4.0
ROUND = 10.0


def central_tol(h: float, m3: float, m0: float) -> float:
    """Bound on the error of a first central difference (see module docstring)."""
    return SAFETY * (h**2 / 6.0 * m3 + ROUND * EPS * m0 / h)


def second_tol(h: float, m4: float, m0: float) -> float:
    """Bound on the error of a second central difference (see module docstring)."""
    return SAFETY * (h**2 / 12.0 * m4 + ROUND * 4.0 * EPS * m0 / h**2)


R, CX, CY = 0.5, 1.0, -0.8


@pytest.fixture(scope="module")
def circle():
    return Constraint.from_expressions(
        f"{R} - sqrt((x - {CX})**2 + (y - ({CY}))**2)",
        f"{R}*atan2(y - ({CY}), x - ({CX}))",
        reference_point=(1.0, -0.3),
    )


@pytest.fixture(scope="module")
def incline():
    return Constraint.line((1.0, -0.3), math.radians(10.0))


# points near the circle's top, well clear of its centre and of atan2's branch cut
POINTS = [np.array(p) for p in [(1.0, -0.3), (1.12, -0.33), (0.85, -0.27), (1.2, -0.4)]]
# Magnitude bounds for the central-difference tolerances at POINTS: the largest
# partial derivative of p and s of orders 1..6 there is 1, 2, 11, 72, 492, 7020
# (evaluated symbolically once); a differenced quantity is at most a 4th derivative.
M_CIRCLE_HIGH = 2e4  # bounds the 3rd derivative of anything differenced below
M_CIRCLE_LOW = 1e2  # bounds the differenced quantity itself


def _grad(f, r, h):
    out = np.empty(2)
    for k in range(2):
        e = np.zeros(2)
        e[k] = h
        out[k] = (f(r + e) - f(r - e)) / (2 * h)
    return out


def _jac(F, r, h):
    """Central-difference derivative of an array-valued F, new axis last."""
    cols = []
    for k in range(2):
        e = np.zeros(2)
        e[k] = h
        cols.append((F(r + e) - F(r - e)) / (2 * h))
    return np.stack(cols, axis=-1)


def test_plane_y_convention():
    c = Constraint.plane_y()
    assert c.p([1.2, -0.31]) == pytest.approx(0.01)  # below the surface: penetrating
    assert c.p([1.2, -0.29]) == pytest.approx(-0.01)
    assert c.p([0.4, -0.3]) == 0.0
    assert c.s([1.2, -0.3]) == pytest.approx(1.2)
    np.testing.assert_array_equal(c.E([1.2, -0.3]), [[1.0, 0.0], [0.0, -1.0]])
    assert Constraint.plane_y(0.1).p([0.0, 0.0]) == pytest.approx(0.1)


def test_inclined_line(incline):
    a = math.radians(10.0)
    d, n = np.array([math.cos(a), math.sin(a)]), np.array([math.sin(a), -math.cos(a)])
    base = np.array([1.0, -0.3])
    r = base + 0.2 * d + 0.03 * n
    assert incline.s(r) == pytest.approx(0.2, abs=1e-15)
    assert incline.p(r) == pytest.approx(0.03, abs=1e-15)
    # p and s are linear: the central difference is exact up to rounding
    h = 1e-6
    E = incline.E(r)
    np.testing.assert_allclose(E[0], _grad(incline.s, r, h), rtol=0, atol=central_tol(h, 0, 2))
    np.testing.assert_allclose(E[1], _grad(incline.p, r, h), rtol=0, atol=central_tol(h, 0, 2))
    for tensor, ndim in ((incline.dE_dr(r), 3), (incline.d2E_dr2(r), 4), (incline.d3E_dr3(r), 5)):
        assert tensor.shape == (2,) * ndim
        assert not np.any(tensor)
    jets = incline.E_derivatives(r, [0.1, 0.2], [1.0, -1.0], [3.0, 4.0])
    np.testing.assert_array_equal(jets.E, E)
    for m in jets[1:]:
        assert not np.any(m)
    inv = inv_T_derivatives(*jets[:3])
    np.testing.assert_allclose(inv.E_inv_T, np.linalg.inv(E).T, atol=1e-15)
    assert not np.any(inv.E_inv_T_dot) and not np.any(inv.E_inv_T_ddot)
    left = Constraint.line((1.0, -0.3), a, environment="left")
    assert left.p(r) == pytest.approx(-0.03)
    with pytest.raises(ValueError, match="environment must be one of"):
        Constraint.line((0, 0), 0.0, environment="below")


def test_circle_values(circle):
    assert circle.p([1.0, -0.3]) == pytest.approx(0.0, abs=1e-15)
    assert circle.p([1.0, -0.35]) == pytest.approx(0.05)  # inside the disk: penetrating
    assert circle.s([1.0, -0.3]) == pytest.approx(R * math.pi / 2)
    # at the top of the circle the roles are: row 0 along -x (s grows counter-clockwise),
    # row 1 pointing into the disk
    np.testing.assert_allclose(circle.E([1.0, -0.3]), [[-1.0, 0.0], [0.0, -1.0]], atol=1e-14)


@pytest.mark.parametrize("r", POINTS, ids=str)
def test_circle_E_rows_are_gradients(circle, r):
    h = 1e-5
    tol = central_tol(h, M_CIRCLE_HIGH, M_CIRCLE_LOW)
    E = circle.E(r)
    np.testing.assert_allclose(E[0], _grad(circle.s, r, h), rtol=0, atol=tol)
    np.testing.assert_allclose(E[1], _grad(circle.p, r, h), rtol=0, atol=tol)


@pytest.mark.parametrize("r", POINTS, ids=str)
def test_circle_tensors_are_derivatives(circle, r):
    h = 1e-5
    tol = central_tol(h, M_CIRCLE_HIGH, M_CIRCLE_LOW)
    pairs = [
        (circle.E, circle.dE_dr),
        (circle.dE_dr, circle.d2E_dr2),
        (circle.d2E_dr2, circle.d3E_dr3),
    ]
    for lower, upper in pairs:
        np.testing.assert_allclose(upper(r), _jac(lower, r, h), rtol=0, atol=tol)


def _path(t):
    """A smooth tip path near the circle's top, and its first three derivatives."""
    r = np.array([1.0 + 0.1 * np.sin(2 * t), -0.3 + 0.05 * np.cos(3 * t)])
    v = np.array([0.2 * np.cos(2 * t), -0.15 * np.sin(3 * t)])
    a = np.array([-0.4 * np.sin(2 * t), -0.45 * np.cos(3 * t)])
    j = np.array([-0.8 * np.cos(2 * t), 1.35 * np.sin(3 * t)])
    return r, v, a, j


# Along _path the time derivatives of E of orders 0..3 stay below 6 and those of
# orders 4, 5, 6 below about 25, 170, 1300 (sampled on t in [0, 3]); those of E^-T
# are smaller.  Margins of about 10 on top:
M_PATH_HIGH = 2e4
M_PATH_LOW = 1e2


@pytest.mark.parametrize("t", [0.0, 0.4, 1.1, 2.5])
def test_E_derivatives_along_path(circle, t):
    h = 1e-4
    tol = central_tol(h, M_PATH_HIGH, M_PATH_LOW)
    at = lambda tt: circle.E_derivatives(*_path(tt))  # noqa: E731
    lo, mid, hi = at(t - h), at(t), at(t + h)
    for k in range(3):
        np.testing.assert_allclose(mid[k + 1], (hi[k] - lo[k]) / (2 * h), rtol=0, atol=tol)
    # independent of the chained first differences: second difference of E itself
    h2 = 1e-3
    E = lambda tt: circle.E(_path(tt)[0])  # noqa: E731
    sd = (E(t + h2) - 2 * E(t) + E(t - h2)) / h2**2
    tol2 = second_tol(h2, M_PATH_HIGH, M_PATH_LOW)
    np.testing.assert_allclose(mid.E_ddot, sd, rtol=0, atol=tol2)


@pytest.mark.parametrize("t", [0.0, 0.4, 1.1, 2.5])
def test_inverse_transpose_derivatives_along_path(circle, t):
    inv_T = lambda tt: np.linalg.inv(circle.E(_path(tt)[0])).T  # noqa: E731
    got = inv_T_derivatives(*circle.E_derivatives(*_path(t))[:3])
    np.testing.assert_allclose(got.E_inv_T, inv_T(t), rtol=0, atol=1e-14)
    h = 1e-4
    fd = (inv_T(t + h) - inv_T(t - h)) / (2 * h)
    tol = central_tol(h, M_PATH_HIGH, M_PATH_LOW)
    np.testing.assert_allclose(got.E_inv_T_dot, fd, rtol=0, atol=tol)
    h2 = 1e-3
    sd = (inv_T(t + h2) - 2 * inv_T(t) + inv_T(t - h2)) / h2**2
    tol2 = second_tol(h2, M_PATH_HIGH, M_PATH_LOW)
    np.testing.assert_allclose(got.E_inv_T_ddot, sd, rtol=0, atol=tol2)


def test_constraint_validation(circle):
    with pytest.raises(ValueError, match="not mutually independent"):
        Constraint.from_expressions("x + y", "2*x + 2*y", reference_point=(0.0, 0.0))
    with pytest.raises(ValueError, match=r"symbols \['z'\]"):
        Constraint.from_expressions("y - z", "x", reference_point=(0.0, 0.0))
    with pytest.raises(ValueError, match="finite"):
        circle.p([math.nan, 0.0])
    with pytest.raises(ValueError, match=r"finite \(2,\)"):
        circle.E([1.0, 2.0, 3.0])
    with pytest.raises(ValueError, match="rdot must be"):
        circle.E_derivatives([1.0, -0.3], [math.inf, 0.0], [0, 0], [0, 0])
    with pytest.raises(ValueError, match="not finite"):
        circle.E([CX, CY])  # the centre, where the circle's gradients blow up
    with pytest.raises(ValueError, match="not finite at r"):
        Constraint.from_expressions("1 - sqrt(x**2 + y**2)", "atan2(y, x)", reference_point=(0, 0))
    with pytest.raises(ValueError, match="singular"):
        inv_T_derivatives(np.ones((2, 2)), np.zeros((2, 2)), np.zeros((2, 2)))
    with pytest.raises(ValueError, match="finite"):
        Constraint.line((0.0, math.inf), 0.0)


def test_sympy_expressions_accepted(circle):
    import sympy

    x, y = sympy.symbols("x y")
    c = Constraint.from_expressions(-0.3 - y, x, reference_point=(1.2, -0.3))
    np.testing.assert_allclose(c.E([0.3, 0.4]), Constraint.plane_y().E([0.3, 0.4]))
    assert c.p([1.2, -0.31]) == pytest.approx(0.01)
    assert c.dE_dr([0.3, 0.4]).shape == (2, 2, 2) and not np.any(c.d3E_dr3([0.3, 0.4]))


@pytest.mark.parametrize("which", ["circle", "incline", "plane"])
def test_surface_coordinates_at_many_points_are_s_and_p(which, circle, incline):
    surface = {"circle": circle, "incline": incline,
               "plane": Constraint.plane_y(-0.3)}[which]
    got = surface.surface_coordinates(np.array(POINTS))
    want = np.array([[surface.s(r), surface.p(r)] for r in POINTS])
    assert got.shape == (len(POINTS), 2)
    assert np.allclose(got, want, rtol=1e-15, atol=1e-15)
    with pytest.raises(ValueError, match="shape \\(m, 2\\)"):
        surface.surface_coordinates(np.zeros(3))
