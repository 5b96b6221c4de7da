"""Tests of zerodyn.symbolic.normal_form on systems with known zero dynamics.

Every expected result below is derived by hand in the test's comments (or, for
the linear systems, is the zero set of the transfer function, computed
independently with numpy). Symbolic results of these small systems are compared
exactly with ``simplify(...) == 0``.

Numerical tolerances: matrices are evaluated at 30 significant digits and then
handled in float64 (eigenvalues, SVD), so their errors are a few ulp of the
matrix norm; ``RTOL = 1e-10`` leaves five orders of magnitude of margin.
"""

import dataclasses

import numpy as np
from sets import assert_same_set
import pytest
import sympy as sp

from zerodyn.symbolic.normal_form import (
    RelativeDegree,
    ZeroDynamics,
    check_local_diffeomorphism,
    decoupling_matrix,
    lie_derivative,
    linearize_zero_dynamics,
    normal_form_coordinates,
    rank_at_points,
    numeric_singular_values,
    relative_degree,
    zero_dynamics,
    zero_dynamics_jacobian,
)

RTOL = 1e-10


def is_zero(expr) -> bool:
    return sp.simplify(expr) == 0


def matrices_equal(a, b) -> bool:
    return sp.simplify(sp.Matrix(a) - sp.Matrix(b)) == sp.zeros(*sp.Matrix(a).shape)


def companion(num, den):
    """Controllable canonical form of num(s)/den(s), den monic of degree n.

    Coefficients are in increasing powers of s. Returns (f, G, h, x) with
    f = A x, G = B, h = C x.
    """
    n = len(den) - 1
    x = sp.symbols(f"x1:{n + 1}")
    A = sp.zeros(n, n)
    for i in range(n - 1):
        A[i, i + 1] = 1
    A[n - 1, :] = sp.Matrix([[-sp.Integer(c) for c in den[:-1]]])
    B = sp.zeros(n, 1)
    B[n - 1] = 1
    C = sp.Matrix([[sp.Integer(c) for c in num] + [0] * (n - len(num))])
    X = sp.Matrix(x)
    return A * X, B, C * X, x


# --------------------------------------------------------------------------
# Lie derivatives
# --------------------------------------------------------------------------


def test_lie_derivative_scalar_vector_and_repeated():
    x1, x2 = x = sp.symbols("x1 x2")
    f = sp.Matrix([x2, -sp.sin(x1)])
    G = sp.Matrix([[1, 0], [x1, 1]])
    assert lie_derivative(x1**2, f, x) == 2 * x1 * x2
    # L_f^2 x1 = L_f x2 = -sin x1
    assert lie_derivative(x1, f, x, order=2) == -sp.sin(x1)
    assert lie_derivative(x1, f, x, order=0) == x1
    vector = lie_derivative([x1, x2], f, x)
    assert vector.shape == (2, 1) and list(vector) == [x2, -sp.sin(x1)]
    # Several fields: the row L_G h = dh/dx G.
    row = lie_derivative(x1 * x2, G, x)
    assert row.shape == (1, 2)
    assert is_zero(row[0] - (x2 + x1**2)) and is_zero(row[1] - x1)
    assert lie_derivative(sp.Matrix([x1, x2]), G, x) == sp.Matrix(G)


def test_lie_derivative_rejects_bad_orders():
    x1, x2 = x = sp.symbols("x1 x2")
    with pytest.raises(ValueError, match="single vector field"):
        lie_derivative(x1, sp.eye(2), x, order=2)
    with pytest.raises(ValueError, match="order"):
        lie_derivative(x1, sp.Matrix([x2, x1]), x, order=-1)
    with pytest.raises(TypeError):
        lie_derivative(x1, sp.Matrix([x2, x1]), x, k=2)


# --------------------------------------------------------------------------
# 1. Linear SISO systems: the zero dynamics are the zeros of the transfer function
# --------------------------------------------------------------------------


