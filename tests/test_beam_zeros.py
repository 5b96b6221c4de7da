"""Frequencies, output zeros and α* of beam arms (zerodyn.analysis.beam).

Independent values: the clamped-with-tip-load frequencies (computed by
zerodyn.symbolic.beam_modes and checked there against Ritz and element models), a
finite-element model of the whole straight arm (locked and hinged joints), the exact
frequency equation of a hub-driven beam, :func:`control.zeros` of the linearised
arm, and the closed form of α* with one mode. Sets of zeros are compared by a
matching, never by sort order.
"""

import math
import sys
from pathlib import Path

import control
import numpy as np
import pytest
from scipy.optimize import brentq, linear_sum_assignment

from zerodyn.analysis.beam import (alpha_star_by_modes, critical_alpha, free_frequencies_rad_s,
                                   frequencies, linear_system, natural_frequencies_rad_s,
                                   output_alpha, output_matrix, output_zeros)
from zerodyn.errors import InputError, InputTypeError
from zerodyn.symbolic.beam import BeamArm
from zerodyn.symbolic.beam_modes import BeamLink, clamped_modes

sys.path.insert(0, str(Path(__file__).parent))
from beam_reference_models import (beam_equation_alpha_star, beam_equation_tip_zeros,  # noqa: E402
                                   chain_frequencies)

EPS = np.finfo(float).eps


def uniform_beam(modes, hub=0.1, m=0.0, I=0.0):  # noqa: E741
    return BeamArm.from_links([BeamLink(0.5, 0.2, 1.0, modes, hub=hub, m=m, I=I)])


def deluca_siciliano(modes=2):
    return [BeamLink(0.5, 0.2, 1.0, modes, hub=0.1, m=1.0),
            BeamLink(0.5, 0.2, 1.0, modes, hub=0.1, m=0.1, I=5e-4)]


def assert_same_set(a, b, rtol):
    """Every element of a has a partner in b (one each) within rtol of its size."""
    a, b = np.asarray(a, complex), np.asarray(b, complex)
    assert a.shape == b.shape, (a, b)
    cost = np.abs(a[:, None] - b[None, :])
    i, j = linear_sum_assignment(cost)
    scale = np.maximum(np.abs(a[i]), np.abs(b[j]))
    assert np.all(cost[i, j] <= rtol * scale), (a, b)


def test_single_link_locked_frequencies_are_the_clamped_ones():
    arm = uniform_beam(4)
    # exact shapes: the locked-joint problem is the clamped one, its modal matrices
    # are I and diag ω² to 1e-13 (quadrature rounding), so 1e-12 relative
    np.testing.assert_allclose(natural_frequencies_rad_s(arm),
                               arm.link_mode_frequencies_rad_s[0], rtol=1e-12)


def test_uniform_beam_locked_frequencies_are_the_quoted_cantilever_ones():
    # the hub clamped (joint locked), no tip load: ω = (βl)² √(EI/(ρl⁴)) with the
    # quoted (βl)², to half a unit of their last digit
    import json
    ref = json.loads((Path(__file__).parent / "reference" / "beam.json").read_text())
    got = natural_frequencies_rad_s(uniform_beam(4)) / math.sqrt(1.0 / (0.2 * 0.5 ** 4))
    want = ref["cantilever_beta_l_squared"]["values"]
    assert np.all(np.abs(got - want) <= [5e-5, 5e-5, 5e-5, 5e-4]), got


def test_any_shapes_can_be_assumed():
    # the cantilever's own shapes on a link with a tip mass: a valid assumed-mode
    # model whose locked frequencies are Ritz upper bounds of the tip-loaded ones
    link = BeamLink(0.5, 0.2, 1.0, 3, hub=0.1, m=0.05)
    ritz = natural_frequencies_rad_s(BeamArm.from_modes([link], [clamped_modes(0.5, 0.2, 1.0, 3)]))
    exact = BeamArm.from_links([link]).link_mode_frequencies_rad_s[0]
    assert np.all(ritz >= exact * (1 - 1e-12)) and np.all(ritz[:1] < exact[:1] * 1.05)


@pytest.fixture(scope="module")
def ds_arms():
    return {k: BeamArm.from_links(deluca_siciliano(k)) for k in (2, 3)}


