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
    s = json.loads((tmp_path / "summary.json").read_text())
    assert "zero dynamics (no_damping)" in s["completed_steps"]
    assert "zero_dynamics_no_damping" in s and s["errors"][-1].endswith("simulated failure")
    assert "incomplete" in (tmp_path / "report.md").read_text()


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