@pytest.mark.parametrize("zero, num", [(-2, [2, 1]), (1, [-1, 1])])
def test_linear_third_order(zero, num):
    # G(s) = (s - zero) / (s^3 + 4 s^2 + 5 s + 6): x1' = x2, x2' = x3,
    # x3' = -6 x1 - 5 x2 - 4 x3 + u, y = -zero x1 + x2. C B = 0, C A B = 1, so
    # r = 2. On y = y' = 0: x2 = zero x1, x3 = zero x2, and eta = x1 obeys
    # eta' = x2 = zero * eta.
    f, G, h, x = companion(num, [6, 5, 4, 1])
    x1, x2, x3 = x
    rd = relative_degree(f, G, h, x)
    assert isinstance(rd, RelativeDegree)
    assert rd.orders == (2,) and rd.total == 2
    assert rd.decoupling_matrix == sp.Matrix([[1]])
    assert rd.generic_rank == 1 and rd.is_well_defined

    zd = zero_dynamics(f, G, h, x, [x1], rd, eta_symbols=[x1], solve_inverse=True)
    assert isinstance(zd, ZeroDynamics) and zd.dimension == 1
    assert zd.rhs == sp.Matrix([x2])  # L_G x1 = 0
    assert dict(zd.inverse) == {x1: x1, x2: zero * x1, x3: zero**2 * x1}
    assert is_zero(zd.rhs_eta[0] - zero * x1)

    for coordinates, point in [("eta", [0.0]), ("state", [0.0, 0.0, 0.0])]:
        lin = linearize_zero_dynamics(zd, point, coordinates=coordinates)
        assert lin.coordinates == coordinates
        np.testing.assert_allclose(lin.matrix, [[zero]], rtol=RTOL)
        np.testing.assert_allclose(lin.eigenvalues, [zero], rtol=RTOL)
        assert lin.manifold_residual == 0.0


def test_linear_inverse_given_by_hand_matches_solved():
    f, G, h, x = companion([2, 1], [6, 5, 4, 1])
    x1, x2, x3 = x
    e = sp.Symbol("e")
    zd = zero_dynamics(f, G, h, x, [x1], (2,), eta_symbols=[e],
                       inverse={x1: e, x2: -2 * e, x3: 4 * e})
    assert zd.rhs_eta == sp.Matrix([-2 * e])
    # u* = -b / A = -(L_f^2 h) = -(2 x3 + x2'') keeps y'' = 0.
    assert is_zero(zd.input[0] + lie_derivative(h[0], f, x, order=2))
    assert zero_dynamics_jacobian(zd) == sp.Matrix([[-2]])


def test_linear_fourth_order_in_other_coordinates():
    # An independent cross-check: a fourth-order system with zeros 3 and -1,
    # written in random integer coordinates z = T x, with a complement eta
    # chosen by the diffeomorphism check. The linearised zero dynamics (state
    # route, no inverse map) must have the zeros of the numerator as eigenvalues.
    num, den = [-3, -2, 1], [7, 3, 5, 2, 1]
    f, G, h, x = companion(num, den)
    rng = np.random.default_rng(3)
    while True:
        T = sp.Matrix(rng.integers(-3, 4, (4, 4)).tolist())
        if T.det() != 0:
            break
    z = sp.symbols("z1:5")
    to_x = dict(zip(x, T.inv() * sp.Matrix(z)))
    fz = T * f.xreplace(to_x)
    Gz = T * G
    hz = h.xreplace(to_x)
    rd = relative_degree(fz, Gz, hz, z)
    assert rd.orders == (2,)
    point = rng.uniform(-1, 1, 4)
    for eta in ([z[0], z[1]], [z[0], z[2]], [z[1], z[3]], [z[2], z[3]]):
        coords = normal_form_coordinates(fz, hz, z, rd, eta=eta)
        if check_local_diffeomorphism(coords, z, point).is_local_diffeomorphism:
            break
    zd = zero_dynamics(fz, Gz, hz, z, eta, rd)
    lin = linearize_zero_dynamics(zd, [0.0] * 4)
    assert lin.coordinates == "state"
    assert_same_set(lin.eigenvalues, np.roots(num[::-1]), rtol=RTOL)


