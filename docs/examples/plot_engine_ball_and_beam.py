"""
Engine: the ball and beam
=========================

A ball rolls on a beam whose angle x3 is driven (angular acceleration u); with the
ball position x1 as output (Hauser, Sastry and Kokotović, "Nonlinear control via
approximate input-output linearization: the ball and beam example", IEEE TAC 37(3),
1992):

.. math::

    \\dot x = \\begin{pmatrix} x_2 \\\\ B(x_1x_4^2 - G\\sin x_3) \\\\ x_4 \\\\ 0
    \\end{pmatrix} + \\begin{pmatrix} 0 \\\\ 0 \\\\ 0 \\\\ 1 \\end{pmatrix} u,
    \\qquad y = x_1 .

Here :math:`L_G L_f^2 h = 2Bx_1x_4`: it is not identically zero, but it vanishes on
the set x1 x4 = 0 — through the equilibrium. The relative degree is **not defined**
there, and the engine says so (see :doc:`/engine/relative_degree`).
"""

# %%
# What the engine says
# --------------------
import matplotlib.pyplot as plt
import numpy as np
import sympy as sp

from zerodyn import ControlAffineSystem

x1, x2, x3, x4 = sp.symbols("x1:5")
B, G = sp.symbols("B G", positive=True)
bb = ControlAffineSystem([x2, B * (x1 * x4 ** 2 - G * sp.sin(x3)), x4, 0],
                         [[0], [0], [0], [1]], [x1], [x1, x2, x3, x4],
                         params={"B": 0.7143, "G": 9.81}, name="ball_beam")
at_rest = bb.relative_degree([0, 0, 0, 0])
print(at_rest.cause)
print(at_rest.message)
print(at_rest.to_pandas())
print(bb.relative_degree([0.5, 0, 0, 0.2]))

# %%
# The margin over the (x1, x4) plane
# ----------------------------------
# The margin σ_min = :math:`|2Bx_1x_4|` is zero on both axes: every state where the ball is
# at the centre or the beam does not turn. Exact input–output linearisation needs u
# of the order of 1/margin near them. Dashed: the closed form :math:`|2Bx_1x_4|` = 0.2, 0.6,
# 1.0.
grid = np.linspace(-1, 1, 13)
margin = np.array([[bb.relative_degree([a, 0, 0, b]).margin for a in grid] for b in grid])
fig, ax = plt.subplots(figsize=(6.5, 4.8), layout="constrained")
cs = ax.contourf(grid, grid, margin, levels=12, cmap="viridis")
ax.contour(grid, grid, np.abs(2 * 0.7143 * np.outer(grid, grid)), levels=[0.2, 0.6, 1.0],
           colors="w", linewidths=0.8, linestyles="--")
fig.colorbar(cs, ax=ax, label="σ_min of the decoupling row")
ax.set_xlabel("ball position x1 [m]")
ax.set_ylabel("beam rate x4 [rad/s]")
ax.set_title("relative degree 3 off the axes, undefined on them", fontsize=9)
