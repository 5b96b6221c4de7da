"""Closed-form zero-dynamics poles against the finite-difference linearisation of eq (34).

The numeric reference is the frozen-time Z2 of :class:`ZeroDynamicsModel` at t = 0
(arm at rest at x0, zero contact force), whose central differences are accurate to
about 1e-8 relative; the tolerance 1e-6 leaves a margin for that.
"""

import math

import numpy as np
import pytest
import sympy as sp
from scipy.linalg import eig

from zerodyn.analysis import closed_form as cf
from zerodyn.analysis.zero_dynamics import ZeroDynamicsModel
from zerodyn.control.flexible import FlexibleHybridController
from zerodyn.model import ArmModel, ModelError
from zerodyn.params import STIFFNESS_MODELS, Params
from zerodyn.trajectories import paper_force_trajectory, paper_position_trajectory

RTOL = 1e-6
VARIED = ("EI1", "EI2", "I1", "I2", "m1", "m2", "Im2", "N2", "l1", "l2")


def numeric_omega_squared(params):
    """ω² of the two pole pairs from Z2 at t = 0, ascending (λ = −s² per pole)."""
    arm = ArmModel(params)
    ctl = FlexibleHybridController(arm, paper_position_trajectory(), paper_force_trajectory())
    Z2 = ZeroDynamicsModel(ctl).linearize(0.0, np.zeros(4))[1]
    lam = -np.linalg.eigvals(Z2) ** 2
    assert np.max(np.abs(lam.imag)) < 1e-6 * np.max(np.abs(lam.real))
    lam = np.sort(lam.real)
    # the poles come in pairs ±s, so every λ appears twice
    np.testing.assert_allclose(lam[0::2], lam[1::2], rtol=RTOL)
    return lam[0::2]


def random_params(seed, stiffness_model, n):
    """``n`` parameter sets with VARIED drawn within ±50 % of the defaults.

    Sets whose initial tip position is out of reach, or nearly singular
    (|sin θ2| < 0.2), are redrawn.
    """
    rng = np.random.default_rng(seed)
    base = Params(stiffness_model=stiffness_model)
    out = []
    while len(out) < n:
        changes = {k: getattr(base, k) * rng.uniform(0.5, 1.5) for k in VARIED}
        p = base.replace(**changes)
        try:
            x0 = ArmModel(p).x0
        except ModelError:
            continue
        if abs(math.sin(x0[1])) > 0.2:
            out.append(p)
    return out


@pytest.mark.parametrize("stiffness_model", STIFFNESS_MODELS)
def test_defaults_match_linearised_zero_dynamics(stiffness_model):
    p = Params(stiffness_model=stiffness_model)
    np.testing.assert_allclose(cf.zero_dynamics_frequencies(p),
                               np.sqrt(numeric_omega_squared(p)), rtol=RTOL)


@pytest.mark.parametrize("stiffness_model", STIFFNESS_MODELS)
def test_random_parameters_match_linearised_zero_dynamics(stiffness_model):
    params = random_params(20240 + len(stiffness_model), stiffness_model, 6)
    for p in params:
        closed = np.sort(cf.link_mode_omega_squared(p))
        np.testing.assert_allclose(closed, numeric_omega_squared(p), rtol=RTOL,
                                   err_msg=str({k: getattr(p, k) for k in VARIED}))


def test_real_pair_when_rotor_momentum_exceeds_tip_inertia():
    # (N2 − 1) Im2 = 74 × 3e-4 > I1 = 1.73e-2: the link-1 pair leaves the imaginary axis
    p = Params(Im2=3.0e-4)
    assert cf.effective_tip_inertia(p)[0] < 0
    poles = cf.zero_dynamics_poles(p)
    assert poles[0].real > 0 and poles[0].imag == 0
    closed = np.sort(cf.link_mode_omega_squared(p))
    np.testing.assert_allclose(closed, numeric_omega_squared(p), rtol=RTOL)
    with pytest.raises(ValueError, match="not oscillatory"):
        cf.zero_dynamics_frequencies(p)


