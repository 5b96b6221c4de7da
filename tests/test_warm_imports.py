"""With a warm cache, the task and the zero-dynamics study import only what they use.

The symbolic derivation (sympy, mpmath) runs only when the compiled model is built;
python-control, matplotlib and pandas are for systems, figures and tables; the task
and the study need no scipy at all. Each check
runs the library calls in a fresh interpreter after a first run has filled the cache,
and reads ``sys.modules`` (a list of modules, not a timing).
"""

import json
import os
import subprocess
import sys
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[1]

#: Packages the warm path must not import.
NOT_NEEDED = ("sympy", "mpmath", "control", "matplotlib", "pandas")

_RUN = """
import json, sys
from zerodyn.params import load_params
from zerodyn.analysis.stability import zero_dynamics_study
from zerodyn.task import simulate_task

params = load_params({config!r})
simulate_task(params, t_end=0.02)
zero_dynamics_study(params, points=5, periods=(2e-3,), sampled_points=1)
print(json.dumps(sorted({{m.split(".")[0] for m in sys.modules}})))
"""


def _modules(config):
    env = dict(os.environ)
    env["PYTHONPATH"] = os.pathsep.join(filter(None, [str(REPO), env.get("PYTHONPATH")]))
    out = subprocess.run([sys.executable, "-c", _RUN.format(config=config)], cwd=REPO,
                         env=env, capture_output=True, text=True, check=True).stdout
    return set(json.loads(out.strip().splitlines()[-1]))


@pytest.mark.parametrize("config", [None, "three-link"])
def test_warm_task_and_study_import_no_symbolic_or_plotting_modules(config):
    first = _modules(config)             # fills the cache if it is cold
    assert "numpy" in first and "zerodyn" in first   # the probe sees imports at all
    warm = _modules(config)
    # the study's spline, exponentials and zero-order hold are numpy: no scipy either
    assert sorted(warm.intersection(NOT_NEEDED + ("scipy",))) == []


_SIMULATE = """
import atexit, json, runpy, sys
atexit.register(lambda: print(json.dumps(sorted(m for m in sys.modules
                                                 if m.split(".")[0] in ("scipy", "sympy",
                                                 "mpmath", "control", "matplotlib",
                                                 "pandas", "subprocess", "tomllib")))))
sys.argv = ["zerodyn", "simulate", "--json"] + {config!r}
runpy.run_module("zerodyn.cli", run_name="__main__")
"""


@pytest.mark.parametrize("config", [[], ["--config", "three-link"]])
def test_warm_simulate_command_runs_without_scipy_integrate(config):
    """``zerodyn simulate`` on a warm cache: the compiled loop needs neither
    scipy.integrate (its DOP853 is generated C) nor the symbolic or plotting stacks,
    and the warm load neither runs the compiler nor, for the default arm, reads TOML."""
    env = dict(os.environ)
    env["PYTHONPATH"] = os.pathsep.join(filter(None, [str(REPO), env.get("PYTHONPATH")]))
    env["ZERODYN_PROGRESS"] = "0"
    code = _SIMULATE.format(config=config)
    runs = [subprocess.run([sys.executable, "-c", code], cwd=REPO, env=env,
                           capture_output=True, text=True, check=True).stdout
            for _ in range(2)]                    # the first fills the cache if cold
    summary = json.loads(runs[1][:runs[1].rindex("}") + 1])
    assert summary["completed"] is True           # the probe saw a real run
    loaded = json.loads(runs[1].strip().splitlines()[-1])
    assert [m for m in loaded if m.startswith("scipy.integrate")] == []
    assert sorted({m.split(".")[0] for m in loaded}.intersection(NOT_NEEDED)) == []
    # a warm load asks no compiler; only a config file needs the TOML parser
    assert "subprocess" not in loaded
    assert ("tomllib" in loaded) == bool(config)
