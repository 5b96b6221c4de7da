"""Parameter sweeps: grid parsing and validation, the table, resume, failures, the
local process pool, the command line and a Dask cluster on loopback."""

import json
import os
import shutil
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from zerodyn import cli
from zerodyn.studies import case, grid as gr, store
from zerodyn.studies import sweep as sw
from zerodyn.params import Params, ParamsError

REPO = Path(__file__).resolve().parent.parent
#: Short task and coarse time grid: each case takes well under a second.
FAST = dict(points=11)
SHORT = Params(t_end=0.2)
PNG = b"\x89PNG\r\n\x1a\n"


@pytest.fixture(scope="module")
def cache_env():
    """Environment for child processes: the warm model cache of this process."""
    from zerodyn.model import load_kernels
    from zerodyn.symbolic.codegen import cache_dir

    load_kernels()
    env = dict(os.environ)
    env["ZERODYN_CACHE_DIR"] = str(cache_dir())
    env["PYTHONPATH"] = os.pathsep.join(filter(None, [str(REPO), env.get("PYTHONPATH")]))
    return env


def _json_run(capsys, *args, **kw):
    code = cli.run_sweep_command(*args, as_json=True, **kw)
    out = capsys.readouterr().out
    return code, json.loads(out)


def _fake_run_case(params, settings):
    """A record shaped like run_case's, instantly, with values from the parameters."""
    verdict = "unstable" if params.EI2 < 30 else "stable"
    return {
        "digest": params.digest(), "status": "ok", "error": None, "traceback": None,
        "settings": settings.to_dict(), "params": params.to_dict(),
        "results": {**dict.fromkeys(case.RESULT_KEYS),
                    "mode_frequencies_rad_s": {"phi1": 2 * params.EI2 + params.m2,
                                               "phi2": params.EI2},
                    "max_real_part": params.EI2 - 30, "ftle_per_s": 0.0,
                    "verdict": verdict, "sampled_max_real_part": 1.0,
                    "sampled_verdict": "marginal",
                    "max_position_error_m": 1e-4 * params.m2,
                    "max_force_error_n": 1e-2 * params.EI2,
                    "completed": params.EI2 > 10, "sim_t_end_s": 4.0},
        "wall_time_s": 0.0, "worker": "test/0", "finished": "now"}


# ---------------------------------------------------------------------- parse_vary
def test_parse_vary_linear_log_and_single():
    a = gr.parse_vary("EI2=20:60:5")
    assert (a.name, a.scale, a.values) == ("EI2", "linear", (20.0, 30.0, 40.0, 50.0, 60.0))
    b = gr.parse_vary("Im2=log:1e-5:1e-3:5")
    assert b.scale == "log" and len(b) == 5
    np.testing.assert_allclose(b.values, [1e-5, 10 ** -4.5, 1e-4, 10 ** -3.5, 1e-3],
                               rtol=1e-12)
    assert b.values[0] == 1e-5 and b.values[-1] == 1e-3
    assert gr.parse_vary(" N1 = 100 : 50 : 3 ").values == (100.0, 75.0, 50.0)
    assert gr.parse_vary("damping_ratio=0.02:0.02:1").values == (0.02,)
    assert gr.parse_vary("m2=LOG:0.1:10:3").values == pytest.approx((0.1, 1.0, 10.0))


