"""User-given output chains (zerodyn.symbolic.chain) against closed forms.

The cart-pole (point mass m on a massless rod of length l, θ from upright, cart mass
M) with a known force d on the cart, written by hand from its equations of motion:

    ẍ = (u + d + m sin θ (l θ̇² − g cos θ)) / (M + m sin² θ),
    l θ̈ = g sin θ − ẍ cos θ.

The controller's chain is ξ = (x, ẋ) with ẍ = a + b u modelled with a pole mass m̂ and
without d. Exact tracking of x_d then leaves, at θ = θ̇ = 0 with v = ẍ_d,
u* = M v + m̂ g θ + O(θ²), so ẍ = v + ((m̂ − m) g θ + d) / M and

    Z2 = [[0, 1], [g (1 − (m̂ − m)/M) / l, 0]],  Z3 = [0, −1/l]ᵀ,  Zd = [0, −1/(M l)]ᵀ,
    Z1 = 0.

With m̂ = m (the exact chain) the tracking dynamics are l θ̈ = g sin θ − ẍ_d cos θ at any
θ, whose Jacobian is Z2 = [[0, 1], [(g cos θ + ẍ_d sin θ)/l, 0]] (as in test_along).
"""

import numpy as np
from sets import assert_same_set
import pytest
import sympy as sp

from test_systems import CART, cart_pole
from zerodyn.analysis.along import zero_dynamics_along
from zerodyn.symbolic.chain import ChainZeroDynamics, OutputChain

M, m, l, g = CART["M"], CART["m"], CART["l"], CART["g"]


def cart_pole_chain(m_model):
    """The cart-pole plant with the force d on the cart, and the chain of a controller
    that models the pole mass as ``m_model`` and ignores d."""
    x, th, xd, thd, d = sp.symbols("x theta x_dot theta_dot d")
    s, c = sp.sin(th), sp.cos(th)
    den = M + m * s ** 2
    xdd0 = (d + m * s * (l * thd ** 2 - g * c)) / den
    f = [xd, thd, xdd0, (g * s - c * xdd0) / l]
    G = sp.Matrix([0, 0, 1 / den, -c / (l * den)])
    den_model = M + m_model * s ** 2
    a = [m_model * s * (l * thd ** 2 - g * c) / den_model]
    b = sp.Matrix([[1 / den_model]])
    return OutputChain.from_sympy([x, th, xd, thd], [x, xd], a, b, f, G, orders=[2],
                                  eta=[1, 3], exogenous=[d], outputs=["x"], inputs=["F"],
                                  name="cart_pole_chain")


def test_approximate_chain_and_exogenous_force_at_upright():
    m_hat = 2.0 * m
    zd = cart_pole_chain(m_hat).zero_dynamics()
    pt = zd.at([0.0, 0.0], reference=[[0.0, 0.0, 0.0]], exogenous=[0.0])
    Z2 = np.array([[0.0, 1.0], [g * (1 - (m_hat - m) / M) / l, 0.0]])
    assert np.allclose(pt.Z2, Z2, rtol=1e-9, atol=1e-9 * np.abs(Z2).max())
    assert np.allclose(pt.Z3, [[0.0], [-1.0 / l]], rtol=1e-12, atol=0)
    assert np.allclose(pt.Zw, [[0.0], [-1.0 / (M * l)]], rtol=0, atol=1e-9 / (M * l))
    assert np.allclose(pt.Z1, 0.0, atol=1e-9)
    assert np.allclose(pt.Z4, 0.0, atol=1e-12)
    w = np.sqrt(g * (1 - (m_hat - m) / M) / l)
    assert_same_set(pt.poles, [-w, w], rtol=1e-9)
    # the chain defines the relative degree and the margin: b = 1/(M + m̂ sin²θ)
    th = 0.4
    rd = cart_pole_chain(m_hat).relative_degree([0.0, th, 0.0, 0.0], exogenous=[0.0])
    assert rd.is_defined and rd.orders == (2,) and rd.lie_derivatives == ()
    assert np.isclose(rd.margin, 1.0 / (M + m_hat * np.sin(th) ** 2), rtol=1e-14)


@pytest.mark.parametrize("th, thd, xdd", [(0.0, 0.0, 0.0), (0.3, -0.7, 1.5),
                                          (-1.1, 2.0, -4.0)])
def test_exact_chain_equals_the_lie_derivative_engine_and_the_closed_form(th, thd, xdd):
    chain = cart_pole_chain(m).zero_dynamics()
    lie = cart_pole().zero_dynamics()
    ref = [[0.2, -0.1, xdd]]
    pt = chain.at([th, thd], reference=ref, exogenous=[0.0])
    ex = lie.at([th, thd], reference=ref)
    assert np.isclose(pt.Z2[1, 0], (g * np.cos(th) + xdd * np.sin(th)) / l, rtol=1e-9)
    assert np.allclose(pt.rate, ex.rate, rtol=1e-12, atol=1e-14)
    assert np.allclose(pt.state, ex.state, rtol=1e-12, atol=1e-14)
    for name in ("Z1", "Z2", "Z3", "Z4"):
        a, b = getattr(pt, name), getattr(ex, name)
        assert np.max(np.abs(a - b)) <= 1e-9 * max(np.max(np.abs(b)), 1.0), name


