import matplotlib.pyplot as plt
import numpy as np
import sympy as sp

from zerodyn import MechanicalSystem, zero_dynamics_along

# TORA: a cart on a spring, driven through an eccentric rotor (torque u)
x, th, xd, thd = sp.symbols("x theta x_dot theta_dot")
M, m, e, I, k = sp.symbols("M m e I k", positive=True)
mass = sp.Matrix([[M + m, m * e * sp.cos(th)], [m * e * sp.cos(th), I + m * e**2]])
forces = sp.Matrix([k * x - m * e * thd**2 * sp.sin(th), 0])
tora = MechanicalSystem(mass, forces, sp.Matrix([0, 1]), [x, th], [th],
                        velocities=[xd, thd], params=dict(M=1.3, m=0.2, e=0.06,
                                                          I=2e-4, k=190.0))
print(tora.relative_degree([0.0, 0.0, 0.0, 0.0]))       # (2,), with its margin
zd = tora.zero_dynamics()                                # compiled, cached
print(zd.rhs_eta.T, zd.poles())                          # the cart oscillator
# the rotor's spin-up θ_d = 2 t² with the derivatives its relative degree needs
res = zero_dynamics_along(zd, lambda t: [[2 * t**2, 4 * t, 4.0]], np.linspace(0, 2, 200),
                          sampling_period=0.005, servo_poles=[-40.0, -40.0])
print(f"FTLE {res.ftle:+.3f} 1/s")
print(res.to_pandas().head())
res.plot()
plt.show()                                  # a script draws nothing until this call
