"""The engine on textbook systems, each against its published closed form.

* Spong's flexible-joint robot (M. W. Spong, "Modeling and control of elastic joint
  robots", ASME J. Dyn. Syst. Meas. Control 109, 1987; Spong, Hutchinson and
  Vidyasagar, *Robot Modeling and Control*, 2006, Sec. 12.3): with the link angle as
  output the relative degree is 4 = n, y⁽⁴⁾ = … + k/(I J) u, no zero dynamics.
* Cart-pole, point mass on a massless rod, cart position as output (Åström and
  Murray, *Feedback Systems*, 2008, Example 2.1 and Exercise 3.?: the transfer
  function from force to cart position has zeros at ±√(m g l / J_t), J_t = m l²):
  the zero dynamics is the inverted pendulum l θ̈ = g sin θ, poles ±√(g/l).
* PVTOL aircraft (J. Hauser, S. Sastry and G. Meyer, "Nonlinear control design for
  slightly non-minimum phase systems", Automatica 28(4), 1992, eqs (1)–(4)):
  outputs x, y have relative degree (2, 2), det A = −ε, and the zero dynamics is
  ε θ̈ = sin θ, poles ±1/√ε at hover: non-minimum phase for ε > 0.
* Ball and beam (J. Hauser, S. Sastry and P. Kokotović, "Nonlinear control via
  approximate input-output linearization: the ball and beam example", IEEE TAC 37(3),
  1992, Sec. II): L_G L_f² h = 2 B x1 x4 vanishes on x1 x4 = 0 but not identically,
  so the relative degree is not defined at the origin.
* Linear systems: the zero-dynamics poles are the invariant zeros (``control.zeros``).

Tolerances: the engine evaluates exact symbolic Jacobians compiled to C, so results
agree with the closed forms to rounding (1e-12 relative unless stated).
"""

import numpy as np
from sets import assert_same_set
import pytest
import sympy as sp
import sympy.physics.mechanics as me

from zerodyn.analysis.along import zero_dynamics_along
from zerodyn.errors import ZeroDynamicsError
from zerodyn.symbolic.mechanical import MechanicalSystem
from zerodyn.symbolic.systems import ControlAffineSystem, RelativeDegreeError

RTOL = 1e-12


# ----------------------------------------------------------------- the systems
def flexible_joint():
    q1, q2 = sp.symbols("q1 q2")
    I, J, k, MgL = sp.symbols("I J k MgL", positive=True)
    M = sp.diag(I, J)
    c = sp.Matrix([MgL * sp.sin(q1) + k * (q1 - q2), -k * (q1 - q2)])
    return MechanicalSystem(M, c, sp.Matrix([0, 1]), [q1, q2], [q1],
                            params={I: 0.03, J: 0.004, k: 31.0, MgL: 0.8},
                            name="flexible_joint")


CART = {"M": 1.5, "m": 0.2, "l": 0.6, "g": 9.81}


def cart_pole():
    x, th, xd, thd = sp.symbols("x theta x_dot theta_dot")
    M, m, l, g = sp.symbols("M m l g", positive=True)
    mass = sp.Matrix([[M + m, m * l * sp.cos(th)], [m * l * sp.cos(th), m * l ** 2]])
    c = sp.Matrix([-m * l * thd ** 2 * sp.sin(th), -m * g * l * sp.sin(th)])
    return MechanicalSystem(mass, c, sp.Matrix([1, 0]), [x, th], [x],
                            velocities=[xd, thd], params=CART, name="cart_pole")


def cart_pole_lagrange():
    t = me.dynamicsymbols._t
    x, th = me.dynamicsymbols("x theta")
    F = me.dynamicsymbols("F")
    M, m, l, g = sp.symbols("M m l g", positive=True)
    N = me.ReferenceFrame("N")
    O = me.Point("O")
    O.set_vel(N, 0)
    cart = O.locatenew("C", x * N.x)
    cart.set_vel(N, x.diff(t) * N.x)
    bob = cart.locatenew("P", l * sp.sin(th) * N.x + l * sp.cos(th) * N.y)
    bob.set_vel(N, bob.pos_from(O).dt(N))
    Pc, Pb = me.Particle("cart", cart, M), me.Particle("bob", bob, m)
    Pb.potential_energy = m * g * l * sp.cos(th)
    L = me.Lagrangian(N, Pc, Pb)
    lm = me.LagrangesMethod(L, [x, th], forcelist=[(cart, F * N.x)], frame=N)
    lm.form_lagranges_equations()
    return MechanicalSystem.from_lagrange(lm, [F], [x], params=CART, name="cart_pole_lm")