@pytest.mark.parametrize("hinged", [False, True])
def test_two_link_frequencies_converge_from_above_to_a_finite_element_arm(ds_arms, hinged):
    # The linearised assumed-mode arm is a Ritz model of the straight continuous arm
    # (link-1 modes carried rigidly by link 2): its frequencies are upper bounds that
    # fall toward the exact ones as modes are added. 32 Hermite elements per link
    # are within 1e-7 of the exact values for these modes (the 16 → 32 change is
    # ≤ 5e-7 and the error falls as h⁴), so 1e-6 bounds the reference's error.
    fe = chain_frequencies(deluca_siciliano(), 32, hinged=hinged)[:4]
    freq = free_frequencies_rad_s if hinged else natural_frequencies_rad_s
    err2 = freq(ds_arms[2])[:4] / fe - 1
    err3 = freq(ds_arms[3])[:4] / fe - 1
    assert np.all(err2 >= -1e-6) and np.all(err3 >= -1e-6), (err2, err3)
    assert np.all(err3 <= err2 + 1e-6), (err2, err3)
    assert np.all(err3 <= 2e-3), err3


def hub_beam_free_frequencies(l, rho, EI, hub, count):
    """Exact elastic frequencies of a uniform beam on a free hub of inertia ``hub``
    (u(0) = 0, EI u''(0) = −ω² hub u'(0), free end), from its own frequency equation
    in the sin, cos, sinh, cosh basis (βl ≤ 15 here, so cosh βl ≤ 2e6 and the 4×4
    determinant keeps ~10 digits)."""
    def det(b):
        beta = b / l
        s, c, sh, ch = math.sin(b), math.cos(b), math.sinh(b), math.cosh(b)
        k = hub * beta ** 3 / rho          # ω² hub u'(0) / (EI β²) in units of β
        A = np.array([[0, 1, 0, 1],
                      [k, -1, k, 1],      # u''(0)/β² + k u'(0)/β = 0
                      [-s, -c, sh, ch],   # u''(l) = 0
                      [-c, s, ch, sh]])   # u'''(l) = 0
        return np.linalg.det(A) / ch ** 2
    grid = np.linspace(0.5, (count + 1.5) * math.pi, 4000)
    vals = [det(b) for b in grid]
    roots = [brentq(det, a, b, xtol=1e-14) for a, b, fa, fb
             in zip(grid[:-1], grid[1:], vals[:-1], vals[1:]) if fa * fb < 0]
    return np.array(roots[:count]) ** 2 * math.sqrt(EI / (rho * l ** 4))


@pytest.mark.parametrize("hub", [0.1, 0.005])
def test_free_frequencies_converge_from_above_to_the_hub_beam(hub):
    # Ritz upper bounds of the exact hub-beam frequencies, decreasing with k
    exact = hub_beam_free_frequencies(0.5, 0.2, 1.0, hub, 4)
    prev = None
    for k in (1, 2, 3, 4):
        free = free_frequencies_rad_s(uniform_beam(k, hub=hub))
        assert np.all(free >= exact[:k] * (1 - 1e-10)), (k, free, exact)
        if prev is not None:
            assert np.all(free[:k - 1] <= prev * (1 + 1e-12))
        prev = free
    # with 4 modes the lowest elastic frequency is within 1e-4 of the exact one
    assert prev[0] / exact[0] - 1 <= 1e-4


@pytest.mark.parametrize("hub", [0.0, 0.01, 0.1, 10.0])
@pytest.mark.parametrize("load", [(0.0, 0.0), (0.05, 1e-4)])
def test_joint_output_zeros_are_the_clamped_frequencies(hub, load):
    # control.zeros of the 2N-state linearisation against ±jω_clamped: zeros of a
    # well-separated set are accurate to about their condition (≤ 1e4 here) times
    # eps, so 1e-9 relative
    arm = uniform_beam(4, hub=hub, m=load[0], I=load[1])
    w = arm.link_mode_frequencies_rad_s[0]
    want = np.concatenate([1j * w, -1j * w])
    assert_same_set(control.zeros(linear_system(arm, "joint")), want, 1e-9)
    assert_same_set(output_zeros(arm, "joint"), want, 1e-9)


