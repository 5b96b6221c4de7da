"""Speed of the compiled arm model, against a ``sympy.lambdify`` baseline in the same run.

Measures

* **cold build**: derivation, C generation, compilation and self-check, i.e. the
  first ``ArmModel()`` with an empty cache. It runs in a fresh subprocess with a
  fresh temporary ``ZERODYN_CACHE_DIR``, so neither the in-process library nor the
  on-disk cache can help;
* **warm load**: ``ArmModel()`` in a fresh subprocess once that cache is filled,
  timed inside the subprocess (interpreter start-up and ``import zerodyn.model``
  reported apart);
* **evaluation**: µs per call of ``ArmModel.raw_dynamics`` (M, h, J, and also r2
  and J̇ẋ) at one state, against ``sympy.lambdify`` with the numpy backend of the same
  symbolic M, h, J (with and without ``cse=True``). Both are checked to agree first.

Targets (the paper's arm): warm load < 1 s, M + h + J < 20 µs per evaluation.
``--config NAME|FILE`` measures another arm (e.g. ``three-link``: its cold build
derives and compiles the 3-link kernels).

Usage::

    python benchmarks/bench_model.py [--json] [--warm-runs N] [--check] [--config NAME]
"""

from __future__ import annotations

import argparse
import json
import os
import shutil
import statistics
import subprocess
import sys
import tempfile
import time
import timeit
from pathlib import Path

import numpy as np

REPO = Path(__file__).resolve().parent.parent
TARGET_WARM_LOAD_S = 1.0
TARGET_EVAL_US = 20.0

_CHILD = r"""
import json, sys, time
t0 = time.perf_counter()
from zerodyn.model import ArmModel
from zerodyn.params import load_params
t1 = time.perf_counter()
steps = []
params = load_params(sys.argv[1] if len(sys.argv) > 1 else None)
ArmModel(params, progress=lambda done, total, message=None: steps.append(message))
t2 = time.perf_counter()
print(json.dumps(dict(import_s=t1 - t0, construct_s=t2 - t1, build_steps=steps)))
"""


def _child_env(cache: Path) -> dict:
    env = dict(os.environ)
    env["ZERODYN_CACHE_DIR"] = str(cache)
    env["PYTHONPATH"] = os.pathsep.join(filter(None, [str(REPO), env.get("PYTHONPATH")]))
    return env


def _run_child(cache: Path, config=None) -> dict:
    start = time.perf_counter()
    done = subprocess.run([sys.executable, "-c", _CHILD] + ([config] if config else []),
                          env=_child_env(cache), cwd=REPO,
                          capture_output=True, text=True, check=False)
    wall = time.perf_counter() - start
    if done.returncode != 0:
        raise SystemExit(f"benchmark subprocess failed:\n{done.stderr[-3000:]}")
    out = json.loads(done.stdout.strip().splitlines()[-1])
    out["process_s"] = wall
    return out


def _per_call_us(fn, *, number: int, repeat: int) -> dict:
    fn()
    times = np.array(timeit.repeat(fn, number=number, repeat=repeat)) / number * 1e6
    return dict(best_us=float(times.min()), median_us=float(np.median(times)))


