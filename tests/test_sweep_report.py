"""The figures of a sweep: what they draw, cell by cell, and how they label it.

Each figure is drawn on axes made by :func:`zerodyn.reporting.figures.new_subplots`
(no pyplot) from a small hand-written sweep table, and read back from the artists
matplotlib holds: the image data of a heat map, the colour codes of a verdict map,
the tick labels (written with :func:`zerodyn.reporting.format.format_number`, the
formatter of every report).
"""

from __future__ import annotations

import numpy as np
import pytest

pytest.importorskip("matplotlib")
pd = pytest.importorskip("pandas")

from zerodyn.reporting.figures import new_subplots  # noqa: E402
from zerodyn.reporting.format import format_number  # noqa: E402
from zerodyn.reporting.sweep_report import (VERDICT_COLORS, plot_sweep_heatmap,  # noqa: E402
                                            plot_sweep_lines, plot_verdict_map,
                                            sweep_slice)
from zerodyn.studies.grid import VaryAxis  # noqa: E402

EI2 = VaryAxis("EI2", (20.0, 41.4, 80.0))
M2 = VaryAxis("m2", (0.5, 1.3))
K = VaryAxis("env_stiffness", (15000.0, 30000.0), scale="log")


def _table():
    rows = []
    for k in K.values:
        for m in M2.values:
            for e in EI2.values:
                rows.append({"EI2": e, "m2": m, "env_stiffness": k,
                             "value": e * 10 + m + k * 1e-6,
                             "verdict": "stable" if e < 50 else "unstable",
                             "sampled_verdict": None if m > 1 else "marginal",
                             "completed": not (e == 80.0 and m == 1.3)})
    return pd.DataFrame(rows).sample(frac=1.0, random_state=1)   # rows in any order


def _labels(ticks):
    return [t.get_text() for t in ticks]


def test_sweep_slice_holds_the_third_axis_at_its_first_value():
    table = _table()
    rows, note = sweep_slice(table, (EI2, M2, K))
    assert len(rows) == len(EI2) * len(M2)
    assert set(rows["env_stiffness"]) == {15000.0}
    assert note == f" (env_stiffness = {format_number(15000.0)})"
    rows2, note2 = sweep_slice(table, (EI2, M2))
    assert len(rows2) == len(table) and note2 == ""


def test_heatmap_puts_each_value_in_its_cell_and_labels_the_grid():
    rows, _ = sweep_slice(_table(), (EI2, M2, K))
    _, ax = new_subplots(figsize=(4, 3))
    plot_sweep_heatmap(rows, EI2, M2, "value", ax=ax, colorbar=False,
                       mark_incomplete=True)
    z = np.asarray(ax.images[0].get_array())
    expected = [[e * 10 + m + 15000.0 * 1e-6 for e in EI2.values] for m in M2.values]
    assert z.shape == (len(M2), len(EI2))
    assert np.allclose(z, expected, rtol=0, atol=1e-12)
    assert _labels(ax.get_xticklabels()) == [format_number(v) for v in EI2.values]
    assert _labels(ax.get_yticklabels()) == [format_number(v) for v in M2.values]
    # the one incomplete case (EI2 = 80, m2 = 1.3) is marked, at its cell
    marks = [(t.get_position(), t.get_text()) for t in ax.texts]
    assert marks == [((2, 1), "×")]


def test_verdict_map_colours_each_verdict_and_a_missing_one_as_failed():
    rows, _ = sweep_slice(_table(), (EI2, M2, K))
    one = rows[rows["m2"] == 0.5]
    _, ax = new_subplots(figsize=(4, 3))
    plot_verdict_map(one, (EI2,), ax=ax, legend=False)
    codes = np.asarray(ax.images[0].get_array())
    order = list(VERDICT_COLORS)
    assert codes.tolist() == [[order.index(v) for v in ("stable", "stable", "unstable")],
                              [order.index("marginal")] * 3]
    assert _labels(ax.get_xticklabels()) == [format_number(v) for v in EI2.values]
    _, ax = new_subplots(figsize=(4, 3))
    plot_verdict_map(rows, (EI2, M2), ax=ax, columns=("sampled_verdict",), legend=False)
    codes = np.asarray(ax.images[0].get_array())
    assert codes.tolist() == [[order.index("marginal")] * 3, [order.index("failed")] * 3]


def test_lines_follow_the_axis_order_and_mark_the_incomplete_case():
    rows, _ = sweep_slice(_table(), (EI2, M2, K))
    heavy = rows[rows["m2"] == 1.3]
    _, ax = new_subplots(figsize=(4, 3))
    plot_sweep_lines(heavy, EI2, ["value"], ax=ax, mark_incomplete=True)
    line, cross = ax.lines
    assert np.array_equal(line.get_xdata(), EI2.values)
    assert np.allclose(line.get_ydata(), [e * 10 + 1.3 + 0.015 for e in EI2.values],
                       rtol=0, atol=1e-12)
    assert np.array_equal(cross.get_xdata(), [80.0])


def test_axes_name_the_swept_parameter_with_its_unit():
    """EI2 in N m^2, m2 in kg, a per-link rigidity in N m^2, a ratio without a unit;
    a log axis on evenly drawn cells says so."""
    from zerodyn.reporting.sweep_report import axis_label

    assert axis_label(EI2) == "EI2 [N m^2]" and axis_label(M2) == "m2 [kg]"
    assert axis_label(VaryAxis("links.3.EI", (5.0, 20.0))) == "links.3.EI [N m^2]"
    assert axis_label(VaryAxis("N2", (50.0, 75.0))) == "N2"
    assert axis_label(K, grid=True) == "env_stiffness [N/m] (log grid)"
    rows, _ = sweep_slice(_table(), (EI2, M2, K))
    _, ax = new_subplots(figsize=(4, 3))
    plot_sweep_heatmap(rows, EI2, M2, "value", ax=ax, colorbar=False)
    assert (ax.get_xlabel(), ax.get_ylabel()) == ("EI2 [N m^2]", "m2 [kg]")
    _, ax = new_subplots(figsize=(4, 3))
    plot_sweep_lines(rows[rows["m2"] == 0.5], EI2, ["value"], ax=ax)
    assert ax.get_xlabel() == "EI2 [N m^2]"


@pytest.mark.parametrize("axes", [(EI2,), (EI2, M2)], ids=["one axis", "two axes"])
def test_verdict_figure_keeps_its_legend_clear_of_the_title(axes, tmp_path):
    """The saved verdict.png: the colour key's box and the title's box (in the saved
    figure's pixels) do not overlap (the key sat over the title's end)."""
    rows, _ = sweep_slice(_table(), (EI2, M2, K))
    rows = rows[rows["m2"] == 0.5] if len(axes) == 1 else rows
    captured = {}
    import zerodyn.reporting.sweep_report as sr

    real_save = sr.save_figure

    def save(fig, path):
        if path.name == "verdict.png":
            fig.draw_without_rendering()          # lays the figure out as saved
            captured["legend"] = fig.legends[0].get_window_extent()
            captured["title"] = fig._suptitle.get_window_extent()
        return real_save(fig, path)

    sr.save_figure = save
    try:
        sr._save_verdicts(rows, axes, "", tmp_path / "verdict.png")
    finally:
        sr.save_figure = real_save
    legend, title = captured["legend"], captured["title"]
    assert not legend.overlaps(title), (legend, title)
