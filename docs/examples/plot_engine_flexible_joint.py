"""
Engine: Spong's flexible-joint robot
====================================

A link driven through an elastic joint (Spong 1987; Spong, Hutchinson and
Vidyasagar, *Robot Modeling and Control*, 2006, Sec. 12.3):

.. math::

    I\\ddot q_1 + MgL\\sin q_1 + k(q_1 - q_2) = 0,\\qquad
    J\\ddot q_2 - k(q_1 - q_2) = u .

With the link angle q1 as output the input appears only in the fourth derivative,
:math:`y^{(4)} = \\dots + \\frac{k}{IJ}u`: the relative degree is 4, the order of the
system, so there is **no zero dynamics** — the link angle is a flat output, and the
whole state and the input follow from y and its derivatives.
"""

# %%
# Relative degree and margin
# --------------------------
# The margin is the decoupling "matrix" L_G L_f³ h = k/(I J); the table lists the
# three Lie derivatives that vanish identically before it.
import matplotlib.pyplot as plt
import numpy as np
import sympy as sp

from zerodyn import MechanicalSystem, zero_dynamics_along

q1, q2 = sp.symbols("q1 q2")
I, J, k, MgL = sp.symbols("I J k MgL", positive=True)
values = {"I": 0.03, "J": 0.004, "k": 31.0, "MgL": 0.8}
robot = MechanicalSystem(sp.diag(I, J),
                         sp.Matrix([MgL * sp.sin(q1) + k * (q1 - q2), -k * (q1 - q2)]),
                         sp.Matrix([0, 1]), [q1, q2], [q1], params=values,
                         name="flexible_joint")
rd = robot.relative_degree([0.3, -0.2, 1.0, 0.5])
print(rd)
print("k/(I J) =", values["k"] / (values["I"] * values["J"]))
print(rd.to_pandas())

# %%
# The state and the input from the output trajectory
# ---------------------------------------------------
# With no internal dynamics, :func:`~zerodyn.analysis.along.zero_dynamics_along`
# reconstructs the state x* = Φ⁻¹(y_d, ẏ_d, ÿ_d, y⃛_d) and the exact tracking input
# u* along a rest-to-rest swing of the link (a quintic-like profile with its four
# derivatives). The motor angle q2 leads the link by the spring's twist.
zd = robot.zero_dynamics()
T_end = 1.0


def swing(t):
    s = t / T_end
    c = np.array([0, 0, 0, 0, 35, -84, 70, -20])          # 7th order, smooth to y''''
    poly = np.polynomial.Polynomial(c)
    return [[0.8 * poly.deriv(j)(s) / T_end ** j for j in range(5)]]


times = np.linspace(0.0, T_end, 201)
res = zero_dynamics_along(zd, swing, times)
fig, (ax1, ax2) = plt.subplots(2, 1, figsize=(7, 5), sharex=True)
ax1.plot(times, res.states[:, 0], label="link q1 = y_d")
ax1.plot(times, res.states[:, 1], "--", label="motor q2*")
ax1.set_ylabel("angle [rad]")
ax1.legend()
ax2.plot(times, res.inputs[:, 0], color="tab:red")
ax2.set_ylabel("u* [N m]")
ax2.set_xlabel("time [s]")
for ax in (ax1, ax2):
    ax.grid(True, alpha=0.3)
print("zero-dynamics poles:", res.poles.shape[1], "(none)")
