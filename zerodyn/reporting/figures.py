"""Figures of a task run and of its zero dynamics.

The figure modules of :mod:`zerodyn.reporting` (this one, :mod:`.sweep_report`,
:mod:`.engine_figures` and the report's own figures in :mod:`.report`) import
matplotlib; no room to their left does.

Every ``plot_*`` function takes an optional ``ax`` (or ``axes``) and returns what it
drew on; only when no axes are given does it ask :mod:`matplotlib.pyplot` for a new
figure (so that a notebook shows it). ``save_*`` functions draw on a
:class:`matplotlib.figure.Figure` of their own, outside pyplot, and write it to a
file. No module selects a backend: the user's backend is left as it is.
"""

from __future__ import annotations

import os

import numpy as np
from matplotlib.figure import Figure

__all__ = ["plot_tracking_errors", "plot_pole_map", "plot_poles_vs_time",
           "plot_transition_growth", "save_pole_figure", "save_tracking_figure",
           "tracking_figure", "save_figure", "new_figure", "new_subplots",
           "upper_half_poles"]


def new_figure(*, figsize, layout="constrained") -> Figure:
    """A figure outside pyplot (no backend involved until it is saved).

    Parameters
    ----------
    figsize : (float, float)
        Width and height [inch].
    layout : {'constrained', 'tight', None}
        Layout engine, as for :class:`matplotlib.figure.Figure` (default: constrained,
        which also lets :func:`save_figure` write the figure in one drawing).

    Returns
    -------
    Figure
    """
    return Figure(figsize=figsize, layout=layout)


def new_subplots(nrows=1, ncols=1, *, figsize, layout="constrained", sharex=False,
                 squeeze=True):
    """A figure outside pyplot and its grid of axes, as ``pyplot.subplots`` returns them.

    Parameters
    ----------
    nrows, ncols : int
        Rows and columns of the grid of axes.
    figsize : (float, float)
        Width and height [inch].
    layout : {'constrained', 'tight', None}
        Layout engine, as for :class:`matplotlib.figure.Figure` (default: constrained).
    sharex : bool
        The axes share their x axis.
    squeeze : bool
        A 1×1 grid gives one Axes, a single row or column a 1-D array (as pyplot).

    Returns
    -------
    (Figure, Axes or ndarray of Axes)
    """
    fig = new_figure(figsize=figsize, layout=layout)
    return fig, fig.subplots(nrows, ncols, sharex=sharex, squeeze=squeeze)


def _pyplot_subplots(nrows=1, ncols=1, *, figsize, sharex=False):
    """New figure and axes from pyplot: for a ``plot_*`` call given no axes."""
    import matplotlib.pyplot as plt

    return plt.subplots(nrows, ncols, figsize=figsize, sharex=sharex)


def save_figure(fig, path) -> str:
    """Write ``fig`` to ``path`` (PNG, 120 dpi) and release it.

    A figure with a layout engine (those of :func:`new_figure`) is written as laid
    out, in one drawing; one without is cropped to its drawn extent
    (``bbox_inches="tight"``, which draws it twice). A figure that pyplot manages is
    closed; one of :func:`new_figure` needs no closing.

    Parameters
    ----------
    fig : Figure
        The figure to write (closed afterwards if pyplot manages it).
    path : str or Path
        The PNG file.

    Returns
    -------
    str
        ``path``.
    """
    from zerodyn.files import atomic_file

    laid_out = fig.get_layout_engine() is not None
    bbox = None if laid_out else "tight"
    if isinstance(path, (str, os.PathLike)):
        with atomic_file(path) as tmp:       # a full disk leaves no truncated image
            fig.savefig(tmp, dpi=120, bbox_inches=bbox)
    else:                                    # a file object of the caller's
        fig.savefig(path, dpi=120, bbox_inches=bbox)
    if getattr(fig.canvas, "manager", None) is not None:
        import matplotlib.pyplot as plt

        plt.close(fig)
    return str(path)


def plot_tracking_errors(result, axes=None):
    """Position error along the surface and force error against time (Fig. 7–10).

    Parameters
    ----------
    result : zerodyn.task.TaskResult
        A run of the task (its position and force errors).
    axes : sequence of two Axes, optional
        Position error above, force error below (default: a new pyplot figure).

    Returns
    -------
    sequence of two Axes
    """
    if axes is None:
        _, axes = _pyplot_subplots(2, 1, figsize=(7, 5), sharex=True)
    name = {"flexible": "proposed (flexible) controller",
            "rigid": "rigid-manipulator controller"}.get(result.controller, result.controller)
    axes[0].plot(result.time, result.position_error * 1e3, lw=0.9)
    axes[0].set_ylabel("position error e_P [mm]")
    axes[0].set_title(f"{name}: tracking errors"
                      + ("" if result.completed else f" (stopped at {result.t_end:.3f} s)"))
    axes[1].plot(result.time, result.force_error, lw=0.9, color="tab:red")
    axes[1].set_ylabel("force error e_F [N]")
    axes[1].set_xlabel("time [s]")
    for ax in axes:
        ax.grid(True, alpha=0.3)
    return axes