def pvtol(eps=0.1):
    x, y, th = sp.symbols("x y theta")
    e = sp.Symbol("epsilon")
    B = sp.Matrix([[-sp.sin(th), e * sp.cos(th)], [sp.cos(th), e * sp.sin(th)], [0, 1]])
    return MechanicalSystem(sp.eye(3), sp.Matrix([0, 1, 0]), B, [x, y, th], [x, y],
                            params={e: eps}, name="pvtol")


def ball_and_beam():
    x1, x2, x3, x4 = sp.symbols("x1:5")
    B, G = sp.symbols("B G", positive=True)
    f = [x2, B * (x1 * x4 ** 2 - G * sp.sin(x3)), x4, 0]
    return ControlAffineSystem(f, [[0], [0], [0], [1]], [x1], [x1, x2, x3, x4],
                               params={B: 0.7143, G: 9.81}, name="ball_beam")


# ----------------------------------------------------------------- flexible joint
def test_flexible_joint_relative_degree_four_no_zero_dynamics():
    sys = flexible_joint()
    rd = sys.relative_degree([0.3, -0.2, 1.0, 0.5])
    assert rd.is_defined and rd.orders == (4,)
    # y'''' = ... + k/(I J) u (Spong 1987)
    assert rd.margin == pytest.approx(31.0 / (0.03 * 0.004), rel=RTOL)
    table = rd.to_pandas()
    assert table["identically_zero"].tolist() == [True, True, True, False]
    assert np.all(table["norm_at_point"][:3] == 0.0)
    zd = sys.zero_dynamics()
    assert zd.dimension == 0 and zd.poles().shape == (0,)
    res = zero_dynamics_along(zd, lambda t: [[0.1 * t, 0.1, 0, 0, 0]], np.linspace(0, 1, 5))
    assert res.poles.shape == (5, 0) and res.growth is None
    # x* reproduces the desired link angle exactly (no internal freedom)
    assert np.allclose(res.states[:, 0], 0.1 * res.times, rtol=0, atol=1e-13)


# ----------------------------------------------------------------- cart-pole
@pytest.mark.parametrize("make", [cart_pole, cart_pole_lagrange])
def test_cart_pole_zero_dynamics_is_the_pendulum(make):
    sys = make()
    rd = sys.relative_degree(np.zeros(4))
    assert rd.is_defined and rd.orders == (2,)
    assert rd.margin == pytest.approx(1.0 / CART["M"], rel=RTOL)   # 1/(M + m sin²θ)
    zd = sys.zero_dynamics()
    theta, theta_dot = zd.eta_symbols
    g, l = sp.symbols("g l", positive=True)
    assert sp.simplify(zd.rhs_eta - sp.Matrix([theta_dot, g * sp.sin(theta) / l])) == sp.zeros(2, 1)
    w = np.sqrt(CART["g"] / CART["l"])                     # Åström and Murray (2008)
    assert np.allclose(zd.poles(), [-w, w], rtol=RTOL)
    # away from upright the linearisation is g cos θ / l
    pt = zd.at([0.4, -0.3])
    assert pt.Z2[1, 0] == pytest.approx(CART["g"] * np.cos(0.4) / CART["l"], rel=RTOL)
    assert pt.Z3[1, 0] == pytest.approx(-np.cos(0.4) / CART["l"], rel=RTOL)


