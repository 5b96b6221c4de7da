"""zero_dynamics_along on the cart-pole, against independent computations.

The cart-pole with the cart position as output (point mass m on a massless rod of
length l, θ from upright) has, written by hand from its equations of motion,

    ẍ = (u + m sin θ (l θ̇² − g cos θ)) / (M + m sin² θ),
    l θ̈ = g sin θ − ẍ cos θ,

so exact tracking of x_d(t) leaves the tracking dynamics l θ̈ = g sin θ − ẍ_d cos θ
and its linearisation Z2 = [[0, 1], [(g cos θ + ẍ_d sin θ)/l, 0]],
Z3 = [0, −cos θ / l]ᵀ. These formulas, solve_ivp on them, python-control's c2d, and
a nonlinear simulation of the sampled loop are the independent references.
"""

import numpy as np
from sets import assert_same_set, paired
import pytest
from scipy.integrate import solve_ivp

from test_systems import CART, cart_pole
from zerodyn.analysis.along import zero_dynamics_along

M, m, l, g = CART["M"], CART["m"], CART["l"], CART["g"]
A0, W0 = 0.05, 2.0                       # x_d(t) = A0 sin(W0 t)


def x_d(t):
    s, c = np.sin(W0 * t), np.cos(W0 * t)
    return [[A0 * s, A0 * W0 * c, -A0 * W0 ** 2 * s]]


@pytest.fixture(scope="module")
def zd():
    return cart_pole().zero_dynamics()


def test_tracking_dynamics_blocks_and_transition_matrix_against_solve_ivp(zd):
    times = np.linspace(0.0, 1.5, 301)
    res = zero_dynamics_along(zd, x_d, times, eta0=[0.01, 0.0])

    # the reference motion: the nonlinear tracking dynamics integrated independently
    def pendulum(t, z):
        th, om, *phi = z
        xdd = x_d(t)[0][2]
        a = (g * np.cos(th) + xdd * np.sin(th)) / l
        P = np.array(phi).reshape(2, 2)
        return [om, (g * np.sin(th) - xdd * np.cos(th)) / l,
                *(np.array([[0, 1], [a, 0]]) @ P).ravel()]

    ref = solve_ivp(pendulum, (0, 1.5), [0.01, 0.0, 1, 0, 0, 1], method="DOP853",
                    rtol=1e-12, atol=1e-14, t_eval=times)
    # DOP853 at rtol 1e-9 in the engine; the upright pendulum amplifies errors ~e^6
    assert np.allclose(res.eta, ref.y[:2].T, rtol=0, atol=1e-7)
    th = res.eta[:, 0]
    xdd = -A0 * W0 ** 2 * np.sin(W0 * times)
    assert np.allclose(res.Z2[:, 1, 0], (g * np.cos(th) + xdd * np.sin(th)) / l, rtol=1e-12)
    assert np.allclose(res.Z2[:, 0], [[0.0, 1.0]] * len(times), atol=0)
    assert np.allclose(res.Z3[:, 1, 0], -np.cos(th) / l, rtol=1e-12)
    assert np.allclose(res.Z1, 0.0, atol=1e-13)          # θ̈ does not involve x or ẋ
    # Z4 makes the affine form exact at the reference
    rate = np.einsum("nij,nj->ni", res.Z2, res.eta) + res.Z3[:, :, 0] * xdd[:, None] + res.Z4
    assert np.allclose(rate[:, 1], (g * np.sin(th) - xdd * np.cos(th)) / l, rtol=1e-12)
    # the transition matrix against the variational equation; the exponential
    # midpoint rule on a linearly interpolated grid is second order, h = 5 ms
    Phi = ref.y[2:, -1].reshape(2, 2)
    err = np.linalg.norm(res.growth.final - Phi) / np.linalg.norm(Phi)
    assert err < 1e-3, err
    assert res.ftle > 0                                    # the upright pendulum falls
    table = res.to_pandas()
    assert len(table) == 2 * len(times) and set(table["case"]) == {"frozen"}


def _closed_loop_one_sample_map(T, c0, c1):
    """One period of the nonlinear plant with u held, under the linearising law
    u = (M + m sin²θ) v − m sin θ (l θ̇² − g cos θ), v = −c0 x − c1 ẋ (written from
    the equations above, not from the engine); returns its Jacobian at 0 (FD)."""
    def law(X):
        x, th, xd, thd = X
        v = -c0 * x - c1 * xd
        return (M + m * np.sin(th) ** 2) * v - m * np.sin(th) * (l * thd ** 2
                                                                - g * np.cos(th))

    def plant(t, X, u):
        x, th, xd, thd = X
        xdd = (u + m * np.sin(th) * (l * thd ** 2 - g * np.cos(th))) / (
            M + m * np.sin(th) ** 2)
        return [xd, thd, xdd, (g * np.sin(th) - xdd * np.cos(th)) / l]

    def step(X):
        return solve_ivp(plant, (0, T), X, args=(law(X),), method="DOP853", rtol=1e-12,
                         atol=1e-15).y[:, -1]

    h = 1e-6
    J = np.empty((4, 4))
    for j in range(4):
        e = np.zeros(4)
        e[j] = h
        J[:, j] = (step(e) - step(-e)) / (2 * h)
    return J


def test_sampled_poles_against_a_nonlinear_simulation_c2d_and_the_limit(zd):
    control = pytest.importorskip("control")
    servo = [-6.0, -8.0]                               # s² + 14 s + 48
    T = 0.05
    res = zero_dynamics_along(zd, lambda t: [[0.0, 0.0, 0.0]], [0.0, 0.1], eta0=[0.0, 0.0],
                              sampling_period=[T, 1e-5], servo_poles=servo)
    w = np.sqrt(g / l)
    # continuous closed loop at the equilibrium: zero-dynamics and servo poles, exactly
    assert_same_set(res.closed_loop_poles[0], [-8.0, -6.0, -w, w], rtol=1e-10)
    # the sampled loop against the simulated nonlinear loop (FD error ~1e-9)
    J = _closed_loop_one_sample_map(T, 48.0, 14.0)
    sim = np.log(np.linalg.eigvals(J).astype(complex)) / T
    assert_same_set(res.all_sampled[T][0], sim, rtol=1e-6)
    # against python-control's zero-order hold of the same linearisation
    pt = zd.at([0.0, 0.0])
    loop = zd.closed_loop(pt, servo_poles=servo)
    sysd = control.c2d(control.ss(loop.A, loop.B, np.eye(4), np.zeros((4, 1))), T, "zoh")
    lam = np.linalg.eigvals(sysd.A + sysd.B @ loop.K).astype(complex)
    assert_same_set(np.log(lam) / T, res.all_sampled[T][0], rtol=1e-10)
    # the zero-dynamics modes are identified, and tend to ±√(g/l) as T → 0
    assert_same_set(res.sampled[1e-5][0], [-w, w], rtol=1e-4)
    zd_T, limit = paired(res.sampled[T][0], [-w, w])
    assert np.all(np.abs(zd_T - limit) < 0.2 * w) and np.all(np.abs(zd_T - limit) > 0)
    assert set(res.to_pandas()["case"]) == {"frozen", "sampled"}


def test_plot_draws_the_three_panels(zd):
    pytest.importorskip("matplotlib")
    res = zero_dynamics_along(zd, x_d, np.linspace(0, 0.5, 21), sampling_period=0.01,
                              servo_poles=[-3.0, -4.0])
    axes = res.plot()
    assert len(axes) == 3 and axes[0].collections
    import matplotlib.pyplot as plt

    plt.close(axes[0].figure)
