"""The figure modules leave the user's matplotlib backend alone."""

from __future__ import annotations

import ast
import json
import os
import subprocess
import sys
from pathlib import Path

import pytest

pytest.importorskip("matplotlib")

ROOT = Path(__file__).resolve().parents[1]

_SCRIPT = r"""
import json, sys, tempfile, types
from pathlib import Path
import numpy as np
import matplotlib
before = matplotlib.get_backend()
import zerodyn.reporting.figures as figures
import zerodyn.reporting.sweep_report as sweep_report
import zerodyn.reporting.engine_figures
import zerodyn.reporting.report
after_import = matplotlib.get_backend()
pyplot_on_import = "matplotlib.pyplot" in sys.modules
from zerodyn.task import TaskResult

t = np.linspace(0.0, 1.0, 50)
run = types.SimpleNamespace(time=t, position_error=1e-3 * np.sin(t), force_error=np.cos(t),
                            controller="flexible", completed=True, t_end=1.0)
axes = TaskResult.plot(run)                      # the notebook call: pyplot, asked for
import matplotlib.pyplot as plt
figures_after_plot = len(plt.get_fignums())
plt.close("all")
out = Path(tempfile.mkdtemp())
figures.save_tracking_figure(run, out / "errors.png")   # a file: no pyplot figure
figures_after_save = len(plt.get_fignums())
print(json.dumps(dict(before=before, after_import=after_import,
                      after_plot=matplotlib.get_backend(),
                      pyplot_on_import=pyplot_on_import,
                      figures_after_plot=figures_after_plot,
                      figures_after_save=figures_after_save,
                      png=(out / "errors.png").read_bytes()[:4].hex(),
                      n_axes=len(axes))))
"""


@pytest.mark.parametrize("backend", ["svg", "template"])
def test_plotting_keeps_the_users_backend(backend, tmp_path):
    env = dict(os.environ, MPLBACKEND=backend, PYTHONPATH=str(ROOT),
               MPLCONFIGDIR=str(tmp_path))
    out = subprocess.run([sys.executable, "-c", _SCRIPT], capture_output=True, text=True,
                         cwd=ROOT, env=env, timeout=120)
    assert out.returncode == 0, out.stderr
    got = json.loads(out.stdout.strip().splitlines()[-1])
    assert got["before"] == backend
    assert got["after_import"] == backend
    assert got["after_plot"] == backend
    assert not got["pyplot_on_import"]
    assert got["figures_after_plot"] == 1 and got["n_axes"] == 2
    assert got["figures_after_save"] == 0
    assert got["png"] == "89504e47"              # a PNG file, written without pyplot


def test_no_module_selects_a_backend():
    calls = []
    for path in sorted((ROOT / "zerodyn").rglob("*.py")):
        for node in ast.walk(ast.parse(path.read_text(encoding="utf-8"))):
            if (isinstance(node, ast.Call) and isinstance(node.func, ast.Attribute)
                    and node.func.attr in {"use", "switch_backend"}
                    and isinstance(node.func.value, ast.Name)
                    and node.func.value.id in {"matplotlib", "plt", "mpl"}):
                calls.append(f"{path.relative_to(ROOT)}:{node.lineno}")
    assert calls == []


def test_upper_half_poles_of_any_dimension():
    """Rows sorted by imaginary part: the upper half is one pole of each pair."""
    import numpy as np

    from zerodyn.analysis.poles import sorted_by_imag
    from zerodyn.reporting.figures import upper_half_poles

    for n_pairs in (2, 3, 4):
        w = np.arange(1, n_pairs + 1) * 10.0
        row = sorted_by_imag(np.r_[-1 + 1j * w, -1 - 1j * w])
        up = upper_half_poles(np.vstack([row, row]))
        assert up.shape == (2, n_pairs)
        assert np.all(up.imag > 0) and list(up[0].imag) == list(w)
