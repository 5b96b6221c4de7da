"""
Fig. 7–8: the paper's controller on the task
============================================

The full nonlinear arm (eq 7, no approximation) presses on the spring–damper
environment while the paper's controller (eqs 17–24), sampled every 2 ms with the
torque held, moves the tip along the surface (eq 31) and the force normal to it
(eq 32). :func:`zerodyn.task.simulate_task` runs it and returns the tracking errors
of Fig. 7 and 8.
"""

# %%
# One run
# -------
import matplotlib.pyplot as plt

from zerodyn.analysis.quasi_static import quasi_static_error_prediction
from zerodyn.model import ArmModel
from zerodyn.params import Params
from zerodyn.task import simulate_task

params = Params()
run = simulate_task(params, controller="flexible")
for key in ("completed", "max_position_error_m", "max_force_error_n",
            "max_deflection_m", "max_torque_nm", "wall_time_s"):
    print(f"{key:22s} {run.summary()[key]}")

run.plot()
plt.gcf().set_size_inches(7, 5)
plt.show()

# %%
# Where the errors come from
# --------------------------
# The errors follow the load, slowly. The controller evaluates :math:`M` and
# :math:`J` at zero deflection and drops :math:`h` (approximations 5 and 6); on the
# arm deflected under the pressing force this leaves two model errors, in the tip
# acceleration of eq (11) and in the fourth derivative of eq (15).
# :func:`~zerodyn.analysis.quasi_static.quasi_static_error_prediction` evaluates
# them along the run and turns them into the tracking errors they imply once the
# servo has settled (the derivation is in its docstring; :doc:`/reproduction`
# discusses it).
import numpy as np

qs = quasi_static_error_prediction(run, ArmModel(params))
fig, axes = plt.subplots(2, 1, figsize=(7, 5), sharex=True, layout="constrained")
axes[0].plot(run.time, run.position_error * 1e3, label="simulation")
axes[0].plot(qs.time, qs.position_error * 1e3, "--", label="quasi-static prediction")
axes[0].set_ylabel("e_P [mm]")
axes[1].plot(run.time, run.force_error, label="simulation")
axes[1].plot(qs.time, qs.force_error, "--", label="quasi-static prediction")
axes[1].set_ylabel("e_F [N]")
axes[1].set_xlabel("time [s]")
for ax in axes:
    ax.grid(True, alpha=0.3)
    ax.legend(fontsize=8)
plt.show()

# %%
# At the peak load (t = 2 s) the prediction splits into additive parts
# (``torque_term`` is the share of ``acceleration_bias`` due to
# :math:`J M^{-1} D \tau` alone, not a further summand), and the error of eq (15)
# into its sources:
k = int(np.argmin(np.abs(qs.time - 2.0)))
for name, values in qs.position_terms.items():
    print(f"e_P part {name:24s} {values[k]:+.3e} m")
for name, values in qs.fourth_derivative_parts.items():
    print(f"eq (15) error from {name:9s} along {values[k, 0]:+9.1f}  "
          f"normal {values[k, 1]:+9.1f} m/s^4")

# %%
# How the controller obtains the force rate
# -----------------------------------------
# The paper does not say where :math:`\dot F` comes from. The default is an ideal
# sensor; a backward difference of the sampled force and a filtered derivative are
# the realistic alternatives (:mod:`zerodyn.control.force_rate`).
fig, ax = plt.subplots(figsize=(7, 3.5), layout="constrained")
for method in ("ideal", "difference", "filtered"):
    r = run if method == "ideal" else simulate_task(params, force_rate=method)
    s = r.summary()
    print(f"{method:10s} completed={s['completed']!s:5s} max|e_P| = "
          f"{s['max_position_error_m']:.3e} m  max|e_F| = {s['max_force_error_n']:.3e} N")
    ax.plot(r.time, r.force_error, lw=0.9, label=f"Ḟ: {method}")
ax.set_xlabel("time [s]")
ax.set_ylabel("e_F [N]")
ax.grid(True, alpha=0.3)
ax.legend(fontsize=8)
plt.show()
