"""The zerodyn command: --help everywhere, the JSON contracts, refusals."""

import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from zerodyn.cli import build_parser, main

SUBCOMMANDS = ("model", "poles", "simulate", "sweep", "report", "outputs")


def run(*args):
    return subprocess.run([sys.executable, "-m", "zerodyn.cli", *args], capture_output=True,
                          text=True, timeout=600, env={"ZERODYN_PROGRESS": "0",
                                                       **__import__("os").environ})


@pytest.mark.parametrize("cmd", SUBCOMMANDS)
def test_every_subcommand_has_help(cmd, capsys):
    with pytest.raises(SystemExit) as e:
        main([cmd, "--help"])
    assert e.value.code == 0
    assert "usage: zerodyn " + cmd in capsys.readouterr().out


def test_model_json_contract(capsys):
    assert main(["model", "--json"]) == 0
    d = json.loads(capsys.readouterr().out)
    for key in ("parameters", "x0", "tip_position_m", "mass_matrix", "stiffness_matrix",
                "natural_frequencies_rad_s"):
        assert key in d
    assert np.allclose(d["tip_position_m"], [1.2, -0.3], atol=1e-12)
    assert np.array(d["mass_matrix"]).shape == (6, 6)
    w = d["natural_frequencies_rad_s"]
    assert len(w) == 4 and w == sorted(w)
    assert d["x0"][1] < 0


def test_bad_config_is_refused_with_the_field_named(tmp_path, capsys):
    f = tmp_path / "bad.toml"
    f.write_text("[arm]\nEI2 = -3\n")
    assert main(["model", "--config", str(f)]) == 2
    assert "EI2 = -3 must be positive" in capsys.readouterr().err


def test_bad_option_value_is_refused():
    r = run("simulate", "--sampling-period", "-1")
    assert r.returncode == 2 and "must be a positive number" in r.stderr


def test_simulate_json_contract(tmp_path):
    r = run("simulate", "--t-end", "0.1", "--json", "--csv", str(tmp_path / "s.csv"))
    assert r.returncode == 0, r.stderr
    d = json.loads(r.stdout)
    for key in ("controller", "max_position_error_m", "max_force_error_n",
                "rms_position_error_m", "rms_force_error_n", "completed", "t_end_s",
                "diverged_reason", "wall_time_s"):
        assert key in d
    assert d["completed"] is True and d["diverged_reason"] is None
    assert abs(d["t_end_s"] - 0.1) < 1e-12
    assert (tmp_path / "s.csv").read_text().startswith("t_s,")


def test_simulate_choices_are_the_registered_controllers_and_estimators(capsys):
    """--controller and --force-rate offer exactly the names of the controller
    registry and of the force-rate methods, and refuse any other."""
    from zerodyn.control import CONTROLLERS, controller_class
    from zerodyn.control.force_rate import FORCE_RATE_METHODS

    parser = build_parser()
    for name in CONTROLLERS:
        controller_class(name)                      # registered, not just listed
        assert parser.parse_args(["simulate", "--controller", name]).controller == name
    for name in FORCE_RATE_METHODS:
        assert parser.parse_args(["simulate", "--force-rate", name]).force_rate == name
    with pytest.raises(SystemExit):
        main(["simulate", "--help"])
    usage = capsys.readouterr().out
    assert "{" + ",".join(CONTROLLERS) + "}" in usage
    assert "{" + ",".join(FORCE_RATE_METHODS) + "}" in usage
    for option, bad in (("--controller", "pid"), ("--force-rate", "guess")):
        with pytest.raises(SystemExit) as e:
            parser.parse_args(["simulate", option, bad])
        assert e.value.code == 2
        assert f"invalid choice: '{bad}'" in capsys.readouterr().err


def test_simulate_summary_prints_numbers_as_the_reports_do(capsys):
    """The console summary writes each error with reporting.format.format_number,
    the formatter of the stability report."""
    from zerodyn.reporting.format import format_number

    assert main(["simulate", "--t-end", "0.1", "--json"]) == 0
    d = json.loads(capsys.readouterr().out)
    assert main(["simulate", "--t-end", "0.1"]) == 0
    out = capsys.readouterr().out
    assert (f"max |position error|: {format_number(d['max_position_error_m'])} m "
            f"(rms {format_number(d['rms_position_error_m'])})") in out
    assert (f"max |force error|   : {format_number(d['max_force_error_n'])} N "
            f"(rms {format_number(d['rms_force_error_n'])})") in out


