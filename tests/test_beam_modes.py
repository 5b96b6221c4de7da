"""Clamped-with-tip-load modes of an Euler–Bernoulli link (zerodyn.symbolic.beam_modes).

Every frequency is checked against a value computed without the module's frequency
equation (a quoted table, the cantilever's closed-form equation, a Rayleigh–Ritz model
with polynomial shapes, a finite-element model); each tolerance says what bounds it.
"""

import json
import math
import sys
from pathlib import Path

import numpy as np
import pytest
from scipy.optimize import brentq

from zerodyn.errors import ComputationError, InputError, InputTypeError
from zerodyn.symbolic.beam_modes import BeamLink, cantilever_beta_l, clamped_modes

sys.path.insert(0, str(Path(__file__).parent))
from beam_reference_models import element_frequencies, ritz_frequencies  # noqa: E402

REFERENCE = json.loads((Path(__file__).parent / "reference" / "beam.json").read_text())
EPS = np.finfo(float).eps

#: Tip loads of the checks: none, De Luca & Siciliano's link 1 and link 2, an inertia
#: alone, a heavy mass alone (kg, kg m² on the beam rho = 0.2, l = 0.5, EI = 1).
LOADS = [(0.0, 0.0), (1.2, 0.1 + 0.2 * 0.5 ** 3 / 3 + 0.1 * 0.25 + 5e-4), (0.1, 5e-4),
         (0.0, 0.05), (10.0, 0.0)]


def test_cantilever_beta_l_squared_to_the_quoted_digits():
    ref = REFERENCE["cantilever_beta_l_squared"]["values"]
    got = cantilever_beta_l(4) ** 2
    half_unit = np.array([5e-5, 5e-5, 5e-5, 5e-4])
    assert np.all(np.abs(got - ref) <= half_unit), got


def test_cantilever_roots_of_the_closed_form_equation():
    # 1 + cos b cosh b = 0 written as cos b + 1/cosh b = 0 (bounded, well conditioned),
    # solved on its own brackets ((j - 1/2)π ± 0.4): brentq to 1e-15, so the two
    # computations agree to a few eps times b.
    k = 8
    got = cantilever_beta_l(k)
    ref = [brentq(lambda b: math.cos(b) + 1 / math.cosh(b), (j - 0.5) * math.pi - 0.4,
                  (j - 0.5) * math.pi + 0.4, xtol=1e-15) for j in range(1, k + 1)]
    np.testing.assert_allclose(got, ref, rtol=50 * EPS)


def test_frequencies_scale_with_the_beam():
    m = clamped_modes(0.7, 3.0, 250.0, 3)
    np.testing.assert_allclose(m.frequencies_rad_s,
                               cantilever_beta_l(3) ** 2 * math.sqrt(250.0 / (3.0 * 0.7 ** 4)),
                               rtol=50 * EPS)


@pytest.mark.parametrize("m_t, j_t", LOADS)
def test_shapes_are_orthonormal_with_the_tip_load(m_t, j_t):
    # quadrature exact to rounding: the bound is k eps per entry times the largest
    # entry (1 for the mass, ω_max² for the stiffness)
    modes = clamped_modes(0.5, 0.2, 1.0, 6, tip_mass=m_t, tip_inertia=j_t)
    g = modes.integrals
    M = (g.mass_matrix + m_t * np.outer(g.tip_values, g.tip_values)
         + j_t * np.outer(g.tip_slopes, g.tip_slopes))
    np.testing.assert_allclose(M, np.eye(6), atol=1e-13)
    w2 = modes.frequencies_rad_s ** 2
    np.testing.assert_allclose(g.stiffness, np.diag(w2), atol=1e-13 * w2.max())


