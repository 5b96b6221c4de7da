"""
Damping: where it is modelled matters
=====================================

The paper explains that its zero-dynamics poles lie on the imaginary axis "because
the damping force is considered neither in the inverse dynamic model nor in the
manipulator model". zerodyn can add structural damping — modal damping of the
locked-joint elastic modes, :meth:`zerodyn.model.ArmModel.modal_damping_matrix` —
to the arm only (``damping_in="plant"``) or to the arm and the controller's model
(``damping_in="both"``), and compare the three cases.
"""

# %%
# Three studies
# -------------
import matplotlib.pyplot as plt

from zerodyn.analysis.stability import zero_dynamics_study
from zerodyn.params import Params
from zerodyn.reporting.figures import plot_pole_map, plot_transition_growth

base = Params()
damped = base.replace(damping_ratio=0.02)
studies = {
    "no damping": zero_dynamics_study(base, points=61),
    "ζ = 0.02 in the plant": zero_dynamics_study(damped, damping_in="plant", points=61),
    "ζ = 0.02 in the plant and the controller": zero_dynamics_study(
        damped, damping_in="both", points=61),
}
for name, st in studies.items():
    print(f"{name}\n    continuous: max Re = {st.frozen.max_real_part:+.3f} 1/s, "
          f"FTLE = {st.growth.ftle:+.3f} 1/s -> {st.verdict}\n"
          f"    sampled every 2 ms: max Re = {st.sampled_max_real_part:+.3f} 1/s -> "
          f"{st.sampled_verdict}")

# %%
# The poles move left
# -------------------
# With damping, the frozen-time poles leave the imaginary axis to the left.
fig, ax = plt.subplots(figsize=(7, 5.5), layout="constrained")
plot_pole_map([st.frozen for st in studies.values()], ax=ax)
ax.set_title("frozen-time zero-dynamics poles")
plt.show()

# %%
# Sampled, the controller's model matters too
# -------------------------------------------
# The sampled-data zero-dynamics poles (controller sampled every 2 ms, torque held)
# for each case: compare how far right of the frozen-time poles each set sits.
fig, axes = plt.subplots(3, 1, figsize=(7, 8), sharex=True, layout="constrained")
for ax, (name, st) in zip(axes, studies.items()):
    up = st.frozen.poles[:, 2:]
    ax.plot(up.real.ravel(), up.imag.ravel(), "k.", ms=2, label="frozen-time")
    P = st.sampled.sampled[st.sampling_period][:, 2:]
    ax.plot(P.real.ravel(), P.imag.ravel(), "o", mfc="none", color="C3",
            label="sampled-data, T = 2 ms")
    ax.axvline(0, color="k", lw=0.6)
    ax.set_title(name, fontsize=9)
    ax.set_ylabel("imaginary part [rad/s]")
    ax.grid(True, alpha=0.3)
axes[-1].set_xlabel("real part [1/s]")
axes[0].legend(fontsize=7)
plt.show()

# %%
# Transition-matrix growth
# ------------------------
fig, ax = plt.subplots(figsize=(7, 3.2), layout="constrained")
plot_transition_growth([st.growth for st in studies.values()], ax,
                       labels=[f"{name}: FTLE {st.growth.ftle:+.3g} 1/s"
                               for name, st in studies.items()])
plt.show()