@pytest.mark.parametrize("text, message", [
    ("EI2=1:2", "--vary 'EI2=1:2' must be NAME=START:STOP:COUNT"),
    ("EI2", "must be NAME=START:STOP:COUNT"),
    ("=1:2:3", "must be NAME=START:STOP:COUNT"),
    ("EI2=1:2:3:4", "must be NAME=START:STOP:COUNT"),
    ("EI2=log:1:2", "must be NAME=START:STOP:COUNT"),
    ("EIx=1:2:3", "unknown parameter 'EIx'"),
    ("stiffness_model=1:2:2", "stiffness_model is not numeric"),
    ("elbow=1:2:2", "elbow is not numeric"),
    ("damping_in=0:1:2", "damping_in is not numeric"),
    ("EI2=a:2:3", "START 'a' is not a number"),
    ("EI2=1:inf:3", "STOP 'inf' must be finite"),
    ("EI2=1:2:0", "COUNT '0' must be an integer >= 1"),
    ("EI2=1:2:2.5", "COUNT '2.5' must be an integer >= 1"),
    ("EI2=1:2:1", "COUNT 1 needs START == STOP"),
    ("EI2=3:3:4", "use COUNT 1"),
    ("Im2=log:0:1e-3:3", "log range needs START > 0"),
    ("Im2=log:-1e-5:1e-3:3", "log range needs START > 0"),
])
def test_parse_vary_errors(text, message):
    with pytest.raises(gr.SweepError) as err:
        gr.parse_vary(text)
    assert message in str(err.value)
    assert isinstance(err.value, ValueError)


def test_numeric_parameters_cover_the_issue_list():
    for name in ("EI1", "EI2", "m2", "damping_ratio", "sampling_period", "Im1", "Im2",
                 "N1", "N2"):
        assert name in gr.NUMERIC_PARAMETERS
    for name in ("stiffness_model", "elbow", "damping_in"):
        assert name not in gr.NUMERIC_PARAMETERS


# ---------------------------------------------------------------------- validation
def test_expand_grid_order_and_params():
    cases = gr.expand_grid(SHORT, {"EI2": [20.0, 40.0], "m2": [1.0, 2.0, 3.0]})
    assert [c.values for c in cases][:4] == [
        {"EI2": 20.0, "m2": 1.0}, {"EI2": 20.0, "m2": 2.0}, {"EI2": 20.0, "m2": 3.0},
        {"EI2": 40.0, "m2": 1.0}]
    assert cases[4].params == SHORT.replace(EI2=40.0, m2=2.0)
    assert len({c.digest for c in cases}) == 6


@pytest.mark.parametrize("grid, error, words", [
    ({"EI2": [10.0, -1.0]}, ParamsError, ["EI2", "-1", "must be positive", "case 2 of 2"]),
    ({"damping_ratio": [0.5, 1.2]}, ParamsError, ["damping_ratio", "1.2"]),
    ({"sampling_period": [1e-3, 0.5]}, ParamsError, ["sampling_period", "0.5", "t_end"]),
    ({"EIx": [1.0]}, gr.SweepError, ["unknown parameter 'EIx'"]),
    ({"elbow": [1.0]}, gr.SweepError, ["elbow is not numeric"]),
    ({"EI2": []}, gr.SweepError, ["no values"]),
    ({"EI2": [1.0, 1.0]}, gr.SweepError, ["appears more than once"]),
    ({"EI2": ["stiff"]}, gr.SweepError, ["'stiff' is not a number"]),
    ({"EI2": [float("nan")]}, gr.SweepError, ["not finite"]),
    ({}, gr.SweepError, ["grid is empty"]),
])
def test_invalid_grid_is_refused_before_anything_runs(tmp_path, monkeypatch, grid, error,
                                                       words):
    def never(*a, **k):
        raise AssertionError("a case ran")

    monkeypatch.setattr(sw, "run_case", never)
    out = tmp_path / "out"
    with pytest.raises(error) as err:
        sw.sweep(SHORT, grid, out=out, workers=1, **FAST)
    for w in words:
        assert w in str(err.value)
    assert not out.exists()


def test_command_refuses_bad_values_with_status_2(tmp_path, monkeypatch, capsys):
    monkeypatch.setattr(sw, "run_case", lambda *a: pytest.fail("a case ran"))
    out = tmp_path / "out"
    grid = [gr.parse_vary("EI2=-10:10:3")]
    code = cli.run_sweep_command(SHORT, grid, out=str(out), workers=1, scheduler=None,
                                points=11, simulate=True, as_json=False)
    err = capsys.readouterr().err
    assert code == 2
    assert "EI2 = -10.0 must be positive" in err and "case 1 of 3" in err
    assert not out.exists()
    for bad in (dict(workers=0, scheduler=None), dict(workers=2, scheduler="tcp://x:1")):
        assert cli.run_sweep_command(SHORT, [gr.parse_vary("EI2=1:2:2")], out=str(out),
                                    points=11, simulate=True, as_json=False, **bad) == 2
    assert not out.exists()


