"""
Sweep: link stiffness
=====================

:func:`zerodyn.studies.sweep.sweep` runs the zero-dynamics study (and, unless
``simulate=False``, the task) for every point of a parameter grid and returns one
table row per case. Here the bending rigidity of link 2 is varied; the link-2 pole
pair should follow the closed form :math:`\\omega_2 = \\sqrt{(EI_2/l_2)/I_2}`
(:doc:`/theory/closed_form`) and the link-1 pair should not move.

The sweep is kept small so that the documentation builds quickly: five cases, a
coarse time grid, no simulation. ``zerodyn sweep --vary EI2=20:80:13`` runs a finer
one from the command line, in parallel and resumable.
"""

# %%
# The sweep
# ---------
import matplotlib.pyplot as plt
import numpy as np

from zerodyn.analysis.closed_form import link_mode_omega_squared, zero_dynamics_frequencies
from zerodyn.analysis.stability import growth_threshold
from zerodyn.studies.sweep import run_sweep
from zerodyn.params import Params
from zerodyn.reporting.sweep_report import plot_sweep_lines, plot_verdict_map

base = Params()
result = run_sweep(base, {"EI2": [20.0, 30.0, 41.4, 60.0, 80.0]}, workers=1,
                   points=21, simulate=False)
table = result.table
print(result.backend, f"{result.n_ok} ok, {result.n_failed} failed, "
      f"{result.wall_time:.1f} s")
print(table[["EI2", "pole_frequency_phi1_rad_s", "pole_frequency_phi2_rad_s",
             "max_real_part", "ftle_per_s", "verdict", "sampled_verdict"]]
      .to_string(index=False))

# %%
# Against the closed form
# -----------------------
# Each frequency column follows one mode, told apart by the internal coordinate it
# lives on (φ1 or φ2, :func:`zerodyn.analysis.modes.modes_by_coordinate`), and the
# closed form gives each link's frequency:
closed = np.sqrt([link_mode_omega_squared(base.replace(EI2=v)) for v in table["EI2"]])
fig, ax = plt.subplots(figsize=(7, 4), layout="constrained")
plot_sweep_lines(table, result.axes[0],
                 ["pole_frequency_phi1_rad_s", "pole_frequency_phi2_rad_s"], ax=ax,
                 labels=["sweep, link-1 mode (φ1)", "sweep, link-2 mode (φ2)"],
                 ylabel="pole frequency at t = 0 [rad/s]")
for j in range(2):
    ax.plot(table["EI2"], closed[:, j], "k+", ms=10, label="closed form" if j == 0 else None)
ax.axvline(base.EI2, color="k", lw=0.6, ls=":")
ax.legend(fontsize=8)
plt.show()

# %%
# The link-2 mode passes the link-1 mode where its frequency reaches that of link 1,
w1 = np.sqrt(link_mode_omega_squared(base))[0]
print(f"EI2 = w1^2 l2 I2 = {w1**2 * base.l2 * base.I2:.1f} N m^2")

# %%
# Frozen-time poles and the transition matrix
# -------------------------------------------
# The largest frozen-time real part and the FTLE measure different things (the
# first looks at each instant, the second at the passage through the whole task;
# :doc:`/theory/stability`); the verdict classes the FTLE, the frozen-time real part
# is classed on its own beside it.
fig, ax = plt.subplots(figsize=(7, 3.5), layout="constrained")
plot_sweep_lines(table, result.axes[0], ["max_real_part", "ftle_per_s"], ax=ax,
                 labels=["largest frozen-time real part", "FTLE"], ylabel="1/s")
eps = growth_threshold(base.t_end)
ax.axhspan(-eps, eps, color="0.85", label="±ε of the verdict rule")
ax.legend(fontsize=8)
plt.show()

# %%
# The verdict map shows the continuous and the sampled-data verdict per case.
fig, ax = plt.subplots(figsize=(7, 2.2), layout="constrained")
plot_verdict_map(table, result.axes, ax=ax)
plt.show()

# %%
# The other stiffness reading
# ---------------------------
# ``stiffness_model`` takes a name, not a number, so it is not swept; compare the
# two readings by building the parameters directly.
for model in ("decoupled", "cantilever"):
    print(f"{model:10s}", zero_dynamics_frequencies(base.replace(stiffness_model=model)).round(2),
          "rad/s")
