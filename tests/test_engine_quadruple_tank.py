"""The quadruple-tank process (Johansson 2000) in its minimum- and non-minimum-phase
settings: zeros of the linearisation, zero-dynamics poles, the nonlinear internal motion.

K. H. Johansson, "The quadruple-tank process: a multivariable laboratory process with
an adjustable zero", IEEE Trans. Control Systems Technology 8(3), 2000, 456–465:
Table I (areas, outlets, k_c = 0.50 V/cm, g = 981 cm/s²), Table II (the settings P−
and P+: voltages, pump gains k_i, valve ratios γ_i, time constants T_i), eq (1)–(3)
(the model and its transfer matrix). Independent references:

* the zeros in closed form: det G(s) = 0 ⇔ γ1 γ2 (1 + s T3)(1 + s T4) = (1 − γ1)(1 − γ2)
  with T_i = (A_i / a_i) √(2 h_i⁰ / g) (Johansson's Sec. III): minimum phase iff
  1 < γ1 + γ2 < 2;
* Table II's time constants (62, 90, 23, 30) s and (63, 91, 39, 56) s, given to the
  second from levels rounded to 0.1 cm: within 1 s.

Tolerances: the zeros of the engine's linearisation against the closed form to 1e-9
relative (a 2 × 2 pencil with well-separated zeros, ε κ ~ 1e-15; the closed form is a
quadratic's roots); poles of the compiled zero dynamics to the same.
"""

import numpy as np
import pytest
import sympy as sp
from scipy.integrate import solve_ivp
from sets import assert_same_set

from zerodyn import ControlAffineSystem

GRAVITY = 981.0                                       # cm/s²
AREAS = (28.0, 32.0, 28.0, 32.0)                      # A1 … A4, cm²
OUTLETS = (0.071, 0.057, 0.071, 0.057)                # a1 … a4, cm²
KC = 0.50                                             # V/cm
SETTINGS = {
    "P-": dict(k=(3.33, 3.35), gamma=(0.70, 0.60), v=(3.00, 3.00), T=(62, 90, 23, 30)),
    "P+": dict(k=(3.14, 3.29), gamma=(0.43, 0.34), v=(3.15, 3.15), T=(63, 91, 39, 56)),
}


def quadruple_tank(setting):
    s = SETTINGS[setting]
    h = sp.symbols("h1:5", positive=True)
    (k1, k2), (g1, g2) = s["k"], s["gamma"]
    q = [a * sp.sqrt(2 * GRAVITY * hi) for a, hi in zip(OUTLETS, h)]
    A1, A2, A3, A4 = AREAS
    f = [(-q[0] + q[2]) / A1, (-q[1] + q[3]) / A2, -q[2] / A3, -q[3] / A4]
    G = [[g1 * k1 / A1, 0], [0, g2 * k2 / A2], [0, (1 - g2) * k2 / A3],
         [(1 - g1) * k1 / A4, 0]]
    return ControlAffineSystem(f, G, [KC * h[0], KC * h[1]], list(h), inputs=["v1", "v2"],
                               outputs=["y1", "y2"], name=f"quadruple_tank_{setting}")


def equilibrium(setting):
    """Levels (cm) at the setting's voltages: each outflow a_i √(2 g h_i) equals its
    inflow."""
    s = SETTINGS[setting]
    (k1, k2), (g1, g2), (v1, v2) = s["k"], s["gamma"], s["v"]
    q3, q4 = (1 - g2) * k2 * v2, (1 - g1) * k1 * v1
    q = (g1 * k1 * v1 + q3, g2 * k2 * v2 + q4, q3, q4)
    return np.array([(qi / a) ** 2 / (2 * GRAVITY) for qi, a in zip(q, OUTLETS)]), \
        np.array([v1, v2])


def closed_form_zeros(setting, h0):
    g1, g2 = SETTINGS[setting]["gamma"]
    T = [A / a * np.sqrt(2 * h / GRAVITY) for A, a, h in zip(AREAS, OUTLETS, h0)]
    return np.roots([g1 * g2 * T[2] * T[3], g1 * g2 * (T[2] + T[3]),
                     g1 * g2 - (1 - g1) * (1 - g2)]), np.array(T)


@pytest.mark.parametrize("setting", ["P-", "P+"])
def test_zeros_are_the_closed_form_and_the_zero_dynamics_poles(setting):
    sys = quadruple_tank(setting)
    h0, v0 = equilibrium(setting)
    ref, T = closed_form_zeros(setting, h0)
    assert np.all(np.abs(T - SETTINGS[setting]["T"]) <= 1.0)
    res = sys.zeros(h0, input=v0)
    assert res.route == "zero_dynamics" and res.equilibrium_residual <= 1e-15
    assert_same_set(res.zeros, ref, rtol=1e-9)
    zd = sys.zero_dynamics()
    assert zd.eta_symbols == sys.states[2:]                  # η = (h3, h4)
    pt = zd.at(h0[2:], reference=[[KC * h0[0], 0.0], [KC * h0[1], 0.0]])
    np.testing.assert_allclose(pt.state, h0, rtol=1e-13)
    np.testing.assert_allclose(pt.input, v0, rtol=1e-12)
    assert_same_set(pt.poles, res.zeros, rtol=1e-9)
    g1, g2 = SETTINGS[setting]["gamma"]
    assert res.is_minimum_phase == (1 < g1 + g2 < 2)


@pytest.mark.parametrize("setting", ["P-", "P+"])
def test_nonlinear_internal_motion_with_the_levels_held(setting):
    # y held at the equilibrium: the upper tanks follow the nonlinear zero dynamics;
    # from 0.3 cm above, they return (P-) or leave along the zero's direction (P+)
    zd = quadruple_tank(setting).zero_dynamics()
    h0, _ = equilibrium(setting)
    ref = [[KC * h0[0], 0.0], [KC * h0[1], 0.0]]
    sol = solve_ivp(lambda t, e: zd.vector_field(e, reference=ref), (0.0, 400.0),
                    h0[2:] + 0.3, rtol=1e-9, atol=1e-12)
    assert sol.success
    dist = np.linalg.norm(sol.y - h0[2:, None], axis=0)
    if setting == "P-":
        # slowest zero -0.0175 1/s: after 400 s below e^{-7} of the start, with margin
        assert dist[-1] < 0.01 * dist[0]
    else:
        # unstable zero +0.0128 1/s: the linearisation grows the start's component
        # along it by e^{5.1} ≈ 160 in 400 s; nonlinearly tank 3 drains towards empty
        # (measured: 21 times the start's distance, h3 = 0.17 cm)
        assert dist[-1] > 10 * dist[0] and sol.y[0, -1] < 0.5 * h0[2]