# ---------------------------------------------------------------------- table logic
def test_table_schema_csv_fallback_and_three_axis_plots(tmp_path, monkeypatch):
    monkeypatch.setattr(sw, "run_case", _fake_run_case)
    monkeypatch.setattr(store, "_table_format", lambda: "csv")
    grid = {"EI2": [20.0, 40.0, 60.0], "m2": [1.0, 2.0], "Im2": [1e-5, 1e-4, 1e-3]}
    res = sw.run_sweep(SHORT, grid, out=tmp_path, workers=1, **FAST)
    assert res.table_path == tmp_path / "results.csv"
    assert res.axes[2].scale == "log" and res.axes[0].scale == "linear"
    t = store.read_table(res.table_path)
    assert len(t) == 18 and list(t["case"]) == list(range(18))
    assert list(t.columns[:4]) == ["case", "EI2", "m2", "Im2"]
    assert t["completed"].dtype == "boolean"
    pd.testing.assert_frame_equal(t[["EI2", "m2", "pole_frequency_phi2_rad_s"]],
                                  res.table[["EI2", "m2", "pole_frequency_phi2_rad_s"]])
    from zerodyn.reporting.sweep_report import save_sweep_plots

    paths = save_sweep_plots(res.table, res.axes, tmp_path)
    assert set(paths) == {"poles", "errors", "verdict"}
    for p in paths.values():
        assert Path(p).read_bytes()[:8] == PNG
    assert not list((tmp_path / "cases").glob(".*"))


def test_progress_callable_and_no_output_folder(monkeypatch):
    monkeypatch.setattr(sw, "run_case", _fake_run_case)
    seen = []
    df = sw.sweep(SHORT, {"EI2": [20.0, 40.0]}, workers=1, out=None,
                  progress=lambda n, total, message=None: seen.append((n, total)), **FAST)
    assert seen == [(0, 2), (1, 2), (2, 2)]
    assert list(df["verdict"]) == ["unstable", "stable"]


def test_interrupted_sweep_keeps_finished_cases_and_resumes(tmp_path, monkeypatch,
                                                            capsys):
    calls = []

    def interrupted(params, settings):
        calls.append(params.EI2)
        if len(calls) == 3:
            raise KeyboardInterrupt
        return _fake_run_case(params, settings)

    monkeypatch.setattr(sw, "run_case", interrupted)
    grid = [gr.parse_vary("EI2=20:50:4")]
    kw = dict(out=str(tmp_path), workers=1, scheduler=None, points=11, simulate=True)
    assert cli.run_sweep_command(SHORT, grid, as_json=True, **kw) == 130
    assert "re-run the same command to resume" in capsys.readouterr().err
    assert len(list((tmp_path / "cases").glob("*.json"))) == 2
    assert list(pd.read_parquet(tmp_path / "results.parquet")["EI2"]) == [20.0, 30.0]
    monkeypatch.setattr(sw, "run_case", _fake_run_case)
    code, d = _json_run(capsys, SHORT, grid, **kw)
    assert code == 0 and (d["n_skipped"], d["n_computed"], d["n_ok"]) == (2, 2, 4)


def test_cli_reports_a_malformed_vary(tmp_path, capsys):
    from zerodyn.cli import main

    out = tmp_path / "out"
    assert main(["sweep", "--vary", "EI2=1:2", "--out", str(out)]) == 2
    assert "--vary 'EI2=1:2' must be NAME=START:STOP:COUNT" in capsys.readouterr().err
    assert main(["sweep", "--vary", "EI2=-1:2:2", "--out", str(out)]) == 2
    assert "EI2 = -1.0 must be positive" in capsys.readouterr().err
    assert not out.exists()


