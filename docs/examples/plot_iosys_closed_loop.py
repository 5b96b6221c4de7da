"""
The closed loop as a python-control system
==========================================

:mod:`zerodyn.iosys` wraps the arm in contact and the paper's controller as
``control.NonlinearIOSystem`` objects and connects them by signal name, so that
python-control's own tools apply: ``input_output_response`` simulates the
*continuous-time* control law (not the paper's sampled controller), ``linearize``
gives the Jacobian of the closed loop at any state and time.
"""

# %%
# Build and inspect
# -----------------
# The controller reads the plant's measurement (joint and elastic coordinates and
# rates, tip position and velocity, contact force) by name. With the ideal
# force-rate sensor the measured :math:`\dot F` depends on the torque of the same
# instant; :func:`~zerodyn.iosys.closed_loop_iosys` solves that algebraic loop
# inside the controller, so python-control sees no loop.
import control
import matplotlib.pyplot as plt
import numpy as np

from zerodyn.control.flexible import FlexibleHybridController
from zerodyn.iosys import closed_loop_initial_state, closed_loop_iosys
from zerodyn.model import ArmModel
from zerodyn.params import Params
from zerodyn.plant import ArmPlant
from zerodyn.task import simulate_task
from zerodyn.trajectories import paper_force_trajectory, paper_position_trajectory

params = Params()
arm = ArmModel(params)
plant = ArmPlant(arm)
position, force = paper_position_trajectory(), paper_force_trajectory()
controller = FlexibleHybridController(arm, position, force)
loop = closed_loop_iosys(plant, controller)
print(type(loop).__name__, "| states:", loop.nstates, "| outputs:", loop.output_labels)

# %%
# ``input_output_response``
# -------------------------
# The loop has no inputs: the desired motion lives in the controller.
T = np.linspace(0.0, params.t_end, 2001)
X0 = closed_loop_initial_state(plant, controller)
resp = control.input_output_response(loop, T, X0=X0)
continuous_eP = position.evaluate(T, 0)[0] - resp.outputs[0]
continuous_fF = -resp.outputs[3]            # push into the plane y = -0.3: -F_y

sampled = simulate_task(params)             # the same controller sampled every 2 ms
fig, axes = plt.subplots(2, 1, figsize=(7, 5), sharex=True, layout="constrained")
axes[0].plot(T, continuous_eP * 1e3, label="continuous law (python-control)")
axes[0].plot(sampled.time, sampled.position_error * 1e3, "--",
             label="sampled every 2 ms (zerodyn.task)")
axes[0].set_ylabel("e_P [mm]")
axes[1].plot(T, force.evaluate(T, 0)[0] - continuous_fF, label="continuous law")
axes[1].plot(sampled.time, sampled.force_error, "--", label="sampled every 2 ms")
axes[1].set_ylabel("e_F [N]")
axes[1].set_xlabel("time [s]")
for ax in axes:
    ax.grid(True, alpha=0.3)
    ax.legend(fontsize=8)
plt.show()
print(f"max |e_P|: continuous {np.max(np.abs(continuous_eP)):.3e} m, "
      f"sampled {np.max(np.abs(sampled.position_error)):.3e} m")

# %%
# Where the two runs differ, the difference is the sample and hold alone; the
# zero-dynamics poles of the sampled loop are drawn in
# :ref:`sphx_glr_auto_examples_plot_pole_map.py`.

# %%
# ``linearize``
# -------------
# The Jacobian of the closed loop at the state reached at t = 2 s, with the
# compliant environment in the loop (the zero-dynamics analysis instead holds the
# force at its desired value). Its eigenvalues belong to that instant: for a
# time-varying loop they are frozen-time poles, not a stability proof
# (:doc:`/theory/stability`). Among them are the two zero-dynamics pairs near
# 160 and 200 rad/s.
i = np.searchsorted(T, 2.0)
lin = loop.linearize(resp.states[:, i], [], t=T[i])
poles = np.linalg.eigvals(lin.A)
poles = poles[np.argsort(-np.abs(poles.imag))]
print(np.array2string(poles, precision=2, max_line_width=88))

fig, ax = plt.subplots(figsize=(6, 4.5), layout="constrained")
ax.plot(poles.real, poles.imag, "x", ms=8)
ax.axvline(0, color="k", lw=0.6)
ax.set_xscale("symlog", linthresh=10)
ax.set_xlabel("real part [1/s] (symmetric log scale)")
ax.set_ylabel("imaginary part [rad/s]")
ax.set_title(f"closed-loop Jacobian at t = {T[i]:g} s")
ax.grid(True, alpha=0.3)
plt.show()