@pytest.mark.parametrize("output", ["tip", "alpha=0.5", "alpha=-1"])
def test_zeros_do_not_depend_on_the_hub(output):
    # τ acts on the joint row only: with y ≡ 0 that row only fixes τ, so the hub
    # inertia (and N² Im) cannot move a zero; equal as sets to the zeros' accuracy
    a, b = uniform_beam(3, hub=0.0), uniform_beam(3, hub=10.0)
    assert_same_set(control.zeros(linear_system(a, output)),
                    control.zeros(linear_system(b, output)), 1e-8)


@pytest.mark.parametrize("k", [1, 2, 3, 4])
def test_tip_output_has_a_real_zero_pair(k):
    arm = uniform_beam(k)
    z = control.zeros(linear_system(arm, "tip"))
    real = z[np.abs(z.imag) <= 1e-9 * np.abs(z)]
    assert np.any(real.real > 0) and np.any(real.real < 0), z
    assert_same_set(output_zeros(arm, "tip"), z, 1e-9)


def test_tip_output_real_zero_converges_to_the_beam_equations():
    # the beam equation's tip output has only real zero pairs (the lowest at
    # ±100.056 rad/s here); the lowest real zero of the assumed-mode arm approaches
    # it: at 4 modes its error is below the 3 → 4 change (the truncation still
    # being made) and below 1e-3 relative
    exact = beam_equation_tip_zeros(0.5, 0.2, 1.0, 1)[0]

    def lowest_real(k):
        z = output_zeros(uniform_beam(k), "tip")
        return np.min(z.real[(z.real > 0) & (np.abs(z.imag) <= 1e-9 * np.abs(z))])

    z3, z4 = lowest_real(3), lowest_real(4)
    assert abs(z4 - exact) <= min(abs(z4 - z3), 1e-3 * exact), (z3, z4, exact)


@pytest.mark.parametrize("k", [1, 2, 3, 4])
def test_reflected_tip_and_beyond_are_minimum_phase(k):
    # α = −1 (Wang & Vidyasagar's reflected tip) and further: every zero on the
    # imaginary axis (control.zeros, to 1e-7 of its size as above)
    arm = uniform_beam(k)
    for alpha in (-1.0, -5.0, -50.0):
        z = control.zeros(linear_system(arm, alpha))
        assert len(z) == 2 * k
        assert np.all(np.abs(z.real) <= 1e-7 * np.abs(z)), (alpha, z)


def test_one_mode_alpha_star_has_a_closed_form():
    # one mode: y = θ + α φ(l) δ / l has the zero s² = −ω²/(1 − α φ(l) M_θδ / l),
    # with M_θδ = ∫ρxφ + m l φ(l) + I φ'(l) (mass-normalised shape); it passes
    # through infinity at α* = l / (φ(l) M_θδ). Bisection stops at 1e-12 relative.
    for m, I in [(0.0, 0.0), (0.05, 1e-4)]:  # noqa: E741
        arm = uniform_beam(1, m=m, I=I)
        sh = arm.link_modes[0]
        g = sh.integrals
        m_td = g.w[0] + m * 0.5 * g.tip_values[0] + I * g.tip_slopes[0]
        want = 0.5 / (g.tip_values[0] * m_td)
        got = critical_alpha(arm)
        assert got.alpha_star == pytest.approx(want, rel=1e-9)
        assert got.mechanism == "infinity"
        assert got.alpha_infinity == pytest.approx(want, rel=1e-9)


@pytest.mark.parametrize("k", [2, 3, 4])
def test_alpha_star_separates_minimum_from_non_minimum_phase(k):
    # checked with control.zeros, not with the pencil that found α*: below α* every
    # zero is on the imaginary axis (to 1e-7 of its size: near a collision two zeros
    # are close and each is accurate to ~√eps relative), above it one is not
    arm = uniform_beam(k)
    a = critical_alpha(arm)
    below = control.zeros(linear_system(arm, a.alpha_star * (1 - 1e-3)))
    above = control.zeros(linear_system(arm, a.alpha_star * (1 + 1e-3)))
    assert np.all(np.abs(below.real) <= 1e-7 * np.abs(below)), below
    assert np.any(above.real > 1e-4 * np.abs(above)), above
    assert a.mechanism in ("infinity", "collision", "origin")