def test_lagrange_and_direct_cart_pole_agree():
    a, b = cart_pole(), cart_pole_lagrange()
    rng = np.random.default_rng(4)
    for x in rng.uniform(-1, 1, (3, 4)):
        fa = sp.Matrix(a.f.row_join(a.G)).subs({**dict(zip(a.states, x)),
                                                **{sp.Symbol(k, positive=True): v
                                                   for k, v in CART.items()}})
        fb = sp.Matrix(b.f.row_join(b.G)).subs({**dict(zip(b.states, x)),
                                                **{sp.Symbol(k, positive=True): v
                                                   for k, v in CART.items()}})
        assert np.allclose(np.array(fa, float), np.array(fb, float), rtol=1e-13)


def test_kane_cart_pole_matches_lagrange():
    t = me.dynamicsymbols._t
    x, th = me.dynamicsymbols("x theta")
    v, w = me.dynamicsymbols("v w")
    F = me.dynamicsymbols("F")
    M, m, l, g = sp.symbols("M m l g", positive=True)
    N = me.ReferenceFrame("N")
    O = me.Point("O")
    O.set_vel(N, 0)
    cart = O.locatenew("C", x * N.x)
    cart.set_vel(N, v * N.x)
    bob = cart.locatenew("P", l * sp.sin(th) * N.x + l * sp.cos(th) * N.y)
    bob.set_vel(N, bob.pos_from(O).dt(N).subs({x.diff(t): v, th.diff(t): w}))
    km = me.KanesMethod(N, [x, th], [v, w], kd_eqs=[x.diff(t) - v, th.diff(t) - w])
    km.kanes_equations([me.Particle("cart", cart, M), me.Particle("bob", bob, m)],
                       [(cart, F * N.x), (bob, -m * g * N.y)])
    sys = MechanicalSystem.from_kane(km, [F], [x], params=CART, name="cart_pole_kane")
    w0 = np.sqrt(CART["g"] / CART["l"])
    assert np.allclose(sys.zero_dynamics().poles(), [-w0, w0], rtol=RTOL)


# ----------------------------------------------------------------- PVTOL
@pytest.mark.parametrize("eps", [0.1, 0.01])
def test_pvtol_relative_degree_and_non_minimum_phase_zero_dynamics(eps):
    sys = pvtol(eps)
    rd = sys.relative_degree(np.zeros(6))
    assert rd.is_defined and rd.orders == (2, 2)
    # A = [[-sin θ, ε cos θ], [cos θ, ε sin θ]]: orthogonal columns of norms 1 and ε
    assert rd.margin == pytest.approx(eps, rel=RTOL)
    assert abs(np.linalg.det(rd.decoupling_matrix)) == pytest.approx(eps, rel=RTOL)
    zd = sys.zero_dynamics()
    theta, theta_dot = zd.eta_symbols
    e = sp.Symbol("epsilon")
    assert sp.simplify(zd.rhs_eta - sp.Matrix([theta_dot, sp.sin(theta) / e])) == \
        sp.zeros(2, 1)                                     # ε θ̈ = sin θ (HSM 1992)
    assert np.allclose(zd.poles(), [-1 / np.sqrt(eps), 1 / np.sqrt(eps)], rtol=RTOL)
    # the parameter may also change at evaluation time
    assert np.allclose(zd.poles(params={"epsilon": 0.04}), [-5.0, 5.0], rtol=RTOL)
    # u* on the zero-dynamics manifold: u1 = cos θ, u2 = sin θ / ε
    pt = zd.at([0.2, 0.0])
    assert np.allclose(pt.input, [np.cos(0.2), np.sin(0.2) / eps], rtol=RTOL)


def test_pvtol_without_coupling_needs_a_dynamic_extension():
    sys = pvtol(0.0)
    rd = sys.relative_degree(np.zeros(6))
    assert not rd.is_defined and rd.cause == "singular_decoupling_matrix"
    assert "rank 1 < 2 at every state" in rd.message and "dynamic extension" in rd.message
    with pytest.raises(RelativeDegreeError, match="rank 1 < 2"):
        sys.zero_dynamics()


