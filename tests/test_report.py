"""zerodyn report: files, numbers consistent with summary.json, offline HTML in a browser."""

import json

import pytest

from zerodyn.params import Params
from zerodyn.reporting.report import build_report

from browser import render, screenshot


@pytest.fixture(scope="module")
def report(tmp_path_factory):
    out = tmp_path_factory.mktemp("report")
    return build_report(Params(), out, points=41)


def test_report_files_exist(report):
    for name in ("report.html", "report.md", "summary.json", "pole_map.png",
                 "poles_vs_time.png", "transition_growth.png", "flexible_errors.png",
                 "rigid_errors.png", "crosscheck.png"):
        assert (report.out_dir / name).stat().st_size > 1000, name


def test_summary_holds_the_numbers_the_report_states(report):
    s = json.loads(report.summary_path.read_text())
    md = report.markdown.read_text()
    nd = s["zero_dynamics_no_damping"]
    assert s["errors"] == []
    assert f"Zero dynamics of eq (34), no damping: {nd['verdict']}" in md
    assert f"{s['flexible']['max_position_error_m']:.3e}" in md
    for w in nd["frequencies_rad_s_at_t0"]:
        assert f"±{w:.3f}i" in md
    assert s["parameters_digest"] in md and s["parameters_digest"] == Params().digest()
    assert {"numpy", "scipy", "sympy", "control"} <= set(s["versions"])
    assert "Im1" in s["assumed_parameters"] and "m2" not in s["assumed_parameters"]
    # the comparison table names each paper value and says where it differs
    assert {r["quantity"] for r in s["comparison"]} >= {
        "largest position error (flexible) [m]", "largest force error (flexible) [N]"}


def test_html_is_self_contained(report):
    text = report.html.read_text()
    assert "http://" not in text and "https://" not in text
    assert text.count("data:image/png;base64,") == 6


@pytest.mark.browser
def test_report_renders_in_headless_chromium_with_every_image(report, tmp_path):
    r = render(report.html, tmp_path)
    assert r["images"] == 6
    assert r["loaded"] == r["images"]
    assert r["height"] > 2000
    png = screenshot(report.html, tmp_path, tmp_path / "report.png")
    assert png.stat().st_size > 20_000


def test_a_failing_step_keeps_what_finished(tmp_path, monkeypatch):
    import zerodyn.task

    def boom(*args, **kwargs):
        raise RuntimeError("simulated failure")

    monkeypatch.setattr(zerodyn.task, "simulate_task", boom)
    with pytest.raises(RuntimeError, match="simulated failure"):
        build_report(Params(), tmp_path, points=11)
    assert [p.name for p in tmp_path.iterdir()] == ["incomplete"]   # nothing beside it
    s = json.loads((tmp_path / "incomplete" / "summary.json").read_text())
    assert "zero dynamics (no_damping)" in s["completed_steps"]
    assert "zero_dynamics_no_damping" in s and s["errors"][-1].endswith("simulated failure")
    assert s["complete"] is False and s["incomplete"].endswith("simulated failure")
    assert "incomplete" in (tmp_path / "incomplete" / "report.md").read_text()


def test_a_figure_that_cannot_be_drawn_is_named_and_the_report_written(tmp_path,
                                                                       monkeypatch):
    """Drawn in this process (one core), the transition figure fails: the report is
    complete without it, names it under the failed steps, and keeps the others."""
    import zerodyn.reporting.drawing as drawing
    import zerodyn.reporting.report as report_module

    def boom(studies):
        raise RuntimeError("no ink")

    monkeypatch.setattr(drawing, "available_cores", lambda: 1)
    monkeypatch.setattr(report_module, "_growth_figure", boom)
    result = build_report(Params(), tmp_path, points=11)
    s = json.loads((tmp_path / "summary.json").read_text())
    assert s["errors"] == ["figure transition_growth.png: RuntimeError: no ink"]
    assert "transition" not in s["figures"] and len(s["figures"]) == 5
    assert not (tmp_path / "transition_growth.png").exists()
    md = (tmp_path / "report.md").read_text()
    assert "![transition growth]" not in md and "![pole map](pole_map.png)" in md
    assert "* figure transition_growth.png: RuntimeError: no ink" in md
    assert result.report.complete and "figures" in s["completed_steps"]


