"""Throughput and memory of the parameter sweep: serial against 2 local workers, and
a Dask cluster of 2 workers against 1, as ratios measured in the same run.

A 16-case sweep (EI2 × m2, 4 × 4; ``--side K`` for K × K) runs each case's zero-dynamics study and the
flexible controller's simulation. To keep the benchmark to a few minutes the task
is shortened to ``t_end = 1 s`` (the paper's task is 4 s) and the zero-dynamics time
grid has 41 points; both are options.

Each configuration runs in a fresh subprocess (so that none benefits from modules or
worker processes left by another) with the compiled model already in the cache (the
parent warms it). Inside the subprocess the whole :func:`run_sweep` call is timed:
worker start-up and warm-up (each worker loads the compiled kernels once,
:func:`zerodyn.studies.backends.warm_worker`), the cases, the per-case records and
the table; interpreter start, ``import zerodyn`` and, for Dask, starting the local
cluster (``distributed.LocalCluster``, one thread per worker process) are not.

* ``serial``: the cases in the subprocess itself, the baseline of the local pool;
* ``loky 2``: the local process pool with 2 workers;
* ``dask 1`` and ``dask 2``: a local Dask cluster of 1 and 2 worker processes.

Reported: wall time, cases per minute, the summed per-case time (the work), the
largest resident memory of any process that ran a case (``ru_maxrss`` recorded
with every case, MB), and the speed-ups wall(serial) / wall(loky 2) and
wall(dask 1) / wall(dask 2); with ``--repeat K`` the runs alternate and the median of
each is used. The 1-minute load average before the runs is printed: other processes
on the machine take cores from the 2-worker runs and bias the ratios.

Targets (issue 12): speed-up >= 1.6 with 2 local workers and >= 1.8 with 2 Dask
workers on a 2-core machine; memory <= 300 MB per worker.

Usage::

    python benchmarks/bench_sweep.py [--json] [--check] [--t-end S] [--points N]
                                     [--repeat K] [--no-dask]
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile
from pathlib import Path

REPO = Path(__file__).resolve().parent.parent
TARGET_SPEEDUP = 1.6
TARGET_DASK_SPEEDUP = 1.8
TARGET_RSS_MB = 300.0

_CHILD = r"""
import contextlib, json, sys, tempfile
from zerodyn.params import Params
from zerodyn.studies.sweep import run_sweep
cfg = json.loads(sys.argv[1])
k = cfg["side"]
grid = {"EI2": [20.0 + 45.0 * i / (k - 1) for i in range(k)],
        "m2": [0.8 + 1.5 * i / (k - 1) for i in range(k)]}
with contextlib.ExitStack() as stack:
    kw = dict(workers=cfg["workers"])
    if cfg["dask"]:
        from distributed import LocalCluster
        cluster = stack.enter_context(LocalCluster(
            n_workers=cfg["dask"], threads_per_worker=1, processes=True,
            dashboard_address=None))
        kw = dict(scheduler=cluster.scheduler_address)
    out = stack.enter_context(tempfile.TemporaryDirectory())
    r = run_sweep(Params(t_end=cfg["t_end"]), grid, out=out, points=cfg["points"],
                  simulate=True, **kw)
    t = r.table
    print(json.dumps(dict(wall_s=r.wall_time, work_s=float(t["wall_time_s"].sum()),
                          n_ok=r.n_ok, n_cases=r.n_cases, backend=r.backend,
                          n_processes=int(t["worker"].nunique()),
                          max_rss_mb=float(t["worker_max_rss_mb"].max()),
                          verdicts=t["verdict"].value_counts().to_dict())))
