"""With a warm cache, the task and the zero-dynamics study import only what they use.

The symbolic derivation (sympy, mpmath) runs only when the compiled model is built;
python-control, matplotlib and pandas are for systems, figures and tables. Each check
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
    assert "scipy" in warm
    assert sorted(warm.intersection(NOT_NEEDED)) == []
