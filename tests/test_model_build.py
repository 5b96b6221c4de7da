"""The cold build of compiled kernels: shared between processes, self-checked with a
tolerance from the computation, and a failure that says what disagreed."""

from __future__ import annotations

import json
import os
import subprocess
import sys
import textwrap
from pathlib import Path

import numpy as np
import pytest

from zerodyn.symbolic import codegen

REPO = Path(__file__).resolve().parents[1]

BUILDER = textwrap.dedent("""
    import os, sys, time
    import sympy as sp
    from zerodyn.symbolic import codegen

    def specs(symbolic=True):
        x = sp.symbols("x0:2")
        if symbolic:
            with open(os.environ["MARKS"], "a") as f:     # one line per derivation
                f.write(f"{os.getpid()}\\n")
            time.sleep(2.0)                              # a slow derivation
        exprs = (x[0] ** 2 + sp.sin(x[1]), x[0] * x[1]) if symbolic else ()
        return [codegen.KernelSpec("shared", (("x", 2),), (("y", (2,)),),
                                   (x,) if symbolic else (), exprs)]

    lib = codegen.build_or_load("shared", "v1", specs,
                                progress=lambda d, t, m=None: m and print(m, flush=True))
    print("value", lib.call("shared", [1.5, 0.5])[0])
""")


def test_two_processes_building_the_same_library_share_one_build(tmp_path):
    env = dict(os.environ, ZERODYN_CACHE_DIR=str(tmp_path / "cache"),
               MARKS=str(tmp_path / "marks"),
               PYTHONPATH=os.pathsep.join([str(REPO), os.environ.get("PYTHONPATH", "")]))
    procs = [subprocess.Popen([sys.executable, "-c", BUILDER], env=env, text=True,
                              stdout=subprocess.PIPE, stderr=subprocess.PIPE)
             for _ in range(2)]
    outs = [p.communicate(timeout=300) for p in procs]
    assert [p.returncode for p in procs] == [0, 0], [o[1][-500:] for o in outs]
    # one derivation for the two processes; the other waited and loaded it
    assert len((tmp_path / "marks").read_text().split()) == 1
    stdout = [o[0] for o in outs]
    assert sum("waiting for another process" in s for s in stdout) == 1
    want = 1.5 ** 2 + np.sin(0.5)
    for s in stdout:
        assert float(s.split("value")[-1]) == pytest.approx(want, rel=1e-15)


def _specs(symbolic=True):
    import sympy as sp
    x = sp.symbols("x0:3")
    # (x0 + 1e8)² − 1e16 − 2e8 x0 = x0²: the square rounds by about u·1e16 ≈ 1, which
    # the tolerance must carry; the plain product only its own rounding
    exprs = ((x[0] + sp.Float(1e8)) ** 2 - sp.Float(1e16) - sp.Float(2e8) * x[0],
             x[0] * x[1] * x[2]) if symbolic else ()
    return [codegen.KernelSpec("cancel", (("x", 3),), (("y", (2,)),),
                               (x,) if symbolic else (), exprs)]


def test_tolerance_follows_the_computation_and_a_failure_names_what_disagreed(
        tmp_path, monkeypatch):
    monkeypatch.setenv("ZERODYN_CACHE_DIR", str(tmp_path))
    codegen.build_or_load("cancel", "v1", _specs)
    entry = next(p for p in tmp_path.iterdir() if p.is_dir() and p.name.startswith("cancel-"))
    ref = json.loads((entry / "manifest.json").read_text())["selftest"]["cancel"]
    x = np.array(ref["inputs"][0])
    tol = np.array(ref["tolerance"])
    assert ref["outputs"][0] == pytest.approx(x[0] ** 2, rel=1e-12)   # the 30-digit value
    assert 1e-2 < tol[0] < 1e3            # rounding of 1e16-sized terms, not of x0² ≈ 0.5
    assert tol[1] < 1e-14 * abs(ref["outputs"][1])
    # a compiled kernel that disagrees is named with its output, input and size
    real = codegen._c_source

    def wrong(specs, **kw):
        return real(specs, **kw).replace("out[1] =", "out[1] = 1e-9 +")

    monkeypatch.setattr(codegen, "_c_source", wrong)
    with pytest.raises(codegen.CodegenError) as err:
        codegen.build_or_load("cancel", "v2", _specs)
    msg = str(err.value)
    assert "kernel 'cancel', output y[1]" in msg and "times its tolerance" in msg
    assert "input x = [" in msg and "manifest.json" in msg


def test_a_cold_build_says_its_expected_cost_first_and_reports_progress(tmp_path,
                                                                        monkeypatch):
    from zerodyn import model
    from zerodyn.preflight import estimate_build

    monkeypatch.setenv("ZERODYN_CACHE_DIR", str(tmp_path))
    monkeypatch.setattr(model, "_LIBRARIES", {})
    seen = []
    model.load_kernels(lambda d, t, m=None: seen.append((d, t, m)), n_links=2)
    messages = [m for _, _, m in seen if m]
    expected = estimate_build(2)
    assert messages[0].startswith("building the compiled model: expected about ")
    assert f"{expected.seconds:.0f} s" in messages[0]
    assert any("compiling" in m for m in messages) and any("checking" in m for m in messages)
    done = [d for d, _, _ in seen]
    assert done == sorted(done) and seen[-1][:2] == (100, 100)
    seen.clear()
    monkeypatch.setattr(model, "_LIBRARIES", {})
    model.load_kernels(lambda d, t, m=None: seen.append(m), n_links=2)
    assert seen == []                                # a warm load says nothing