def tracking_figure(result):
    """Figure of :func:`plot_tracking_errors` (outside pyplot).

    Parameters
    ----------
    result : zerodyn.task.TaskResult
        A run of the task (its position and force errors).

    Returns
    -------
    Figure
    """
    fig, axes = new_subplots(2, 1, figsize=(7, 5), sharex=True)
    plot_tracking_errors(result, axes=axes)
    return fig


def save_tracking_figure(result, path) -> str:
    """Figure of :func:`plot_tracking_errors` written to ``path``.

    Parameters
    ----------
    result : zerodyn.task.TaskResult
        A run of the task (its position and force errors).
    path : str or Path
        The PNG file.

    Returns
    -------
    str
        ``path``.
    """
    return save_figure(tracking_figure(result), path)


def plot_pole_map(frozen, ax=None, *, sampled=None, marker_size=6, colorbar=True):
    """Paths of the frozen-time poles in the complex plane, coloured by time (Fig. 6).

    Parameters
    ----------
    frozen : FrozenPoles or sequence of FrozenPoles
        Frozen-time poles of one or more cases (one colour each).
    ax : Axes, optional
        Default: a new pyplot figure.
    sampled : SampledPoles, optional
        Adds the sampled-data poles (one marker per period) and the continuous
        closed-loop poles.
    marker_size : float
        Size of the frozen-time markers [pt²].
    colorbar : bool
        Adds the colour bar of time along the task.

    Returns
    -------
    Axes
    """
    if ax is None:
        _, ax = _pyplot_subplots(figsize=(6, 5))
    cases = frozen if isinstance(frozen, (list, tuple)) else [frozen]
    markers = ["o", "s", "^", "D"]
    sc = None
    for k, fp in enumerate(cases):
        tt = np.repeat(fp.times, fp.poles.shape[1])
        sc = ax.scatter(fp.poles.real.ravel(), fp.poles.imag.ravel(), c=tt, cmap="viridis",
                        s=marker_size, marker=markers[k % 4], label=fp.label or None)
    if sampled is not None:
        for j, (T, P) in enumerate(sorted(sampled.sampled.items())):
            ax.scatter(P.real.ravel(), P.imag.ravel(), s=14, facecolors="none",
                       edgecolors=f"C{j + 1}", marker="o",
                       label=f"sampled-data closed loop, T = {T * 1e3:g} ms")
    ax.axvline(0.0, color="k", lw=0.6)
    ax.set_xlabel("real part [1/s]")
    ax.set_ylabel("imaginary part [rad/s]")
    ax.grid(True, alpha=0.3)
    if sc is not None and colorbar:
        ax.figure.colorbar(sc, ax=ax, label="time along the task [s]")
    ax.legend(loc="center left", fontsize=7)
    return ax


