"""The registry of stability measures: its contents, its checks, and that a measure
added by one module and one registry line reaches every output."""

import json
import subprocess
import sys
import textwrap
from dataclasses import fields
from pathlib import Path

import pytest

from zerodyn.analysis import measures
from zerodyn.analysis.measures.base import Column, Measure

ROOT = Path(__file__).resolve().parents[1]


def test_the_shipped_measures_and_the_study_verdict():
    assert [m.name for m in measures.MEASURES] == ["frozen_poles", "transition_growth",
                                                   "sampled_poles"]
    assert measures.primary().verdict_key == "verdict"
    assert measures.verdict_keys() == ("verdict", "frozen_verdict", "sampled_verdict")
    with pytest.raises(KeyError, match="registered: frozen_poles, transition_growth"):
        measures.by_name("lyapunov")


def test_the_report_schema_names_exactly_the_shipped_measures_keys():
    """ZeroDynamicsCase has a field for every summary key of a shipped measure (its
    prose reads them by name); any other measure's keys go to ``measures``."""
    from zerodyn.reporting.stability_report import ZeroDynamicsCase

    keys = {k for m in measures.MEASURES for k in (*m.summary_keys, m.verdict_key)}
    study_keys = {"transform_min_singular_value", "damping_ratio", "damping_in",
                  "growth_threshold_per_s", "servo_poles", "wall_time_s",
                  "internal_coordinates", "measures"}
    assert {f.name for f in fields(ZeroDynamicsCase)} == keys | study_keys


def test_the_registry_refuses_a_measure_before_the_one_it_reads_and_a_reused_key():
    class Late(Measure):
        name, verdict_key, requires = "late", "late_verdict", ("frozen_poles",)

    class Copy(Measure):
        name, verdict_key = "copy", "verdict"

    class Clash(Measure):
        name, verdict_key, summary_keys = "clash", "clash_verdict", ("wall_time_s",)

    with pytest.raises(RuntimeError, match="registered before"):
        measures._check((Late(),) + measures.MEASURES)
    with pytest.raises(RuntimeError, match="reuses keys"):
        measures._check(measures.MEASURES + (Copy(),))
    with pytest.raises(RuntimeError, match=r"reuses keys \['wall_time_s'\]"):
        measures._check(measures.MEASURES + (Clash(),))
    with pytest.raises(RuntimeError, match="name is empty or taken"):
        measures._check(measures.MEASURES + (measures.MEASURES[0],))


def test_the_verdict_rule_is_the_band_of_the_threshold():
    eps = measures.growth_threshold(4.0)
    assert eps == 0.025
    assert [measures.verdict(r, eps) for r in (0.03, 0.025, -0.025, -0.03)] == [
        "unstable", "marginal", "marginal", "stable"]
    assert Column("x", "1/s", "x").kind == "rate"


#: A measure defined outside the package and put into the registry before anything
#: else is imported: what a new module plus its registry line does.
_NEW_MEASURE = textwrap.dedent('''
    import json, sys
    import numpy as np
    import zerodyn.analysis.measures as M
    from zerodyn.analysis.measures.base import Column, Measure, ReportColumn

    class PeakRate(Measure):
        """Largest eigenvalue real part of the symmetric part of Z2 (a bound on the
        growth of ||z||)."""
        name = "peak_rate"
        title = "largest symmetric-part rate"
        rate_key = "peak_rate_per_s"
        verdict_key = "peak_verdict"
        summary_keys = ("peak_rate_per_s",)
        columns = (Column("peak_rate_per_s", "1/s", "max sym. rate"),
                   Column("peak_verdict", "", "peak verdict", kind="verdict", mapped=True))
        report_columns = (ReportColumn("sym. rate [1/s]", "peak_rate_per_s"),
                          ReportColumn("peak verdict", "peak_verdict", "text"))
        def compute(self, inputs, progress=None):
            Z = inputs.linearization.Z2
            return float(max(np.linalg.eigvalsh((A + A.T) / 2).max() for A in Z))
        def rate(self, study):
            return study.results[self.name]
        def to_dict(self, study):
            return {"peak_rate_per_s": study.results[self.name]}

    M.MEASURES = M.MEASURES + (PeakRate(),)

    from zerodyn.analysis.stability import zero_dynamics_study
    from zerodyn.params import Params
    from zerodyn.reporting import console, render, sweep_report
    from zerodyn.reporting.stability_report import (Configuration, StabilityReport,
                                                    ZeroDynamicsCase, ZeroDynamicsCases)
    from zerodyn.studies.case import RESULT_KEYS, SweepSettings, run_case

    params = Params()
    study = zero_dynamics_study(params, points=11, sampled_points=2)
    d = study.to_dict()
    case = ZeroDynamicsCase.from_study(study)
    rep = StabilityReport(Configuration(params, 0.02), {}, ZeroDynamicsCases(no_damping=case))
    back = StabilityReport.from_dict(json.loads(json.dumps(rep.to_dict())))
    record = run_case(params, SweepSettings(points=11, simulate=False, sampled_points=2))
    print(json.dumps({
        "json": {k: d[k] for k in ("peak_rate_per_s", "peak_verdict", "verdict")},
        "lines": console.poles_lines(d),
        "summary": rep.to_dict()["zero_dynamics_no_damping"]["measures"],
        "read_back": back.zero_dynamics.no_damping.value("peak_rate_per_s"),
        "report_headers": [c.header for c in render.measure_columns()],
        "cell": render.measure_cell(case, render.measure_columns()[-1]),
        "result_keys": list(RESULT_KEYS),
        "record": {k: record["results"][k] for k in ("peak_rate_per_s", "peak_verdict")},
        "verdict_map": list(sweep_report.verdict_map_columns()),
    }))
''')


def test_a_new_measure_reaches_every_output_from_its_registry_line():
    """The study computes it, ``poles --json`` and the ``poles`` table show it with its
    verdict, summary.json keeps it under ``measures`` and reads it back, the report's
    table has its columns, a sweep record and the table's keys hold it, and the verdict
    map draws its verdict."""
    out = subprocess.run([sys.executable, "-c", _NEW_MEASURE], capture_output=True,
                         text=True, cwd=ROOT, check=True)
    r = json.loads(out.stdout.splitlines()[-1])
    rate = r["json"]["peak_rate_per_s"]
    assert rate > 0 and r["json"]["peak_verdict"] in ("stable", "marginal", "unstable")
    assert r["json"]["verdict"] == "marginal"                # the study's verdict stays
    assert f"  largest symmetric-part rate: {rate:+.4e} 1/s" in r["lines"]
    assert r["lines"][-1].startswith("  verdict (transition matrix, eq 34): marginal; ")
    assert f"largest symmetric-part rate: {r['json']['peak_verdict']} (threshold" in \
        r["lines"][-1]
    assert r["summary"] == {"peak_rate_per_s": rate,
                            "peak_verdict": r["json"]["peak_verdict"]}
    assert r["read_back"] == rate
    assert r["report_headers"][-2:] == ["sym. rate [1/s]", "peak verdict"]
    assert r["cell"] == r["json"]["peak_verdict"]
    assert {"peak_rate_per_s", "peak_verdict"} <= set(r["result_keys"])
    assert r["record"] == {"peak_rate_per_s": rate, "peak_verdict": r["json"]["peak_verdict"]}
    assert r["verdict_map"] == ["verdict", "sampled_verdict", "peak_verdict"]