# ----------------------------------------------------------------- ball and beam
def test_ball_and_beam_relative_degree_not_defined_at_the_origin():
    sys = ball_and_beam()
    rd = sys.relative_degree(np.zeros(4))
    assert not rd.is_defined and rd.cause == "vanishing_lie_derivative"
    assert "vanishes at this point" in rd.message and "2*B*x1*x4" in rd.message
    assert rd.margin == 0.0
    # on the set x1 x4 = 0 away from the origin as well
    assert sys.relative_degree([0.0, 0.3, 0.1, 2.0]).cause == "vanishing_lie_derivative"
    # off the set it is 3 with the margin |2 B x1 x4| (HSK 1992)
    rd = sys.relative_degree([0.5, 0.0, 0.0, 0.2])
    assert rd.is_defined and rd.orders == (3,)
    assert rd.margin == pytest.approx(2 * 0.7143 * 0.5 * 0.2, rel=RTOL)
    # the zero dynamics exists generically but not at the origin, and says so
    zd = sys.zero_dynamics()
    assert zd.dimension == 1
    with pytest.raises(ZeroDynamicsError, match="decoupling matrix is singular"):
        zd.at([0.0])


# ----------------------------------------------------------------- linear systems
def test_linear_zero_dynamics_poles_are_the_invariant_zeros():
    control = pytest.importorskip("control")
    rng = np.random.default_rng(7)
    A, B, C = rng.normal(size=(5, 5)), rng.normal(size=(5, 2)), rng.normal(size=(2, 5))
    ss = control.ss(A, B, C, np.zeros((2, 2)))
    sys = ControlAffineSystem.from_statespace(ss)
    assert sys.relative_degree(np.zeros(5)).orders == (1, 1)
    poles = sys.zero_dynamics().poles()
    assert poles.shape == (3,)
    assert_same_set(poles, control.zeros(ss), rtol=1e-9)
    # SISO, relative degree 2: (s + 2)(s - 3) / (s + 1)^4
    tf = control.tf([1, -1, -6], [1, 4, 6, 4, 1])
    sys = ControlAffineSystem.from_statespace(control.ss(tf))
    zd = sys.zero_dynamics()
    assert zd.orders == (2,)
    assert_same_set(zd.poles(), [-2.0, 3.0], rtol=1e-9)
    assert_same_set(zd.linearize().poles(), zd.poles(), rtol=1e-12)


# ----------------------------------------------------------------- bad input
def test_bad_input_gets_one_clear_error():
    x1, x2, a = sp.symbols("x1 x2 a")
    f, G = [x2, -a * x1], [[0], [1]]
    # non-square systems are systems: the relative degree says why it is not defined
    # and which route answers instead, the zero dynamics refuses with that message
    fat = ControlAffineSystem(f, [[0, 1], [1, 0]], [x1], [x1, x2], params={a: 1.0})
    rd = fat.relative_degree([0.0, 0.0])
    assert rd.cause == "non_square" and "2 inputs and 1 output" in rd.message
    assert "zeros(point) answers" in rd.route
    with pytest.raises(RelativeDegreeError, match="2 inputs and 1 output"):
        fat.zero_dynamics()
    with pytest.raises(RelativeDegreeError, match="1 input and 2 outputs"):
        ControlAffineSystem(f, G, [x1, x2], [x1, x2], params={a: 1.0}).normal_form()
    with pytest.raises(ValueError, match=r"h\[0\] = a does not depend on the state"):
        ControlAffineSystem(f, G, [a], [x1, x2])
    with pytest.raises(TypeError, match=r"f\[1\] is a function"):
        ControlAffineSystem([x2, lambda x: -x], G, [x1], [x1, x2])
    with pytest.raises(TypeError, match=r"f\[0\] is a str"):
        ControlAffineSystem(["x2", -a * x1], G, [x1], [x1, x2])
    sys = ControlAffineSystem(f, G, [x1], [x1, x2])
    with pytest.raises(ValueError, match="free symbols without values: a"):
        sys.relative_degree([0.0, 0.0])
    with pytest.raises(ValueError, match="'b' is not a parameter"):
        sys.relative_degree([0.0, 0.0], params={"b": 1.0})
    with pytest.raises(ValueError, match="point must have 2 entries"):
        sys.relative_degree([0.0], params={"a": 1.0})
    zd = sys.zero_dynamics(params={"a": 1.0})
    with pytest.raises(ValueError, match="free symbols without values: a"):
        zd.at([])
    with pytest.raises(ValueError, match="relative degree 2 needs y and its first 2 "
                                         r"derivatives \(3 values\)"):
        zero_dynamics_along(zd, lambda t: [[0.0, 0.0]], [0.0, 1.0], params={"a": 1.0})
    with pytest.raises(ValueError, match="eta_reference"):
        zero_dynamics_along(zd, lambda t: [[0.0] * 3], [0.0, 1.0], params={"a": 1.0},
                            eta_reference="zero")
    with pytest.raises(ValueError, match="increasing"):
        zero_dynamics_along(zd, lambda t: [[0.0] * 3], [1.0, 0.0], params={"a": 1.0})
    # no input path: y = x1 of a system whose input never reaches x1
    sys = ControlAffineSystem([0, x2], G, [x1], [x1, x2])
    rd = sys.relative_degree([0.0, 0.0])
    assert rd.cause == "no_input_path" and "never reached by the input" in rd.message