def test_three_link_report_through_the_command(tmp_path, capsys):
    """An arm of three links: the report is written, its summary is strict JSON, the
    command's summary gives the frozen poles at rest (the 2-link closed form does not
    apply) and exits 0."""
    from zerodyn.cli import main
    from zerodyn.params import shipped_configs

    text = shipped_configs()["three-link"].read_text()
    assert 'elbow = "negative"' in text
    config = tmp_path / "short.toml"
    config.write_text(text.replace('elbow = "negative"', 'elbow = "negative"\nt_end = 0.6'))
    out = tmp_path / "three"
    assert main(["report", "--config", str(config), "--out", str(out), "--points", "11"]) == 0
    printed = capsys.readouterr().out
    assert "(frozen, t = 0)" in printed and "closed form" not in printed
    s = json.loads((out / "summary.json").read_text(),
                   parse_constant=lambda c: pytest.fail(f"summary.json holds {c}"))
    assert s["errors"] == [] and s["closed_form_frequencies_rad_s"] is None
    nd = s["zero_dynamics_no_damping"]
    assert len(nd["frequencies_rad_s_at_t0"]) == 4          # 8-dim zero dynamics: 4 pairs
    assert "3 links" in (out / "report.md").read_text()


@pytest.fixture(scope="module")
def three_link(tmp_path_factory):
    """The short three-link report (t_end = 0.6 s, 11 points) and its summary."""
    from zerodyn.params import load_params, shipped_configs

    root = tmp_path_factory.mktemp("three")
    text = shipped_configs()["three-link"].read_text()
    config = root / "short.toml"
    config.write_text(text.replace('elbow = "negative"', 'elbow = "negative"\nt_end = 0.6'))
    r = build_report(load_params(config), root / "out", points=11)
    return r, json.loads(r.summary_path.read_text()), r.markdown.read_text()


def test_structure_line_prints_ranks_plainly(report, three_link):
    import re

    for md in (report.markdown.read_text(), three_link[2]):
        assert "rank(J M⁻¹ D) = [" not in md and "rank [" not in md
        assert re.search(r"rank\(J M⁻¹ D\) = \d(–\d)? when deflected", md)
        assert re.search(r"J̃_P M0⁻¹ D has rank \d(–\d)? \(smallest", md)


def test_three_link_structure_names_the_tip_outputs_and_all_task_degrees(three_link,
                                                                         capsys):
    from zerodyn.cli import main

    r, s, md = three_link
    st = s["structure"]
    assert "relative degree of the tip outputs (4, 4)" in md
    assert main(["model", "--config", str(r.out_dir.parent / "short.toml"), "--json"]) == 0
    model = json.loads(capsys.readouterr().out)
    assert st["outputs"] == model["outputs"] and "theta2" in st["outputs"]
    assert st["relative_degrees"] == model["relative_degrees"]
    assert "relative degrees of all task outputs at rest: " + ", ".join(
        f"{o} {d}" for o, d in zip(model["outputs"], model["relative_degrees"])) in md


def test_crosscheck_names_the_coordinates_the_study_used(report, three_link):
    _, s, md = three_link
    names = s["zero_dynamics_no_damping"]["internal_coordinates"][:2]
    assert names == ["delta2", "phi1"]
    assert s["crosscheck"]["coordinates"] == names
    assert "Relative error of δ2, φ1 predicted" in md and "φ1, φ2" not in md
    # the paper's arm keeps its keys, and its first coordinates are φ1, φ2
    p = json.loads(report.summary_path.read_text())["crosscheck"]
    assert p["coordinates"] == ["phi1", "phi2"]
    assert {"relative_error_phi", "relative_error_phi_first_75_percent",
            "max_phi_simulated_rad"} <= set(p)
    assert "Relative error of φ1, φ2 predicted" in report.markdown.read_text()


def test_paper_prose_only_in_the_paper_arms_report(report, three_link):
    md = three_link[2]
    assert "For the paper's configuration" not in md
    assert "paper's continuous analysis" not in md
    assert "For the paper's configuration" in report.markdown.read_text()


def test_pole_map_right_panel_holds_the_upper_poles_for_any_dimension():
    """Eight-dimensional zero dynamics: the right panel shows 4 poles per time, all in
    the upper half-plane (the upper half of each row sorted by imaginary part)."""
    from types import SimpleNamespace

    import numpy as np

    from zerodyn.analysis.poles import FrozenPoles, sorted_by_imag
    from zerodyn.reporting.report import _pole_map_figure

    t = np.linspace(0.0, 1.0, 5)
    w = np.array([20.0, 150.0, 235.0, 300.0])        # as the three-link arm at rest
    rows = [sorted_by_imag(np.r_[-0.1 + 1j * w * (1 + 0.01 * k), -0.1 - 1j * w * (1 + 0.01 * k)])
            for k in range(len(t))]
    studies = {key: SimpleNamespace(frozen=FrozenPoles(t, np.array(rows), key), sampled=None)
               for key in ("no_damping", "damping_plant", "damping_both")}
    fig = _pole_map_figure(studies)
    for line in fig.axes[2].get_lines()[:3]:
        y = np.asarray(line.get_ydata())
        assert y.size == 4 * len(t) and np.all(y > 0)
        assert sorted(y[:4]) == pytest.approx(w)
        lo, hi = fig.axes[2].get_ylim()
        assert lo <= y.min() and y.max() <= hi        # no pole cropped by the view


