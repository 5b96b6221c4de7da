"""
Three links: choosing the extra output
======================================

An arm of three links has three torques; the tip's position along the surface and
the normal force take two, and the third output is the user's choice. zerodyn offers
the joint angles ``theta<i>`` and the absolute tip-body angles ``body<i>``. This
example compares all six on the shipped ``three-link`` arm and the paper's task:
their relative degree on the controller's model, the conditioning of the decoupling
matrix along the task (the check every run makes before it starts), the zero-dynamics
poles at rest, and how the paper's controller tracks with each admissible choice.
"""

# %%
# Relative degree and conditioning
# --------------------------------
# The check follows the undeflected poses that put the tip on the desired point and
# hold the extra output, with the desired contact force, and computes the
# decoupling matrix (eq 16 with the extra row) with each row scaled to unit norm.
# Three natural choices are refused: holding the wrist joint θ3, the forearm's tip
# body (body2) or the tool's (body3) makes the matrix singular at zero contact force,
# that is at t = 0 of the paper's task. body3 is of relative degree 4 (no motor reacts
# on the last tip body), like the tip.
import matplotlib.pyplot as plt
import numpy as np

from zerodyn.analysis.structure import linear_zero_dynamics_poles
from zerodyn.control.outputs import (SingularTaskError, check_task, extra_outputs,
                                     extra_trajectories, output_structure)
from zerodyn.model import ArmModel
from zerodyn.params import load_params
from zerodyn.task import simulate_task
from zerodyn.constraints import Constraint
from zerodyn.trajectories import paper_force_trajectory, paper_position_trajectory

base = load_params("three-link")
position, force = paper_position_trajectory(), paper_force_trajectory()
plane = Constraint.plane_y(base.surface_y)
choices = ["theta1", "theta2", "theta3", "body1", "body2", "body3"]
checks, rows = {}, []
for name in choices:
    params = base.replace(extra_outputs=(name,))
    arm = ArmModel(params)
    outs = extra_outputs([name], 3)
    degree = output_structure(arm, outs, arm.x0, F=np.array([0.0, -5.0])).relative_degrees
    try:
        chk = check_task(arm, outs, position, force, extra_trajectories(outs, arm.x0), plane)
        checks[name] = chk
        verdict = f"smallest singular value {chk.smallest_singular_value:.3f}"
    except SingularTaskError as exc:
        verdict = f"refused: singular at t = {exc.t:g} s ({exc.sigma_min:.1e})"
    zeros = linear_zero_dynamics_poles(arm)
    kind = ("all on the imaginary axis" if np.abs(zeros.real).max() < 1e-6 * np.abs(zeros).max()
            else f"real parts up to {zeros.real.max():.1f} 1/s")
    rows.append((name, degree, verdict, len(zeros), kind))
    print(f"{name:7s} relative degrees {degree}  {verdict}; {len(zeros)} zeros at rest, {kind}")

# %%
# Conditioning along the task
# ---------------------------
fig, ax = plt.subplots(figsize=(7, 3.2))
for name, chk in checks.items():
    ax.plot(chk.times, chk.singular_values[:, -1], label=name)
ax.set_xlabel("t [s]")
ax.set_ylabel("smallest singular value")
ax.set_title("row-normalised decoupling matrix along the task")
ax.legend()
fig.tight_layout()

# %%
# Zero-dynamics poles at rest
# ---------------------------
# The invariant zeros of the arm linearised at rest with the task's outputs are the
# zero-dynamics poles at t = 0 (a test checks them against the normal form). With
# θ2 held (the shipped choice) all four pairs are oscillatory; holding body1 gives a
# real pair: that zero dynamics is unstable from the start.
fig, ax = plt.subplots(figsize=(7, 3.2))
for k, name in enumerate(choices):
    z = linear_zero_dynamics_poles(ArmModel(base.replace(extra_outputs=(name,))))
    ax.plot(z.real, z.imag, "o", ms=5, label=name, alpha=0.8)
ax.set_xlabel("Re [1/s]")
ax.set_ylabel("Im [rad/s]")
ax.legend(ncol=3, fontsize=8)
fig.tight_layout()

# %%
# Tracking
# --------
# The paper's controller on the real arm for each admissible choice. θ2 held tracks
# the task (sub-millimetre position error, a fraction of a newton in force); with θ1
# or body1 the run diverges early (the times are printed above): a well-conditioned
# decoupling matrix is necessary, not sufficient.
fig, axes = plt.subplots(2, 1, figsize=(7, 5), sharex=True)
for name in checks:
    res = simulate_task(base.replace(extra_outputs=(name,)))
    status = "completed" if res.completed else f"stopped at {res.t_end:.2f} s"
    print(f"{name:7s} {status}: max |e_P| = {np.abs(res.position_error).max():.2e} m, "
          f"max |e_F| = {np.abs(res.force_error).max():.3g} N")
    axes[0].plot(res.time, res.position_error * 1e3, label=f"{name} ({status})")
    axes[1].plot(res.time, res.force_error, label=name)
axes[0].set_ylabel("e_P [mm]")
axes[0].set_ylim(-1, 1)
axes[1].set_ylabel("e_F [N]")
axes[1].set_ylim(-1, 1)
axes[1].set_xlabel("t [s]")
axes[0].legend(fontsize=8)
fig.tight_layout()
plt.show()
