"""Independent checks of the flexible hybrid controller (paper eqs 11-24, ERRATA).

Every reference below is built in this file from the two matrices
``M0 = M(θ, 0)`` and ``J0 = J(θ, 0)`` read from :meth:`ArmModel.dynamics` at zero
deflection (approximation 5) and the stiffness matrix ``K``; the model's tip
acceleration of eq (11) is

    g(x, F) = -J0(θ) M0(θ)⁻¹ (J0(θ)ᵀ F + K x) = J_F F + J_P x .

Its derivatives -- J̃_P = ∂g/∂x at fixed F (ERRATA), r⃛2 = d/ds g(x + ẋ s, F + Ḟ s)
and v1 = d²/ds² g(x + ẋ s, F + Ḟ s) at s = 0 -- are central finite differences, so the
derivative kernels of :meth:`ArmModel.hybrid_terms` and the implicit-differentiation
formulas of :func:`zerodyn.control.flexible.hybrid_terms` are not used by any
reference.

Finite-difference tolerances
----------------------------
Stencils are central with ``2m + 1`` points and exact rational weights
(:func:`sympy.finite_diff_weights`). For a derivative of order ``d`` the truncation
error is ``O(h^(2m + 2 - 2⌈d/2⌉))`` and the rounding error is at most
``eps · max|f| · Σ|w_k|`` (``w_k`` the weights, which carry ``h^-d``). Each tolerance is
``SAFETY × (truncation estimate + rounding bound)`` written next to the comparison;
the rounding bound is computed from the actual weights and sample values rather than
guessed.
"""

from __future__ import annotations

import math
import re

import numpy as np
import pytest
from scipy.integrate import solve_ivp
from scipy.optimize import brentq
from sympy import finite_diff_weights

from zerodyn.control.flexible import (FlexibleHybridController, SingularConfigurationError,
                                      hybrid_terms)
from zerodyn.model import ArmModel
from zerodyn.params import Params
from zerodyn.constraints import Constraint
from zerodyn.trajectories import (CallableTrajectory, PolynomialTrajectory,
                                  paper_force_trajectory, paper_position_trajectory)

EPS = np.finfo(float).eps
SAFETY = 100.0

#: Servo gains of eq (24), section 5 with the ERRATA's names (K_P1 = K_Pt, K_P0 = K_Pa).
GAINS = dict(K_Pt=50.0, K_Pa=5.0e3, K_Pv=4.0e4, K_Pp=3.0e6, K_Fv=20.0, K_Fp=8.0e3)

INCLINE_POINT = np.array([1.2, -0.3])
INCLINE_ANGLE = np.deg2rad(10.0)
CIRCLE_CENTRE = np.array([1.2, -0.8])
CIRCLE_RADIUS = 0.5


# ------------------------------------------------------------------ FD machinery
def fd_weights(order: int, m: int, h: float, dtype=float) -> np.ndarray:
    """Central weights on the points ``k h, k = -m..m`` for the ``order``-th derivative."""
    w = finite_diff_weights(order, list(range(-m, m + 1)), 0)[order][-1]
    return np.array([dtype(int(c.p)) / dtype(int(c.q)) for c in w], dtype=dtype) / dtype(h) ** order


