"""
Beam links: redefining the output until the zero dynamics is stable
===================================================================

The tip of a flexible link is a non-minimum-phase output (Cannon & Schmitz 1984); the
joint angle is minimum phase. Between them lie the redefined outputs
y = θ + α w(l)/l (De Luca & Lanari 1991). This example runs the study of
``zerodyn redefine`` on the two shipped arms of Euler–Bernoulli links: the zeros of
y against α, the critical α* up to which no zero lies in the right half-plane, and
how α* converges with the number of assumed modes.
"""

# %%
# The uniform beam
# ----------------
# One link (ρ = 0.2 kg/m, l = 0.5 m, EI = 1 N m², hub 0.1 kg m²) with four clamped
# modes. At α = 0 the zeros are the clamped frequencies; as α grows the two lowest
# imaginary pairs move toward each other and collide at α*, leaving the axis as a
# complex quartet (red). With one mode the zero goes through infinity instead.
import matplotlib.pyplot as plt

from zerodyn.analysis.beam_study import mechanism_text, redefine_study
from zerodyn.params import load_config
from zerodyn.reporting.beam_report import plot_zeros_against_alpha

study = redefine_study(load_config("uniform-beam"))
for star in study.by_modes:
    print(f"{star.modes[0]} modes: alpha* = {star.alpha_star:.6f}  {mechanism_text(star)}")

fig, axes = plt.subplots(2, 1, figsize=(7, 6), sharex=True, height_ratios=(2, 1),
                         layout="constrained")
plot_zeros_against_alpha(study, ax=axes)

# %%
# De Luca & Siciliano's two-link arm
# ----------------------------------
# Both links redefined, two modes each: α* = 0.454, where two imaginary pairs collide
# near 15 rad/s. Above it the minimum phase comes back: the quartet returns to the
# imaginary axis near α = 0.81, until a pair passes through infinity at α ≈ 0.997 and
# comes back as the tip's real pair.
study = redefine_study(load_config("deluca-siciliano"))
print(f"alpha* = {study.alpha_star.alpha_star:.6f}; minimum phase on "
      + ", ".join(f"[{a:.2f}, {b:.2f}]" for a, b in study.minimum_phase_intervals()))
fig, axes = plt.subplots(2, 1, figsize=(7, 6), sharex=True, height_ratios=(2, 1),
                         layout="constrained")
plot_zeros_against_alpha(study, ax=axes)
plt.show()
