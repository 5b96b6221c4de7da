"""
An inclined surface
===================

The paper's surface is the plane :math:`y = -0.3` m. Any straight line works the
same way: :meth:`zerodyn.constraints.Constraint.line` takes a point and a
direction, and the controller, the plant's contact and the zero-dynamics analysis
all follow it. Here the surface passes through the start point
:math:`(1.2, -0.3)` m rising at 10°, with the environment below it.
"""

# %%
# The constraint and a consistent trajectory
# ------------------------------------------
# On a line, the along-surface coordinate is :math:`s = d\cdot(r - r_0)` with
# :math:`d` the unit direction and :math:`r_0` the given point, so :math:`s = 0` at
# the start point (on the paper's plane :math:`s = x` and eq (31) starts at 1.2 m).
# The position trajectory must start where the tip is: the shape of eq (31), from
# :math:`s = 0` to :math:`s = -0.15` m (down the slope, towards the base). The
# degree-9 polynomial has derivatives 1–4 zero at both ends, so held outside
# :math:`[0, 4]` s it is four times differentiable, as the controller requires.
import matplotlib.pyplot as plt
import numpy as np

from zerodyn.analysis.stability import zero_dynamics_study
from zerodyn.params import Params
from zerodyn.task import simulate_task
from zerodyn.constraints import Constraint
from zerodyn.trajectories import PolynomialTrajectory, paper_force_trajectory

surface = Constraint.line((1.2, -0.3), np.deg2rad(10.0))
shape = np.array([0, 0, 0, 0, 0, 126, -420, 540, -315, 70], dtype=float)
position = PolynomialTrajectory(tuple(-0.15 * shape), t_end=4.0, name="s: 0 -> -0.15 m")
force = paper_force_trajectory()
print(surface.description)
print("trajectory order:", position.order, "| s at the start point:",
      surface.s((1.2, -0.3)), "| E =", surface.E((1.2, -0.3)).round(4).tolist())

# %%
# The task on the slope
# ---------------------
params = Params()
run = simulate_task(params, constraint=surface, position=position, force=force)
s = run.summary()
print(f"completed {s['completed']}, max|e_P| = {s['max_position_error_m']:.3e} m, "
      f"max|e_F| = {s['max_force_error_n']:.3e} N")

fig, axes = plt.subplot_mosaic([["path", "eP"], ["path", "eF"]], figsize=(11, 4.5),
                               layout="constrained")
ax = axes["path"]
u = np.linspace(-0.3, 0.1, 2)
d = np.array([np.cos(np.deg2rad(10.0)), np.sin(np.deg2rad(10.0))])
line = np.array([1.2, -0.3])[:, None] + d[:, None] * u
ax.plot(*line, "k-", lw=1.5, label="surface")
ax.fill_between(line[0], line[1], line[1] - 0.05, color="0.85", label="environment")
ax.plot(run.tip[:, 0], run.tip[:, 1], "C0", lw=2, label="tip path")
ax.plot(*run.tip[0], "go", label="start")
ax.plot(*run.tip[-1], "rs", label="end")
ax.set_aspect("equal")
ax.set_xlabel("x [m]")
ax.set_ylabel("y [m]")
ax.legend(fontsize=8)
ax.set_title("tip on the inclined surface")
run.plot(axes=[axes["eP"], axes["eF"]])
plt.show()

# %%
# The zero dynamics on the slope
# ------------------------------
# The analysis takes the same constraint and trajectories.
study = zero_dynamics_study(params, points=41, constraint=surface, position=position,
                            force=force)
print("pole frequencies at t = 0:", study.frozen.frequencies_at_t0.round(3), "rad/s")
print(f"verdict {study.verdict}, sampled (2 ms) {study.sampled_verdict}")