def test_along_with_exogenous_signal_and_sampled_poles_of_the_exact_chain():
    times = np.linspace(0.0, 1.0, 11)
    traj = lambda t: [[0.0, 0.0, 0.0]]                  # noqa: E731
    res = zero_dynamics_along(cart_pole_chain(2 * m), traj, times, eta_reference="fixed",
                              exogenous=lambda t: [np.sin(t)])
    assert np.allclose(res.exogenous[:, 0], np.sin(times))
    assert np.allclose(res.Zw[:, 1, 0], -1.0 / (M * l), rtol=1e-9)
    # the exact chain, sampled, equals the Lie-derivative engine's sampled loop
    servo, T = [-6.0, -8.0], 0.05
    a = zero_dynamics_along(cart_pole_chain(m), traj, [0.0, 0.1], eta_reference="fixed",
                            exogenous=lambda t: [0.0], sampling_period=T, servo_poles=servo)
    b = zero_dynamics_along(cart_pole().zero_dynamics(), traj, [0.0, 0.1],
                            eta_reference="fixed", sampling_period=T, servo_poles=servo)
    assert_same_set(a.all_sampled[T][0], b.all_sampled[T][0], rtol=1e-8)
    assert np.allclose(a.sampled[T], b.sampled[T], rtol=1e-8)


def test_singular_decoupling_of_a_chain_is_named():
    chain = OutputChain([1], lambda x, w: x[:1],
                        lambda x, w: (np.zeros(1), np.array([[x[1]]])),
                        lambda x, w: (np.zeros(2), np.array([[x[1]], [1.0]])),
                        eta=[1], nstates=2)
    rd = chain.relative_degree([0.0, 0.0])
    assert not rd.is_defined and rd.cause == "singular_at_point" and rd.margin == 0.0
    assert "rank 0 < 1" in rd.message
    assert chain.relative_degree([0.0, 0.5]).is_defined


def test_bad_input_is_named():
    ok = dict(eta=[1], nstates=2)
    xi = lambda x, w: x[:1]                                           # noqa: E731
    top = lambda x, w: (np.zeros(1), np.eye(1))                       # noqa: E731
    plant = lambda x, w: (np.zeros(2), np.ones((2, 1)))               # noqa: E731
    with pytest.raises(ValueError, match="eta must name"):
        OutputChain([1], xi, top, plant, eta=[0, 1], nstates=2)
    with pytest.raises(TypeError, match="top must be a callable"):
        OutputChain([1], xi, "a + b u", plant, **ok)
    with pytest.raises(ValueError, match="orders\\[0\\]"):
        OutputChain([0], xi, top, plant, **ok)
    bad = OutputChain([1], lambda x, w: x, top, plant, **ok)
    with pytest.raises(ValueError, match="returned 2 values"):
        bad.zero_dynamics().at([0.0])
    with pytest.raises(ValueError, match="exogenous signals"):
        zero_dynamics_along(cart_pole_chain(m), lambda t: [[0, 0, 0]], [0.0, 1.0])
    x, y, k = sp.symbols("x y k")
    with pytest.raises(ValueError, match="free symbols without values: k"):
        OutputChain.from_sympy([x, y], [x], [k * y], [[1]], [y, 0], [[0], [1]],
                               orders=[1], eta=[1])
    wrong_top = OutputChain([1], xi, lambda x, w: (np.zeros(2), np.eye(1)), plant, **ok)
    with pytest.raises(ValueError, match=r"top\(x, w\) returned a of shape \(2,\)"):
        wrong_top.zero_dynamics().at([0.0])
    no_pair = OutputChain([1], xi, top, lambda x, w: None, **ok)
    with pytest.raises(ValueError, match=r"plant\(x, w\) must return the pair \(f, G\)"):
        no_pair.zero_dynamics().at([0.0])
    assert isinstance(cart_pole_chain(m).zero_dynamics(), ChainZeroDynamics)


def test_integrated_tracking_dynamics_of_the_exact_chain_equal_the_lie_engine():
    traj = lambda t: [[0.05 * np.sin(2 * t), 0.1 * np.cos(2 * t), -0.2 * np.sin(2 * t)]]  # noqa
    times = np.linspace(0.0, 1.0, 21)
    a = zero_dynamics_along(cart_pole_chain(m), traj, times, eta0=[0.01, 0.0],
                            exogenous=lambda t: [0.0])
    b = zero_dynamics_along(cart_pole(), traj, times, eta0=[0.01, 0.0])
    # both integrate with DOP853 at rtol 1e-9 from the same start
    assert np.allclose(a.eta, b.eta, rtol=0, atol=1e-9)
    assert np.max(np.abs(a.Z2 - b.Z2)) <= 1e-8 * np.max(np.abs(b.Z2))
    assert np.allclose(a.ftle, b.ftle, rtol=1e-6)
