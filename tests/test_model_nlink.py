"""The generated model of a 3-link arm against independent checks.

* M is symmetric positive definite at random states;
* free motion conserves eq (5) + eq (6) (the energies have their own kernel);
* J and J̇ẋ match central differences of the tip position;
* the rigid limit (θ only) matches the textbook planar 3-link arm with point masses
  at the link tips, tip-body inertias and geared rotors, written out here with its
  own kinematics;
* the controller's model terms (hybrid_full) match the numpy evaluation of the
  formulas of :func:`zerodyn.control.flexible.hybrid_terms` from the ``hybrid``
  kernel, and the plant's line-contact kernel matches eq (7) solved by numpy.
"""

from __future__ import annotations

import numpy as np
import pytest
from scipy.integrate import solve_ivp

from zerodyn.model import ArmModel
from zerodyn.params import Link, Params

THIRD = Link(l=0.35, m=0.6, EI=30.0, I=1.0e-3, Im=1.0e-4, N=50.0)


@pytest.fixture(scope="module")
def arm3():
    links = Params().links
    return ArmModel(Params.with_links(
        (links[0].__class__(**{**links[0].to_dict(), "l": 0.6}),
         links[1].__class__(**{**links[1].to_dict(), "l": 0.5, "m": 1.0}), THIRD),
        extra_outputs=("theta3",)))


def _state(arm, rng, defl=1e-2):
    n = arm.n_links
    q = np.r_[rng.uniform(-1.5, 1.5, n), rng.normal(0, defl, 2 * n)]
    return q, rng.normal(0, 1.0, 3 * n)


def test_mass_matrix_is_spd(arm3):
    rng = np.random.default_rng(1)
    for _ in range(20):
        q, _ = _state(arm3, rng, 5e-2)
        M = arm3.mass_matrix(q)
        assert M.shape == (9, 9)
        np.testing.assert_allclose(M, M.T, rtol=0, atol=1e-14 * np.abs(M).max())
        assert np.linalg.eigvalsh(M).min() > 0


def test_free_motion_conserves_energy(arm3):
    rng = np.random.default_rng(2)
    q0, qd0 = _state(arm3, rng, 5e-3)
    qd0 *= 0.5
    zero_tau, zero_F = np.zeros(3), np.zeros(2)

    def f(t, X):
        return np.r_[X[9:], arm3.forward_dynamics(X[:9], X[9:], zero_tau, zero_F,
                                                  damping=False)]

    sol = solve_ivp(f, (0, 1.0), np.r_[q0, qd0], method="DOP853", rtol=1e-11, atol=1e-13,
                    t_eval=np.linspace(0, 1, 101))
    assert sol.success
    E = np.array([sum(arm3.energy(X[:9], X[9:])) for X in sol.y.T])
    assert np.max(np.abs(E - E[0])) / E[0] < 1e-6
    T = np.array([arm3.energy(X[:9], X[9:])[0] for X in sol.y.T])
    assert T.max() - T.min() > 1e-3 * E[0]


def test_jacobian_and_its_rate_match_central_differences(arm3):
    rng = np.random.default_rng(3)
    h = 1e-6
    for _ in range(5):
        q, qd = _state(arm3, rng)
        d = arm3.dynamics(q, qd)
        J_fd = np.column_stack([(arm3.tip_position(q + h * e) - arm3.tip_position(q - h * e))
                                / (2 * h) for e in np.eye(9)])
        np.testing.assert_allclose(d.J, J_fd, rtol=0, atol=1e-8)
        Jdot = (arm3.jacobian(q + h * qd) - arm3.jacobian(q - h * qd)) / (2 * h)
        np.testing.assert_allclose(d.Jdot_qd, Jdot @ qd, rtol=0, atol=1e-7)
        np.testing.assert_allclose(arm3.link_tips(q)[-1], d.tip, rtol=0, atol=1e-14)


def _textbook_rigid(params, theta, theta_dot):
    """M, h of a planar 3-link arm: point masses at the link tips, tip-body
    inertias turning with the link, rotor i (inertia Im, ratio N) on link i−1."""
    links = params.links
    n = len(links)
    phi = np.cumsum(theta)
    M = np.zeros((n, n))
    for i, link in enumerate(links):
        # ∂p_i/∂θ_k = Σ_{j=k..i} l_j (−sin φ_j, cos φ_j)
        Jp = np.zeros((2, n))
        for k in range(i + 1):
            for j in range(k, i + 1):
                Jp[:, k] += links[j].l * np.array([-np.sin(phi[j]), np.cos(phi[j])])
        a = np.r_[np.ones(i + 1), np.zeros(n - i - 1)]
        rotor = np.r_[np.ones(i), link.N, np.zeros(n - i - 1)]
        M += link.m * Jp.T @ Jp + link.I * np.outer(a, a) + link.Im * np.outer(rotor, rotor)
    return M


