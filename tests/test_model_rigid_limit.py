"""The rigid limit of the flexible model, and structural properties of M and J.

With every deflection and elastic rate at zero (δ = φ = 0, δ̇ = φ̇ = 0) the arm of
eqs (1)–(5) is the textbook planar 2-link arm with point masses m1 at the elbow and
m2 at the tip, body inertias I1 (turned by θ1) and I2 (turned by θ1 + θ2), plus the
two motor terms of eq (5). The textbook formulas are written out here (Spong,
Hutchinson & Vidyasagar, *Robot Modeling and Control*, §7.4; Craig, *Introduction to
Robotics*, §6.8, with the link masses lumped at the link ends).

The second half checks what must hold at every state: M symmetric positive
definite, J the derivative of the tip position, J̇ẋ the time derivative of J ẋ.

References
----------
Paper eqs (1)–(3) kinematics, (5) kinetic energy, (7) equation of motion.
"""

from __future__ import annotations

import numpy as np
import pytest

from zerodyn.model import ArmModel
from zerodyn.params import Params

STIFFNESS_MODELS = ("decoupled", "cantilever")


def textbook_inertia(p: Params, th2):
    """Rigid-arm inertia matrix (2, 2) with the motor terms of eq (5)."""
    l1, l2, m1, m2, I1, I2 = p.l1, p.l2, p.m1, p.m2, p.I1, p.I2
    c2 = np.cos(th2)
    M11 = I1 + I2 + m1 * l1**2 + m2 * (l1**2 + l2**2 + 2 * l1 * l2 * c2)
    M12 = I2 + m2 * (l2**2 + l1 * l2 * c2)
    M22 = I2 + m2 * l2**2
    # ½ Im1 (N1 θ̇1)² + ½ Im2 (θ̇1 + N2 θ̇2)² at φ̇1 = 0
    M11 += p.Im1 * p.N1**2 + p.Im2
    M12 += p.Im2 * p.N2
    M22 += p.Im2 * p.N2**2
    return np.array([[M11, M12], [M12, M22]])


def textbook_coriolis(p: Params, th2, thd):
    """Rigid-arm centrifugal and Coriolis vector (2,); the motor inertias are
    constant and add none."""
    k = p.m2 * p.l1 * p.l2 * np.sin(th2)
    return np.array([-k * (2 * thd[0] * thd[1] + thd[1]**2), k * thd[0]**2])


def textbook_kinematics(p: Params, th, thd):
    """Tip position (2,), Jacobian (2, 2) and J̇ θ̇ (2,) of the rigid arm."""
    l1, l2 = p.l1, p.l2
    s1, c1 = np.sin(th[0]), np.cos(th[0])
    s12, c12 = np.sin(th[0] + th[1]), np.cos(th[0] + th[1])
    w1, w12 = thd[0], thd[0] + thd[1]
    r = np.array([l1 * c1 + l2 * c12, l1 * s1 + l2 * s12])
    J = np.array([[-l1 * s1 - l2 * s12, -l2 * s12], [l1 * c1 + l2 * c12, l2 * c12]])
    Jdot_thd = np.array([-l1 * c1 * w1**2 - l2 * c12 * w12**2,
                         -l1 * s1 * w1**2 - l2 * s12 * w12**2])
    return r, J, Jdot_thd


def arms():
    """The paper's arm and two random arms, with both stiffness models."""
    rng = np.random.default_rng(4242)
    out = [Params()]
    for _ in range(2):
        out.append(Params().replace(
            l1=rng.uniform(0.3, 1.2), l2=rng.uniform(0.3, 1.2),
            m1=rng.uniform(0.5, 6.0), m2=rng.uniform(0.2, 3.0),
            I1=rng.uniform(1e-3, 5e-2), I2=rng.uniform(1e-4, 1e-2),
            Im1=rng.uniform(1e-5, 1e-3), Im2=rng.uniform(1e-5, 1e-3),
            N1=rng.uniform(10.0, 150.0), N2=rng.uniform(10.0, 150.0)))
    return [(f"arm{i}-{s}", p.replace(stiffness_model=s))
            for i, p in enumerate(out) for s in STIFFNESS_MODELS]


