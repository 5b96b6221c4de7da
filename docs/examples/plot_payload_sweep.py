"""
Sweep: payload
==============

The tip mass of link 2, :math:`m_2`, is the payload. The closed form says the
zero-dynamics poles at rest do not depend on it (:doc:`/theory/closed_form`); the
tracking errors, which come from the model errors of approximations 5 and 6, may.
This sweep runs both the zero-dynamics study and the task for three payloads, in two
local worker processes (``workers=2``).
"""

# %%
# The sweep
# ---------
import matplotlib.pyplot as plt

from zerodyn.studies.sweep import run_sweep
from zerodyn.params import Params
from zerodyn.reporting.sweep_report import plot_sweep_lines

result = run_sweep(Params(), {"m2": [0.5, 1.3, 2.5]}, workers=2, points=21,
                   simulate=True)
table = result.table
print(result.backend, f"{result.n_ok} ok, {result.wall_time:.1f} s")
print(table[["m2", "pole_frequency_phi1_rad_s", "pole_frequency_phi2_rad_s", "verdict",
             "completed", "max_position_error_m", "max_force_error_n"]].to_string(index=False))

# %%
# Poles and errors against the payload
# ------------------------------------
axis = result.axes[0]
fig, axes = plt.subplots(1, 2, figsize=(10, 3.8), layout="constrained")
plot_sweep_lines(table, axis, ["pole_frequency_phi1_rad_s", "pole_frequency_phi2_rad_s"],
                 ax=axes[0], labels=["link-1 mode (φ1)", "link-2 mode (φ2)"],
                 ylabel="pole frequency at t = 0 [rad/s]")
plot_sweep_lines(table, axis, ["max_position_error_m"], ax=axes[1],
                 labels=["max |e_P| [m]"], logy=True, ylabel="max |e_P| [m]",
                 mark_incomplete=True)
plt.show()