def run(*, warm_runs: int = 5, number: int = 20000, repeat: int = 7, config=None) -> dict:
    cache = Path(tempfile.mkdtemp(prefix="zerodyn-bench-"))
    try:
        cold = _run_child(cache, config)
        if not cold["build_steps"]:
            raise SystemExit("the cold run found a compiled model: the cache was not fresh")
        warm = [_run_child(cache, config) for _ in range(warm_runs)]
        if any(w["build_steps"] for w in warm):
            raise SystemExit("a warm run rebuilt the model")

        # evaluation, in this process, from the same (now warm) cache
        os.environ["ZERODYN_CACHE_DIR"] = str(cache)
        sys.path.insert(0, str(REPO))
        from zerodyn.model import ArmModel
        from zerodyn.params import load_params

        model = ArmModel(load_params(config))
        rng = np.random.default_rng(0)
        k, N = model.n_links, model.nq
        q = np.concatenate([rng.uniform(-np.pi, np.pi, k), rng.normal(0.0, 1e-2, N - k)])
        qd = rng.normal(0.0, 1.0, N)
        p = model.p

        import sympy as sp

        from zerodyn.symbolic.model import derive

        t0 = time.perf_counter()
        sym = derive(model.n_links)
        t_derive = time.perf_counter() - t0
        args = [list(sym.q), list(sym.qd), list(sym.params)]
        baselines = {}
        for label, cse in (("sympy.lambdify", False), ("sympy.lambdify cse=True", True)):
            t0 = time.perf_counter()
            f = sp.lambdify(args, [sym.M, sym.h, sym.J], "numpy", cse=cse)
            setup = time.perf_counter() - t0
            M_b, h_b, J_b = (np.asarray(v, dtype=float) for v in f(q, qd, p))
            dyn = model.dynamics(q, qd)
            for got, want in ((dyn.M, M_b), (dyn.h, h_b.ravel()), (dyn.J, J_b)):
                if not np.allclose(got, want, rtol=1e-10, atol=1e-12 * np.abs(want).max()):
                    raise SystemExit(f"{label} disagrees with the compiled model")
            n_base = max(1, number // 20)
            baselines[label] = dict(setup_s=setup, **_per_call_us(
                lambda f=f: f(q, qd, p), number=n_base, repeat=repeat))

        kernel = _per_call_us(lambda: model.raw_dynamics(q, qd), number=number, repeat=repeat)
        for b in baselines.values():
            b["ratio"] = b["median_us"] / kernel["median_us"]
    finally:
        shutil.rmtree(cache, ignore_errors=True)

    warm_construct = [w["construct_s"] for w in warm]
    result = dict(
        python=sys.version.split()[0], sympy=sp.__version__, numpy=np.__version__,
        config=config or "paper", n_links=model.n_links,
        cold_build_s=cold["construct_s"], cold_process_s=cold["process_s"],
        warm_load_s=statistics.median(warm_construct), warm_load_max_s=max(warm_construct),
        warm_import_s=statistics.median(w["import_s"] for w in warm),
        warm_process_s=statistics.median(w["process_s"] for w in warm),
        warm_runs=warm_runs, baseline_derive_s=t_derive,
        kernel=kernel, baselines=baselines,
        targets=dict(warm_load_s=TARGET_WARM_LOAD_S, eval_us=TARGET_EVAL_US),
    )
    result["met"] = dict(warm_load=result["warm_load_s"] < TARGET_WARM_LOAD_S,
                         eval=kernel["median_us"] < TARGET_EVAL_US)
    return result


def _table(r: dict) -> str:
    yes = {True: "met", False: "MISSED"}
    rows = [
        ("cold build: ArmModel() with empty cache", f"{r['cold_build_s']:.2f} s",
         f"process {r['cold_process_s']:.2f} s"),
        (f"warm load: ArmModel() (median of {r['warm_runs']})", f"{r['warm_load_s'] * 1e3:.1f} ms",
         f"target < {r['targets']['warm_load_s']:g} s: {yes[r['met']['warm_load']]}"),
        ("  import zerodyn.model", f"{r['warm_import_s'] * 1e3:.1f} ms",
         f"process {r['warm_process_s']:.2f} s"),
        ("M+h+J: ArmModel.raw_dynamics", f"{r['kernel']['median_us']:.2f} µs",
         f"best {r['kernel']['best_us']:.2f} µs; target < {r['targets']['eval_us']:g} µs: "
         f"{yes[r['met']['eval']]}"),
    ]
    for label, b in r["baselines"].items():
        rows.append((f"M+h+J: {label}", f"{b['median_us']:.1f} µs",
                     f"{b['ratio']:.0f}x slower; setup {b['setup_s']:.2f} s"))
    width = max(len(a) for a, _, _ in rows)
    lines = [f"zerodyn model benchmark, {r['config']} ({r['n_links']} links; python "
             f"{r['python']}, sympy {r['sympy']}, numpy {r['numpy']})", ""]
    lines += [f"{a:<{width}}  {b:>10}  {c}" for a, b, c in rows]
    lines += ["", "µs figures are medians of repeated timeit loops at one state; "
              "raw_dynamics also returns r2 and J̇ẋ."]
    return "\n".join(lines)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--json", action="store_true", help="print the results as JSON")
    ap.add_argument("--warm-runs", type=int, default=5, metavar="N",
                    help="warm-load subprocesses to time (default 5)")
    ap.add_argument("--check", action="store_true",
                    help="exit with status 1 if a target is missed")
    ap.add_argument("--config", metavar="NAME|FILE", default=None,
                    help="the arm to measure (default: the paper's)")
    args = ap.parse_args(argv)
    if args.warm_runs < 1:
        ap.error("--warm-runs must be at least 1")
    r = run(warm_runs=args.warm_runs, config=args.config)
    print(json.dumps(r, indent=1) if args.json else _table(r))
    return 1 if args.check and not all(r["met"].values()) else 0


if __name__ == "__main__":
    sys.exit(main())