def test_dependent_complement_is_not_a_diffeomorphism():
    f, G, h, x = companion([2, 1], [6, 5, 4, 1])
    coords = normal_form_coordinates(f, h, x, (2,), eta=[4 * x[0] + 2 * x[1]])
    check = check_local_diffeomorphism(coords, x, [0.1, 0.2, 0.3])
    assert not check.is_local_diffeomorphism
    assert check.smallest_singular_value < 1e-12
    good = check_local_diffeomorphism(
        normal_form_coordinates(f, h, x, (2,), eta=[x[0]]), x, [0.1, 0.2, 0.3])
    assert good.is_local_diffeomorphism and good.jacobian.shape == (3, 3)
    with pytest.raises(ValueError, match="eta must have"):
        normal_form_coordinates(f, h, x, (2,), eta=[x[0], x[1]])


# --------------------------------------------------------------------------
# 2. Nonlinear textbook examples
# --------------------------------------------------------------------------


def khalil_system():
    # Khalil, Nonlinear Systems (3rd ed.), Sec. 13.2:
    #   x1' = -x1 + (2 + x3^2)/(1 + x3^2) u,  x2' = x3,  x3' = x1 x3 + u,  y = x2.
    # L_g h = 0 and L_f h = x3, L_g L_f h = 1: r = 2, A = 1, b = x1 x3, so
    # u* = -x1 x3. On y = y' = 0 (x2 = x3 = 0): x1' = -x1 + 2 u* = -x1.
    # The complement eta = -x1 + x3 + atan(x3) satisfies L_g eta = 0 and, with
    # x3 = 0, x1 = -eta: eta' = -x1' = x1 = -eta.
    x1, x2, x3 = x = sp.symbols("x1 x2 x3")
    gain = (2 + x3**2) / (1 + x3**2)
    f = sp.Matrix([-x1, x3, x1 * x3])
    G = sp.Matrix([gain, 0, 1])
    return f, G, sp.Matrix([x2]), x


def test_khalil_example_with_simple_complement():
    f, G, h, x = khalil_system()
    x1, x2, x3 = x
    rd = relative_degree(f, G, h, x, point=[0.3, 0.0, 0.0])
    assert rd.orders == (2,) and rd.rank_at_point == 1
    assert rd.decoupling_matrix == sp.Matrix([[1]])
    assert rd.drift == sp.Matrix([x1 * x3])
    e = sp.Symbol("e")
    zd = zero_dynamics(f, G, h, x, [x1], rd, eta_symbols=[e], inverse={x1: e, x2: 0, x3: 0})
    assert zd.input == sp.Matrix([-x1 * x3])
    assert is_zero(zd.rhs[0] - (-x1 - (2 + x3**2) / (1 + x3**2) * x1 * x3))
    assert zd.rhs_eta == sp.Matrix([-e])


def test_khalil_example_with_input_free_complement():
    f, G, h, x = khalil_system()
    x1, x2, x3 = x
    eta = -x1 + x3 + sp.atan(x3)
    assert is_zero(lie_derivative(eta, G, x))
    e = sp.Symbol("e")
    zd = zero_dynamics(f, G, h, x, [eta], eta_symbols=[e], solve_inverse=True, simplify=True)
    assert dict(zd.inverse) == {x1: -e, x2: 0, x3: 0}
    assert zd.rhs_eta == sp.Matrix([-e])
    check = check_local_diffeomorphism(normal_form_coordinates(f, h, x, zd.orders, eta=[eta]),
                                       x, [0.2, -0.4, 0.7])
    assert check.is_local_diffeomorphism


def test_slotine_li_internal_dynamics():
    # Slotine & Li, Applied Nonlinear Control, Sec. 6.1: x1' = x2^3 + u,
    # x2' = u, y = x1. r = 1, u* = -x2^3, and eta = x2 (L_g eta = 1, so the
    # input enters): eta' = -eta^3, asymptotically stable although its
    # linearisation at 0 is the critical 0.
    x1, x2 = x = sp.symbols("x1 x2")
    f, G, h = sp.Matrix([x2**3, 0]), sp.Matrix([1, 1]), sp.Matrix([x1])
    zd = zero_dynamics(f, G, h, x, [x2], eta_symbols=[x2], inverse={x1: 0, x2: x2})
    assert zd.orders == (1,)
    assert zd.input == sp.Matrix([-x2**3])
    assert zd.rhs_eta == sp.Matrix([-x2**3])
    lin = linearize_zero_dynamics(zd, [0.0])
    np.testing.assert_array_equal(lin.matrix, [[0.0]])
    lin = linearize_zero_dynamics(zd, [0.5])
    np.testing.assert_allclose(lin.matrix, [[-0.75]], rtol=RTOL)
    np.testing.assert_allclose(lin.rhs_value, [-0.125], rtol=RTOL)