@pytest.mark.parametrize("payload", [0.0, 0.05, 0.5])
def test_alpha_star_converges_to_the_beam_equations(payload):
    # The beam equation's own α* (the double root of its output-constrained frequency
    # equation, no modes at all) against the assumed-mode α* with 3 and 4 modes: the
    # error at 4 modes is below the last change (3 → 4 modes, the truncation still
    # being made) and below 1e-4; the zeros collide at the beam equation's frequency
    # to the same order.
    exact, omega = beam_equation_alpha_star(0.5, 0.2, 1.0, payload)
    a3, a4 = (critical_alpha(uniform_beam(k, m=payload)) for k in (3, 4))
    assert abs(a4.alpha_star - exact) <= min(abs(a4.alpha_star - a3.alpha_star), 1e-4)
    assert a4.mechanism == "collision"
    assert np.abs(a4.zeros_above.imag).max() == pytest.approx(omega, rel=1e-3)


def test_alpha_star_table_of_the_uniform_beam():
    table = alpha_star_by_modes([BeamLink(0.5, 0.2, 1.0, 1, hub=0.1)], 4)
    assert [t.modes for t in table] == [(1,), (2,), (3,), (4,)]
    stars = np.array([t.alpha_star for t in table])
    assert np.all((stars > 0) & (stars < 1))        # the tip (α = 1) is never minimum phase


def test_output_choices():
    assert output_alpha("joint") == 0.0 and output_alpha("tip") == 1.0
    assert output_alpha("alpha=-1") == -1.0 and output_alpha("alpha=0.25") == 0.25
    assert output_alpha(0.5) == 0.5
    for bad in ("alpha=", "Tip", "alpha=1e400", "alpha=nan", "beta=1"):
        with pytest.raises(InputError, match="output"):
            output_alpha(bad)
    for bad in (None, True, [1.0]):
        with pytest.raises(InputTypeError, match="output"):
            output_alpha(bad)


def test_output_matrix_redefines_one_link(ds_arms):
    arm = ds_arms[2]
    C = output_matrix(arm, "tip", link=2)
    assert np.all(C[0, 2:] == 0) and np.all(C[:, :2] == np.eye(2))
    np.testing.assert_allclose(C[1, 4:], arm.link_modes[1].tip_values / 0.5, rtol=1e-15)
    with pytest.raises(InputError, match="link"):
        output_matrix(arm, "tip", link=3)


def test_two_link_joint_zeros_are_the_locked_frequencies(ds_arms):
    # the joint outputs of any arm have as zeros ±j × the locked-joint frequencies
    arm = ds_arms[2]
    w = natural_frequencies_rad_s(arm)
    assert_same_set(control.zeros(linear_system(arm, "joint")),
                    np.concatenate([1j * w, -1j * w]), 1e-9)


def test_pose_is_checked(ds_arms):
    with pytest.raises(InputError, match="theta"):
        natural_frequencies_rad_s(ds_arms[2], theta=[0.0])
    bent = natural_frequencies_rad_s(ds_arms[2], theta=[0.3, 1.2])
    assert not np.allclose(bent, natural_frequencies_rad_s(ds_arms[2]))


def test_linear_system_names():
    sys_ = linear_system(uniform_beam(2), "alpha=0.5")
    assert sys_.input_labels == ["tau1"] and sys_.output_labels == ["y1"]
    assert sys_.state_labels[:3] == ["theta1", "delta1_1", "delta1_2"]


@pytest.mark.parametrize("kwargs, field", [(dict(alpha_max=0.0), "alpha_max"),
                                           (dict(alpha_max=float("inf")), "alpha_max"),
                                           (dict(grid=1), "grid"), (dict(link=2), "link")])
def test_critical_alpha_refuses_bad_options(kwargs, field):
    with pytest.raises(InputError, match=rf"^{field} = "):
        critical_alpha(uniform_beam(1), **kwargs)


def test_frequency_summary_is_plain_data(ds_arms):
    import json
    out = frequencies(ds_arms[2], theta=[0.0, 0.5])
    data = json.loads(json.dumps(out.to_dict()))
    assert data["theta"] == [0.0, 0.5]
    assert len(data["link_mode_frequencies_rad_s"]) == 2
    np.testing.assert_array_equal(data["natural_frequencies_rad_s"],
                                  natural_frequencies_rad_s(ds_arms[2], theta=[0.0, 0.5]))
    np.testing.assert_array_equal(data["free_frequencies_rad_s"],
                                  free_frequencies_rad_s(ds_arms[2], theta=[0.0, 0.5]))
