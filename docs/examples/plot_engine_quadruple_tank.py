"""
Engine: the quadruple-tank process
==================================

Johansson's laboratory process (IEEE TCST 8(3), 2000): two pumps fill four tanks
through two valves; the valve ratios γ1, γ2 send a share of each pump's flow to a
lower tank and the rest to the upper tank on the other side. The outputs are the
lower levels, measured as y = k_c h1, k_c h2. The multivariable zero moves with
γ1 + γ2: the linearised plant is minimum phase for 1 < γ1 + γ2 < 2 (setting P−)
and non-minimum phase for 0 < γ1 + γ2 < 1 (setting P+). With the lower levels
held, the upper tanks follow the zero dynamics, whose poles at the equilibrium are
those zeros:

.. math::

    \\gamma_1\\gamma_2 (1 + sT_3)(1 + sT_4) = (1 - \\gamma_1)(1 - \\gamma_2),
    \\qquad T_i = \\frac{A_i}{a_i}\\sqrt{\\frac{2h_i^0}{g}}.

The parameters are Johansson's Tables I and II.
"""

# %%
# The nonlinear model and its two settings
# ----------------------------------------
import matplotlib.pyplot as plt
import numpy as np
import sympy as sp
from scipy.integrate import solve_ivp

from zerodyn import ControlAffineSystem

g = 981.0                                                  # cm/s²
areas, outlets, kc = (28.0, 32.0, 28.0, 32.0), (0.071, 0.057, 0.071, 0.057), 0.50
settings = {"P-": dict(k=(3.33, 3.35), gamma=(0.70, 0.60), v=(3.00, 3.00)),
            "P+": dict(k=(3.14, 3.29), gamma=(0.43, 0.34), v=(3.15, 3.15))}


def tank(k, gamma):
    h = sp.symbols("h1:5", positive=True)
    q = [a * sp.sqrt(2 * g * hi) for a, hi in zip(outlets, h)]
    (k1, k2), (g1, g2) = k, gamma
    A1, A2, A3, A4 = areas
    f = [(q[2] - q[0]) / A1, (q[3] - q[1]) / A2, -q[2] / A3, -q[3] / A4]
    G = [[g1 * k1 / A1, 0], [0, g2 * k2 / A2], [0, (1 - g2) * k2 / A3],
         [(1 - g1) * k1 / A4, 0]]
    return ControlAffineSystem(f, G, [kc * h[0], kc * h[1]], list(h),
                               inputs=["v1", "v2"], outputs=["y1", "y2"])


def levels(k, gamma, v):
    """The equilibrium: each outflow a_i sqrt(2 g h_i) equals its inflow."""
    (k1, k2), (g1, g2), (v1, v2) = k, gamma, v
    q3, q4 = (1 - g2) * k2 * v2, (1 - g1) * k1 * v1
    q = (g1 * k1 * v1 + q3, g2 * k2 * v2 + q4, q3, q4)
    return np.array([(qi / a) ** 2 / (2 * g) for qi, a in zip(q, outlets)])


results = {}
for name, s in settings.items():
    system = tank(s["k"], s["gamma"])
    h0 = levels(s["k"], s["gamma"], s["v"])
    zeros = system.zeros(h0, input=s["v"])
    zd = system.zero_dynamics()
    ref = [[kc * h0[0], 0.0], [kc * h0[1], 0.0]]
    results[name] = (system, zd, h0, ref, zeros)
    print(f"{name}: gamma1 + gamma2 = {sum(s['gamma']):.2f}, h0 = {np.round(h0, 2)} cm")
    print("   ", zeros)
    print("    zero-dynamics poles:", zd.poles(h0[2:], reference=ref))

# %%
# With the lower levels held, the upper tanks
# -------------------------------------------
# Start the upper tanks 0.3 cm above their equilibrium and hold y at its equilibrium
# value: the internal motion is the nonlinear zero dynamics. In P− it returns with the
# slow zero's time constant; in P+ the unstable zero drains tank 3.
fig, axes = plt.subplots(1, 2, figsize=(9, 3.4), sharey=True)
for ax, (name, (system, zd, h0, ref, zeros)) in zip(axes, results.items()):
    sol = solve_ivp(lambda t, e: zd.vector_field(e, reference=ref), (0, 400),
                    h0[2:] + 0.3, rtol=1e-9, atol=1e-12, dense_output=True)
    t = np.linspace(0, 400, 400)
    for i, label in enumerate(("h3", "h4")):
        ax.plot(t, sol.sol(t)[i], label=label)
        ax.axhline(h0[2 + i], color=f"C{i}", lw=0.6, ls=":")
    phase = "minimum phase" if zeros.is_minimum_phase else "non-minimum phase"
    ax.set(title=f"{name} ({phase})", xlabel="t [s]")
    ax.legend()
axes[0].set_ylabel("level [cm]")
fig.tight_layout()