def test_hidden_zeros_are_recognised_without_simplify():
    # L_g h = (sin^2 + cos^2 - 1) + ((x1 + x2)^8 - expand((x1 + x2)^8)) is
    # identically zero but not structurally; the relative degree is 2.
    x1, x2 = x = sp.symbols("x1 x2")
    hidden = sp.sin(x1) ** 2 + sp.cos(x1) ** 2 - 1 + (x1 + x2) ** 8 - sp.expand((x1 + x2) ** 8)
    assert hidden != 0
    f, G, h = sp.Matrix([x2, -x1]), sp.Matrix([hidden, 1]), sp.Matrix([x1])
    rd = relative_degree(f, G, h, x)
    assert rd.orders == (2,)
    assert rd.output_derivatives == ((x1, x2),)


def test_relative_degree_at_a_singular_point():
    # x1' = x1 u: generic relative degree 1 but A(0) = 0, so it is not
    # defined at x1 = 0 (Isidori, Sec. 4.1).
    x1, x2 = x = sp.symbols("x1 x2")
    f, G, h = sp.Matrix([0, x1]), sp.Matrix([x1, 0]), sp.Matrix([x1])
    assert relative_degree(f, G, h, x, point=[0.5, 0.0]).is_well_defined
    rd = relative_degree(f, G, h, x, point={x1: 0.0, x2: 1.0})
    assert rd.orders == (1,) and rd.rank_at_point == 0 and not rd.is_well_defined


def test_output_not_reached_by_input_has_no_relative_degree():
    x1, x2 = x = sp.symbols("x1 x2")
    with pytest.raises(ValueError, match="no relative degree"):
        relative_degree(sp.Matrix([-x1, x2]), sp.Matrix([0, 1]), sp.Matrix([x1]), x)


# --------------------------------------------------------------------------
# 3. Single-link flexible-joint robot (Spong's model)
# --------------------------------------------------------------------------

I_, J_, k_, MgL = sp.symbols("I J k MgL", positive=True)
Q = sp.symbols("q1 q1d q2 q2d")


def flexible_joint():
    # I q1'' + MgL sin q1 + k (q1 - q2) = 0,  J q2'' - k (q1 - q2) = u.
    q1, q1d, q2, q2d = Q
    f = sp.Matrix([q1d, -(MgL * sp.sin(q1) + k_ * (q1 - q2)) / I_, q2d, k_ * (q1 - q2) / J_])
    G = sp.Matrix([0, 0, 0, 1 / J_])
    return f, G


def test_flexible_joint_link_output_has_no_zero_dynamics():
    # y = q1: y'' = -(MgL sin q1 + k (q1 - q2)) / I, y^(4) contains
    # k q2'' / I = k u / (I J) + ...: r = 4 = n, A = k / (I J).
    f, G = flexible_joint()
    rd = relative_degree(f, G, sp.Matrix([Q[0]]), Q, point=[0.1, 0.2, 0.3, 0.4],
                         params={I_: 1.0, J_: 2.0, k_: 3.0, MgL: 4.0})
    assert rd.orders == (4,) and rd.rank_at_point == 1
    assert is_zero(rd.decoupling_matrix[0] - k_ / (I_ * J_))
    coords = normal_form_coordinates(f, sp.Matrix([Q[0]]), Q, rd)
    check = check_local_diffeomorphism(coords, Q, [0.3, -0.1, 0.2, 0.5],
                                       params={I_: 1.0, J_: 2.0, k_: 3.0, MgL: 4.0})
    assert check.is_local_diffeomorphism
    zd = zero_dynamics(f, G, sp.Matrix([Q[0]]), Q, [], rd, eta_symbols=[], inverse={
        Q[0]: 0, Q[1]: 0, Q[2]: 0, Q[3]: 0})
    assert zd.dimension == 0 and zd.rhs.shape == (0, 1)
    lin = linearize_zero_dynamics(zd, [], params={I_: 1.0, J_: 2.0, k_: 3.0, MgL: 4.0})
    assert lin.matrix.shape == (0, 0) and lin.eigenvalues.shape == (0,)