# ---------------------------------------------------------------------- real cases
def test_tiny_sweep_on_the_command_line(tmp_path, cache_env):
    config = tmp_path / "short.toml"
    config.write_text("[simulation]\nt_end = 0.2\n")
    out = tmp_path / "out"
    cmd = [sys.executable, "-m", "zerodyn.cli", "sweep", "--vary", "EI2=30:50:2",
           "--config", str(config), "--points", "11", "--out", str(out), "--workers", "2",
           "--json"]
    proc = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                            env=cache_env)
    try:
        stdout, stderr = proc.communicate(timeout=120)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.communicate()
    assert proc.returncode == 0, stderr
    d = json.loads(stdout)
    assert (d["n_cases"], d["n_ok"], d["n_failed"], d["n_skipped"]) == (2, 2, 0, 0)
    assert d["backend"] == "loky (2 workers)"
    assert "deriving" not in stderr
    t = pd.read_parquet(d["table"])
    assert list(t["EI2"]) == [30.0, 50.0]
    assert (t["status"] == "ok").all() and t["completed"].all()
    assert t["verdict"].isin(["stable", "marginal", "unstable"]).all()
    assert (t["pole_frequency_phi1_rad_s"] > 0).all() and t["ftle_per_s"].notna().all()
    assert (t["max_position_error_m"] >= 0).all() and (t["max_force_error_n"] >= 0).all()
    assert t["sampled_max_real_part"].notna().all()
    assert str(proc.pid) not in {w.split("/")[1] for w in t["worker"]}
    # a stiffer second link raises the frequency of the link-2 mode
    assert t["pole_frequency_phi2_rad_s"].iloc[1] > t["pole_frequency_phi2_rad_s"].iloc[0]
    assert sorted(Path(p).name for p in d["plots"]) == ["errors.png", "poles.png",
                                                        "verdict.png"]
    for p in d["plots"]:
        assert Path(p).read_bytes()[:8] == PNG
    assert len(list((out / "cases").glob("*.json"))) == 2


def test_resume_computes_only_what_is_missing(tmp_path, capsys):
    grid = [gr.parse_vary("EI2=30:50:2"), gr.parse_vary("m2=1.3:1.3:1")]
    kw = dict(out=str(tmp_path), workers=1, scheduler=None, points=11, simulate=True)
    code, first = _json_run(capsys, SHORT, grid, **kw)
    assert code == 0 and (first["n_computed"], first["n_skipped"]) == (2, 0)
    assert {Path(p).name for p in first["plots"]} == {"poles.png", "errors.png",
                                                      "verdict.png"}
    table = pd.read_parquet(first["table"])
    victim = table["digest"].iloc[1]
    (tmp_path / "cases" / f"{victim}.json").unlink()
    code, second = _json_run(capsys, SHORT, grid, **kw)
    assert code == 0
    assert (second["n_computed"], second["n_skipped"], second["n_ok"]) == (1, 1, 2)
    again = pd.read_parquet(second["table"])
    assert list(again["digest"]) == list(table["digest"])
    cols = ["pole_frequency_phi1_rad_s", "pole_frequency_phi2_rad_s", "verdict"]
    pd.testing.assert_frame_equal(again[cols], table[cols])
    # other settings do not reuse the records
    code, third = _json_run(capsys, SHORT, grid, **{**kw, "simulate": False})
    assert (third["n_computed"], third["n_skipped"]) == (2, 0)
    assert third["plots"] and not any(p.endswith("errors.png") for p in third["plots"])
    # every file the sweep wrote has the mode of a new file (sweep.json was 0600)
    import os
    import stat

    mask = os.umask(0)
    os.umask(mask)
    for path in [tmp_path / "sweep.json", *tmp_path.glob("*.png"), Path(third["table"]),
                 *(tmp_path / "cases").glob("*.json")]:
        assert stat.S_IMODE(path.stat().st_mode) == 0o666 & ~mask, path.name