# ------------------------------------------------------------ the report object
#: The keys of summary.json before the report became one object: users parse them,
#: so every one of them stays (new keys may be added).
SUMMARY_KEYS = {"zerodyn_version", "versions", "parameters", "parameters_digest",
                "assumed_parameters", "study_damping_ratio", "errors",
                "zero_dynamics_no_damping", "zero_dynamics_damping_plant",
                "zero_dynamics_damping_both", "completed_steps",
                "closed_form_frequencies_rad_s", "closed_form_real_poles_per_s",
                "per_link_estimates_rad_s", "structure", "other_stiffness_model", "aliasing",
                "flexible", "rigid", "crosscheck", "figures", "comparison", "wall_time_s"}
CASE_KEYS = {"max_real_part", "frequencies_rad_s_at_t0", "frequency_ranges_rad_s",
             "ftle_per_s", "transition_max_norm", "sampled_max_real_part_by_period",
             "continuous_closed_loop_max_real_part", "transform_min_singular_value",
             "verdict", "frozen_verdict", "sampled_verdict", "damping_ratio", "damping_in",
             "growth_threshold_per_s", "servo_poles", "wall_time_s", "internal_coordinates",
             "poles_at_t0"}


def _json(d):
    """``d`` as summary.json holds it (tuples as lists)."""
    return json.loads(json.dumps(d))


@pytest.mark.parametrize("which", ["paper", "three-link"])
def test_summary_json_is_the_report_object_and_reads_back(which, report, three_link):
    from zerodyn.reporting.stability_report import StabilityReport

    result = report if which == "paper" else three_link[0]
    s = json.loads(result.summary_path.read_text())
    assert SUMMARY_KEYS <= set(s)
    for key in ("no_damping", "damping_plant", "damping_both"):
        assert set(s[f"zero_dynamics_{key}"]) == CASE_KEYS
    assert set(s["timings_s"]) == set(s["completed_steps"])
    assert _json(result.report.to_dict()) == s
    back = StabilityReport.from_dict(s)
    assert _json(back.to_dict()) == s
    assert back.to_markdown() == result.markdown.read_text()
    assert back.summary_lines() == result.report.summary_lines()


def test_to_pandas_holds_every_number_of_the_summary(report):
    df = report.report.to_pandas()
    assert list(df.columns) == ["part", "quantity", "value"]
    s = report.summary
    row = df[(df.part == "flexible") & (df.quantity == "max_position_error_m")]
    assert row.value.item() == s["flexible"]["max_position_error_m"]
    row = df[(df.part == "zero_dynamics_no_damping")
             & (df.quantity == "frequencies_rad_s_at_t0[1]")]
    assert row.value.item() == s["zero_dynamics_no_damping"]["frequencies_rad_s_at_t0"][1]
    assert df[df.part == "parameters_digest"].value.item() == s["parameters_digest"]


def test_a_failed_study_is_rendered_as_failed(report):
    """A report whose cross-check failed: no cross-check section or figure, the failure
    listed in Markdown, HTML and the console summary, the rest rendered."""
    from dataclasses import replace

    from zerodyn.reporting.stability_report import StabilityReport

    error = "cross-check: RuntimeError: the run has no force error"
    figures = {k: v for k, v in report.report.figures.items() if k != "crosscheck"}
    rep = replace(report.report, crosscheck=None, figures=figures, errors=(error,))
    md = rep.to_markdown()
    assert "## Steps that failed" in md and f"* {error}" in md
    assert "## Cross-check" not in md and "crosscheck.png" not in md
    assert "## Tracking (Fig. 7–10)" in md
    page = rep.to_html(report.out_dir)
    assert error in page and page.count("data:image/png;base64,") == 5
    assert f"  failed: {error}" in rep.summary_lines()
    s = _json(rep.to_dict())
    assert "crosscheck" not in s and s["errors"] == [error]
    assert StabilityReport.from_dict(s).to_markdown() == md