def fd_apply(samples, weights):
    """Σ w_k (f_k - f_0): differencing about the centre value keeps constants exact."""
    samples = np.asarray(samples)
    centre = samples[len(samples) // 2]
    return np.tensordot(weights, samples - centre, axes=(0, 0))


def fd_rounding(samples, weights, eps=EPS) -> float:
    """Bound on the rounding error of :func:`fd_apply` (eps per sample value)."""
    return float(eps * np.max(np.abs(samples)) * np.sum(np.abs(weights)))


# ----------------------------------------------------------- reference model (eq 11)
@pytest.fixture(scope="module")
def arm():
    return ArmModel(Params())


def zero_deflection_matrices(arm, x):
    """M0(θ), J0(θ): the full model's M and J with the elastic coordinates set to zero."""
    d = arm.dynamics(np.r_[x[:2], np.zeros(4)], np.zeros(6))
    return d.M, d.J


def g_model(arm, x, F):
    """The controller model's tip acceleration, eq (11)."""
    M0, J0 = zero_deflection_matrices(arm, x)
    return -J0 @ np.linalg.solve(M0, J0.T @ F + arm.K @ x)


class Reference:
    """J_F, J_P, J̃_P, r̈2, r⃛2, v1, M0, J0 at one state, all by finite differences of g."""

    H_X = 1e-4      # step in x for J̃_P, rad or m
    H_S = 1e-3      # step in the path parameter s for r⃛2 and v1, s
    M = 2           # 5-point stencils: truncation O(h⁴)

    def __init__(self, arm, x, xd, F, Fdot):
        self.M0, self.J0 = zero_deflection_matrices(arm, x)
        self.M0_inv = np.linalg.inv(self.M0)
        self.g = g_model(arm, x, F)
        self.J_F = -self.J0 @ self.M0_inv @ self.J0.T
        self.J_P = -self.J0 @ self.M0_inv @ arm.K
        self.w = self.M0_inv @ (self.J0.T @ F + arm.K @ x)
        ks = np.arange(-self.M, self.M + 1)

        w1 = fd_weights(1, self.M, self.H_X)
        cols, self.J_tilde_rounding = [], 0.0
        for j in range(6):
            e = np.zeros(6)
            e[j] = self.H_X
            samples = np.array([g_model(arm, x + k * e, F) for k in ks])
            cols.append(fd_apply(samples, w1))
            self.J_tilde_rounding = max(self.J_tilde_rounding, fd_rounding(samples, w1))
        self.J_tilde = np.array(cols).T

        self.J_F_fd = np.array([
            fd_apply(np.array([g_model(arm, x, F + k * np.eye(2)[j]) for k in ks]),
                     fd_weights(1, self.M, 1.0))
            for j in range(2)]).T

        path = np.array([g_model(arm, x + k * self.H_S * xd, F + k * self.H_S * Fdot)
                         for k in ks])
        w1s, w2s = fd_weights(1, self.M, self.H_S), fd_weights(2, self.M, self.H_S)
        self.r3 = fd_apply(path, w1s)
        self.v1 = fd_apply(path, w2s)
        self.r3_rounding = fd_rounding(path, w1s)
        self.v1_rounding = fd_rounding(path, w2s)
        self.decoupling = self.J_tilde @ self.M0_inv @ arm.D


def random_state(rng, arm, *, F_normal=np.array([0.0, -1.0]), spread=1.0):
    """A state near x0: θ ± 0.02 rad, deflections ~1e-3, contact-like force."""
    x = arm.x0 + np.r_[rng.normal(0, 0.02, 2), rng.normal(0, 1e-3, 4)] * spread
    xd = np.r_[rng.normal(0, 0.3, 2), rng.normal(0, 0.05, 4)]
    F = rng.uniform(3.0, 10.0) * F_normal + rng.normal(0, 0.5, 2)
    Fdot = rng.normal(0, 100.0, 2)
    return x, xd, F, Fdot


def measurement(arm, x, xd, F, Fdot_sensor):
    """The plant's measurement layout [x, ẋ, r2, ṙ2, F, Ḟ] with the full kinematics."""
    d = arm.dynamics(x, xd)
    return np.r_[x, xd, d.tip, d.J @ xd, F, Fdot_sensor]


def relerr(a, b):
    return float(np.linalg.norm(np.asarray(a) - np.asarray(b)) / np.linalg.norm(b))


# ------------------------------------------------------------------- trajectories
def _paper_poly_derivatives(coeffs, t, n):
    """d^k/dt^k of Σ c_i (t/4)^i for k = 0..n, written from eqs (31), (32)."""
    P = np.polynomial.Polynomial(coeffs)
    return np.array([P.deriv(k)(t / 4.0) / 4.0 ** k if k else P(t / 4.0)
                     for k in range(n + 1)])


def paper_position(t, n):
    inner = np.array([0, 0, 0, 0, 0, 126, -420, 540, -315, 70], float)
    c = -0.15 * inner
    c[0] += 1.2
    return _paper_poly_derivatives(c, t, n)


def paper_force(t, n):
    return _paper_poly_derivatives(10.0 * np.array([0, 0, 0, 64, -192, 192, -64], float), t, n)


def _sine(offset, amplitude, omega):
    def f(t, n):
        return [offset * (k == 0) + amplitude * omega ** k * math.sin(omega * t + k * math.pi / 2)
                for k in range(n + 1)]
    return f


#: Smooth desired signals for the inclined line and the circle, s measured from the
#: contact point, so that the servo errors stay of the size of a tracking task.
POS_SINE = _sine(0.01, 0.02, 2.0)
FORCE_SINE = _sine(6.0, 3.0, 3.0)


def sine_trajectories():
    return (CallableTrajectory(POS_SINE, order=4, name="sine position"),
            CallableTrajectory(FORCE_SINE, order=2, name="sine force"))


# ------------------------------------------------------------------- constraints
def line_E(angle):
    """E = [d; n]: unit direction of increasing s, and the normal into the environment
    (to the right of d, i.e. below for angle 0, where p = -0.3 - y > 0)."""
    c, s = math.cos(angle), math.sin(angle)
    return np.array([[c, s], [s, -c]])


def circle_sp(r):
    """(s, p) of the disc environment: s = R·atan2(x - cx, y - cy), p = R - |r - c|."""
    dx, dy = r[0] - CIRCLE_CENTRE[0], r[1] - CIRCLE_CENTRE[1]
    return (CIRCLE_RADIUS * np.arctan2(dx, dy), CIRCLE_RADIUS - np.hypot(dx, dy))


def circle_E(r):
    """Hand-derived gradients of :func:`circle_sp`: rows ∂s/∂r, ∂p/∂r."""
    dx, dy = r[0] - CIRCLE_CENTRE[0], r[1] - CIRCLE_CENTRE[1]
    rho2 = dx * dx + dy * dy
    rho = math.sqrt(rho2)
    return np.array([[CIRCLE_RADIUS * dy / rho2, -CIRCLE_RADIUS * dx / rho2],
                     [-dx / rho, -dy / rho]])


@pytest.fixture(scope="module")
def circle():
    return Constraint.from_expressions(
        f"{CIRCLE_RADIUS} - sqrt((x - {CIRCLE_CENTRE[0]})**2 + (y - ({CIRCLE_CENTRE[1]}))**2)",
        f"{CIRCLE_RADIUS}*atan2(x - {CIRCLE_CENTRE[0]}, y - ({CIRCLE_CENTRE[1]}))",
        reference_point=(1.2, -0.3))


# ============================================================== 1a: eqs (11)-(14)
@pytest.mark.parametrize("seed", range(4))
def test_hybrid_terms_match_finite_differences_of_eq11(arm, seed):
    rng = np.random.default_rng(seed)
    x, xd, F, Fdot = random_state(rng, arm)
    ref = Reference(arm, x, xd, F, Fdot)
    T = hybrid_terms(arm, x, xd, F, Fdot)

    # J_F, J_P, w, M0⁻¹, J0, g: closed forms from the same two matrices; only rounding
    # separates them (a 6×6 solve with cond(M0) ~ 1e4): 1e-10.
    assert relerr(T.J_F, ref.J_F) < 1e-10
    assert relerr(T.J_P, ref.J_P) < 1e-10
    assert relerr(T.w, ref.w) < 1e-10
    assert relerr(T.J0, ref.J0) < 1e-12
    assert relerr(T.M0_inv, ref.M0_inv) < 1e-10
    assert relerr(T.r2_ddot, ref.g) < 1e-10
    # g is linear in F, so the 5-point difference in F is exact up to rounding.
    assert relerr(T.J_F, ref.J_F_fd) < 1e-9
    # g = J_F F + J_P x: eq (11) is the split of g into its F and x parts.
    assert relerr(T.J_F @ F + T.J_P @ x, ref.g) < 1e-10
    # K has zero θ columns, so J_P does too.
    assert np.all(T.J_P[:, :2] == 0.0)

    # J̃_P: 5-point difference, truncation h⁴/30·|g⁽⁵⁾| with |g⁽⁵⁾| ≲ 10³|g| for the
    # trigonometric θ dependence and exact in the elastic coordinates (linear there).
    trunc = ref.H_X ** 4 / 30 * 1e3 * np.linalg.norm(ref.g)
    err = np.abs(T.J_tilde - ref.J_tilde).max()
    assert err < SAFETY * (trunc + ref.J_tilde_rounding), (err, trunc, ref.J_tilde_rounding)
    assert relerr(T.J_tilde, ref.J_tilde) < 1e-8
    # it differs from J_P (the θ columns and the dependence on F): the ERRATA's J̃_P
    # is not the plain J_P of eq (11)
    assert np.abs(T.J_tilde[:, :2]).max() > 1e-3 * np.abs(T.J_tilde).max()

    # r⃛2 (eq 12) and v1 (eq 14) along the straight path (x + ẋ s, F + Ḟ s): steps
    # s = 1e-3 s move θ by ~3e-4 rad; truncation h⁴/30 (first) and h⁴/90 (second)
    # times the 5th/6th path derivative (≲ 10⁴|g| here): ≲ 1e-8 relative.
    scale3 = np.linalg.norm(ref.r3) + np.linalg.norm(ref.g)
    assert np.linalg.norm(T.r2_dddot - ref.r3) < SAFETY * (
        ref.H_S ** 4 / 30 * 1e4 * scale3 + ref.r3_rounding)
    assert relerr(T.r2_dddot, ref.r3) < 1e-7
    scale1 = np.linalg.norm(ref.v1) + np.linalg.norm(ref.g)
    assert np.linalg.norm(T.v1 - ref.v1) < SAFETY * (
        ref.H_S ** 4 / 90 * 1e4 * scale1 + ref.v1_rounding)
    assert relerr(T.v1, ref.v1) < 1e-6
    # eq (12): r⃛2 = J̃_P ẋ + J_F Ḟ with the independent J̃_P
    assert relerr(ref.J_tilde @ xd + ref.J_F @ Fdot, ref.r3) < 1e-8

    # the coefficient of τ in eq (15)
    assert relerr(T.decoupling, ref.decoupling) < 1e-8


# =========================================================== 1b: eqs (15)-(19), (24)
def reference_torque(arm, ref, t, y, Fdot, E, s_of_r, pos, force):
    """τ* of eqs (16)-(19) with constant E (a straight constraint) and the servo (24).

    Position is the along-surface row of E (ERRATA); ÿ_P and y_P⁽³⁾ are the model's
    (eq 11 and its derivative), f = E⁻ᵀ F is the generalised force.
    """
    r, rd, F = y[12:14], y[14:16], y[16:18]
    yP = np.array([s_of_r(r), E[0] @ rd, E[0] @ ref.g, E[0] @ ref.r3])
    f, fdot = np.linalg.solve(E.T, F), np.linalg.solve(E.T, Fdot)
    yd, fd = pos(t, 4), force(t, 2)
    G = GAINS
    u_P = (yd[4] + G["K_Pt"] * (yd[3] - yP[3]) + G["K_Pa"] * (yd[2] - yP[2])
           + G["K_Pv"] * (yd[1] - yP[1]) + G["K_Pp"] * (yd[0] - yP[0]))
    u_F = fd[2] + G["K_Fv"] * (fd[1] - fdot[1]) + G["K_Fp"] * (fd[0] - f[1])
    r4d = np.linalg.solve(E, [u_P, 0.0])                                      # eq (18)
    Fdd_d = E.T @ np.array([0.0, u_F])                                        # eq (19)
    rhs = r4d - ref.J_F @ Fdd_d + ref.J_tilde @ ref.M0_inv @ (ref.J0.T @ F + arm.K @ y[:6]) - ref.v1
    return np.linalg.solve(ref.decoupling, rhs), dict(u_P=u_P, u_F=u_F, y_P=yP, f_F=(f[1], fdot[1]))


def test_paper_gains_are_the_defaults(arm):
    for name, value in GAINS.items():
        assert getattr(arm.params, name) == value, name


@pytest.mark.parametrize("seed", range(3))
@pytest.mark.parametrize("case", ["plane", "incline"])
def test_torque_matches_independent_eq16(arm, case, seed):
    rng = np.random.default_rng(100 + seed)
    if case == "plane":
        ctl = FlexibleHybridController(arm, paper_position_trajectory(), paper_force_trajectory())
        E = np.array([[1.0, 0.0], [0.0, -1.0]])
        s_of_r, pos, force, normal = (lambda r: r[0]), paper_position, paper_force, E[1]
    else:
        P, Fo = sine_trajectories()
        ctl = FlexibleHybridController(arm, P, Fo, Constraint.line(INCLINE_POINT, INCLINE_ANGLE))
        E = line_E(INCLINE_ANGLE)
        s_of_r = lambda r: E[0] @ (r - INCLINE_POINT)          # noqa: E731
        pos, force, normal = POS_SINE, FORCE_SINE, E[1]
    x, xd, F, Fdot = random_state(rng, arm, F_normal=normal)
    t = float(rng.uniform(0.3, 3.7))
    # The sensor slot of y holds a different rate: torque() must use its Fdot argument.
    y = measurement(arm, x, xd, F, Fdot + 1e3)
    ref = Reference(arm, x, xd, F, Fdot)
    tau_ref, servo = reference_torque(arm, ref, t, y, Fdot, E, s_of_r, pos, force)
    tau = ctl.torque(t, y, Fdot)

    # The servo signals of eq (24).
    sig = ctl.servo_signals(t, y, Fdot, hybrid_terms(arm, x, xd, F, Fdot))
    assert np.allclose(sig["y_P"], servo["y_P"], rtol=1e-7, atol=1e-9)
    assert np.allclose(sig["f_F"], servo["f_F"], rtol=1e-12, atol=1e-12)
    # u_P is dominated by K_Pp (y_Pd - y_P); the FD error in y_P⁽³⁾ (≲1e-7 rel) enters
    # through K_Pt = 50 only.
    assert abs(sig["u_P"] - servo["u_P"]) < 1e-7 * (abs(servo["u_P"]) + 1e3)
    assert abs(sig["u_F"] - servo["u_F"]) < 1e-9 * (abs(servo["u_F"]) + 1e3)

    # τ: FD errors ≲ 1e-7 relative in J̃_P, v1 and r⃛2, cond(J̃_P M0⁻¹ D) ≲ 10 at these
    # states, and the terms in braces cancel by at most a factor ~10: 1e-6.
    assert np.linalg.cond(ref.decoupling) < 10
    assert relerr(tau, tau_ref) < 1e-6, (tau, tau_ref)


# ===================================================== 1c: closed loop, eq (23)
CLOSED_LOOP_H = 4e-4      # stencil step, s; fastest mode of the model ~204 rad/s: ωh ≈ 0.08
CLOSED_LOOP_M = 5         # 11-point stencils: 4th derivative truncation O(h⁸)


def closed_loop_check(arm, ctl, t, Z, E_of_r, sp_of_r):
    """Hold τ* and F̈_d, integrate the controller's own model, and difference the outputs.

    Augmented state Z = [x, ẋ, r2, ṙ2, F, Ḟ] (the measurement layout):
        ẍ  = M0⁻¹ (D τ - J0ᵀ F - K x)         (approximations 5, 6)
        r̈2 = g(x, F)                          (eq 11)
        F̈  = F̈_d                              (ideal force actuation)
    r2 is integrated as r2(0) + ṙ2 t + g0 t²/2 + j0 t³/6 + δ(t) with δ the state, so the
    integrator's tolerance acts on the small remainder δ = O(t⁴) rather than on |r2| ≈ 1.2 m;
    the cubic does not affect derivatives of order 4. Sums are in long double.

    Returns the finite-difference derivatives and the controller's claims.
    """
    x, xd, r, rd, F, Fdot = Z[:6], Z[6:12], Z[12:14], Z[14:16], Z[16:18], Z[18:20]
    tau = ctl.torque(t, Z, Fdot)
    terms = hybrid_terms(arm, x, xd, F, Fdot)
    sig = ctl.servo_signals(t, Z, Fdot, terms)
    ref = Reference(arm, x, xd, F, Fdot)
    g0, j0 = ref.g, ref.r3

    # F̈_d of eq (19) with E⁻ᵀ differentiated along the Taylor path r + ṙ s + g0 s²/2,
    # which has the true path's first two derivatives.
    hs, ks = 1e-3, np.arange(-2, 3)
    EiT = np.array([np.linalg.inv(E_of_r(r + k * hs * rd + 0.5 * (k * hs) ** 2 * g0)).T
                    for k in ks])
    EiT1, EiT2 = fd_apply(EiT, fd_weights(1, 2, hs)), fd_apply(EiT, fd_weights(2, 2, hs))
    Fdd_d = E_of_r(r).T @ (np.array([0.0, sig["u_F"]]) - EiT2 @ F - 2 * EiT1 @ Fdot)

    D, K = arm.D, arm.K

    def rhs(s, S):
        xs, F_s = S[:6], S[16:18]
        M0, J0 = zero_deflection_matrices(arm, xs)
        xdd = np.linalg.solve(M0, D @ tau - J0.T @ F_s - K @ xs)
        return np.r_[S[6:12], xdd, S[14:16], g_model(arm, xs, F_s) - g0 - j0 * s,
                     S[18:20], Fdd_d]

    S0 = np.r_[x, xd, 0.0, 0.0, 0.0, 0.0, F, Fdot]
    atol = np.r_[np.full(12, 1e-14), np.full(4, 1e-20), np.full(4, 1e-12)]
    h, m = CLOSED_LOOP_H, CLOSED_LOOP_M
    ts = np.arange(-m, m + 1) * h
    fwd = solve_ivp(rhs, (0.0, m * h), S0, method="DOP853", rtol=1e-12, atol=atol,
                    t_eval=ts[m:])
    bwd = solve_ivp(rhs, (0.0, -m * h), S0, method="DOP853", rtol=1e-12, atol=atol,
                    t_eval=ts[m::-1])
    assert fwd.success and bwd.success
    S = np.vstack([bwd.y.T[::-1], fwd.y.T[1:]])

    ld = np.longdouble
    tl = ts.astype(ld)
    r_t = (r.astype(ld) + np.outer(tl, rd.astype(ld)) + np.outer(tl ** 2 / 2, g0.astype(ld))
           + np.outer(tl ** 3 / 6, j0.astype(ld)) + S[:, 12:14].astype(ld))
    sp = np.array([sp_of_r(rt) for rt in r_t], dtype=ld)              # (n, 2): s, p
    f_t = np.array([np.linalg.solve(E_of_r(rt.astype(float)).T, Ft)
                    for rt, Ft in zip(r_t, S[:, 16:18])])             # E⁻ᵀ F
    eps_ld = float(np.finfo(ld).eps)
    out = {}
    for d in range(5):
        w = fd_weights(d, m, h, dtype=ld) if d else None
        if d:
            out[f"sp{d}"] = np.asarray(fd_apply(sp, w), dtype=float)
            out[f"sp{d}_rounding"] = fd_rounding(sp.astype(float), w.astype(float), eps_ld) \
                + float(np.sum(np.abs(w.astype(float)))) * 1e-20
        else:
            out["sp0"] = sp[m].astype(float)
    for d in (1, 2):
        w = fd_weights(d, m, h)
        out[f"f{d}"] = fd_apply(f_t, w)
        out[f"f{d}_rounding"] = fd_rounding(f_t, w, 10 * EPS)
    out["f0"] = f_t[m]
    xdd0 = ref.M0_inv @ (D @ tau - ref.J0.T @ F - K @ x)
    # the terms that τ* balances in r2⁽⁴⁾ = J̃_P ẍ + J_F F̈ + v1 (eq 13)
    out["scale4"] = (np.linalg.norm(ref.J_tilde @ xdd0) + np.linalg.norm(ref.J_F @ Fdd_d)
                     + np.linalg.norm(ref.v1) + abs(sig["u_P"]))
    out["scaleF"] = np.linalg.norm(Fdd_d) + abs(sig["u_F"])
    return out, sig


def augmented_state(rng, arm, normal):
    x, xd, F, Fdot = random_state(rng, arm, F_normal=normal)
    d = arm.dynamics(x, xd)
    # r2, ṙ2 are states of their own: perturb them off the kinematics on purpose
    return np.r_[x, xd, d.tip + rng.normal(0, 1e-4, 2), d.J @ xd + rng.normal(0, 1e-3, 2), F, Fdot]


@pytest.mark.parametrize("seed", range(2))
@pytest.mark.parametrize("case", ["plane", "incline", "circle"])
def test_closed_loop_on_own_model_is_linear_eq23(arm, circle, case, seed):
    rng = np.random.default_rng(200 + seed)
    if case == "plane":
        ctl = FlexibleHybridController(arm, paper_position_trajectory(), paper_force_trajectory())
        E0 = np.array([[1.0, 0.0], [0.0, -1.0]])
        E_of_r = lambda r: E0                                          # noqa: E731
        sp_of_r = lambda r: np.array([r[0], -0.3 - r[1]])              # noqa: E731
        pos, force = paper_position, paper_force
    elif case == "incline":
        P, Fo = sine_trajectories()
        ctl = FlexibleHybridController(arm, P, Fo, Constraint.line(INCLINE_POINT, INCLINE_ANGLE))
        E0 = line_E(INCLINE_ANGLE)
        E_of_r = lambda r: E0                                          # noqa: E731
        sp_of_r = lambda r: E0 @ (r - INCLINE_POINT)                   # noqa: E731
        pos, force = POS_SINE, FORCE_SINE
    else:
        P, Fo = sine_trajectories()
        ctl = FlexibleHybridController(arm, P, Fo, circle)
        E_of_r = circle_E
        sp_of_r = lambda r: np.array(circle_sp(r))                     # noqa: E731
        pos, force = POS_SINE, FORCE_SINE
    t = float(rng.uniform(0.3, 3.7))
    Z = augmented_state(rng, arm, E_of_r(np.array([1.2, -0.3]))[1])
    out, sig = closed_loop_check(arm, ctl, t, Z, E_of_r, sp_of_r)

    # The measured signals the servo used are the derivatives of y_P = s(r2(t)) and of
    # f = E⁻ᵀF along the model's motion (3rd derivative truncation O(h⁸) as well).
    for d in range(4):
        got, want = sig["y_P"][d], out[f"sp{d}"][0]
        tol = 1e-8 * (abs(want) + 1.0) + (SAFETY * out[f"sp{d}_rounding"] if d else 0.0)
        assert abs(got - want) < tol, (d, got, want)
    assert abs(sig["f_F"][0] - out["f0"][1]) < 1e-12 * abs(out["f0"][1])
    assert abs(sig["f_F"][1] - out["f1"][1]) < 1e-8 * (abs(out["f1"][1]) + 1.0)
    # and the servo of eq (24) recomputed from them
    yd, fd, G = pos(t, 4), force(t, 2), GAINS
    yv = [out["sp0"][0]] + [out[f"sp{d}"][0] for d in (1, 2, 3)]
    u_P = (yd[4] + G["K_Pt"] * (yd[3] - yv[3]) + G["K_Pa"] * (yd[2] - yv[2])
           + G["K_Pv"] * (yd[1] - yv[1]) + G["K_Pp"] * (yd[0] - yv[0]))
    u_F = fd[2] + G["K_Fv"] * (fd[1] - out["f1"][1]) + G["K_Fp"] * (fd[0] - out["f0"][1])
    assert abs(sig["u_P"] - u_P) < 1e-6 * (abs(u_P) + 1e3)
    assert abs(sig["u_F"] - u_F) < 1e-6 * (abs(u_F) + 1e3)

    # eq (23): y_P⁽⁴⁾ = u_P and f̈_F = u_F; eqs (18), (19) also put p⁽⁴⁾ = 0 and the
    # second derivative of the along-surface generalised force to 0. Truncation of the
    # 11-point stencil ~ (ωh)⁸ ≈ 2e-9 of the balanced terms (ω the fastest mode of the
    # model, checked below); the integrator (rtol 1e-12) and the Taylor path for E⁻ᵀ
    # (≲1e-9) add less. Errors seen are ≤ 1e-9 of the terms' size: tolerance 1e-7.
    M0, _ = zero_deflection_matrices(arm, Z[:6])
    omega_max = np.sqrt(np.abs(np.linalg.eigvals(np.linalg.solve(M0, arm.K)))).max()
    assert omega_max * CLOSED_LOOP_H < 0.1
    y4, p4 = out["sp4"]
    tol4 = 1e-7 * out["scale4"] + SAFETY * out["sp4_rounding"]
    assert abs(y4 - sig["u_P"]) < tol4, (y4, sig["u_P"], tol4)
    assert abs(p4) < tol4, (p4, tol4)
    f2 = out["f2"]
    tolF = 1e-7 * out["scaleF"] + SAFETY * out["f2_rounding"]
    assert abs(f2[1] - sig["u_F"]) < tolF, (f2[1], sig["u_F"], tolF)
    assert abs(f2[0]) < tolF, (f2[0], tolF)


# ======================================================= 1d: trajectory smoothness
def test_trajectory_with_too_few_derivatives_is_refused(arm):
    ramp = PolynomialTrajectory((1.2, -0.15), t_end=4.0, name="ramp")      # held: order 0
    assert ramp.order == 0
    with pytest.raises(ValueError, match=r"position trajectory 'ramp' supplies 0 derivatives"
                                         r".*needs 4"):
        FlexibleHybridController(arm, ramp, paper_force_trajectory())
    # one short: a held 7th-degree smoothstep has derivatives 1..3 zero at both ends
    # (eq 31's 9th-degree one has 1..4), so order 3
    smooth3 = PolynomialTrajectory((0, 0, 0, 0, 35, -84, 70, -20), t_end=4.0, name="smooth3")
    assert smooth3.order == 3
    with pytest.raises(ValueError, match=r"'smooth3' supplies 3 derivatives.*needs 4"):
        FlexibleHybridController(arm, smooth3, paper_force_trajectory())
    with pytest.raises(ValueError, match=r"position trajectory 'two' supplies 2 derivatives"):
        FlexibleHybridController(arm, CallableTrajectory(POS_SINE, order=2, name="two"),
                                 paper_force_trajectory())
    with pytest.raises(ValueError, match=r"force trajectory 'one' supplies 1 derivatives"
                                         r".*needs 2"):
        FlexibleHybridController(arm, paper_position_trajectory(),
                                 CallableTrajectory(FORCE_SINE, order=1, name="one"))
    # exactly enough is accepted (eqs 31, 32 have orders 4 and 2)
    FlexibleHybridController(arm, *sine_trajectories())
    FlexibleHybridController(arm, paper_position_trajectory(), paper_force_trajectory())


# ========================================================= 1e: singular configurations
def _singular_message_ok(err, t):
    msg = str(err)
    assert f"t = {t:.6g} s" in msg, msg
    assert "condition number" in msg, msg
    m = re.search(r"\bis ([0-9.]+e[+-]?[0-9]+|inf)\b", msg)
    assert m, msg
    return float(m.group(1))


@pytest.fixture(scope="module")
def paper_controller(arm):
    return FlexibleHybridController(arm, paper_position_trajectory(), paper_force_trajectory())


@pytest.mark.parametrize("theta1", [0.0, 0.3, -0.7])
def test_stretched_arm_raises_singular_configuration(arm, paper_controller, theta1):
    # θ2 = 0, no deflection, no force: every column of J0 is along a1 = a2, so J0 and
    # therefore J̃_P M0⁻¹ D have rank 1.
    x = np.r_[theta1, 0.0, np.zeros(4)]
    xd = np.r_[0.2, -0.1, np.zeros(4)]
    ref = Reference(arm, x, xd, np.zeros(2), np.zeros(2))
    sv = np.linalg.svd(ref.decoupling, compute_uv=False)
    assert sv[1] < 1e-12 * sv[0]
    y = measurement(arm, x, xd, np.zeros(2), np.zeros(2))
    with pytest.raises(SingularConfigurationError) as info:
        paper_controller.torque(0.5, y, np.zeros(2))
    cond = _singular_message_ok(info.value, 0.5)
    assert cond > paper_controller.max_condition
    assert info.value.t == 0.5 and info.value.condition > paper_controller.max_condition


def test_rank_loss_away_from_the_stretched_arm_raises(arm, paper_controller):
    # With deflection and force the singular set moves off θ2 = 0: find it as a root of
    # det of the independent J̃_P M0⁻¹ D in θ2 and check the controller refuses it.
    rng = np.random.default_rng(5)
    xe, F = rng.normal(0, 1e-3, 4), np.array([1.0, -8.0])
    xd = np.r_[0.2, -0.1, np.zeros(4)]

    def det(th2):
        return np.linalg.det(Reference(arm, np.r_[0.3, th2, xe], xd, F, np.zeros(2)).decoupling)

    assert det(-0.05) * det(0.05) < 0
    th2 = brentq(det, -0.05, 0.05, xtol=1e-15, rtol=4 * EPS)
    assert abs(th2) > 1e-3                       # not the stretched arm itself
    x = np.r_[0.3, th2, xe]
    assert np.linalg.cond(Reference(arm, x, xd, F, np.zeros(2)).decoupling) > 1e9
    with pytest.raises(SingularConfigurationError) as info:
        paper_controller.torque(1.25, measurement(arm, x, xd, F, np.zeros(2)), np.zeros(2))
    _singular_message_ok(info.value, 1.25)


@pytest.mark.parametrize("th2", np.geomspace(1e-12, 1e-1, 23))
def test_near_singular_gives_finite_torque_or_the_error(arm, paper_controller, th2):
    x = np.r_[0.3, th2, 1e-4, -1e-4, 2e-4, 0.0]
    xd = np.r_[0.2, -0.1, 0.0, 0.01, 0.0, 0.0]
    F, Fdot = np.array([0.2, -5.0]), np.array([3.0, -40.0])
    y = measurement(arm, x, xd, F, Fdot)
    try:
        tau = paper_controller.torque(2.0, y, Fdot)
    except SingularConfigurationError as err:
        _singular_message_ok(err, 2.0)
        return
    assert np.all(np.isfinite(tau))
    # a torque is returned only below the limit (within the closed form's accuracy,
    # see test_condition_number_is_accurate_near_the_limit)
    T = hybrid_terms(arm, x, xd, F, Fdot)
    assert np.linalg.cond(T.decoupling) < 10 * paper_controller.max_condition


def test_condition_number_in_error_is_the_2norm_condition_number(arm):
    # With a small limit an ordinary state is refused; the number reported must be the
    # 2-norm condition number of J̃_P M0⁻¹ D (np.linalg.cond of the independent matrix,
    # SVD based, accurate to ~eps·cond).
    x = arm.x0 + np.r_[0.0, 0.0, 1e-3, -1e-3, 5e-4, 0.0]
    xd, F, Fdot = np.r_[0.1, 0.1, 0, 0, 0, 0], np.array([0.0, -5.0]), np.array([0.0, 10.0])
    ref = Reference(arm, x, xd, F, Fdot)
    c_ref = np.linalg.cond(ref.decoupling)
    ctl = FlexibleHybridController(arm, paper_position_trajectory(), paper_force_trajectory(),
                                   max_condition=1.0 + 0.5 * (c_ref - 1.0))
    with pytest.raises(SingularConfigurationError) as info:
        ctl.torque(0.75, measurement(arm, x, xd, F, Fdot), Fdot)
    assert abs(info.value.condition / c_ref - 1) < 1e-6
    assert abs(_singular_message_ok(info.value, 0.75) / c_ref - 1) < 1e-3   # printed to 4 digits


@pytest.mark.parametrize("th2", [1e-9, 3.1623e-9])
def test_condition_number_is_accurate_near_the_limit(arm, th2):
    x = np.r_[0.3, th2, np.zeros(4)]
    xd = np.r_[0.2, -0.1, np.zeros(4)]
    ref = Reference(arm, x, xd, np.zeros(2), np.zeros(2))
    c_ref = np.linalg.cond(ref.decoupling)
    assert 1e7 < c_ref < 1e9
    ctl = FlexibleHybridController(arm, paper_position_trajectory(), paper_force_trajectory(),
                                   max_condition=1e5)
    with pytest.raises(SingularConfigurationError) as info:
        ctl.torque(0.5, measurement(arm, x, xd, np.zeros(2), np.zeros(2)), np.zeros(2))
    # SVD condition number is accurate to ~eps·cond ≈ 1e-8 here; FD in J̃_P adds ≲1e-3
    # near rank loss (its absolute error ~1e-10 against σ_min ~1e-8 σ_max): 1e-2.
    assert abs(info.value.condition / c_ref - 1) < 1e-2, (info.value.condition, c_ref)


def test_states_above_the_limit_are_refused(arm, paper_controller):
    # a grid across the band where the closed form goes wrong; every state whose SVD
    # condition number exceeds the limit by 20 % must be refused
    xd = np.r_[0.2, -0.1, np.zeros(4)]
    accepted = []
    for th2 in np.geomspace(1.0e-9, 2.8e-9, 40):
        x = np.r_[0.3, th2, np.zeros(4)]
        c_ref = np.linalg.cond(Reference(arm, x, xd, np.zeros(2), np.zeros(2)).decoupling)
        if c_ref < 1.2 * paper_controller.max_condition:
            continue
        try:
            paper_controller.torque(0.5, measurement(arm, x, xd, np.zeros(2), np.zeros(2)),
                                    np.zeros(2))
        except SingularConfigurationError:
            continue
        accepted.append((th2, c_ref))
    assert not accepted, accepted
