"""
Fig. 9–10: the controller for rigid manipulators
================================================

The paper compares its controller with the hybrid controller for rigid manipulators
of its ref. [2], which uses the joint angles and the rigid model of the arm and knows
nothing of the deflections. The paper reports a large oscillation and a loss of
stability. :class:`zerodyn.control.rigid.RigidHybridController` is that controller;
the paper does not give its gains, and
:func:`~zerodyn.control.rigid.default_rigid_gains` derives them from the paper's
servo gains.
"""

# %%
# The run
# -------
# A run that diverges stops with the reason and keeps everything up to that point.
import matplotlib.pyplot as plt

from zerodyn.control.rigid import default_rigid_gains
from zerodyn.params import Params
from zerodyn.task import simulate_task

params = Params()
gains = default_rigid_gains(params)
print(gains, "position servo poles:", gains.position_poles().round(2))
rigid = simulate_task(params, controller="rigid")
print("completed:", rigid.completed, "| stopped at", rigid.t_end, "s |", rigid.message)

rigid.plot()
plt.gcf().set_size_inches(7, 5)
plt.show()

# %%
# The deflections
# ---------------
# The rigid controller does not model the deflections; they grow until the run is
# stopped. For comparison, the natural frequencies of the arm's elastic modes with
# the joints locked (:meth:`zerodyn.model.ArmModel.locked_modes`):
from zerodyn.model import ArmModel

omega, _ = ArmModel(params).locked_modes()
print("locked-joint elastic modes:", omega.round(1), "rad/s")

fig, ax = plt.subplots(figsize=(7, 3.5), layout="constrained")
ax.plot(rigid.time, rigid.states[:, 2] * 1e3, label="δ1 (link 1)")
ax.plot(rigid.time, rigid.states[:, 3] * 1e3, label="δ2 (link 2)")
ax.set_xlabel("time [s]")
ax.set_ylabel("deflection [mm]")
ax.grid(True, alpha=0.3)
ax.legend(fontsize=8)
plt.show()

# %%
# Against the paper's controller
# ------------------------------
# The same task with the flexible controller, over the time the rigid one lasted.
flexible = simulate_task(params, t_end=rigid.t_end)
for run in (flexible, rigid):
    s = run.summary()
    print(f"{run.controller:9s} max|e_P| = {s['max_position_error_m']:.3e} m  "
          f"max|e_F| = {s['max_force_error_n']:.3e} N  max|δ| = {s['max_deflection_m']:.3e} m")