def test_a_report_without_its_simulations_is_incomplete(report):
    from dataclasses import replace

    steps = report.report.completed_steps[:4]
    rep = replace(report.report, tracking=None, crosscheck=None, figures=None,
                  completed_steps=steps, errors=("RuntimeError: solver failed",))
    md = rep.to_markdown()
    assert md.startswith("# zerodyn stability report (incomplete)")
    assert "A step failed: RuntimeError: solver failed" in md
    assert ", ".join(steps) in md
    s = _json(rep.to_dict())
    assert "flexible" not in s and "comparison" not in s and "figures" not in s
    assert s["completed_steps"] == list(steps)
    # the console still says what was found
    assert any(line.startswith("  zero dynamics (no damping):")
               for line in rep.summary_lines())
    assert not any("controller" in line for line in rep.summary_lines())


def test_figure_numbers_and_paper_labels_only_for_the_paper_arm(report, three_link):
    paper_md, three_md = report.markdown.read_text(), three_link[2]
    for label in ("## Zero dynamics (Fig. 6)", "## Tracking (Fig. 7–10)",
                  "| flexible (paper) |", "| rigid (ref. [2]) |"):
        assert label in paper_md
        assert label not in three_md
    assert "## Zero dynamics\n" in three_md and "## Tracking\n" in three_md
    assert "| flexible | yes |" in three_md


def test_comparison_states_the_papers_values_from_one_place(report):
    from zerodyn.reporting import paper

    rows = {r.quantity: r for r in report.report.comparison()}
    assert rows["largest position error (flexible) [m]"].paper == paper.MAX_POSITION_ERROR.short
    assert rows["largest force error (flexible) [N]"].paper == paper.MAX_FORCE_ERROR.short
    assert (rows["undamped zero-dynamics poles [rad/s]"].paper
            == paper.ZERO_DYNAMICS_FREQUENCIES.short)
    f = report.summary["flexible"]
    # the agreement band is a factor 2 around the published value
    ratio = f["max_position_error_m"] / paper.MAX_POSITION_ERROR.value
    assert rows["largest position error (flexible) [m]"].agrees == (0.5 <= ratio <= 2.0)
    assert paper.PAPER_VALUES["zero_dynamics_frequencies_rad_s"] == [160.0, 200.0]


def test_console_summary_is_the_reports(report, three_link):
    lines = report.summary_lines()
    assert lines[0] == f"zerodyn report written to {report.html}"
    assert lines[-1] == f"  also: {report.markdown}, {report.summary_path}"
    s = report.summary
    assert any("(closed form)" in line for line in lines)
    assert any(f"max |e_P| {s['flexible']['max_position_error_m']:.3e} m" in line
               for line in lines)
    assert any("(frozen, t = 0)" in line for line in three_link[0].summary_lines())


# ------------------------------------------------ sentences computed for the arm
def test_per_link_law_is_the_closed_form_of_the_paper_arm_and_named_as_such(report):
    """For two links the per-link law ω_i² = k_i/I_i* is the closed form (both pairs
    flagged as zero-dynamics poles at rest); the bending estimate without the rotor
    of motor 2 equals link 2's pair only (I2* = I2), as the report says."""
    import numpy as np

    from zerodyn.analysis.closed_form import zero_dynamics_frequencies

    s = report.summary
    law = np.sqrt(s["per_link_law_omega_squared"])
    np.testing.assert_allclose(np.sort(law), zero_dynamics_frequencies(Params()),
                               rtol=1e-12)
    assert s["per_link_law_at_rest"] == [True, True]
    md = report.markdown.read_text()
    assert "Each is a zero-dynamics pole pair at rest" in md
    assert "it equals the law for link 2 (I_i* = I_i)" in md
    assert "the same number in the decoupled stiffness model" in md


def test_three_link_report_keeps_no_paper_comparison_and_lists_poles_by_rank(three_link):
    """The n-link report's summary.json keeps no comparison with the paper (the report
    shows none); the list of frequencies at t = 0 lines up with the ranges, pair by
    pair; the per-link law is computed and, with θ2 held, none of its pairs is a
    zero-dynamics pole (docs/theory_n_links.rst), which the report says."""
    _, s, md = three_link
    assert s["comparison"] == []
    nd = s["zero_dynamics_no_damping"]
    # unstable continuous zero dynamics; the sampled loop grows faster, and says so
    if nd["verdict"] == "unstable" and nd["sampled_max_real_part_by_period"]["0.002"] > (
            nd["continuous_closed_loop_max_real_part"] + nd["growth_threshold_per_s"]):
        assert "sampled every 2 ms it grows faster" in md and "does not see" not in md
    assert len(nd["frequencies_rad_s_at_t0"]) == len(nd["frequency_ranges_rad_s"])
    for w, (lo, hi) in zip(nd["frequencies_rad_s_at_t0"], nd["frequency_ranges_rad_s"]):
        assert lo <= w <= hi
    assert len(s["per_link_law_omega_squared"]) == 3
    assert s["per_link_law_at_rest"] == [False, False, False]
    assert "None of them is a zero-dynamics pole at rest" in md
    assert "2-link closed form does not apply" not in md


