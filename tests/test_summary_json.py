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
