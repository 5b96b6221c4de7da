"""The study runner: resume from a store, records written as jobs finish, jobs lost
to the infrastructure left unfinished, progress in jobs."""

import json

import pandas as pd

from zerodyn.studies import runner
from zerodyn.studies.backends import Backend, Job, Outcome
from zerodyn.studies.store import Store


def _record(x):
    return {"x": x, "square": x * x, "nan": float("nan")}


def _jobs(n):
    return [Job(f"job-{i}", f"x={i}", (i,)) for i in range(n)]


def _table(records):
    return pd.DataFrame(sorted(records.values(), key=lambda r: r["x"]))


def test_records_resume_and_only_accepted_records_are_reused(tmp_path):
    store = Store(tmp_path, manifest_name="t.json")
    seen = []
    out = runner.run_jobs(_record, _jobs(3), workers=1, store=store, manifest={"n": 3},
                          table=_table,
                          progress=lambda done, total, message=None: seen.append((done, total)))
    assert out.n_resumed == 0 and out.backend == "serial" and out.unfinished == ()
    assert seen[0] == (0, 3) and seen[-1] == (3, 3)
    rec = json.loads((tmp_path / "cases" / "job-1.json").read_text())
    assert rec == {"x": 1, "square": 1, "nan": None}            # strict JSON
    assert json.loads((tmp_path / "t.json").read_text()) == {"n": 3}
    assert list(pd.read_parquet(store.table_path)["square"]) == [0, 1, 4]
    calls = []

    def counted(x):
        calls.append(x)
        return _record(x)

    again = runner.run_jobs(counted, _jobs(4), workers=1, store=store, table=_table,
                            accept=lambda job, rec: rec["x"] != 2)
    assert calls == [2, 3] and again.n_resumed == 2
    assert sorted(again.records) == ["job-0", "job-1", "job-2", "job-3"]


class _Losing(Backend):
    """A backend whose second job is lost (a worker died)."""

    name = "losing"

    def run(self, fn, jobs):
        for i, job in enumerate(jobs):
            yield (Outcome(job, None, "BrokenProcessPool: a worker died\nmore")
                   if i == 1 else Outcome(job, fn(*job.args), None))


def test_a_lost_job_is_unfinished_and_has_no_record(tmp_path, monkeypatch):
    monkeypatch.setattr(runner, "make_backend", lambda *a, **k: _Losing())
    out = runner.run_jobs(_record, _jobs(3), workers=2, store=Store(tmp_path))
    assert out.unfinished == (("x=1", "BrokenProcessPool: a worker died"),)
    assert sorted(out.records) == ["job-0", "job-2"]
    assert sorted(p.name for p in (tmp_path / "cases").iterdir()) == ["job-0.json",
                                                                     "job-2.json"]