@pytest.fixture(scope="module")
def motor_output_zero_dynamics():
    # y = q2: y'' = k (q1 - q2)/J + u/J, so r = 2, A = 1/J. On q2 = q2' = 0 the
    # link obeys I q1'' + MgL sin q1 + k q1 = 0, an oscillator with
    # linearisation poles +- i sqrt((MgL + k) / I).
    f, G = flexible_joint()
    q1, q1d, q2, q2d = Q
    return zero_dynamics(f, G, sp.Matrix([q2]), Q, [q1, q1d], eta_symbols=[q1, q1d],
                         solve_inverse=True)


def test_flexible_joint_motor_output_oscillator(motor_output_zero_dynamics):
    zd = motor_output_zero_dynamics
    q1, q1d, q2, q2d = Q
    assert zd.orders == (2,)
    assert is_zero(zd.decoupling_matrix[0] - 1 / J_)
    assert dict(zd.inverse) == {q1: q1, q1d: q1d, q2: 0, q2d: 0}
    assert matrices_equal(zd.rhs_eta, [q1d, -(MgL * sp.sin(q1) + k_ * q1) / I_])
    assert matrices_equal(zero_dynamics_jacobian(zd).subs({q1: 0}),
                          [[0, 1], [-(MgL + k_) / I_, 0]])


@pytest.mark.parametrize("seed", range(8))
def test_flexible_joint_poles_and_coordinate_routes(motor_output_zero_dynamics, seed):
    # Parameters over two decades and a state away from the equilibrium.
    rng = np.random.default_rng(seed)
    values = tuple(10.0 ** rng.uniform(-1, 1, 4))
    a, b = rng.uniform(-1, 1, 2)
    zd = motor_output_zero_dynamics
    params = dict(zip((I_, J_, k_, MgL), values))
    inertia, _, stiffness, gravity = values
    lin = linearize_zero_dynamics(zd, [0.0, 0.0], params=params)
    omega = np.sqrt((gravity + stiffness) / inertia)
    assert_same_set(lin.eigenvalues, [-1j * omega, 1j * omega], atol=RTOL * omega)
    np.testing.assert_allclose(lin.rhs_value, [0.0, 0.0], atol=1e-15)
    # Away from the equilibrium the two routes must agree as well.
    by_eta = linearize_zero_dynamics(zd, [a, b], params=params)
    by_state = linearize_zero_dynamics(zd, [a, b, 0.0, 0.0], coordinates="state", params=params)
    scale = 1.0 + np.abs(by_eta.matrix).max()
    np.testing.assert_allclose(by_state.matrix, by_eta.matrix, rtol=0, atol=RTOL * scale)
    np.testing.assert_allclose(by_state.rhs_value, by_eta.rhs_value, rtol=0, atol=RTOL * scale)


def test_linearisation_reports_points_off_the_manifold(motor_output_zero_dynamics):
    params = {I_: 1.0, J_: 1.0, k_: 1.0, MgL: 1.0}
    lin = linearize_zero_dynamics(motor_output_zero_dynamics, [0.0, 0.0, 0.25, -0.5],
                                  coordinates="state", params=params)
    assert lin.manifold_residual == pytest.approx(0.5)
    with pytest.raises(ValueError, match="coordinates must be one of"):
        linearize_zero_dynamics(motor_output_zero_dynamics, [0.0, 0.0], coordinates="xi",
                                params=params)
    with pytest.raises(ValueError, match="no numeric value"):
        linearize_zero_dynamics(motor_output_zero_dynamics, [0.0, 0.0])
    f, G = flexible_joint()
    singular = zero_dynamics(f, G, sp.Matrix([Q[2]]), Q, [Q[2] + Q[3], Q[3]], (2,))
    with pytest.raises(ValueError, match="is singular at the given point"):
        linearize_zero_dynamics(singular, [0.0] * 4, params=params)


