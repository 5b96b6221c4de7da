"""
Engine: a minimum-phase plant whose sampled inverse is unstable
===============================================================

The plant

.. math::

    G(s) = \\frac{s + 1}{(s + 2)^4}

is minimum phase: its only zero, −1, lies in the left half-plane, so a continuous
inverse (exact input–output linearisation, model matching) is stable. Sampled through
a zero-order hold with period T, it gains sampling zeros (Åström, Hagander and
Sternby, Automatica 20, 1984): its relative degree is 3, so two of them, tending as
T → 0 to the roots −2 ± √3 of the Euler–Fröbenius polynomial z² + 4z + 1. The one
near −3.73 lies outside the unit circle for every period shorter than a crossing
period T* (computed below): there the sampled plant is non-minimum phase, and a
discrete-time inverse of it (a deadbeat controller, exact model matching at the
samples) is unstable — the faster the sampling, the worse. The intrinsic zero goes to
e^{−T}, inside.

:func:`zerodyn.sampled_zeros` labels each zero and gives its limit.
"""

# %%
# Zeros of the sampled plant against the period
# ---------------------------------------------
import control
import matplotlib.pyplot as plt
import numpy as np

import zerodyn
from zerodyn.symbolic.sampled_zeros import euler_frobenius_roots

plant = control.tf([1, 1], [1, 8, 24, 32, 16])
print(zerodyn.sampled_zeros(plant, 0.01))
print(zerodyn.sampled_zeros(plant, 0.01).to_pandas().round(5))
print("Euler-Frobenius roots for r = 3:", euler_frobenius_roots(3))

periods = np.geomspace(1e-3, 3.0, 40)
results = [zerodyn.sampled_zeros(plant, T) for T in periods]

# the period at which the outer sampling zero crosses the unit circle
from scipy.optimize import brentq  # noqa: E402

T_star = brentq(lambda T: np.max(np.abs(zerodyn.sampled_zeros(plant, T).zeros)) - 1.0,
                0.1, 2.0, xtol=1e-10)
print(f"the sampled inverse is unstable for T < T* = {T_star:.4f} s")

# %%
# The z-plane, and the modulus of each zero
# -----------------------------------------
# Left: the zeros for every period (colour: log10 T), the unit circle and the T → 0
# limits (crosses). Right: the modulus :math:`|z|` of each kind; the outer sampling
# zero is outside the unit circle (the sampled inverse unstable) for every T < T*.
fig, (ax, bx) = plt.subplots(1, 2, figsize=(9.5, 3.8))
theta = np.linspace(0, 2 * np.pi, 200)
ax.plot(np.cos(theta), np.sin(theta), "k", lw=0.6)
for T, res in zip(periods, results):
    colour = plt.cm.viridis((np.log10(T) + 3) / np.log10(3000))
    ax.plot(res.zeros.real, res.zeros.imag, "o", ms=3, color=colour)
ax.plot(euler_frobenius_roots(3), [0, 0], "rx", ms=8, label="limits −2 ± √3")
ax.plot([1.0], [0.0], "bx", ms=8, label="limit e^(zT) → 1")
ax.set(xlabel="Re z", ylabel="Im z", title="zeros of the sampled plant", aspect="equal")
ax.legend(loc="upper left", fontsize=8)
for kind, marker, colour in (("intrinsic", "s", "C0"), ("sampling", "o", "C1")):
    mods = [np.abs(r.zeros[[k == kind for k in r.kinds]]) for r in results]
    for j in range(max(len(m) for m in mods)):
        bx.loglog(periods, [m[j] if j < len(m) else np.nan for m in mods], marker,
                  ms=3, color=colour, label=f"{kind} zeros" if j == 0 else None)
bx.axhline(1.0, color="k", lw=0.6)
bx.axvline(T_star, color="r", lw=0.6, ls="--")
bx.set(xlabel="sampling period T [s]", ylabel="|z|", title="outside the circle: |z| > 1")
bx.legend(fontsize=8)
fig.tight_layout()