@pytest.mark.parametrize("m_t, j_t", LOADS)
def test_shapes_solve_the_beam_equation_and_its_boundary_conditions(m_t, j_t):
    l, rho, EI = 0.5, 0.2, 1.0
    modes = clamped_modes(l, rho, EI, 5, tip_mass=m_t, tip_inertia=j_t)
    w2 = modes.frequencies_rad_s ** 2
    x = np.linspace(0, l, 11)
    beta = modes.beta_l / l
    # each term is of size β^n times the coefficients (≤ 1 / √ρl): rounding of the
    # sum of four such terms bounds the residual
    size = lambda n: beta ** n * np.abs(modes.coefficients).sum(1)  # noqa: E731
    residual = EI * modes.shape(x, 4) - rho * w2[:, None] * modes.shape(x)
    assert np.all(np.abs(residual) <= 100 * EPS * EI * size(4)[:, None])
    assert np.all(np.abs(modes.shape([0.0])[:, 0]) <= 100 * EPS * size(0))
    assert np.all(np.abs(modes.shape([0.0], 1)[:, 0]) <= 100 * EPS * size(1))
    # the tip conditions hold to the precision of the root (a few eps in b) times
    # the larger of their two terms
    shear = EI * modes.shape([l], 3)[:, 0] + w2 * m_t * modes.tip_values
    moment = EI * modes.shape([l], 2)[:, 0] - w2 * j_t * modes.tip_slopes
    assert np.all(np.abs(shear) <= 1e-12 * (EI * size(3) + w2 * m_t * size(0)))
    assert np.all(np.abs(moment) <= 1e-12 * (EI * size(2) + w2 * j_t * size(1)))


@pytest.mark.parametrize("m_t, j_t", LOADS)
def test_tip_loaded_frequencies_against_rayleigh_ritz(m_t, j_t):
    # 14 polynomial shapes: the Ritz values are upper bounds that change by < 1e-10
    # from 12 to 16 shapes for these loads; the Ritz eigenproblem's rounding
    # (condition ~1e6 times eps) is below 1e-9.
    exact = clamped_modes(0.5, 0.2, 1.0, 4, tip_mass=m_t, tip_inertia=j_t).frequencies_rad_s
    ritz = ritz_frequencies(0.5, 0.2, 1.0, m_t, j_t, 14)[:4]
    np.testing.assert_allclose(ritz, exact, rtol=1e-9)


@pytest.mark.parametrize("m_t, j_t", LOADS)
def test_tip_loaded_frequencies_against_finite_elements(m_t, j_t):
    # Hermite cubic elements converge from above as h⁴: with 16 and 32 elements the
    # errors of the modes of size above rounding fall by 16 ± 4, and the 32-element
    # value is within its truncation bound (err16/16 ≤ 1e-5) of the exact one;
    # -1e-8 allows the element model's rounding (stiffness condition ~1e8 eps).
    exact = clamped_modes(0.5, 0.2, 1.0, 4, tip_mass=m_t, tip_inertia=j_t).frequencies_rad_s
    e16 = element_frequencies(0.5, 0.2, 1.0, m_t, j_t, 16)[:4] / exact - 1
    e32 = element_frequencies(0.5, 0.2, 1.0, m_t, j_t, 32)[:4] / exact - 1
    assert np.all(e32 >= -1e-8) and np.all(e32 <= 1e-5), e32
    big = e16 > 1e-6
    assert big.any()
    assert np.all((e16[big] / e32[big] > 12) & (e16[big] / e32[big] < 20)), e16 / e32


def test_no_root_is_missed_for_random_loads():
    # 40 loads log-uniform over μ = m_t/(ρl) in [1e-4, 1e6] and ι = J_t/(ρl³) in
    # [1e-5, 1e6]: the first four roots are the first four frequencies of a
    # 40-element model (a missed or spurious root would be off by far more than
    # the elements' truncation, ≤ 1e-5 as above)
    rng = np.random.default_rng(5)
    for _ in range(40):
        mu, iota = 10 ** rng.uniform(-4, 6), 10 ** rng.uniform(-5, 6)
        got = clamped_modes(1.0, 1.0, 1.0, 4, tip_mass=mu, tip_inertia=iota).frequencies_rad_s
        ref = element_frequencies(1.0, 1.0, 1.0, mu, iota, 40)[:4]
        np.testing.assert_allclose(got, ref, rtol=1e-5)


