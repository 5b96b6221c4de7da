"""
Closed-form zero-dynamics poles
===============================

At rest and with no contact force, the four zero-dynamics poles of the paper's
controller are two imaginary pairs :math:`\\pm i\\omega_1, \\pm i\\omega_2`, one per
link, with

.. math::

    \\omega_i^2 = \\frac{k_i}{I_i^*},\\qquad
    k_i = \\frac{l_i (K_{ib}K_{id} - K_{ie}^2)}{K_{ib} l_i + K_{ie}},\\qquad
    I_1^* = I_1 - (N_2 - 1) I_{m2},\\quad I_2^* = I_2

(see :doc:`/theory/closed_form`). This example evaluates them for both readings of
eq (4), shows which one Fig. 6 implies, and follows the link-1 pair as the geared
rotor of motor 2 grows.
"""

# %%
# Both stiffness readings
# -----------------------
# The decoupled reading (the default) gives the ≈160 and ≈200 rad/s of Fig. 6; the
# cantilever reading gives both pairs :math:`\sqrt 2` higher. The link-2 pair does
# not involve the assumed motor data at all, so it alone decides between the two.
import matplotlib.pyplot as plt
import numpy as np

from zerodyn.analysis.closed_form import (characteristic_polynomial,
                                          effective_rotational_stiffness,
                                          effective_tip_inertia, per_link_estimates,
                                          zero_dynamics_frequencies, zero_dynamics_poles)
from zerodyn.params import Params

for model in ("decoupled", "cantilever"):
    p = Params(stiffness_model=model)
    w = zero_dynamics_frequencies(p)
    k = effective_rotational_stiffness(p)
    print(f"{model:10s}: omega = {w[0]:.3f}, {w[1]:.3f} rad/s   "
          f"k = {k[0]:.1f}, {k[1]:.1f} N m/rad")
print("per-link estimates:", {key: v.round(2).tolist()
                              for key, v in per_link_estimates(Params()).items()})
print("I* =", effective_tip_inertia(Params()), "kg m^2")

# %%
# The characteristic polynomial
# -----------------------------
# :func:`~zerodyn.analysis.closed_form.characteristic_polynomial` returns
# :math:`p(\lambda) = \sin\theta_2\, P_1(\lambda) P_2(\lambda)`, :math:`\lambda =
# \omega^2`, as a sympy expression (``method="model"`` derives it from the symbolic
# model instead, in about a second; a test checks that both agree).
cp = characteristic_polynomial()
for factor in cp.link_factors:
    print(factor)

# %%
# The rotor of motor 2 in the link-1 mode
# ---------------------------------------
# In the link-1 mode link 2 keeps still, so the rotor of motor 2 turns
# :math:`N_2 - 1` times faster than tip body 1, the other way: its momentum
# subtracts from :math:`I_1`. As :math:`(N_2 - 1) I_{m2}` approaches :math:`I_1` the
# link-1 pair runs off to infinity and comes back as a real pair — an unstable
# (non-minimum-phase) zero dynamics.
rotor = np.linspace(0.0, 2.5e-2, 400)          # (N2 - 1) Im2, kg m^2
base = Params()
imag_parts, real_parts = [], []
for value in rotor:
    p = base.replace(Im2=max(value, 1e-12) / (base.N2 - 1.0))
    if abs(effective_tip_inertia(p)[0]) < 1e-9:
        imag_parts.append(np.nan)
        real_parts.append(np.nan)
        continue
    s = zero_dynamics_poles(p)[0]          # +s1 of the link-1 pair
    imag_parts.append(abs(s.imag))
    real_parts.append(abs(s.real))

fig, ax = plt.subplots(figsize=(7, 4), layout="constrained")
ax.plot(rotor * 1e3, imag_parts, label="link-1 pair, |Im s| (oscillatory)")
ax.plot(rotor * 1e3, real_parts, label="link-1 pair, |Re s| (real pair: unstable)")
ax.axhline(zero_dynamics_frequencies(base)[0], color="C2", ls="--",
           label="link-2 pair (independent of the motors)")
ax.axvline((base.N2 - 1) * base.Im2 * 1e3, color="k", lw=0.8, ls=":",
           label=f"assumed motor data, (N2 − 1) Im2 = {(base.N2 - 1) * base.Im2:.2g} kg m²")
ax.axvline(base.I1 * 1e3, color="C3", lw=0.8, label="(N2 − 1) Im2 = I1")
ax.set_xlabel("(N2 − 1) Im2 [10⁻³ kg m²]")
ax.set_ylabel("rad/s  or  1/s")
ax.set_ylim(0, 800)
ax.grid(True, alpha=0.3)
ax.legend(fontsize=8)
ax.set_title("Zero-dynamics pole pairs at rest, decoupled stiffness")
plt.show()
