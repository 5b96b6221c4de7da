"""
Engine: the cart-pole
=====================

A point mass m on a massless rod of length l, hinged on a cart of mass M pushed by a
force u; θ is measured from upright. The model comes from
``sympy.physics.mechanics``' ``LagrangesMethod``. With the cart position as output,
keeping the cart still (or on a given path) leaves the pendulum to itself: the zero
dynamics is

.. math::

    l\\ddot\\theta = g\\sin\\theta - \\ddot x_d\\cos\\theta,

with poles :math:`\\pm\\sqrt{g/l}` at upright — the zeros of the transfer function
from force to cart position (Åström and Murray, *Feedback Systems*, 2008,
Example 2.1: :math:`\\pm\\sqrt{mgl/J_t}`, :math:`J_t = ml^2`). The system is
non-minimum phase.
"""

# %%
# From a LagrangesMethod to the zero dynamics
# -------------------------------------------
import numpy as np
import sympy as sp
import sympy.physics.mechanics as me

from zerodyn import MechanicalSystem, zero_dynamics_along

t = me.dynamicsymbols._t
x, th, F = me.dynamicsymbols("x theta F")
M, m, l, g = sp.symbols("M m l g", positive=True)
N = me.ReferenceFrame("N")
O = me.Point("O")
O.set_vel(N, 0)
cart = O.locatenew("C", x * N.x)
cart.set_vel(N, x.diff(t) * N.x)
bob = cart.locatenew("P", l * sp.sin(th) * N.x + l * sp.cos(th) * N.y)
bob.set_vel(N, bob.pos_from(O).dt(N))
bob_particle = me.Particle("bob", bob, m)
bob_particle.potential_energy = m * g * l * sp.cos(th)
L = me.Lagrangian(N, me.Particle("cart", cart, M), bob_particle)
lm = me.LagrangesMethod(L, [x, th], forcelist=[(cart, F * N.x)], frame=N)
lm.form_lagranges_equations()

values = {"M": 1.5, "m": 0.2, "l": 0.6, "g": 9.81}
cart_pole = MechanicalSystem.from_lagrange(lm, [F], [x], params=values, name="cart_pole")
print(cart_pole.relative_degree(np.zeros(4)))
zd = cart_pole.zero_dynamics()
print("eta =", zd.eta_symbols, " eta' =", list(zd.rhs_eta))
print("poles at upright:", zd.poles(), " formula ±sqrt(g/l) =",
      np.sqrt(values["g"] / values["l"]))
print(zd.linearize())

# %%
# Along a cart manoeuvre, continuous and sampled
# ----------------------------------------------
# The cart moves 5 cm back and forth; the pendulum, not held, falls (the tracking
# dynamics is integrated from θ = 0.01 rad), and the poles of the linearisation follow
# :math:`\pm\sqrt{(g\cos\theta + \ddot x_d\sin\theta)/l}` as it does. Rings: the
# zero-dynamics poles of the exact linearising controller (servo poles −6, −8 1/s)
# held over 20 ms.
def manoeuvre(t):
    return [[0.05 * np.sin(2 * t), 0.1 * np.cos(2 * t), -0.2 * np.sin(2 * t)]]


res = zero_dynamics_along(zd, manoeuvre, np.linspace(0.0, 1.2, 121), eta0=[0.01, 0.0],
                          sampling_period=0.02, servo_poles=[-6.0, -8.0],
                          label="cart-pole, output x")
print(f"FTLE = {res.ftle:.3f} 1/s; largest frozen real part "
      f"{res.frozen.max_real_part:.3f} 1/s")
print(res.to_pandas().groupby("case")["real"].max())
res.plot()