def test_a_stopped_run_is_reported_with_its_stop_and_no_last_second(tmp_path):
    """The unstable arm ((N2 - 1) Im2 > I1) over 0.5 s: the flexible run stops; the
    verdict gives the stop time and reason and measures no 'last second'; the
    sampled-data sentence does not claim a pole the continuous analysis misses; the
    cross-check's large error is read with the run's facts."""
    from zerodyn.reporting.stability_report import COMPLETED_MEANS

    r = build_report(Params(Im2=3e-4, t_end=0.5), tmp_path / "r", points=11)
    s, md = r.summary, r.markdown.read_text()
    f = s["flexible"]
    assert not f["completed"] and f["t_end_s"] < 0.5
    assert "late_oscillation_rad_s" not in f and f["oscillation_span_s"][1] == pytest.approx(
        f["contact_lost_s"])
    assert f["completed_means"] == COMPLETED_MEANS and f"Completed means: {COMPLETED_MEANS}" in md
    line = next(x for x in md.splitlines() if x.startswith("* Flexible controller"))
    assert f"stopped at {f['t_end_s']:.3g} s: {f['diverged_reason']}" in line
    assert "last second" not in line
    assert "does not see" not in md and "the zero-order hold adds no faster growth" in md
    assert "The prediction does not follow the run" in md and "it stopped at" in md
    assert f"(stopped at {f['t_end_s']:.3f} s)" in "\n".join(r.summary_lines())


def test_pole_pairs_writes_each_kind_of_pair():
    """Real pairs, imaginary pairs, quartets and lone poles, by modulus (the 4-link
    arm's frozen poles at rest: a real pair ±21.409 and a quartet ±10.258 ± 276.446i
    that the list of |Im p| alone showed as ±0i and ±276.4i)."""
    from zerodyn.reporting.render import pole_pairs

    re = [0.0, -10.258, 10.258, 0.0, -21.409, 21.409, 0.0, 10.258, -10.258, 1e-14]
    im = [-421.046, -276.446, -276.446, -52.928, 0.0, 0.0, 52.928, 276.446, 276.446, 421.046]
    assert pole_pairs(re, im) == "±21.409, ±52.928i, ±10.258 ± 276.446i, ±421.046i"
    assert pole_pairs([0.4, 0.4, -2.0], [-200.7, 200.7, 0.0]) == "-2.000, 0.400 ± 200.700i"


def test_report_files_get_the_permissions_of_any_new_file(report):
    """Every file of the report folder has mode 0666 masked by the umask, as a file
    made by open() would (summary.json was 0600, the mode of the temporary file it is
    written through)."""
    import os
    import stat

    mask = os.umask(0)
    os.umask(mask)
    for path in report.out_dir.iterdir():
        if path.is_file():
            assert stat.S_IMODE(path.stat().st_mode) == 0o666 & ~mask, path.name


def test_an_n_link_arm_unstable_at_rest_says_so_first(three_link):
    """The verdict of an n-link arm opens with the frozen poles at t = 0 that grow (the
    2-link arm's opens with its closed form): the three-link summary with its slowest
    pair replaced by the real pair ±21.409 1/s and a quartet, as the 4-link arm of
    issue 21 has at rest."""
    import copy

    from zerodyn.reporting.stability_report import StabilityReport

    _, s, md = three_link
    assert "unstable already at rest" not in md
    s = copy.deepcopy(s)
    s["zero_dynamics_no_damping"]["poles_at_t0"] = {
        "real": [21.409, -21.409, 10.258, -10.258, 10.258, -10.258, 0.0, 0.0],
        "imag": [0.0, 0.0, 276.446, 276.446, -276.446, -276.446, 52.9, -52.9]}
    text = StabilityReport.from_dict(s).to_markdown()
    assert ("**The zero dynamics is unstable already at rest**: among its frozen poles "
            "at t = 0 are ±21.409, ±10.258 ± 276.446i (largest real part 21.4 1/s); a "
            "motion of the internal coordinates grows by a factor e every 46.7 ms.") in text
