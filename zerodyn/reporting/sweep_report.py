"""Figures of a parameter sweep (:mod:`zerodyn.studies.sweep`).

Three figures, each drawn against the swept parameters — lines for one parameter, a
heat map for two (with more, the first two, the others held at their first grid
value, said in the title):

* pole frequencies at t = 0 (and, for one parameter, the rate of every registered
  stability measure, :mod:`zerodyn.analysis.measures`: the largest real parts and the
  FTLE);
* the flexible controller's max position and force errors (cases whose simulation
  stopped early are marked ×);
* the verdict map: stable / marginal / unstable / failed, for each verdict the
  measures mark for it (the continuous zero dynamics and the sampled-data loop).

Every ``plot_*`` function takes an optional ``ax`` and returns what it drew on;
:func:`save_sweep_plots` writes the PNG files.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
from matplotlib.colors import BoundaryNorm, ListedColormap, LogNorm
from matplotlib.patches import Rectangle

from zerodyn.reporting.figures import _pyplot_subplots, new_subplots, save_figure
from zerodyn.reporting.format import format_number

__all__ = ["plot_sweep_lines", "plot_sweep_heatmap", "plot_verdict_map", "axis_label",
           "save_sweep_plots", "VERDICT_COLORS", "sweep_slice", "verdict_map_columns"]

#: Colours of the verdict map; ``failed`` is a case without a verdict.
VERDICT_COLORS = {"stable": "#2ca02c", "marginal": "#f2c12e", "unstable": "#d62728",
                  "failed": "#9e9e9e"}
_VERDICTS = tuple(VERDICT_COLORS)


def _freq_columns(table):
    return [c for c in table.columns if c.startswith("pole_frequency_")
            and table[c].notna().any()]


_GREEK = (("theta", "θ"), ("delta", "δ"), ("phi", "φ"))


def _mode_label(column):
    """``pole_frequency_phi2_rad_s`` -> ``ω of the φ2 mode``."""
    name = column.removeprefix("pole_frequency_").removesuffix("_rad_s")
    for word, letter in _GREEK:
        if name.startswith(word) and name[len(word):].isdigit():
            name = letter + name[len(word):]
    return f"ω of the {name} mode"


def sweep_slice(table, axes):
    """The rows to draw and a note: all rows for one or two axes; for more, the
    rows with the third and later axes at their first value.

    Parameters
    ----------
    table : DataFrame
        A sweep table.
    axes : sequence of VaryAxis
        The swept parameters, in the order of the sweep.

    Returns
    -------
    (DataFrame, str)
        The rows, and the note for a title (``" (m2 = 0.5)"``; empty for one or two
        axes).
    """
    note = ""
    if len(axes) > 2:
        fixed = {a.name: a.values[0] for a in axes[2:]}
        mask = np.ones(len(table), bool)
        for name, value in fixed.items():
            mask &= table[name].to_numpy() == value
        table = table[mask]
        note = " (" + ", ".join(f"{k} = {format_number(v)}" for k, v in fixed.items()) + ")"
    return table, note


def axis_label(axis, *, grid: bool = False) -> str:
    """The label of a swept parameter's axis: its name and unit (``EI2 [N m^2]``,
    ``links.3.EI [N m^2]``; none for a ratio), and ``(log grid)`` for a log axis
    drawn on evenly spaced cells (``grid``).

    Parameters
    ----------
    axis : VaryAxis
        The swept parameter (its ``name`` and ``scale``).
    grid : bool, keyword-only
        The values are drawn as evenly spaced cells (heat maps, verdict maps).

    Returns
    -------
    str
    """
    from zerodyn.params import LINK_FIELDS, Params

    units = {r["name"]: r["unit"] for r in Params.describe()}
    parts = axis.name.split(".")
    unit = (LINK_FIELDS[parts[2]][0] if len(parts) == 3 and parts[2] in LINK_FIELDS
            else units.get(axis.name, ""))
    label = axis.name + (f" [{unit}]" if unit and unit != "-" else "")
    return label + (" (log grid)" if grid and axis.scale == "log" else "")


def _grid(table, x_axis, y_axis, column):
    """Values of ``column`` on the (y, x) grid, NaN where there is no row."""
    out = np.full((len(y_axis.values), len(x_axis.values)), np.nan, dtype=object)
    xi = {v: i for i, v in enumerate(x_axis.values)}
    yi = {v: i for i, v in enumerate(y_axis.values)}
    for x, y, v in zip(table[x_axis.name], table[y_axis.name], table[column]):
        if x in xi and y in yi:
            out[yi[y], xi[x]] = v
    return out


def _ticks(ax, x_axis, y_axis):
    def labels(axis):
        n = len(axis.values)
        step = max(1, int(np.ceil(n / 8)))
        idx = list(range(0, n, step))
        return idx, [format_number(axis.values[i]) for i in idx]

    ix, lx = labels(x_axis)
    iy, ly = labels(y_axis)
    ax.set_xticks(ix, lx, rotation=45 if len(lx) > 5 else 0)
    ax.set_yticks(iy, ly)
    ax.set_xlabel(axis_label(x_axis, grid=True))
    ax.set_ylabel(axis_label(y_axis, grid=True))


def plot_sweep_lines(table, axis, columns, ax=None, *, labels=None, logy=False,
                     ylabel=None, mark_incomplete=False):
    """Columns of a sweep table against one swept parameter.

    Parameters
    ----------
    table : DataFrame
        A sweep table (rows in any order).
    axis : VaryAxis
        The parameter on the x axis (log scale for a log axis).
    columns : sequence of str
        The table columns to draw, one line each.
    ax : matplotlib.axes.Axes, optional
        Where to draw (default: a new figure).
    labels : sequence of str, optional
        Legend labels, one per column (default: the column names).
    logy : bool
        Log y axis (non-positive values are not drawn).
    ylabel : str, optional
        Label of the y axis.
    mark_incomplete : bool
        Mark with × the cases whose simulation stopped early.

    Returns
    -------
    matplotlib.axes.Axes
        The axes drawn on.
    """
    if ax is None:
        _, ax = _pyplot_subplots(figsize=(6, 4))
    t = table.sort_values(axis.name)
    x = t[axis.name].to_numpy(float)
    for i, col in enumerate(columns):
        y = t[col].to_numpy(float)
        if logy:
            y = np.where(y > 0, y, np.nan)
        line, = ax.plot(x, y, marker="o", ms=3,
                        label=labels[i] if labels is not None else col)
        if mark_incomplete and "completed" in t:
            bad = (t["completed"] == False).to_numpy(bool, na_value=False)  # noqa: E712
            if bad.any():
                ax.plot(x[bad], y[bad], "x", color=line.get_color(), ms=8, mew=2)
    if axis.scale == "log":
        ax.set_xscale("log")
    if logy:
        ax.set_yscale("log")
    ax.set_xlabel(axis_label(axis))
    if ylabel:
        ax.set_ylabel(ylabel)
    ax.grid(True, alpha=0.3)
    if len(columns) > 1 or labels is not None:
        ax.legend(fontsize=7)
    return ax


def plot_sweep_heatmap(table, x_axis, y_axis, column, ax=None, *, log_color=False,
                       label=None, mark_incomplete=False, colorbar=True):
    """Heat map of one column over two swept parameters (grid cells, evenly drawn;
    ticks give the values).

    Parameters
    ----------
    table : DataFrame
        A sweep table (rows in any order; a cell without a row is left blank).
    x_axis, y_axis : VaryAxis
        The parameters along x and y.
    column : str
        The numeric column to colour the cells by.
    ax : matplotlib.axes.Axes, optional
        Where to draw (default: a new figure).
    log_color : bool
        Logarithmic colour scale (non-positive values left blank).
    label : str, optional
        Colour bar label (default ``column``).
    mark_incomplete : bool
        Mark with × the cells whose simulation stopped early.
    colorbar : bool
        Draw the colour bar beside the axes.

    Returns
    -------
    matplotlib.axes.Axes
        The axes drawn on.
    """
    if ax is None:
        _, ax = _pyplot_subplots(figsize=(6, 4.5))
    z = _grid(table, x_axis, y_axis, column).astype(float)
    norm = None
    if log_color:
        z = np.where(z > 0, z, np.nan)
        if np.isfinite(z).any():
            norm = LogNorm(np.nanmin(z), max(np.nanmax(z), np.nanmin(z) * (1 + 1e-12)))
    image = ax.imshow(np.ma.masked_invalid(z), origin="lower", aspect="auto",
                      cmap="viridis", norm=norm, interpolation="nearest")
    if mark_incomplete and "completed" in table:
        done = _grid(table, x_axis, y_axis, "completed")
        for (iy, ix), v in np.ndenumerate(done):
            if v is False or v is np.False_:
                ax.text(ix, iy, "×", ha="center", va="center", color="white", fontsize=12)
    _ticks(ax, x_axis, y_axis)
    if colorbar:
        ax.figure.colorbar(image, ax=ax, label=label or column)
    return ax


def _verdict_handles():
    return [Rectangle((0, 0), 1, 1, color=VERDICT_COLORS[v]) for v in _VERDICTS]


def verdict_map_columns() -> tuple[str, ...]:
    """The verdict columns the verdict map draws: those the registered stability
    measures mark ``mapped`` (:mod:`zerodyn.analysis.measures`), the study's verdict
    first.

    Returns
    -------
    tuple of str
        ``("verdict", "sampled_verdict")`` for the shipped measures.
    """
    from zerodyn.analysis.measures import columns

    return tuple(c.key for c in columns("verdict", mapped=True))


def plot_verdict_map(table, axes, ax=None, *, columns=None, legend=True):
    """The stable / marginal / unstable / failed region.

    For one swept parameter: one row of cells per verdict column; for two: the
    verdict of ``columns[0]`` on the grid (call once per column for the others).

    Parameters
    ----------
    table : DataFrame
        A sweep table (rows in any order).
    axes : sequence of VaryAxis
        One or two (more: the first two are used).
    ax : matplotlib.axes.Axes, optional
        Where to draw (default: a new figure).
    columns : sequence of str, optional
        The verdict columns (default :func:`verdict_map_columns`: ``verdict`` of the
        continuous zero dynamics, ``sampled_verdict`` of the sampled-data loop); a
        cell whose value is not a verdict string is drawn as ``failed``.
    legend : bool
        Draw the colour key beside the axes.

    Returns
    -------
    matplotlib.axes.Axes
        The axes drawn on.
    """
    if ax is None:
        _, ax = _pyplot_subplots(figsize=(6, 4))
    columns = verdict_map_columns() if columns is None else tuple(columns)
    cmap = ListedColormap([VERDICT_COLORS[v] for v in _VERDICTS])
    norm = BoundaryNorm(np.arange(len(_VERDICTS) + 1) - 0.5, cmap.N)
    code = {v: i for i, v in enumerate(_VERDICTS)}

    def codes(values):
        return np.array([[code.get(v, code["failed"]) if isinstance(v, str)
                          else code["failed"] for v in row] for row in values], float)

    if len(axes) == 1:
        axis = axes[0]
        rows = []
        for col in columns:
            by_value = dict(zip(table[axis.name], table[col]))
            rows.append([by_value.get(v) for v in axis.values])
        ax.imshow(codes(rows), origin="lower", aspect="auto", cmap=cmap, norm=norm,
                  interpolation="nearest")
        n = len(axis.values)
        step = max(1, int(np.ceil(n / 10)))
        idx = list(range(0, n, step))
        ax.set_xticks(idx, [format_number(axis.values[i]) for i in idx],
                      rotation=45 if len(idx) > 5 else 0)
        ax.set_yticks(range(len(columns)), [c.replace("_", " ") for c in columns])
        ax.set_xlabel(axis_label(axis, grid=True))
    else:
        x_axis, y_axis = axes[0], axes[1]
        ax.imshow(codes(_grid(table, x_axis, y_axis, columns[0])), origin="lower",
                  aspect="auto", cmap=cmap, norm=norm, interpolation="nearest")
        _ticks(ax, x_axis, y_axis)
        ax.set_title(columns[0].replace("_", " "), fontsize=9)
    if legend:
        ax.legend(_verdict_handles(), _VERDICTS, fontsize=7, loc="upper left",
                  bbox_to_anchor=(1.01, 1), borderaxespad=0)
    return ax


def _save_poles(t, axes, note, path):
    freqs = _freq_columns(t)
    if len(axes) == 1:
        fig, (a0, a1) = new_subplots(2, 1, figsize=(7, 6), sharex=True)
        if freqs:
            plot_sweep_lines(t, axes[0], freqs, ax=a0,
                             labels=[_mode_label(c) for c in freqs],
                             ylabel="pole frequency at t = 0 [rad/s]")
        from zerodyn.analysis.measures import columns

        rates = columns("rate")
        plot_sweep_lines(t, axes[0], [c.key for c in rates], ax=a1,
                         labels=[c.label for c in rates], ylabel="growth [1/s]")
        a1.axhline(0.0, color="k", lw=0.6)
        a0.set_xlabel("")
    else:
        n = max(1, len(freqs))
        fig, axs = new_subplots(1, n, figsize=(5.5 * n, 4.5), squeeze=False)
        for a, col in zip(axs[0], freqs):
            plot_sweep_heatmap(t, axes[0], axes[1], col, ax=a,
                               label=f"{_mode_label(col)} at t = 0 [rad/s]")
        if not freqs:
            axs[0][0].text(0.5, 0.5, "no pole frequencies (all cases failed)",
                           ha="center", va="center", transform=axs[0][0].transAxes)
    fig.suptitle("Zero-dynamics pole frequencies" + note)
    return save_figure(fig, path)


def _save_errors(t, axes, note, path):
    cols = [("max_position_error_m", "max |e_P| [m]"), ("max_force_error_n",
                                                        "max |e_F| [N]")]
    if len(axes) == 1:
        fig, axs = new_subplots(2, 1, figsize=(7, 6), sharex=True)
        for a, (col, label) in zip(axs, cols):
            plot_sweep_lines(t, axes[0], [col], ax=a, logy=True, ylabel=label,
                             mark_incomplete=True)
        axs[0].set_xlabel("")
    else:
        fig, axs = new_subplots(1, 2, figsize=(11, 4.5))
        for a, (col, label) in zip(axs, cols):
            plot_sweep_heatmap(t, axes[0], axes[1], col, ax=a, log_color=True,
                               label=label, mark_incomplete=True)
    fig.suptitle("Flexible controller: max tracking errors (× = stopped early)" + note)
    return save_figure(fig, path)


def _save_verdicts(t, axes, note, path):
    if len(axes) == 1:
        fig, ax = new_subplots(figsize=(7, 2.6))
        plot_verdict_map(t, axes, ax=ax, legend=False)
    else:
        cols = verdict_map_columns()
        fig, axs = new_subplots(1, len(cols), figsize=(5.5 * len(cols), 4.5),
                                squeeze=False)
        for a, col in zip(axs[0], cols):
            plot_verdict_map(t, axes[:2], ax=a, columns=(col,), legend=False)
    fig.legend(_verdict_handles(), _VERDICTS, loc="outside lower center", ncols=4, fontsize=8)
    fig.suptitle("Zero-dynamics verdict (continuous eq 34; sampled-data loop)" + note)
    return save_figure(fig, path)


def save_sweep_plots(table, axes, out_dir, *, simulate=True) -> dict:
    """Write the sweep figures to ``out_dir`` as PNG.

    Parameters
    ----------
    table : DataFrame
        The table of :func:`zerodyn.studies.sweep.run_sweep`.
    axes : sequence of VaryAxis
        The swept parameters (one: line plots; two or more: heat maps).
    out_dir : str or Path
        The folder the PNG files go to (created if missing).
    simulate : bool
        Whether the cases ran the simulation (otherwise no error figure).

    Returns
    -------
    dict
        ``{'poles': path, 'errors': path, 'verdict': path}`` (no ``errors``
        without simulation).
    """
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    axes = tuple(axes)
    t, note = sweep_slice(table, axes)
    paths = {"poles": _save_poles(t, axes[:2], note, out_dir / "poles.png")}
    if simulate:
        paths["errors"] = _save_errors(t, axes[:2], note, out_dir / "errors.png")
    paths["verdict"] = _save_verdicts(t, axes[:2], note, out_dir / "verdict.png")
    return paths