def test_failing_case_records_its_message_and_others_finish(tmp_path, capsys):
    # surface_y = -2 m puts the initial tip out of reach: Params accepts it, the
    # model refuses it at run time.
    grid = {"surface_y": [-0.3, -2.0]}
    res = sw.run_sweep(SHORT, grid, out=tmp_path, workers=1, **FAST)
    t = res.table.set_index("surface_y")
    assert (res.n_ok, res.n_failed) == (1, 1)
    assert t.loc[-0.3, "status"] == "ok" and t.loc[-0.3, "error"] is None
    assert t.loc[-2.0, "status"] == "failed"
    assert "out of reach" in t.loc[-2.0, "error"]
    assert t.loc[-2.0, "error"].startswith("zero dynamics: ModelError")
    assert "simulation: ModelError" in t.loc[-2.0, "error"]
    rec = json.loads((tmp_path / "cases" / f"{t.loc[-2.0, 'digest']}.json").read_text())
    assert rec["status"] == "failed" and "Traceback" in rec["traceback"]
    # failed cases are kept on resume, retried on request; the command says 1
    code, d = _json_run(capsys, SHORT, [gr.VaryAxis("surface_y", (-0.3, -2.0))],
                        out=str(tmp_path), workers=1, scheduler=None, points=11,
                        simulate=True)
    assert code == 1 and (d["n_skipped"], d["n_failed"]) == (2, 1)
    assert "out of reach" in d["failed"][0]["error"]
    again = sw.run_sweep(SHORT, grid, out=tmp_path, workers=1,
                         retry_failed=True, **FAST)
    assert (again.n_skipped, again.n_computed) == (1, 1)


def test_a_failing_stage_keeps_the_other_stage(tmp_path, monkeypatch):
    import zerodyn.task

    real = zerodyn.task.simulate_task

    def flaky(task, **kw):                 # a case hands its Task (built once)
        if getattr(task, "params", task).EI2 > 40:
            raise RuntimeError("boom")
        return real(task, **kw)

    monkeypatch.setattr(zerodyn.task, "simulate_task", flaky)
    res = sw.run_sweep(SHORT, {"EI2": [30.0, 50.0]}, out=tmp_path, workers=1, **FAST)
    ok, bad = res.table.iloc[0], res.table.iloc[1]
    assert ok["status"] == "ok" and ok["max_force_error_n"] > 0
    assert bad["status"] == "failed" and bad["error"] == "simulation: RuntimeError: boom"
    assert bad["verdict"] in ("stable", "marginal", "unstable")
    assert np.isnan(bad["max_force_error_n"]) and bad["pole_frequency_phi1_rad_s"] > 0


@pytest.mark.slow
def test_a_dying_local_worker_leaves_cases_unfinished(tmp_path, monkeypatch, capsys):
    def crashing(params, settings):
        import os

        if params.EI2 == 30.0:
            os._exit(3)
        return _fake_run_case(params, settings)

    monkeypatch.setattr(sw, "run_case", crashing)
    grid = [gr.parse_vary("EI2=10:60:6")]
    kw = dict(out=str(tmp_path), workers=2, scheduler=None, points=11, simulate=True)
    code, d = _json_run(capsys, SHORT, grid, **kw)
    assert code == 1 and d["n_unfinished"] >= 1
    assert d["n_ok"] + d["n_unfinished"] == 6
    assert any("TerminatedWorkerError" in u["reason"] for u in d["unfinished"])
    assert "EI2=30" in [u["case"] for u in d["unfinished"]]
    monkeypatch.setattr(sw, "run_case", _fake_run_case)
    code, d = _json_run(capsys, SHORT, grid, **kw)
    assert code == 0 and d["n_ok"] == 6 and d["n_computed"] == d["n_cases"] - d["n_skipped"]


# ---------------------------------------------------------------------- Dask
def _start(cmd, env, log):
    return subprocess.Popen(cmd, env=env, stdout=log, stderr=subprocess.STDOUT,
                            start_new_session=True)