def test_poles_json_contract(tmp_path):
    r = run("poles", "--points", "11", "--json", "--plot", str(tmp_path / "p.png"))
    assert r.returncode == 0, r.stderr
    d = json.loads(r.stdout)
    assert len(d["times_s"]) == 11
    re, im = np.array(d["poles_real"]), np.array(d["poles_imag"])
    assert re.shape == im.shape == (11, 4)
    assert np.all(np.diff(im, axis=1) >= 0)                 # rows sorted by imaginary part
    assert d["frequencies_rad_s_at_t0"] == sorted(d["frequencies_rad_s_at_t0"])
    for key in ("max_real_part", "ftle_per_s", "sampled_max_real_part"):
        assert isinstance(d[key], float)
    assert d["verdict"] in ("stable", "marginal", "unstable")
    assert (tmp_path / "p.png").stat().st_size > 10_000


def test_parser_lists_all_subcommands():
    text = build_parser().format_help()
    for cmd in SUBCOMMANDS:
        assert cmd in text


# ------------------------------------------- unstable, diverging and stiff arms
CONFIGS = {
    "unstable": "[arm]\nIm2 = 3e-4\n",                    # (N2 - 1) Im2 > I1
    "diverging": "[simulation]\nsampling_period = 0.008\n",   # the sampled loop diverges
    "stiff": "[arm]\nEI1 = 40000.0\nEI2 = 6000.0\n",        # modes above pi/T
}


def _strict(text):
    def refuse(name):
        raise AssertionError(f"non-standard JSON constant {name}")

    return json.loads(text, parse_constant=refuse)


@pytest.fixture
def config(tmp_path):
    def make(name):
        path = tmp_path / f"{name}.toml"
        path.write_text(CONFIGS[name])
        return str(path)

    return make


@pytest.mark.parametrize("name", CONFIGS)
def test_model_and_poles_on_hard_configurations(name, config, capsys):
    assert main(["model", "--json", "--config", config(name)]) == 0
    _strict(capsys.readouterr().out)
    assert main(["poles", "--points", "11", "--json", "--config", config(name)]) == 0
    captured = capsys.readouterr()
    d = _strict(captured.out)
    assert d["verdict"] == ("unstable" if name == "unstable" else d["verdict"])
    above = d["zero_dynamics_modes_above_nyquist_rad_s"] + d[
        "elastic_modes_above_nyquist_rad_s"]
    assert bool(above) == (name == "stiff")
    if name == "stiff":
        assert all(w > d["nyquist_rad_s"] for w in above)
        assert "above the Nyquist frequency" in captured.err


@pytest.mark.parametrize("name", CONFIGS)
def test_simulate_on_hard_configurations(name, config, capsys, tmp_path):
    t_end = {"unstable": "0.2", "diverging": "4", "stiff": "0.1"}[name]
    code = main(["simulate", "--t-end", t_end, "--json", "--fail-on-divergence",
                 "--plot", str(tmp_path / "e.png"), "--config", config(name)])
    d = _strict(capsys.readouterr().out)
    assert code == (0 if d["completed"] else 3)
    assert (tmp_path / "e.png").stat().st_size > 1000
    if name in ("unstable", "diverging"):
        assert not d["completed"]
        assert d["contact_lost_s"] is not None
        assert d["diverged_reason"].startswith(
            f"contact lost at t = {d['contact_lost_s']:.4g} s, then diverged")
    else:
        assert d["elastic_modes_above_nyquist_rad_s"]


