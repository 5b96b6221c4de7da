"""Throughput of the parameter sweep with 1 and 2 local workers, as a ratio.

A 16-case sweep (EI2 × m2, 4 × 4) runs each case's zero-dynamics study and the
flexible controller's simulation. To keep the benchmark to about a minute the task
is shortened to ``t_end = 1 s`` (the paper's task is 4 s) and the zero-dynamics time
grid has 41 points; both are options.

Each worker count runs in a fresh subprocess (so neither run benefits from modules
or worker processes left by the other) with the compiled model already in the cache
(the parent warms it). Inside the subprocess the whole :func:`run_sweep` call is
timed: worker start-up, the cases, the per-case records and the table; interpreter
start and ``import zerodyn`` are not. ``workers=1`` runs the cases in the
subprocess itself, the baseline; ``workers=2`` uses the loky process pool.

Reported: wall time, cases per minute, the summed per-case time (the work), and the
speed-up ratio wall(1) / wall(2); with ``--repeat K`` the runs alternate and the
median of each is used. The 1-minute load average before the runs is printed: other
processes on the machine take cores from the 2-worker run and bias the ratio.

Target: speed-up >= 1.6 with 2 workers on a 2-core machine.

Usage::

    python benchmarks/bench_sweep.py [--json] [--check] [--t-end S] [--points N]
                                     [--repeat K]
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

_CHILD = r"""
import json, sys, tempfile
from zerodyn.params import Params
from zerodyn.analysis.sweep import run_sweep
cfg = json.loads(sys.argv[1])
grid = {"EI2": [20.0, 35.0, 50.0, 65.0], "m2": [0.8, 1.3, 1.8, 2.3]}
with tempfile.TemporaryDirectory() as out:
    r = run_sweep(Params(t_end=cfg["t_end"]), grid, workers=cfg["workers"], out=out,
                  points=cfg["points"], simulate=True)
    work = float(r.table["wall_time_s"].sum())
    print(json.dumps(dict(wall_s=r.wall_time, work_s=work, n_ok=r.n_ok,
                          n_cases=r.n_cases, backend=r.backend,
                          verdicts=r.table["verdict"].value_counts().to_dict())))
"""


def _env() -> dict:
    env = dict(os.environ)
    env["PYTHONPATH"] = os.pathsep.join(filter(None, [str(REPO), env.get("PYTHONPATH")]))
    return env


def _run(workers: int, t_end: float, points: int) -> dict:
    cfg = json.dumps(dict(workers=workers, t_end=t_end, points=points))
    proc = subprocess.run([sys.executable, "-c", _CHILD, cfg], capture_output=True,
                          text=True, env=_env(), cwd=tempfile.gettempdir())
    if proc.returncode != 0:
        raise SystemExit(f"bench_sweep: the {workers}-worker run failed:\n{proc.stderr}")
    row = json.loads(proc.stdout.strip().splitlines()[-1])
    row["workers"] = workers
    row["cases_per_min"] = 60.0 * row["n_cases"] / row["wall_s"]
    return row


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--json", action="store_true", help="print one JSON object")
    ap.add_argument("--check", action="store_true",
                    help="exit status 1 if the speed-up target is missed")
    ap.add_argument("--t-end", type=float, default=1.0, metavar="S",
                    help="task duration of each case (default 1 s; the paper's is 4 s)")
    ap.add_argument("--points", type=int, default=41, metavar="N",
                    help="zero-dynamics time grid points (default 41)")
    ap.add_argument("--repeat", type=int, default=1, metavar="K",
                    help="runs per worker count, alternating; the median is reported "
                    "(default 1)")
    args = ap.parse_args(argv)
    if args.repeat < 1:
        ap.error("--repeat must be at least 1")

    sys.path.insert(0, str(REPO))
    from zerodyn.model import load_kernels
    from zerodyn.symbolic.codegen import cache_dir

    load_kernels()
    load_before = os.getloadavg()[0]
    runs = {1: [], 2: []}
    for _ in range(args.repeat):
        for w in (1, 2):
            runs[w].append(_run(w, args.t_end, args.points))
    rows = [sorted(runs[w], key=lambda r: r["wall_s"])[(len(runs[w]) - 1) // 2]
            for w in (1, 2)]
    for w, r in zip((1, 2), rows):
        r["all_wall_s"] = [x["wall_s"] for x in runs[w]]
    speedup = rows[0]["wall_s"] / rows[1]["wall_s"]
    result = {
        "cases": rows[0]["n_cases"], "t_end_s": args.t_end, "points": args.points,
        "cores": os.cpu_count(), "repeat": args.repeat,
        "load_average_before": load_before, "cache_dir": str(cache_dir()), "runs": rows,
        "speedup_2_workers": speedup, "target_speedup": TARGET_SPEEDUP,
        "target_met": speedup >= TARGET_SPEEDUP,
    }
    if args.json:
        json.dump(result, sys.stdout, indent=1)
        sys.stdout.write("\n")
    else:
        print(f"zerodyn sweep benchmark: {result['cases']} cases (EI2 x m2), t_end = "
              f"{args.t_end:g} s, {args.points} points, {result['cores']} cores, "
              f"load average {load_before:.2f} before, median of {args.repeat}")
        print(f"  {'workers':>7} {'backend':>18} {'wall [s]':>9} {'cases/min':>10} "
              f"{'work [s]':>9} {'ok':>4}")
        for r in rows:
            print(f"  {r['workers']:>7} {r['backend']:>18} {r['wall_s']:9.2f} "
                  f"{r['cases_per_min']:10.1f} {r['work_s']:9.2f} {r['n_ok']:>4}")
        print(f"  speed-up with 2 workers: {speedup:.2f}x (target >= {TARGET_SPEEDUP}x: "
              f"{'met' if result['target_met'] else 'missed'})")
    return 1 if args.check and not result["target_met"] else 0


if __name__ == "__main__":
    sys.exit(main())
