"""Independent checks of :class:`zerodyn.plant.ArmPlant`: the contact model and eq (7).

References are written here: the tip position from eqs (1)-(3) directly, its velocity
by differentiating them by hand (checked against a 5-point difference), and the
contact law of the module docstring (the environment can only push, ERRATA
"Contact")::

    f_n = max(0, k p + c ṗ) while p > 0, else 0;   F = f_n ∇p / |∇p|

with F the force of the end effector on the environment (paper, eq 7).

Finite-difference tolerances
----------------------------
A 5-point central first difference has truncation ``h⁴/30·|f⁽⁵⁾|`` and rounding
``eps·max|f|·Σ|w|`` (``Σ|w| = 3/(2h)``); each comparison states its bound.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy.integrate import solve_ivp

from zerodyn.model import ArmModel
from zerodyn.params import Params
from zerodyn.plant import MEASUREMENT_NAMES, ArmPlant
from zerodyn.constraints import Constraint

EPS = np.finfo(float).eps
K_ENV, C_ENV = 15000.0, 2000.0          # section 5
SURFACE_Y = -0.3
INCLINE_POINT, INCLINE_ANGLE = np.array([1.2, -0.3]), np.deg2rad(10.0)
CIRCLE_CENTRE, CIRCLE_RADIUS = np.array([1.2, -0.8]), 0.5
W5 = np.array([1.0, -8.0, 0.0, 8.0, -1.0]) / 12.0     # 5-point first derivative × h


# ----------------------------------------------------------------- references
def tip(params, x):
    """r2 of eqs (1)-(3)."""
    th1, th2, d1, d2, ph1, _ = x
    a1 = np.array([-math.sin(th1), math.cos(th1)])
    b1 = np.array([math.cos(th1), math.sin(th1)])
    ang = th1 + th2 + ph1
    a2 = np.array([-math.sin(ang), math.cos(ang)])
    b2 = np.array([math.cos(ang), math.sin(ang)])
    return params.l1 * b1 + d1 * a1 + params.l2 * b2 + d2 * a2


def tip_velocity(params, x, xd):
    """ṙ2 from eqs (1)-(3) differentiated by hand (ḃ = ω a, ȧ = -ω b)."""
    th1, th2, d1, d2, ph1, _ = x
    w1, d1dot, d2dot = xd[0], xd[2], xd[3]
    w2 = xd[0] + xd[1] + xd[4]
    a1 = np.array([-math.sin(th1), math.cos(th1)])
    b1 = np.array([math.cos(th1), math.sin(th1)])
    ang = th1 + th2 + ph1
    a2 = np.array([-math.sin(ang), math.cos(ang)])
    b2 = np.array([math.cos(ang), math.sin(ang)])
    return ((params.l1 * w1 + d1dot) * a1 - d1 * w1 * b1
            + (params.l2 * w2 + d2dot) * a2 - d2 * w2 * b2)


def tip_jacobian(params, x, h=1e-6):
    return np.array([sum(w * tip(params, x + k * h * e) for k, w in zip(range(-2, 3), W5)) / h
                     for e in np.eye(6)]).T


# p, ∇p, ∇²p of the three environments, written by hand
def plane_p(r):
    return SURFACE_Y - r[1], np.array([0.0, -1.0]), np.zeros((2, 2))


def incline_p(r):
    n = np.array([math.sin(INCLINE_ANGLE), -math.cos(INCLINE_ANGLE)])   # to the right of d
    return float(n @ (r - INCLINE_POINT)), n, np.zeros((2, 2))


def disc_p(r):
    """p = (R² - |r - c|²)/(2R): the disc, with a gradient that is not of unit length."""
    d = r - CIRCLE_CENTRE
    return ((CIRCLE_RADIUS ** 2 - d @ d) / (2 * CIRCLE_RADIUS), -d / CIRCLE_RADIUS,
            -np.eye(2) / CIRCLE_RADIUS)


def reference_force(params, x, xd, p_of_r):
    r = tip(params, x)
    v = tip_velocity(params, x, xd)
    p, grad, _ = p_of_r(r)
    if p <= 0:
        return np.zeros(2), p, grad @ v
    fn = max(0.0, K_ENV * p + C_ENV * (grad @ v))
    return fn * grad / np.linalg.norm(grad), p, grad @ v


# ------------------------------------------------------------------- fixtures
@pytest.fixture(scope="module")
def arm():
    return ArmModel(Params())


@pytest.fixture(scope="module")
def disc():
    c, R = CIRCLE_CENTRE, CIRCLE_RADIUS
    return Constraint.from_expressions(
        f"({R}**2 - (x - {c[0]})**2 - (y - ({c[1]}))**2)/(2*{R})",
        f"{R}*atan2(x - {c[0]}, y - ({c[1]}))", reference_point=(1.2, -0.3))


@pytest.fixture(scope="module", params=["plane", "incline", "disc"])
def environment(request, arm, disc):
    if request.param == "plane":
        return ArmPlant(arm), plane_p
    if request.param == "incline":
        return ArmPlant(arm, Constraint.line(INCLINE_POINT, INCLINE_ANGLE)), incline_p
    return ArmPlant(arm, disc), disc_p


def state_with_tip(arm, target, v_target, rng, *, deflection=0.0, elastic_rate=0.0):
    """x, ẋ with the tip at `target` (to ~1e-6 m) moving at `v_target`."""
    x = np.zeros(6)
    x[2:] = rng.normal(0, deflection, 4) if deflection else 0.0
    x[:2] = arm.inverse_kinematics(target)
    for _ in range(20):   # Newton on θ so that the deflected tip sits at the target
        J = tip_jacobian(arm.params, x)
        x[:2] -= np.linalg.solve(J[:, :2], tip(arm.params, x) - target)
    xd = np.zeros(6)
    xd[2:] = rng.normal(0, elastic_rate, 4) if elastic_rate else 0.0
    J = tip_jacobian(arm.params, x)
    xd[:2] = np.linalg.solve(J[:, :2], v_target - J[:, 2:] @ xd[2:])
    assert np.allclose(tip(arm.params, x), target, atol=1e-9)
    return x, xd


def test_hand_tip_velocity_matches_finite_difference(arm):
    # 5-point difference along ẋ with h = 1e-5 s: truncation h⁴/30·|r⁽⁵⁾| ≲ 1e-20,
    # rounding eps·1.2 m·1.5/h ≈ 4e-11 m/s
    rng = np.random.default_rng(0)
    x = arm.x0 + rng.normal(0, 1e-3, 6)
    xd = rng.normal(0, 0.5, 6)
    h = 1e-5
    fd = sum(w * tip(arm.params, x + k * h * xd) for k, w in zip(range(-2, 3), W5)) / h
    assert np.allclose(tip_velocity(arm.params, x, xd), fd, rtol=0, atol=4e-9)
    assert np.allclose(tip(arm.params, x), arm.tip_position(x), rtol=0, atol=1e-14)


def test_plant_uses_section5_environment(arm):
    plant = ArmPlant(arm)
    assert (plant.k, plant.c) == (K_ENV, C_ENV)
    assert len(MEASUREMENT_NAMES) == 20


# ============================================= 2a: the environment only pushes
@pytest.mark.parametrize("v", [(0.0, -5.0), (3.0, -0.5), (-2.0, 4.0), (0.0, 0.0)])
def test_no_force_off_the_surface_whatever_the_velocity(arm, v):
    plant = ArmPlant(arm)
    rng = np.random.default_rng(1)
    x, xd = state_with_tip(arm, np.array([1.2, -0.299]), np.array(v), rng,
                           deflection=1e-4, elastic_rate=0.05)
    X = np.r_[x, xd]
    assert tip(arm.params, x)[1] > SURFACE_Y
    assert np.array_equal(plant.contact_force(X), np.zeros(2))
    y = plant.measure(0.0, X, np.array([3.0, -2.0]))
    assert np.array_equal(y[16:20], np.zeros(4))          # F and Ḟ
    assert np.array_equal(plant.outputs(X)[2:], np.zeros(2))
    # the free arm: eq (7) with F = 0 (same kernel, one assembly each: rounding only)
    qdd = arm.forward_dynamics(x, xd, np.array([3.0, -2.0]), np.zeros(2))
    assert np.allclose(plant.rhs(0.0, X, np.array([3.0, -2.0]))[6:], qdd, rtol=1e-12, atol=1e-9)


@pytest.mark.parametrize("vy, pushes", [(0.05, False), (1.0, False), (0.0074, True),
                                         (-0.1, True)])
def test_no_pull_when_separating_fast(arm, vy, pushes):
    # tip 1 mm inside: k p = 15 N, so c ṗ = -2000 vy cancels it at vy = 7.5 mm/s
    plant = ArmPlant(arm)
    rng = np.random.default_rng(2)
    x, xd = state_with_tip(arm, np.array([1.2, SURFACE_Y - 1e-3]), np.array([0.3, vy]), rng)
    X = np.r_[x, xd]
    F = plant.contact_force(X)
    F_ref, p, pdot = reference_force(arm.params, x, xd, plane_p)
    assert p == pytest.approx(1e-3, abs=1e-9)
    if pushes:
        assert K_ENV * p + C_ENV * pdot > 0
        assert F[1] < 0 and F[0] == 0.0       # pushes the environment down, away from the arm
        assert np.allclose(F, F_ref, rtol=1e-9, atol=1e-9)
    else:
        assert K_ENV * p + C_ENV * pdot < 0
        assert np.array_equal(F, np.zeros(2))
        assert np.array_equal(plant.measure(0.0, X, np.zeros(2))[16:20], np.zeros(4))


# ======================================================= 2b: force inside
@pytest.mark.parametrize("seed", range(3))
def test_force_inside_is_spring_damper_along_normal(arm, environment, seed):
    plant, p_of_r = environment
    rng = np.random.default_rng(10 + seed)
    _, n_in, _ = p_of_r(np.array([1.2, -0.3]))
    n_in = n_in / np.linalg.norm(n_in)
    target = np.array([1.2, -0.3]) + rng.uniform(2e-4, 2e-3) * n_in + rng.normal(0, 2e-3) * \
        np.array([-n_in[1], n_in[0]])
    t_dir = np.array([-n_in[1], n_in[0]])
    depth = float(n_in @ (target - np.array([1.2, -0.3])))
    # normal speed between "separating at half the spring force" and 5 cm/s inwards
    v = rng.normal(0, 0.3) * t_dir + rng.uniform(-0.5 * K_ENV * depth / C_ENV, 0.05) * n_in
    x, xd = state_with_tip(arm, target, v, rng, deflection=1e-4, elastic_rate=0.05)
    X = np.r_[x, xd]
    F_ref, p, pdot = reference_force(arm.params, x, xd, p_of_r)
    assert p > 0 and K_ENV * p + C_ENV * pdot > 0
    # same closed forms evaluated in a different order: rounding only
    F = plant.contact_force(X)
    assert np.allclose(F, F_ref, rtol=1e-9, atol=1e-9), (F, F_ref)
    y = plant.measure(0.0, X, np.zeros(2))
    assert np.array_equal(y[:12], X)
    assert np.allclose(y[12:14], tip(arm.params, x), rtol=0, atol=1e-13)
    assert np.allclose(y[14:16], tip_velocity(arm.params, x, xd), rtol=0, atol=1e-12)
    assert np.allclose(y[16:18], F_ref, rtol=1e-9, atol=1e-9)
    assert np.allclose(plant.outputs(X), np.r_[y[12:14], y[16:18]], rtol=0, atol=0)


def test_plane_force_by_hand(arm):
    # one number worked by hand: p = 1 mm, ṗ = 2 mm/s -> F_y = -(15 + 4) N
    plant = ArmPlant(arm)
    x, xd = state_with_tip(arm, np.array([1.2, -0.301]), np.array([0.0, -0.002]),
                           np.random.default_rng(0))
    F = plant.contact_force(np.r_[x, xd])
    assert F[0] == 0.0
    assert F[1] == pytest.approx(-19.0, rel=1e-8)


# ===================================================== 2c: ideal Ḟ
@pytest.mark.parametrize("seed", range(2))
def test_ideal_force_rate_is_the_time_derivative(arm, environment, seed):
    plant, p_of_r = environment
    rng = np.random.default_rng(20 + seed)
    _, n_in, _ = p_of_r(np.array([1.2, -0.3]))
    n_in = n_in / np.linalg.norm(n_in)
    target = np.array([1.2, -0.3]) + 1e-3 * n_in + 3e-3 * np.array([-n_in[1], n_in[0]])
    x, xd = state_with_tip(arm, target, np.array([0.2, -0.1]) + 0.01 * n_in, rng,
                           deflection=1e-4, elastic_rate=0.05)
    X0 = np.r_[x, xd]
    tau = rng.normal(0, 5.0, 2)
    Fdot = plant.measure(0.0, X0, tau)[18:20]
    h = 3e-6
    ts = np.arange(-2, 3) * h
    kw = dict(method="DOP853", rtol=1e-13, atol=1e-15, args=(tau,))
    fwd = solve_ivp(plant.rhs, (0, 2 * h), X0, t_eval=ts[2:], **kw)
    bwd = solve_ivp(plant.rhs, (0, -2 * h), X0, t_eval=ts[2::-1], **kw)
    assert fwd.success and bwd.success
    Xs = np.vstack([bwd.y.T[::-1], fwd.y.T[1:]])
    Fs = np.array([plant.contact_force(X) for X in Xs])
    assert np.all(np.linalg.norm(Fs, axis=1) > 1.0)          # in contact throughout
    Fdot_fd = W5 @ Fs / h
    # Truncation h⁴/30·|F⁽⁵⁾| with the fastest time constant ≳ 1/3000 s (damper over
    # tip mass, c/m2 ≈ 1500 1/s): ≲ (3000 h)⁴/30 |Ḟ| ≈ 2e-10 |Ḟ|; rounding and
    # integration error (~1e-13 relative in ẋ, × c|v| ≈ 1e-10 N) over Σ|w| = 1.5/h:
    # ≲ 5e-5 N/s. Tolerance 1e-8 |Ḟ| + 1e-3 N/s (errors seen: ≤ 1e-11 |Ḟ|).
    tol = 1e-8 * np.linalg.norm(Fdot) + 1e-3
    assert np.linalg.norm(Fdot - Fdot_fd) < tol, (Fdot, Fdot_fd)
    assert np.linalg.norm(Fdot) > 10.0                         # not a trivial zero


# ====================================================== 2d: eq (7) assembly
@pytest.mark.parametrize("ratio, structural", [(0.0, True), (0.02, True), (0.02, False)])
def test_rhs_is_forward_dynamics_with_the_contact_force(ratio, structural):
    arm = ArmModel(Params(damping_ratio=ratio))
    plant = ArmPlant(arm, structural_damping=structural)
    rng = np.random.default_rng(30)
    x, xd = state_with_tip(arm, np.array([1.21, -0.3015]), np.array([0.1, -0.02]), rng,
                           deflection=1e-4, elastic_rate=0.1)
    X = np.r_[x, xd]
    tau = np.array([4.0, -1.5])
    F_ref, p, _ = reference_force(arm.params, x, xd, plane_p)
    assert p > 0 and np.linalg.norm(F_ref) > 1.0
    dX = plant.rhs(0.0, X, tau)
    assert np.array_equal(dX[:6], xd)
    qdd = arm.forward_dynamics(x, xd, tau, F_ref, damping=structural)
    # same kernel, F from the hand formulas: rounding of a 6×6 solve (cond(M) ~ 1e4)
    assert np.linalg.norm(dX[6:] - qdd) < 1e-10 * np.linalg.norm(qdd), (dX[6:], qdd)
    if ratio and structural:
        undamped = arm.forward_dynamics(x, xd, tau, F_ref, damping=False)
        assert np.linalg.norm(dX[6:] - undamped) > 1e-6 * np.linalg.norm(qdd)