def test_sweep_over_an_unstable_boundary(tmp_path, capsys):
    from zerodyn.cli import run_sweep_command
    from zerodyn.studies.grid import parse_vary
    from zerodyn.params import Params

    kw = dict(out=str(tmp_path / "s"), workers=1, scheduler=None, points=11, simulate=True,
              as_json=True)
    grid = [parse_vary("Im2=1e-4:3e-4:2")]
    assert run_sweep_command(Params(t_end=0.2), grid, **kw) == 0
    d = _strict(capsys.readouterr().out)
    assert d["verdicts"] == {"marginal": 1, "unstable": 1} and d["n_diverged"] == 1
    assert d["n_warned"] == 1
    from zerodyn.studies.store import read_table

    t = read_table(d["table"]).set_index("verdict")
    assert t.loc["unstable", "contact_lost_s"] > 0 and not t.loc["unstable", "completed"]
    assert t.loc["unstable", "diverged_reason"].startswith("contact lost at t = ")
    for f in (tmp_path / "s").rglob("*.json"):
        _strict(f.read_text())
    assert run_sweep_command(Params(t_end=0.2), grid, fail_on_divergence=True, **kw) == 3
    capsys.readouterr()


def test_report_on_a_stiff_arm_names_the_aliasing(tmp_path, config, capsys):
    assert main(["report", "--points", "11", "--out", str(tmp_path / "r"), "--config",
                 config("stiff")]) == 0
    assert "aliasing: elastic modes" in capsys.readouterr().out
    s = _strict((tmp_path / "r" / "summary.json").read_text())
    assert s["aliasing"]["elastic_modes_above_nyquist_rad_s"]
    assert "**Aliasing**" in (tmp_path / "r" / "report.md").read_text()


@pytest.mark.parametrize("setting", ["1", "0"])
def test_the_one_bar_takes_the_progress_protocol(setting, capsys, monkeypatch):
    """``bar(done, total, message)`` with the running stage's message after the times;
    ZERODYN_PROGRESS=0 silences it."""
    from zerodyn.cli import _Bar
    from zerodyn.progress import stage

    monkeypatch.setenv("ZERODYN_PROGRESS", setting)
    bar = _Bar("study", unit="case", delay=0.0)
    first = stage(bar, 0, 3, 4, "undamped")
    for k in range(4):
        first(k, 3)
    stage(bar, 3, 4, 4, "damped")(1, 1)
    bar.close()
    err = capsys.readouterr().err
    if setting == "0":
        assert err == ""
    else:
        last = err.replace("\r", "\n").strip().splitlines()[-1]
        assert last.startswith("study: 100%") and "4/4 cases" in last
        assert last.endswith(", damped")


def test_the_bar_waits_for_work_that_lasts(capsys, monkeypatch):
    """Work done before the delay draws nothing; after it, the bar shows the latest
    state and the message of the stage that started before it appeared."""
    from zerodyn import cli

    monkeypatch.setenv("ZERODYN_PROGRESS", "1")
    clock = [100.0]
    monkeypatch.setattr(cli.time, "monotonic", lambda: clock[0])
    bar = cli._Bar("study", delay=0.5)
    bar(0, 10, "stage one")
    clock[0] = 100.4
    bar(3, 10)
    assert capsys.readouterr().err == ""
    clock[0] = 100.6
    bar(4, 10)
    bar.close()
    last = capsys.readouterr().err.replace("\r", "\n").strip().splitlines()[-1]
    assert last.startswith("study:  40%") and last.endswith(", stage one")

    quick = cli._Bar("quick", delay=0.5)
    quick(10, 10, "done")
    quick.close()
    assert capsys.readouterr().err == ""


def test_the_program_freezes_what_the_imports_left_and_exits_with_mains_status(
        monkeypatch):
    """``run`` (the console script and ``python -m zerodyn.cli``) moves the imported
    modules out of the collector's reach before the command, then exits with the
    command's status."""
    import gc
    import tomllib

    from zerodyn import cli

    calls = []
    monkeypatch.setattr(gc, "freeze", lambda: calls.append("freeze"))
    monkeypatch.setattr(cli, "main", lambda: calls.append("main") or 3)
    with pytest.raises(SystemExit) as stop:
        cli.run()
    assert stop.value.code == 3 and calls == ["freeze", "main"]
    scripts = tomllib.loads((Path(__file__).resolve().parents[1] / "pyproject.toml")
                            .read_text())["project"]["scripts"]
    assert scripts == {"zerodyn": "zerodyn.cli:run"}