def test_entry_points_are_exported_lazily():
    import subprocess
    import sys

    code = ("import sys, zerodyn; light = 'sympy' not in sys.modules; "
            "S = zerodyn.ControlAffineSystem; f = zerodyn.zero_dynamics_along; "
            "print(light, 'sympy' in sys.modules, 'matplotlib' in sys.modules, "
            "S.__module__, f.__module__)")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                         check=True).stdout.split()
    assert out == ["True", "True", "False", "zerodyn.symbolic.systems",
                   "zerodyn.analysis.along"], out


def test_pvtol_without_coupling_after_dynamic_extension_has_no_zero_dynamics():
    # docs/engine/relative_degree.rst: two integrators on the thrust give relative
    # degree (4, 4) in x, y where the thrust is nonzero; det A = -u1 (Isidori 1995,
    # Sec. 5.4): x'''' = -sin θ w - 2 cos θ θ' u1' + (sin θ θ'^2 - cos θ u2) u1
    x, y, th, xd, yd, thd, u1, u1d = sp.symbols("x y theta x_dot y_dot theta_dot u1 u1_dot")
    f = [xd, yd, thd, -sp.sin(th) * u1, sp.cos(th) * u1 - 1, 0, u1d, 0]
    G = [[0, 0]] * 5 + [[0, 1], [0, 0], [1, 0]]
    sys = ControlAffineSystem(f, G, [x, y], [x, y, th, xd, yd, thd, u1, u1d])
    rd = sys.relative_degree([0, 0, 0.3, 0, 0, 0, 1.5, 0])
    assert rd.is_defined and rd.orders == (4, 4)
    assert abs(np.linalg.det(rd.decoupling_matrix)) == pytest.approx(1.5, rel=RTOL)
    assert sys.relative_degree([0, 0, 0.3, 0, 0, 0, 0.0, 0]).cause == "singular_at_point"
    assert sys.zero_dynamics().dimension == 0


def test_zero_dynamics_poles_do_not_depend_on_the_choice_of_eta():
    # a complement that is not a set of states: no symbolic q(η), Newton on Φ(x);
    # the poles are invariant under the change of coordinates (Isidori 1995, Sec. 4.3)
    sys = cart_pole()
    x, th, xd, thd = sys.states
    zd = sys.zero_dynamics(eta=[th + sp.Rational(1, 2) * x + thd / 10, thd - xd])
    assert zd.rhs_eta is None and zd.rhs is not None
    w = np.sqrt(CART["g"] / CART["l"])
    assert_same_set(zd.poles(), [-w, w], rtol=1e-10)
    pt = zd.at([0.3, -0.2])
    assert np.allclose(pt.state[[0, 2]], 0.0, atol=1e-14)            # on ξ = 0
    assert pt.state[1] + pt.state[3] / 10 == pytest.approx(0.3, rel=1e-13)