"""

#: (label, local workers, Dask workers) of the configurations, in the order they run.
CONFIGS = (("serial", 1, 0), ("loky 2", 2, 0), ("dask 1", None, 1), ("dask 2", None, 2))


def _env() -> dict:
    env = dict(os.environ)
    env["PYTHONPATH"] = os.pathsep.join(filter(None, [str(REPO), env.get("PYTHONPATH")]))
    for name in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS"):
        env.setdefault(name, "1")          # as local workers get: one BLAS thread each
    return env


def _run(label: str, workers, dask: int, t_end: float, points: int, side: int) -> dict:
    cfg = json.dumps(dict(workers=workers, dask=dask, t_end=t_end, points=points,
                          side=side))
    proc = subprocess.run([sys.executable, "-c", _CHILD, cfg], capture_output=True,
                          text=True, env=_env(), cwd=tempfile.gettempdir())
    if proc.returncode != 0:
        raise SystemExit(f"bench_sweep: the {label} run failed:\n{proc.stderr[-3000:]}")
    row = json.loads(proc.stdout.strip().splitlines()[-1])
    row["config"] = label
    row["cases_per_min"] = 60.0 * row["n_cases"] / row["wall_s"]
    return row


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--json", action="store_true", help="print one JSON object")
    ap.add_argument("--check", action="store_true",
                    help="exit status 1 if a speed-up or memory target is missed")
    ap.add_argument("--t-end", type=float, default=1.0, metavar="S",
                    help="task duration of each case (default 1 s; the paper's is 4 s)")
    ap.add_argument("--points", type=int, default=41, metavar="N",
                    help="zero-dynamics time grid points (default 41)")
    ap.add_argument("--side", type=int, default=4, metavar="K",
                    help="cases per axis: a K x K grid of EI2 20..65 and m2 0.8..2.3 "
                         "(default 4: 16 cases; the start-up of the workers weighs "
                         "less on a larger grid)")
    ap.add_argument("--repeat", type=int, default=1, metavar="K",
                    help="runs per configuration, alternating; the median is reported "
                    "(default 1)")
    ap.add_argument("--no-dask", action="store_true", help="skip the Dask runs")
    args = ap.parse_args(argv)
    if args.side < 2:
        ap.error(f"--side {args.side}: the grid needs at least 2 cases per axis")
    if args.repeat < 1:
        ap.error("--repeat must be at least 1")

    sys.path.insert(0, str(REPO))
    from zerodyn.model import load_kernels
    from zerodyn.symbolic.codegen import cache_dir

    load_kernels()
    configs = [c for c in CONFIGS if not (args.no_dask and c[2])]
    load_before = os.getloadavg()[0]
    runs = {c[0]: [] for c in configs}
    for _ in range(args.repeat):
        for label, workers, dask in configs:
            runs[label].append(_run(label, workers, dask, args.t_end, args.points,
                                    args.side))
    rows = {}
    for label, got in runs.items():
        rows[label] = sorted(got, key=lambda r: r["wall_s"])[(len(got) - 1) // 2]
        rows[label]["all_wall_s"] = [x["wall_s"] for x in got]
    speedup = rows["serial"]["wall_s"] / rows["loky 2"]["wall_s"]
    dask_speedup = (rows["dask 1"]["wall_s"] / rows["dask 2"]["wall_s"]
                    if "dask 2" in rows else None)
    max_rss = max(r["max_rss_mb"] for r in rows.values())
    met = (speedup >= TARGET_SPEEDUP and max_rss <= TARGET_RSS_MB
           and (dask_speedup is None or dask_speedup >= TARGET_DASK_SPEEDUP))
    result = {
        "cases": rows["serial"]["n_cases"], "t_end_s": args.t_end, "points": args.points,
        "cores": os.cpu_count(), "repeat": args.repeat,
        "load_average_before": load_before, "cache_dir": str(cache_dir()),
        "runs": list(rows.values()),
        "speedup_2_workers": speedup, "target_speedup": TARGET_SPEEDUP,
        "dask_speedup_2_vs_1": dask_speedup, "target_dask_speedup": TARGET_DASK_SPEEDUP,
        "max_rss_mb_per_worker": max_rss, "target_rss_mb": TARGET_RSS_MB,
        "targets_met": met,
    }
    if args.json:
        json.dump(result, sys.stdout, indent=1)
        sys.stdout.write("\n")
    else:
        print(f"zerodyn sweep benchmark: {result['cases']} cases (EI2 x m2), t_end = "
              f"{args.t_end:g} s, {args.points} points, {result['cores']} cores, "
              f"load average {load_before:.2f} before, median of {args.repeat}")
        print(f"  {'config':>7} {'backend':>26} {'wall [s]':>9} {'cases/min':>10} "
              f"{'work [s]':>9} {'max RSS [MB]':>13} {'ok':>4}")
        for r in rows.values():
            print(f"  {r['config']:>7} {r['backend'][:26]:>26} {r['wall_s']:9.2f} "
                  f"{r['cases_per_min']:10.1f} {r['work_s']:9.2f} "
                  f"{r['max_rss_mb']:13.0f} {r['n_ok']:>4}")
        print(f"  speed-up, 2 local workers vs serial: {speedup:.2f}x "
              f"(target >= {TARGET_SPEEDUP}x)")
        if dask_speedup is not None:
            print(f"  speed-up, Dask 2 workers vs 1: {dask_speedup:.2f}x "
                  f"(target >= {TARGET_DASK_SPEEDUP}x)")
        print(f"  largest memory of a worker: {max_rss:.0f} MB (target <= "
              f"{TARGET_RSS_MB:g} MB); targets {'met' if met else 'missed'}")
    return 1 if args.check and not met else 0


if __name__ == "__main__":
    sys.exit(main())