# --------------------------------------------------------------------------
# 4. MIMO: vector relative degree, decoupling matrix, tracking
# --------------------------------------------------------------------------


def mimo_system():
    # x1' = x2, x2' = x3^2 + (1 + x1^2) u1 + x3 u2, x3' = x4 + u2,
    # x4' = -x4 + x1 + x2^3 + u1 + 2 u2, y = (x1, x3).
    # Orders (2, 1), A = [[1 + x1^2, x3], [0, 1]] (det 1 + x1^2 > 0),
    # b = (x3^2, x4). With y = 0: u2* = -x4, u1* = (x3 x4 - x3^2)/(1 + x1^2) = 0
    # on x1 = x2 = x3 = 0, so eta = x4 obeys eta' = -eta - 2 eta = -3 eta.
    x = sp.symbols("x1:5")
    x1, x2, x3, x4 = x
    f = sp.Matrix([x2, x3**2, x4, -x4 + x1 + x2**3])
    G = sp.Matrix([[0, 0], [1 + x1**2, x3], [0, 1], [1, 2]])
    return f, G, sp.Matrix([x1, x3]), x


def test_mimo_vector_relative_degree_and_zero_dynamics():
    f, G, h, x = mimo_system()
    x1, x2, x3, x4 = x
    rd = relative_degree(f, G, h, x, point=[0.0, 0.0, 0.0, 1.0])
    assert rd.orders == (2, 1) and rd.total == 3
    A = sp.Matrix([[1 + x1**2, x3], [0, 1]])
    assert rd.decoupling_matrix == A
    assert decoupling_matrix(f, G, h, x, (2, 1)) == A
    assert rd.drift == sp.Matrix([x3**2, x4])
    assert rd.generic_rank == 2 and rd.rank_at_point == 2 and rd.is_well_defined
    coords = normal_form_coordinates(f, h, x, (2, 1), eta=[x4])
    assert coords.xi == sp.Matrix([x1, x2, x3]) and coords.mapping.shape == (4, 1)

    e = sp.Symbol("e")
    zd = zero_dynamics(f, G, h, x, [x4], rd, eta_symbols=[e], inverse={x1: 0, x2: 0, x3: 0, x4: e})
    assert matrices_equal(A * zd.input + rd.drift, [0, 0])
    assert zd.rhs_eta == sp.Matrix([-3 * e])
    lin = linearize_zero_dynamics(zd, [0.7])
    np.testing.assert_allclose(lin.eigenvalues, [-3.0], rtol=RTOL)


def test_mimo_tracking():
    f, G, h, x = mimo_system()
    x1, x2, x3, x4 = x
    yd, yd1, yd2, zd_, zd1 = ref = sp.symbols("yd yd1 yd2 zd zd1")
    e = sp.Symbol("e")
    track = zero_dynamics(f, G, h, x, [x4], (2, 1), reference=[[yd, yd1, yd2], [zd_, zd1]],
                          eta_symbols=[e], solve_inverse=True)
    assert track.xi_reference == sp.Matrix([yd, yd1, zd_])
    assert track.reference == sp.Matrix([yd2, zd1])
    assert dict(track.inverse) == {x1: yd, x2: yd1, x3: zd_, x4: e}
    assert matrices_equal(track.decoupling_matrix * track.input + track.drift, [yd2, zd1])
    # By hand: u2 = zd1 - e, u1 = (yd2 - zd^2 - zd u2)/(1 + yd^2).
    u2 = zd1 - e
    u1 = (yd2 - zd_**2 - zd_ * u2) / (1 + yd**2)
    assert is_zero(track.rhs_eta[0] - (-e + yd + yd1**3 + u1 + 2 * u2))
    params = dict(zip(ref, [0.3, -0.2, 0.5, 0.4, 0.1]))
    by_eta = linearize_zero_dynamics(track, [0.6], params=params)
    by_state = linearize_zero_dynamics(track, [0.3, -0.2, 0.4, 0.6], coordinates="state",
                                       params=params)
    expected = -1 + 0.4 / (1 + 0.3**2) - 2  # d(rhs_eta)/de = -1 + zd/(1 + yd^2) - 2
    np.testing.assert_allclose(by_eta.matrix, [[expected]], rtol=RTOL)
    np.testing.assert_allclose(by_state.matrix, [[expected]], rtol=RTOL)
    assert by_state.manifold_residual < 1e-15


