"""
Fig. 6: the zero-dynamics poles along the task
==============================================

The paper's Fig. 6 shows the poles of the zero dynamics (eq 34) while the arm tracks
the task precisely: near :math:`\\pm 200i` and :math:`\\pm 160i` rad/s, on the
imaginary axis because nothing is damped. This example reproduces it with
:func:`zerodyn.analysis.stability.zero_dynamics_study`, which also measures what the
frozen-time poles cannot — the growth of the transition matrix of the time-varying
system — and adds the poles of the loop with the controller sampled every 2 ms.
"""

# %%
# The study
# ---------
# ``points`` is the time grid over the 4 s task; the report uses 201, fewer are
# enough for the picture.
import matplotlib.pyplot as plt
import numpy as np

from zerodyn.analysis.closed_form import zero_dynamics_frequencies
from zerodyn.analysis.stability import zero_dynamics_study
from zerodyn.params import Params
from zerodyn.reporting.figures import (plot_pole_map, plot_poles_vs_time,
                                       plot_transition_growth)

params = Params()
study = zero_dynamics_study(params, points=101)
fp = study.frozen
print("pole frequencies at t = 0:", fp.frequencies_at_t0.round(3), "rad/s")
print("ranges along the task    :", fp.frequency_range().round(3).tolist())
print("closed form at rest, F=0 :", zero_dynamics_frequencies(params).round(3))
print(f"largest frozen-time real part {fp.max_real_part:+.2e} 1/s, "
      f"FTLE {study.growth.ftle:+.2e} 1/s -> verdict {study.verdict}")

# %%
# The pole map
# ------------
# Dots are the frozen-time poles of :math:`Z_2(t)`, coloured by time; rings are the
# zero-dynamics poles of the sampled-data closed loop, one colour per sampling
# period (0.5, 1 and 2 ms).
fig, ax = plt.subplots(figsize=(7, 5.5), layout="constrained")
plot_pole_map(fp, ax=ax, sampled=study.sampled)
ax.set_title("Zero-dynamics poles along the task (Fig. 6)")
plt.show()

# %%
# A closer look at the upper half-plane: the frozen-time poles and, for each
# sampling period, where the sample and hold move them. The largest real part of
# the sampled-data poles decides the sampled verdict.
fig, ax = plt.subplots(figsize=(7, 4), layout="constrained")
upper = fp.poles[:, 2:]
ax.plot(upper.real.ravel(), upper.imag.ravel(), "k.", ms=3, label="frozen-time (continuous)")
for j, (T, P) in enumerate(sorted(study.sampled.sampled.items())):
    top = P[:, 2:]
    ax.plot(top.real.ravel(), top.imag.ravel(), "o", mfc="none", color=f"C{j}",
            label=f"sampled-data loop, T = {T * 1e3:g} ms")
ax.axvline(0, color="k", lw=0.6)
ax.set_xlabel("real part [1/s]")
ax.set_ylabel("imaginary part [rad/s]")
ax.legend(fontsize=8)
ax.grid(True, alpha=0.3)
plt.show()
print({f"{T * 1e3:g} ms": round(float(P.real.max()), 3)
       for T, P in sorted(study.sampled.sampled.items())},
      "-> sampled verdict at 2 ms:", study.sampled_verdict)

# %%
# Along the task
# --------------
# The frequencies drift slightly as the pressing force rises to 10 N and falls
# again (:doc:`/theory/closed_form`, section 5). In the modal coordinates of
# :math:`Z_2(0)` an undamped zero dynamics keeps the norm of its transition matrix
# near 1 — a finite-time Lyapunov exponent near zero, the "boundary of stability".
fig, axes = plt.subplots(3, 1, figsize=(7, 7), sharex=True, layout="constrained")
plot_poles_vs_time(fp, axes=axes[:2])
plot_transition_growth(study.growth, axes[2],
                       labels=[f"FTLE = {study.growth.ftle:+.2e} 1/s"])
plt.show()

# %%
# The numbers, as a table
# -----------------------
# Results are small objects with ``to_pandas()``.
table = fp.to_pandas()
print(table[table["imag"] > 0].groupby("index")["imag"].describe()[["min", "max"]])
print("transform N = [J; J~P; S] smallest singular value along the task:",
      float(np.min(study.linearization.transform_min_singular_value)))