ARMS = arms()
ARM_IDS = [name for name, _ in ARMS]


def flexible_states(rng, n):
    """Angles uniform in [-π, π], deflections ~1e-2 m or rad, rates O(1)."""
    for _ in range(n):
        yield (np.concatenate([rng.uniform(-np.pi, np.pi, 2), rng.normal(0.0, 1e-2, 4)]),
               rng.normal(0.0, 1.0, 6))


# Tolerances for the rigid limit: the model and the textbook evaluate the same
# closed forms in different orders, so only rounding separates them; 1e-12 of the
# largest entry is ~1e4 ulps.
RIGID_RTOL = 1e-12


@pytest.mark.parametrize("name, params", ARMS, ids=ARM_IDS)
def test_rigid_limit_of_the_flexible_model(name, params):
    model = ArmModel(params)
    rng = np.random.default_rng(11 + ARM_IDS.index(name))
    for _ in range(25):
        th = rng.uniform(-np.pi, np.pi, 2)
        thd = rng.normal(0.0, 1.0, 2)
        q = np.concatenate([th, np.zeros(4)])
        qd = np.concatenate([thd, np.zeros(4)])
        M_tb = textbook_inertia(params, th[1])
        h_tb = textbook_coriolis(params, th[1], thd)
        r_tb, J_tb, Jdot_tb = textbook_kinematics(params, th, thd)
        scale_M = np.abs(M_tb).max()
        scale_h = max(np.abs(h_tb).max(), params.m2 * params.l1 * params.l2 * thd @ thd)
        scale_r = params.l1 + params.l2

        # the full model at zero deflection
        dyn = model.dynamics(q, qd)
        np.testing.assert_allclose(dyn.M[:2, :2], M_tb, rtol=0, atol=RIGID_RTOL * scale_M)
        np.testing.assert_allclose(dyn.h[:2], h_tb, rtol=0, atol=RIGID_RTOL * scale_h)
        np.testing.assert_allclose(dyn.tip, r_tb, rtol=0, atol=RIGID_RTOL * scale_r)
        np.testing.assert_allclose(dyn.J[:, :2], J_tb, rtol=0, atol=RIGID_RTOL * scale_r)
        np.testing.assert_allclose(dyn.Jdot_qd, Jdot_tb, rtol=0,
                                   atol=RIGID_RTOL * scale_r * (1 + thd @ thd))

        # the rigid kernel used by the comparison controller
        Mr, hr, Jr, Jr_dot_qd, r2r = model.rigid_terms(q, qd)
        np.testing.assert_allclose(Mr, M_tb, rtol=0, atol=RIGID_RTOL * scale_M)
        np.testing.assert_allclose(hr, h_tb, rtol=0, atol=RIGID_RTOL * scale_h)
        np.testing.assert_allclose(Jr, J_tb, rtol=0, atol=RIGID_RTOL * scale_r)
        np.testing.assert_allclose(Jr_dot_qd, Jdot_tb, rtol=0,
                                   atol=RIGID_RTOL * scale_r * (1 + thd @ thd))
        np.testing.assert_allclose(r2r, r_tb, rtol=0, atol=RIGID_RTOL * scale_r)