def upper_half_poles(poles) -> np.ndarray:
    """The upper half of each row of poles sorted by imaginary part.

    Parameters
    ----------
    poles : array_like, shape (N, nz), complex
        Rows sorted by imaginary part, as in ``FrozenPoles.poles`` (and the matched
        ``SampledPoles.sampled``, ordered like them).

    Returns
    -------
    ndarray, shape (N, nz // 2), complex
        One pole of each conjugate (or ±σ real) pair, for any zero-dynamics dimension nz.
    """
    poles = np.asarray(poles)
    return poles[:, poles.shape[1] // 2:]


def plot_poles_vs_time(frozen, axes=None, *, sampled=None):
    """Pole frequencies |Im p| and real parts against time.

    Parameters
    ----------
    frozen : FrozenPoles or sequence of FrozenPoles
        Frozen-time poles of one or more cases (one colour each).
    axes : two Axes, optional
        Frequencies above, real parts below (default: a new pyplot figure).
    sampled : SampledPoles, optional
        Adds the sampled-data closed loop's real parts (markers).

    Returns
    -------
    two Axes
    """
    if axes is None:
        _, axes = _pyplot_subplots(2, 1, figsize=(7, 5), sharex=True)
    cases = frozen if isinstance(frozen, (list, tuple)) else [frozen]
    for k, fp in enumerate(cases):
        upper = upper_half_poles(fp.poles)
        for j in range(upper.shape[1]):
            lab = fp.label if j == 0 else None
            axes[0].plot(fp.times, np.abs(upper[:, j].imag), color=f"C{k}", lw=1, label=lab)
            axes[1].plot(fp.times, upper[:, j].real, color=f"C{k}", lw=1, label=lab)
    if sampled is not None:
        for j, (T, P) in enumerate(sorted(sampled.sampled.items())):
            up = upper_half_poles(P)
            axes[1].plot(sampled.times, up.real, ls="none", marker="o", ms=3,
                         color=f"C{len(cases) + j}")
            axes[1].plot([], [], ls="none", marker="o", ms=3, color=f"C{len(cases) + j}",
                         label=f"sampled-data closed loop, T = {T * 1e3:g} ms"
                         + (f" ({cases[0].label})" if cases[0].label else ""))
    axes[0].set_ylabel("frequency |Im p| [rad/s]")
    axes[1].set_ylabel("real part [1/s]")
    axes[1].set_xlabel("time [s]")
    axes[1].axhline(0.0, color="k", lw=0.6)
    for ax in axes:
        ax.grid(True, alpha=0.3)
    axes[1].legend(fontsize=7)
    return axes


def plot_transition_growth(growths, ax=None, *, labels=None):
    """‖Φ(t, 0)‖ in modal coordinates against time for one or several cases.

    On a log axis; when a norm exceeds 1e100 (an unstable case, possibly beyond the
    range of a float) log10 ‖Φ‖ is drawn on a linear axis instead.

    Parameters
    ----------
    growths : TransitionGrowth or sequence of TransitionGrowth
        ‖Φ(t, 0)‖ of one or more cases.
    ax : Axes, optional
        Default: a new pyplot figure.
    labels : sequence of str, optional
        One legend entry per case.

    Returns
    -------
    Axes
    """
    if ax is None:
        _, ax = _pyplot_subplots(figsize=(7, 3))
    growths = growths if isinstance(growths, (list, tuple)) else [growths]
    huge = any(not np.all(np.asarray(growth.norms) < 1e100) for growth in growths)
    for k, growth in enumerate(growths):
        lab = labels[k] if labels else None
        if huge:
            logs = growth.log_norms if growth.log_norms is not None else np.log(growth.norms)
            ax.plot(growth.times, np.asarray(logs) / np.log(10.0), label=lab)
        else:
            ax.semilogy(growth.times, growth.norms, label=lab)
    ax.set_xlabel("time [s]")
    ax.set_ylabel("log10 ‖Φ(t, 0)‖ (modal norm)" if huge else "‖Φ(t, 0)‖ (modal norm)")
    ax.grid(True, which="both", alpha=0.3)
    if labels:
        ax.legend(fontsize=7)
    return ax


def save_pole_figure(study, path, *, tracking=None) -> str:
    """Pole map, poles against time and transition growth of a zero-dynamics study.

    Parameters
    ----------
    study : ZeroDynamicsStudy
        The zero-dynamics study of a parameter set.
    path : str or Path
        The image file (.png, .pdf or .svg).
    tracking : TaskResult, optional
        Adds the tracking error of the same run beneath (as Fig. 6 next to Fig. 7).

    Returns
    -------
    str
        ``path``.
    """
    rows = 4 if tracking is not None else 3
    fig = new_figure(figsize=(12, 3.2 * rows))
    grid = fig.add_gridspec(rows, 2)
    plot_pole_map(study.frozen, fig.add_subplot(grid[:2, 0]), sampled=study.sampled)
    ax1 = fig.add_subplot(grid[0, 1])
    ax2 = fig.add_subplot(grid[1, 1], sharex=ax1)
    plot_poles_vs_time(study.frozen, axes=(ax1, ax2), sampled=study.sampled)
    plot_transition_growth(study.growth, fig.add_subplot(grid[2, :]),
                           labels=[f"FTLE = {study.growth.ftle:+.3g} 1/s"])
    if tracking is not None:
        ax = fig.add_subplot(grid[3, :])
        ax.plot(tracking.time, tracking.position_error * 1e3, lw=0.8)
        ax.set_ylabel("e_P [mm]")
        ax.set_xlabel("time [s]")
        ax.grid(True, alpha=0.3)
    fig.suptitle(f"Zero dynamics: {study.frozen.label}; verdict {study.verdict} "
                 f"(sampled at {study.sampling_period * 1e3:g} ms: {study.sampled_verdict})")
    return save_figure(fig, path)
