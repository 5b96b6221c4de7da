"""``ControlAffineSystem.zeros(point)``: every shape of system answers, and says how.

References, independent of the code under test:

* cart-pole with the cart position as output: zeros ±√(g/l) (Åström and Murray,
  *Feedback Systems*, 2008, Example 2.1), the poles of its zero dynamics;
* PVTOL at hover (Hauser, Sastry and Meyer, Automatica 28(4), 1992): zeros ±1/√ε;
* linear systems: ``control.zeros`` (square), the common factor of stacked transfer
  functions (non-square), as in tests/test_zeros.py;
* ball and beam at the origin: the linearisation is x1'''' = −B G u, no zeros.

Tolerances: closed forms to 1e-10 relative (the linearisation is exact, the zeros of
a well-conditioned pencil carry errors of a few ε κ ≤ 1e-13).
"""

import numpy as np
import pytest
import sympy as sp
from scipy.linalg import block_diag
from sets import assert_same_set

from zerodyn.errors import InputError
from zerodyn.symbolic.systems import ControlAffineSystem, RelativeDegreeError
from test_systems import CART, ball_and_beam, cart_pole, pvtol

control = pytest.importorskip("control")


def test_square_system_with_a_relative_degree_answers_by_its_zero_dynamics():
    sys = cart_pole()
    res = sys.zeros(np.zeros(4))
    w = np.sqrt(CART["g"] / CART["l"])
    assert res.route == "zero_dynamics" and res.cause is None
    assert_same_set(res.zeros, [-w, w], rtol=1e-10)
    assert_same_set(res.zeros, sys.zero_dynamics().poles(), rtol=1e-10)
    assert res.equilibrium_residual == 0.0 and not res.is_minimum_phase
    assert "poles of the linearised zero dynamics at this equilibrium" in res.message
    assert res.linearization.state_labels == ["x", "theta", "x_dot", "theta_dot"]


def test_pvtol_at_hover_has_the_zeros_plus_minus_one_over_root_epsilon():
    eps = 0.1
    res = pvtol(eps).zeros(np.zeros(6), input=[1.0, 0.0])     # thrust = weight
    assert res.equilibrium_residual == 0.0 and res.route == "zero_dynamics"
    assert_same_set(res.zeros, [-1 / np.sqrt(eps), 1 / np.sqrt(eps)], rtol=1e-10)
    # off hover the point is no equilibrium, and the message says so
    off = pvtol(eps).zeros(np.zeros(6))
    assert off.equilibrium_residual == pytest.approx(1.0) and "no equilibrium" in off.message


def test_singular_decoupling_answers_through_the_linearisation():
    rng = np.random.default_rng(3)
    A, B, C = rng.normal(size=(4, 4)), rng.normal(size=(4, 2)), rng.normal(size=(2, 4))
    u, s, vh = np.linalg.svd(C @ B)
    C = C - s[1] * np.outer(u[:, 1], vh[1]) @ np.linalg.pinv(B)      # C B of rank 1
    ss = control.ss(A, B, C, np.zeros((2, 2)))
    sys = ControlAffineSystem.from_statespace(ss)
    rd = sys.relative_degree(np.zeros(4))
    assert rd.cause == "singular_decoupling_matrix" and "zeros(point)" in rd.message
    with pytest.raises(RelativeDegreeError, match="zeros\\(point\\) answers"):
        sys.zero_dynamics()
    res = sys.zeros(np.zeros(4))
    assert res.route == "linearisation" and res.cause == "singular_decoupling_matrix"
    ref = np.asarray(control.zeros(ss), complex)
    ref = ref[np.abs(ref) < 1e8]          # python-control keeps its pencil's infinite ones
    assert_same_set(res.zeros, ref, rtol=1e-9)


@pytest.mark.parametrize("transpose", [False, True])
def test_non_square_systems_answer_through_the_linearisation(transpose):
    tfs = [control.ss(control.tf([1, 1], [1, 5, 6])), control.ss(control.tf([1, 1], [1, 9, 20]))]
    A = block_diag(*[s.A for s in tfs])
    B, C = np.vstack([s.B for s in tfs]), block_diag(*[s.C for s in tfs])
    if transpose:
        A, B, C = A.T, C.T, B.T
    ss = control.ss(A, B, C, np.zeros((C.shape[0], B.shape[1])))
    sys = ControlAffineSystem.from_statespace(ss)
    res = sys.zeros(np.zeros(4))
    assert res.route == "linearisation" and res.cause == "non_square"
    assert_same_set(res.zeros, [-1.0], rtol=1e-10)
    assert "the numbers of inputs and outputs differ" in res.message


def test_a_nonlinear_tall_system_has_its_zeros_at_a_point():
    # ẋ1 = x2, ẋ2 = -sin x1 + u, ẋ3 = -x3 + u; outputs x1 + x3 and x2: one input, two
    # outputs. Its linearisation at 0, written by hand, against the engine's
    x1, x2, x3 = sp.symbols("x1:4")
    sys = ControlAffineSystem([x2, -sp.sin(x1), -x3], [[0], [1], [1]], [x1 + x3, x2],
                              [x1, x2, x3])
    res = sys.zeros([0.0, 0.0, 0.0])
    A = np.array([[0, 1, 0], [-1, 0, 0], [0, 0, -1.0]])
    B, C = np.array([[0], [1], [1.0]]), np.array([[1, 0, 1], [0, 1, 0.0]])
    from zerodyn.symbolic.zeros import linear_zeros
    ref = linear_zeros((A, B, C, np.zeros((2, 1))))
    np.testing.assert_allclose(res.linearization.A, A, atol=1e-15)
    assert res.zeros.size == ref.zeros.size
    assert_same_set(res.zeros, ref.zeros, atol=1e-12)


def test_ball_and_beam_names_why_and_answers_at_the_origin():
    res = ball_and_beam().zeros(np.zeros(4))
    assert res.route == "linearisation" and res.cause == "vanishing_lie_derivative"
    assert res.zeros.size == 0            # x1'''' = -B G u at the origin: no zeros
    assert "a Lie derivative vanishes at the point" in res.message


def test_bad_points_and_inputs_are_refused_with_the_argument_named():
    sys = cart_pole()
    with pytest.raises(InputError, match="point: the zeros are those of the linearisation"):
        sys.zeros()
    with pytest.raises(InputError, match="input must have 1 entries"):
        sys.zeros(np.zeros(4), input=[0.0, 1.0])
    with pytest.raises(InputError, match="input has non-finite entries"):
        sys.zeros(np.zeros(4), input=[np.nan])
    with pytest.raises(InputError, match="point must have 4 entries"):
        sys.zeros(np.zeros(3))