@pytest.mark.parametrize("stiffness_model", STIFFNESS_MODELS)
def test_independent_of_configuration(stiffness_model):
    # the constrained pencil det[(K − λ M0) elastic rows; J0] evaluated numerically
    # at configurations other than x0. B is singular, so the pencil has infinite
    # eigenvalues, which QZ returns as inf or, on some BLAS kernels, as |λ| of order
    # ‖A‖/(ε‖B‖) (5.6e17 seen); the finite ones are of order ‖A‖/‖B‖ (here 1e2 of it).
    # A value counts as finite below ‖A‖/(√ε ‖B‖), eight orders clear of both.
    p = Params(stiffness_model=stiffness_model)
    arm = ArmModel(p)
    closed = np.sort(cf.link_mode_omega_squared(p))
    rng = np.random.default_rng(3)
    for theta in [(0.0, 0.5), (-2.0, 2.5), *rng.uniform(-3, 3, (4, 2))]:
        q = np.r_[theta, np.zeros(4)]
        M0, J0 = arm.hybrid_terms(q)[0], arm.hybrid_terms(q)[3]
        A = np.vstack([arm.K[2:], J0])
        B = np.vstack([M0[2:], np.zeros((2, 6))])
        with np.errstate(divide="ignore", invalid="ignore"):
            lam = eig(A, B, right=False)
        finite_below = np.linalg.norm(A) / (np.linalg.norm(B) * np.sqrt(np.finfo(float).eps))
        lam = np.sort(lam[np.abs(lam) < finite_below].real)
        assert lam.size == 2
        np.testing.assert_allclose(lam, closed, rtol=1e-9)
        np.testing.assert_allclose(np.sort(cf.link_mode_omega_squared(p, theta)), closed)


def test_singular_configuration_is_refused():
    with pytest.raises(ValueError, match="singular"):
        cf.zero_dynamics_frequencies(Params(), theta=(0.3, 0.0))
    with pytest.raises(ValueError, match="shape"):
        cf.zero_dynamics_frequencies(Params(), theta=(0.3,))


def test_per_link_estimates_relation():
    for p in [Params(), *random_params(5, "decoupled", 3)]:
        est = cf.per_link_estimates(p)
        np.testing.assert_array_equal(est["bending"], est["rotational_spring"])
        w = np.sqrt(cf.link_mode_omega_squared(p))
        # link 2: exactly the tip body on its rotational spring
        assert w[1] == pytest.approx(est["rotational_spring"][1], rel=1e-14)
        # link 1: the same estimate with I1 replaced by I1 − (N2 − 1) Im2
        scale = math.sqrt(p.I1 / (p.I1 - (p.N2 - 1) * p.Im2))
        assert w[0] == pytest.approx(est["bending"][0] * scale, rel=1e-14)
    for p in [Params(stiffness_model="cantilever"), *random_params(6, "cantilever", 3)]:
        est = cf.per_link_estimates(p)
        w_c = np.sqrt(cf.link_mode_omega_squared(p))
        w_d = np.sqrt(cf.link_mode_omega_squared(p.replace(stiffness_model="decoupled")))
        np.testing.assert_allclose(w_c, math.sqrt(2) * w_d, rtol=1e-14)
        assert w_c[1] == pytest.approx(est["rotational_spring"][1] / math.sqrt(2), rel=1e-14)
        assert w_c[1] == pytest.approx(est["bending"][1] * math.sqrt(2), rel=1e-14)


def test_rotor_terms_vanish_for_direct_drive():
    # N2 = 1: the rotor of motor 2 turns with tip body 1 and the per-link estimate is exact
    p = Params(N2=1.0)
    w = np.sqrt(cf.link_mode_omega_squared(p))
    np.testing.assert_allclose(w, cf.per_link_estimates(p)["bending"], rtol=1e-14)
    np.testing.assert_allclose(np.sort(w) ** 2, numeric_omega_squared(p), rtol=RTOL)


def test_symbolic_polynomial_from_model_equals_closed_form():
    derived = cf.characteristic_polynomial(method="model")
    closed = cf.characteristic_polynomial()
    rename = {closed.symbols[n]: derived.symbols[n] for n in closed.symbols}
    rename[closed.theta2] = derived.theta2
    rename[closed.variable] = derived.variable
    assert sp.expand(derived.polynomial - closed.polynomial.xreplace(rename)) == 0
    for f_d, f_c in zip(derived.link_factors, closed.link_factors):
        assert sp.expand(f_d - f_c.xreplace(rename)) == 0
    # p does not involve the parameters the closed form says it does not
    free = {s.name for s in derived.polynomial.free_symbols}
    assert free.isdisjoint({"m1", "m2", "Im1", "N1", "theta1"})


def test_symbolic_roots_equal_numeric_closed_form():
    poly = cf.characteristic_polynomial()
    for stiffness_model in STIFFNESS_MODELS:
        p = Params(stiffness_model=stiffness_model)
        values = {poly.symbols[n]: v for n, v in
                  zip(("l1", "l2", "m1", "m2", "I1", "I2", "Im1", "Im2", "N1", "N2",
                       "Kb1", "Ke1", "Kd1", "Kb2", "Ke2", "Kd2"), p.model_vector())}
        roots = [float(sp.solve(f.subs(values), poly.variable)[0])
                 for f in poly.link_factors]
        np.testing.assert_allclose(roots, cf.link_mode_omega_squared(p), rtol=1e-12)


def test_bad_arguments():
    with pytest.raises(ValueError, match="method"):
        cf.characteristic_polynomial(method="numeric")
    with pytest.raises(TypeError):
        cf.zero_dynamics_frequencies({"I1": 1.0})