def test_rigid_limit_matches_textbook_three_link_arm(arm3):
    rng = np.random.default_rng(4)
    h = 1e-6
    for _ in range(5):
        th, thd = rng.uniform(-2, 2, 3), rng.normal(0, 1, 3)
        q, qd = np.r_[th, np.zeros(6)], np.r_[thd, np.zeros(6)]
        Mr, hr, Jr, _, tip = arm3.rigid_terms(q, qd)
        M_tb = _textbook_rigid(arm3.params, th, thd)
        np.testing.assert_allclose(Mr, M_tb, rtol=1e-12, atol=1e-14)
        np.testing.assert_allclose(arm3.mass_matrix(q)[:3, :3], M_tb, rtol=1e-12, atol=1e-14)
        # h = Ṁθ̇ − ½ ∂(θ̇ᵀMθ̇)/∂θ from central differences of the textbook M
        Mdot = (_textbook_rigid(arm3.params, th + h * thd, thd)
                - _textbook_rigid(arm3.params, th - h * thd, thd)) / (2 * h)
        dT = np.array([(thd @ _textbook_rigid(arm3.params, th + h * e, thd) @ thd
                        - thd @ _textbook_rigid(arm3.params, th - h * e, thd) @ thd) / (4 * h)
                       for e in np.eye(3)])
        np.testing.assert_allclose(hr, Mdot @ thd - dT, rtol=1e-6, atol=1e-8)
        phi = np.cumsum(th)
        ls = np.array([link.l for link in arm3.params.links])
        np.testing.assert_allclose(tip, [ls @ np.cos(phi), ls @ np.sin(phi)], atol=1e-14)
        assert Jr.shape == (2, 3)


def test_controller_terms_match_their_formulas(arm3):
    rng = np.random.default_rng(5)
    n, N = 3, 9
    for _ in range(3):
        q, qd = _state(arm3, rng)
        F, Fd = rng.normal(0, 5, 2), rng.normal(0, 50, 2)
        out = arm3.kernels["hybrid_full"].unpack(
            arm3._hybrid_full(q, qd, F, Fd, arm3.p, arm3.K_flat))
        M0, dM0, ddM0, J0, dJ0, ddJ0 = arm3.hybrid_terms(q)
        a = qd[:n]
        dM, dJ = np.tensordot(a, dM0, 1), np.tensordot(a, dJ0, 1)
        ddM = np.einsum("k,l,klij->ij", a, a, ddM0)
        ddJ = np.einsum("k,l,klij->ij", a, a, ddJ0)
        Mi = np.linalg.inv(M0)
        K = arm3.K
        w = Mi @ (J0.T @ F + K @ q)
        Jt = -J0 @ Mi @ K
        for j in range(n):
            Jt[:, j] -= dJ0[j] @ w + J0 @ Mi @ (dJ0[j].T @ F - dM0[j] @ w)
        wd = Mi @ (dJ.T @ F + J0.T @ Fd + K @ qd - dM @ w)
        wdd = Mi @ (ddJ.T @ F + 2 * dJ.T @ Fd - 2 * dM @ wd - ddM @ w)
        want = dict(J_F=-J0 @ Mi @ J0.T, J_tilde=Jt, w=w, g=-J0 @ w, M0_inv=Mi,
                    r3=-dJ @ w - J0 @ wd, v1=-ddJ @ w - 2 * dJ @ wd - J0 @ wdd,
                    decoupling=Jt @ Mi[:, :n])
        for name, value in want.items():
            np.testing.assert_allclose(out[name], value, rtol=1e-9,
                                       atol=1e-11 * (1 + np.abs(value).max()), err_msg=name)
        # the derivatives are those of M0(θ): central differences along θ̇
        h = 1e-6
        e = np.r_[a, np.zeros(2 * n)]
        M0p, M0m = arm3.hybrid_terms(q + h * e)[0], arm3.hybrid_terms(q - h * e)[0]
        np.testing.assert_allclose(dM, (M0p - M0m) / (2 * h), rtol=0, atol=1e-7)


def test_line_contact_kernel_matches_eq7(arm3):
    from zerodyn.plant import ArmPlant
    from zerodyn.constraints import Constraint

    rng = np.random.default_rng(6)
    q, qd = _state(arm3, rng)
    tip = arm3.tip_position(q)
    plant = ArmPlant(arm3, Constraint.plane_y(tip[1] + 1e-3))     # 1 mm inside
    tau = rng.normal(0, 3, 3)
    X = np.r_[q, qd]
    got = plant.evaluate(X, tau)
    d = arm3.dynamics(q, qd)
    pen, rate = 1e-3, -(d.J @ qd)[1]
    fn = max(0.0, plant.k * pen + plant.c * rate)
    F = np.array([0.0, -fn])
    rhs = -d.h - arm3.K @ q - arm3.damping_matrix @ qd - d.J.T @ F
    rhs[:3] += tau
    np.testing.assert_allclose(got.force, F, rtol=1e-9, atol=1e-9)
    np.testing.assert_allclose(got.qdd, np.linalg.solve(d.M, rhs), rtol=1e-9, atol=1e-9)
    assert plant.measure(0.0, X, tau).shape == (plant.layout.size,) == (26,)