@pytest.mark.parametrize("name, params", ARMS, ids=ARM_IDS)
def test_rigid_kernel_ignores_deflection(name, params):
    """The rigid kernel takes the full x but is defined at δ = φ = 0 with zero
    elastic rates: whatever the elastic entries hold, it returns the textbook arm."""
    model = ArmModel(params)
    rng = np.random.default_rng(23 + ARM_IDS.index(name))
    for q, qd in flexible_states(rng, 10):
        Mr, hr, Jr, Jr_dot_qd, r2r = model.rigid_terms(q, qd)
        r_tb, J_tb, Jdot_tb = textbook_kinematics(params, q[:2], qd[:2])
        M_tb = textbook_inertia(params, q[1])
        np.testing.assert_allclose(Mr, M_tb, rtol=0, atol=RIGID_RTOL * np.abs(M_tb).max())
        np.testing.assert_allclose(hr, textbook_coriolis(params, q[1], qd[:2]), rtol=0,
                                   atol=RIGID_RTOL * np.abs(M_tb).max() * (1 + qd @ qd))
        np.testing.assert_allclose(r2r, r_tb, rtol=0, atol=1e-12)
        np.testing.assert_allclose(Jr, J_tb, rtol=0, atol=1e-12)
        np.testing.assert_allclose(Jr_dot_qd, Jdot_tb, rtol=0, atol=1e-12 * (1 + qd @ qd))


@pytest.mark.parametrize("stiffness_model", STIFFNESS_MODELS)
def test_mass_matrix_symmetric_positive_definite(stiffness_model):
    """Eq (5) is a sum of squares that vanishes only at ẋ = 0 (θ̇ = φ̇ = 0 from the
    rotational terms, then δ̇ = 0 from |ṙ1| and |ṙ2|), so M is positive definite at
    every state. M does not involve the stiffness parameters, so both stiffness
    models must give the same M."""
    params = Params().replace(stiffness_model=stiffness_model)
    model = ArmModel(params)
    other = ArmModel(params.replace(
        stiffness_model=next(s for s in STIFFNESS_MODELS if s != stiffness_model)))
    rng = np.random.default_rng(3)
    zero = np.zeros(6)
    for q, _ in flexible_states(rng, 200):
        M = model.dynamics(q, zero).M
        np.testing.assert_array_equal(M, M.T)
        np.linalg.cholesky(M)   # raises LinAlgError unless positive definite
        assert np.linalg.eigvalsh(M).min() > 0.0
        np.testing.assert_array_equal(M, other.dynamics(q, zero).M)


@pytest.mark.parametrize("stiffness_model", STIFFNESS_MODELS)
def test_jacobian_is_derivative_of_tip_position(stiffness_model):
    """J = ∂r2/∂x against central differences of the tip position.

    Step 1e-6: the truncation error is |r'''| h²/6 ~ 1e-12 m and the rounding error
    ~ ε |r2| / h ~ 1e-10, both far below the tolerance of 1e-7.
    """
    model = ArmModel(Params().replace(stiffness_model=stiffness_model))
    rng = np.random.default_rng(5)
    step = 1e-6
    for q, _ in flexible_states(rng, 30):
        J = model.jacobian(q)
        J_fd = np.empty((2, 6))
        for k in range(6):
            e = np.zeros(6)
            e[k] = step
            J_fd[:, k] = (model.tip_position(q + e) - model.tip_position(q - e)) / (2 * step)
        np.testing.assert_allclose(J, J_fd, rtol=0, atol=1e-7)


@pytest.mark.parametrize("stiffness_model", STIFFNESS_MODELS)
def test_jdot_qd_is_time_derivative_of_j_qd(stiffness_model):
    """J̇ẋ = d/dt [J(x + ẋ t) ẋ] at t = 0, against a central difference in t.

    Same step and error budget as for J; the tolerance grows with |ẋ|², the size of
    J̇ẋ.
    """
    model = ArmModel(Params().replace(stiffness_model=stiffness_model))
    rng = np.random.default_rng(6)
    step = 1e-6
    for q, qd in flexible_states(rng, 30):
        got = model.dynamics(q, qd).Jdot_qd
        fd = (model.jacobian(q + step * qd) @ qd
              - model.jacobian(q - step * qd) @ qd) / (2 * step)
        np.testing.assert_allclose(got, fd, rtol=0, atol=1e-7 * (1 + qd @ qd))