def test_a_heavier_tip_load_lowers_every_frequency():
    light = clamped_modes(0.5, 0.2, 1.0, 4, tip_mass=0.1, tip_inertia=1e-4).frequencies_rad_s
    heavy = clamped_modes(0.5, 0.2, 1.0, 4, tip_mass=0.2, tip_inertia=2e-4).frequencies_rad_s
    assert np.all(heavy < light)


def test_many_modes_stay_accurate():
    # the bounded basis keeps 30 modes (βl ≈ 93) orthonormal to rounding
    g = clamped_modes(1.0, 1.0, 1.0, 30, tip_mass=0.3, tip_inertia=0.01).integrals
    M = (g.mass_matrix + 0.3 * np.outer(g.tip_values, g.tip_values)
         + 0.01 * np.outer(g.tip_slopes, g.tip_slopes))
    np.testing.assert_allclose(M, np.eye(30), atol=1e-12)


@pytest.mark.parametrize("kwargs, cls, field", [
    (dict(l=0.0), InputError, "l"), (dict(l=-1.0), InputError, "l"),
    (dict(rho=0.0), InputError, "rho"), (dict(EI=float("nan")), InputError, "EI"),
    (dict(EI=float("inf")), InputError, "EI"), (dict(modes=0), InputError, "modes"),
    (dict(modes=1.5), InputTypeError, "modes"), (dict(modes=True), InputTypeError, "modes"),
    (dict(l="0.5"), InputTypeError, "l"),
    (dict(tip_mass=-1.0), InputError, "tip_mass"),
    (dict(tip_inertia=float("inf")), InputError, "tip_inertia"),
])
def test_bad_input_names_the_field(kwargs, cls, field):
    args = dict(l=0.5, rho=0.2, EI=1.0, modes=2) | kwargs
    with pytest.raises(cls, match=rf"^{field} = "):
        clamped_modes(args.pop("l"), args.pop("rho"), args.pop("EI"), args.pop("modes"), **args)


@pytest.mark.parametrize("field, value, cls", [
    ("l", 0.0, InputError), ("rho", -0.2, InputError), ("EI", float("nan"), InputError),
    ("modes", 0, InputError), ("modes", 2.0, InputTypeError), ("hub", -0.1, InputError),
    ("m", float("inf"), InputError), ("I", -1e-3, InputError), ("Im", float("nan"), InputError),
    ("N", 0.0, InputError), ("hub", None, InputTypeError),
])
def test_a_bad_link_names_the_field(field, value, cls):
    args = dict(l=0.5, rho=0.2, EI=1.0, modes=2) | {field: value}
    with pytest.raises(cls, match=rf"^{field} = "):
        BeamLink(**args)


def test_a_link_reflects_the_rotor_into_the_hub():
    link = BeamLink(0.5, 0.2, 1.0, 2, hub=0.1, Im=1e-5, N=50)
    assert link.hub_inertia == pytest.approx(0.1 + 2500 * 1e-5, rel=1e-15)
    assert link.mass == pytest.approx(0.1, rel=1e-15)


@pytest.mark.parametrize("load", ["tip_mass", "tip_inertia"])
def test_too_heavy_a_tip_is_refused_with_the_reason(load):
    with pytest.raises(InputError, match=rf"^{load} = .* its first root"):
        clamped_modes(1.0, 1.0, 1.0, 2, **{load: 1e13})


def test_a_very_heavy_tip_keeps_its_lowest_mode():
    # μ = 1e12: the quasi-static first mode ω² = 3EI/(l³(m_t + 33ρl/140)) is at
    # βl ≈ 1.3e-3, inside the scan; the static estimate is exact to O(1/μ)
    modes = clamped_modes(1.0, 1.0, 1.0, 2, tip_mass=1e12)
    static = math.sqrt(3.0 / (1e12 + 33 / 140))
    assert modes.frequencies_rad_s[0] == pytest.approx(static, rel=1e-9)
    assert issubclass(ComputationError, RuntimeError)


def test_a_bad_derivative_order_is_refused():
    with pytest.raises(InputError, match="derivative"):
        clamped_modes(1.0, 1.0, 1.0, 1).shape([0.5], 5)
