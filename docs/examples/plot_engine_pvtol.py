"""
Engine: the PVTOL aircraft
==========================

The planar vertical take-off and landing aircraft of Hauser, Sastry and Meyer
("Nonlinear control design for slightly non-minimum phase systems", Automatica 28(4),
1992), in their normalised units:

.. math::

    \\ddot x = -\\sin\\theta\\,u_1 + \\varepsilon\\cos\\theta\\,u_2,\\quad
    \\ddot y = \\cos\\theta\\,u_1 + \\varepsilon\\sin\\theta\\,u_2 - 1,\\quad
    \\ddot\\theta = u_2 .

With outputs x and y the relative degree is (2, 2) with det A = −ε, and the zero
dynamics is the ε-coupled pendulum :math:`\\varepsilon\\ddot\\theta = \\sin\\theta`:
poles :math:`\\pm 1/\\sqrt\\varepsilon` at hover, a saddle for ε > 0 (non-minimum
phase), a centre for ε < 0. At ε = 0 the decoupling matrix loses rank everywhere.
"""

# %%
# Relative degree and the zero dynamics
# -------------------------------------
import matplotlib.pyplot as plt
import numpy as np
import sympy as sp

from zerodyn import MechanicalSystem

x, y, th = sp.symbols("x y theta")
eps = sp.Symbol("epsilon")
B = sp.Matrix([[-sp.sin(th), eps * sp.cos(th)], [sp.cos(th), eps * sp.sin(th)], [0, 1]])
pvtol = MechanicalSystem(sp.eye(3), sp.Matrix([0, 1, 0]), B, [x, y, th], [x, y],
                         params={"epsilon": 0.1}, name="pvtol")
print(pvtol.relative_degree(np.zeros(6)))
zd = pvtol.zero_dynamics()
print("eta' =", list(zd.rhs_eta))
print("hover poles:", zd.poles(), " formula ±1/sqrt(0.1) =", 1 / np.sqrt(0.1))
print(pvtol.relative_degree(np.zeros(6), params={"epsilon": 0.0}))

# %%
# The poles against ε
# -------------------
# Each ε is a parameter value at evaluation time; nothing is derived or compiled
# again. The margin σ_min(A) = :math:`|\varepsilon|` shrinks to zero as the coupling vanishes.
values = np.r_[-np.logspace(0, -3, 40), np.logspace(-3, 0, 40)]
poles = np.array([zd.poles(params={"epsilon": e}) for e in values])
margin = [pvtol.relative_degree(np.zeros(6), params={"epsilon": e}).margin
          for e in values[::8]]
fig, (ax1, ax2) = plt.subplots(1, 2, figsize=(10, 4))
for sign, mask in ((1, values > 0), (-1, values < 0)):
    part = poles.real if sign > 0 else poles.imag
    ax1.loglog(np.abs(values[mask]), np.abs(part[mask, -1]), "o" if sign > 0 else "s",
               ms=3 if sign > 0 else 6, mfc=None if sign > 0 else "none",
               label="engine, ε > 0 (real)" if sign > 0 else "engine, ε < 0 (imaginary)")
ax1.loglog(np.abs(values), 1 / np.sqrt(np.abs(values)), "k-", lw=0.8,
           label="1/√|ε| (HSM 1992)")
ax1.set_xlabel("|ε|")
ax1.set_ylabel("|pole| [1/s]")
ax1.legend(fontsize=8)
ax2.loglog(np.abs(values[::8]), margin, "s", label="σ_min(A) from the engine")
ax2.loglog(np.abs(values), np.abs(values), "k-", lw=0.8, label="|ε|")
ax2.set_xlabel("|ε|")
ax2.legend(fontsize=8)
for ax in (ax1, ax2):
    ax.grid(True, which="both", alpha=0.3)