def test_mimo_singular_decoupling_matrix():
    x1, x2 = x = sp.symbols("x1 x2")
    f, G, h = sp.Matrix([x2, x1]), sp.Matrix([[1, 1], [1, 1]]), sp.Matrix([x1, x2])
    rd = relative_degree(f, G, h, x)
    assert rd.orders == (1, 1) and rd.generic_rank == 1 and not rd.is_well_defined
    with pytest.raises(ValueError, match="generic rank 1"):
        zero_dynamics(f, G, h, x, [], rd)


def test_rank_at_points_of_rank_one_matrices():
    a, b = sp.symbols("a b")
    # Row 2 = b * row 1 once sin^2 = 1 - cos^2 is used; never simplified here.
    M = sp.Matrix([[sp.sin(a) ** 2, sp.cos(a)], [(1 - sp.cos(a) ** 2) * b, b * sp.cos(a)]])
    points = np.random.default_rng(0).uniform(-1, 1, (6, 2))
    np.testing.assert_array_equal(rank_at_points(M, [a, b], points), np.ones(6, dtype=int))
    np.testing.assert_array_equal(rank_at_points(sp.Matrix([[a, 0], [0, b]]), [a, b], points),
                                  np.full(6, 2))
    s = numeric_singular_values(M, [a, b], points)
    assert s.shape == (6, 2) and np.all(s[:, 1] <= 1e-15 * s[:, 0])
    assert rank_at_points(M, [a, b], points[0]).shape == (1,)
    # Entries that cancel exactly leave ~1e-31 residues: rank 0, not 1.
    hidden = sp.Matrix([[sp.sin(a) ** 2 + sp.cos(a) ** 2 - 1, 0], [0, (a + b) ** 3
                         - sp.expand((a + b) ** 3)]])
    np.testing.assert_array_equal(rank_at_points(hidden, [a, b], points), np.zeros(6, dtype=int))


def test_rank_at_points_of_a_constrained_mass_matrix_product():
    # rank(J M^-1 D) = 1 when D = d w^T has rank one, whatever M and J.
    q, m1, m2, l = sp.symbols("q m1 m2 l")
    M = sp.Matrix([[m1 + m2, m2 * l * sp.cos(q)], [m2 * l * sp.cos(q), m2 * l**2]])
    J = sp.Matrix([[1, l * sp.cos(q)], [0, 1]])
    D = sp.Matrix([1, sp.cos(q)]) * sp.Matrix([[1, 2]])
    states = np.random.default_rng(1).uniform(-np.pi, np.pi, (5, 1))
    params = {m1: 2.0, m2: 0.5, l: 0.7}
    ranks = rank_at_points(J * M.inv() * D, [q], states, params=params)
    np.testing.assert_array_equal(ranks, np.ones(5, dtype=int))
    ranks = rank_at_points(J * M.inv(), [q], states, params=params)
    np.testing.assert_array_equal(ranks, np.full(5, 2))


def test_results_are_frozen_and_options_checked():
    f, G, h, x = mimo_system()
    rd = relative_degree(f, G, h, x)
    with pytest.raises(dataclasses.FrozenInstanceError):
        rd.orders = (1, 1)
    with pytest.raises(TypeError):
        relative_degree(f, G, h, x, maxorder=3)
    with pytest.raises(ValueError, match="too small for dps"):
        relative_degree(f, G, h, x, dps=15)
    with pytest.raises(ValueError, match="as many outputs as inputs"):
        zero_dynamics(f, G, h[:1, :], x, [x[1], x[2], x[3]])
    with pytest.raises(ValueError, match="eta must have"):
        zero_dynamics(f, G, h, x, [], rd)
    with pytest.raises(ValueError, match="need eta_symbols"):
        zero_dynamics(f, G, h, x, [x[3]], rd, solve_inverse=True)