def test_sweep_on_a_dask_cluster(tmp_path, cache_env, capsys):
    pytest.importorskip("distributed")
    scheduler_file = tmp_path / "scheduler.json"
    logs = [open(tmp_path / f"log{i}.txt", "w") for i in range(3)]
    procs = []
    try:
        procs.append(_start([sys.executable, "-m", "distributed.cli.dask_scheduler",
                             "--host", "127.0.0.1", "--port", "0", "--no-dashboard",
                             "--scheduler-file", str(scheduler_file)], cache_env, logs[0]))
        deadline = time.monotonic() + 60
        while not scheduler_file.exists():
            assert time.monotonic() < deadline, "the scheduler did not start"
            assert procs[0].poll() is None, "the scheduler exited"
            time.sleep(0.1)
        time.sleep(0.2)
        address = json.loads(scheduler_file.read_text())["address"]
        assert address.startswith("tcp://127.0.0.1:")
        for i in (1, 2):
            procs.append(_start([sys.executable, "-m", "distributed.cli.dask_worker",
                                 address, "--host", "127.0.0.1", "--nthreads", "1",
                                 "--no-nanny", "--no-dashboard", "--name", f"w{i}",
                                 "--local-directory", str(tmp_path / f"w{i}")],
                                cache_env, logs[i]))
        from distributed import Client

        with Client(address, timeout="30s") as client:
            client.wait_for_workers(2, timeout=60)
        grid = [gr.parse_vary("EI2=30:50:2"), gr.parse_vary("m2=1:1.5:2")]
        code, d = _json_run(capsys, SHORT, grid, out=str(tmp_path / "out"), workers=None,
                            scheduler=address, points=11, simulate=True)
        assert code == 0, d
        assert d["backend"] == f"dask {address}"
        assert (d["n_cases"], d["n_ok"], d["n_computed"]) == (4, 4, 4)
        t = pd.read_parquet(d["table"])
        pids = {w.split("/")[1] for w in t["worker"]}
        assert str(os.getpid()) not in pids and pids <= {str(p.pid) for p in procs[1:]}
        local = sw.run_sweep(SHORT, grid, workers=1, **FAST).table
        np.testing.assert_allclose(t["pole_frequency_phi1_rad_s"],
                                   local["pole_frequency_phi1_rad_s"], rtol=1e-9)
        assert list(t["verdict"]) == list(local["verdict"])
    finally:
        # workers first: a worker whose scheduler is gone can hang while closing
        for group in (procs[1:], procs[:1]):
            for p in group:
                p.terminate()
            for p in group:
                try:
                    p.wait(timeout=15)
                except subprocess.TimeoutExpired:
                    p.kill()
                    p.wait(timeout=5)
        for f in logs:
            f.close()
        shutil.rmtree(tmp_path / "w1", ignore_errors=True)
        shutil.rmtree(tmp_path / "w2", ignore_errors=True)


# ---------------------------------------------------------------------- modes by identity
def test_sweep_labels_each_mode_by_its_link_across_the_crossing():
    """EI2 = 20…80 takes the link-2 mode through the link-1 mode; each labelled column
    equals the closed form of its own link (ω_i² = k_i / I_i*, closed_form.py; the
    study's Z2 at t = 0 is at rest under zero force, where the closed form is exact to
    the 1e-8 of the finite differences, test_closed_form.py)."""
    from zerodyn.analysis.closed_form import link_mode_omega_squared

    grid = {"EI2": [20.0, 35.0, 50.0, 60.0, 70.0, 80.0]}
    t = sw.run_sweep(SHORT, grid, workers=1, simulate=False,
                     **FAST).table
    w1, w2 = t[case.mode_column("phi1")].to_numpy(), t[case.mode_column("phi2")].to_numpy()
    closed = np.sqrt([link_mode_omega_squared(SHORT.replace(EI2=e)) for e in t["EI2"]])
    np.testing.assert_allclose(w1, closed[:, 0], rtol=1e-6)
    np.testing.assert_allclose(w2, closed[:, 1], rtol=1e-6)
    assert w2[0] < w1[0] and w2[-1] > w1[-1]        # the grid does cross
    assert np.all(np.diff(w2) > 0)                  # one mode, stiffening with EI2
    assert not any(c in t.columns for c in ("pole_frequency_1_rad_s",
                                            "pole_frequency_2_rad_s"))
