"""Figures of the zero dynamics of any system along a trajectory.

Built on :mod:`zerodyn.reporting.figures` (the arm's pole map and transition-growth
plots), so that both speak the same visual language.
"""

from __future__ import annotations

import numpy as np

from zerodyn.reporting.figures import plot_pole_map, plot_transition_growth

__all__ = ["plot_zero_dynamics_along"]


def plot_zero_dynamics_along(result, axes=None):
    """Pole map, real parts against time, and ‖Φ(t, t0)‖ of a ``ZeroDynamicsAlong``.

    Parameters
    ----------
    result : zerodyn.analysis.along.ZeroDynamicsAlong
        The zero dynamics along a trajectory.
    axes : sequence of three Axes, optional
        Where to draw (default: a new pyplot figure).

    Returns
    -------
    sequence of three Axes
    """
    if axes is None:
        import matplotlib.pyplot as plt

        fig = plt.figure(figsize=(11, 6.5))
        grid = fig.add_gridspec(2, 2)
        axes = (fig.add_subplot(grid[:, 0]), fig.add_subplot(grid[0, 1]),
                fig.add_subplot(grid[1, 1]))
    ax_map, ax_re, ax_growth = axes
    plot_pole_map(result.frozen, ax_map, sampled=result if result.sampled else None)
    ax_map.legend(loc="best", fontsize=7)
    for j in range(result.poles.shape[1]):
        ax_re.plot(result.times, result.poles[:, j].real, color="C0", lw=1.2, zorder=3,
                   label="frozen-time poles" if j == 0 else None)
    for c, (T, P) in enumerate(sorted(result.sampled.items())):
        ax_re.plot(result.times, P.real, ls="none", marker="o", ms=4, mfc="none",
                   color=f"C{c + 1}")
        ax_re.plot([], [], ls="none", marker="o", ms=4, mfc="none", color=f"C{c + 1}",
                   label=f"sampled-data, T = {T * 1e3:g} ms")
    ax_re.axhline(0.0, color="k", lw=0.6)
    ax_re.set_ylabel("real part [1/s]")
    ax_re.set_xlabel("time [s]")
    ax_re.grid(True, alpha=0.3)
    if result.poles.size:
        ax_re.legend(fontsize=7)
    if result.growth is not None:
        plot_transition_growth(result.growth, ax_growth,
                               labels=[f"FTLE = {result.growth.ftle:+.3g} 1/s"])
    else:
        ax_growth.text(0.5, 0.5, "no zero dynamics (k = 0)", ha="center",
                       transform=ax_growth.transAxes)
    title = result.label or "zero dynamics along the trajectory"
    ax_map.set_title(title, fontsize=9)
    return tuple(np.atleast_1d(axes))
