"""summary.json read back: every version zerodyn has written, and what a newer one adds.

The fixtures ``tests/reference/summary_v1_paper.json`` and
``summary_v1_three_link.json`` are the ``summary.json`` of ``python -m zerodyn.cli report``
(``--config three-link`` for the second) at commit 64ccc43, before ``schema_version``
existed: version 1, with the ``report.md`` written beside each (``report_v1_*.md``).
They are kept as written; the figures are left out (the Markdown names them, nothing
here opens them).
"""

import copy
import json
from pathlib import Path

import pytest

from zerodyn.reporting.stability_report import StabilityReport

REFERENCE = Path(__file__).parent / "reference"
V1 = {"paper": REFERENCE / "summary_v1_paper.json",
      "three-link": REFERENCE / "summary_v1_three_link.json"}


def _load(which):
    return json.loads(V1[which].read_text())


def _json(d):
    return json.loads(json.dumps(d))


@pytest.mark.parametrize("which", sorted(V1))
def test_a_version_1_summary_reads_back_to_the_same_numbers(which):
    old = _load(which)
    assert "schema_version" not in old
    rep = StabilityReport.from_dict(old)
    back = _json(rep.to_dict())
    back.pop("schema_version", None)
    assert back == old


@pytest.mark.parametrize("which", sorted(V1))
def test_a_version_1_summary_renders_the_report_it_was_written_with(which):
    """The Markdown of a version-1 summary is, character for character, the
    ``report.md`` written beside it (``report_v1_*.md``)."""
    rep = StabilityReport.from_dict(_load(which))
    md = (REFERENCE / f"report_v1_{which.replace('-', '_')}.md").read_text()
    assert rep.to_markdown() == md
    assert rep.summary_lines()[0].startswith("  zero dynamics (no damping): ")


def test_a_summary_written_now_carries_its_schema_version():
    from zerodyn.reporting.summary_json import SCHEMA_VERSION, summary_version

    s = _json(StabilityReport.from_dict(_load("paper")).to_dict())
    assert list(s)[0] == "schema_version" and s["schema_version"] == SCHEMA_VERSION == 2
    assert summary_version(s) == 2 and summary_version(_load("paper")) == 1
    assert _json(StabilityReport.from_dict(s).to_dict()) == s


def test_an_entry_missing_reads_as_none_and_an_added_one_is_ignored():
    """Forward tolerance: a newer writer's summary with an entry this schema lacks
    (a measure's value, a whole new part) and without one it has."""
    s = _load("paper")
    s["schema_version"] = 2
    case = s["zero_dynamics_no_damping"]
    del case["transform_min_singular_value"]
    case["lyapunov_spectrum_per_s"] = [0.0, -1.0]
    s["structure"].pop("invariant_zeros_at_rest")
    s["flexible"]["energy_drift_j"] = 1e-9
    s["new_part"] = {"value": 1}
    rep = StabilityReport.from_dict(s)
    nd = rep.zero_dynamics.no_damping
    assert nd.transform_min_singular_value is None
    assert nd.ftle_per_s == case["ftle_per_s"]
    assert rep.at_rest.structure.invariant_zeros_at_rest is None
    back = _json(rep.to_dict())
    assert "new_part" not in back and "lyapunov_spectrum_per_s" not in back[
        "zero_dynamics_no_damping"]
    assert back["flexible"]["energy_drift_j"] == 1e-9       # a run's entries are the run's
    md = rep.to_markdown()
    assert "Undamped frozen-time poles at t = 0: ±160.382i, ±200.730i rad/s" in md


def test_a_newer_version_is_read_with_a_warning_and_a_bad_one_refused():
    from zerodyn.errors import ZerodynWarning

    s = _load("three-link")
    s["schema_version"] = 99
    with pytest.warns(ZerodynWarning, match="schema_version 99, newer"):
        rep = StabilityReport.from_dict(s)
    assert rep.params.n_links == 3
    for bad in ("2", 0, True):
        with pytest.raises(ValueError, match="schema_version"):
            StabilityReport.from_dict({**s, "schema_version": bad})
    without = {**copy.deepcopy(s), "schema_version": 2}
    del without["parameters_digest"]
    with pytest.raises(ValueError, match="parameters_digest"):
        StabilityReport.from_dict(without)
    wrong = copy.deepcopy(_load("paper"))
    wrong["parameters"]["m2"] *= 2
    with pytest.raises(ValueError, match="not the digest"):
        StabilityReport.from_dict(wrong)
