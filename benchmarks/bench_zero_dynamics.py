"""Speed of the zero-dynamics study: ``zerodyn poles`` as a whole process and the study
inside it, for the paper's and the three-link arm (issue 12: whole process ≤ 0.6 s
warm; the zero-dynamics and sampled-poles part of a sweep case well under 0.15 s).

For each arm, on a warm cache (warmed first), in one run:

* ``zerodyn poles --json`` as a whole process (201 points, 21 sampled times, four
  periods), median of ``--runs``, with the study's own ``wall_time_s``;
* in the process: ``zero_dynamics_study`` (median of ``--runs``, wall and CPU time)
  and its parts — eq (34) along the task (two passes and z*), frozen poles with the
  transition matrix, the sampled-data poles;
* baseline, the straightforward route: z*(t) from ``solve_ivp`` (DOP853) of the
  nonlinear zero dynamics ż = g(t, z) instead of the two-pass affine scheme, then Z2
  on the same grid; it is slow, so it runs over the first ``--baseline-fraction`` of
  the task and is scaled;
* with ``--against REV``: the same ``zerodyn poles --json`` process of another
  revision of this repository (checked out into a temporary worktree, the same cache
  directory), timed alternately with this tree's, so that before and after come from
  one run on one machine.

The machine's load average is printed before and after: other work on a shared machine
inflates every time, the ratios are of one run.

Run: ``python benchmarks/bench_zero_dynamics.py [--json] [--runs N] [--against REV]``.
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO))
CONFIGS = ("paper", "three-link")


def _env(root: Path) -> dict:
    env = dict(os.environ, ZERODYN_PROGRESS="0")
    env["PYTHONPATH"] = os.pathsep.join(filter(None, [str(root), env.get("PYTHONPATH")]))
    return env


def poles_process(root: Path, config: str) -> tuple[float, float]:
    """(process wall s, the study's own wall_time_s) of ``zerodyn poles --json``."""
    cmd = [sys.executable, "-m", "zerodyn.cli", "poles", "--json", "--config", config]
    start = time.perf_counter()
    p = subprocess.run(cmd, cwd=root, env=_env(root), capture_output=True, text=True)
    wall = time.perf_counter() - start
    if p.returncode:
        raise RuntimeError(f"{' '.join(cmd[2:])} in {root} failed: {p.stderr[-500:]}")
    return wall, float(json.loads(p.stdout)["wall_time_s"])


def study_parts(config: str, runs: int) -> dict:
    """Median wall and CPU seconds of the study and of its parts, in this process."""
    from threadpoolctl import threadpool_limits

    from zerodyn.analysis.ltv import transition_growth
    from zerodyn.analysis.poles import frozen_poles
    from zerodyn.analysis.sampled import sampled_zero_dynamics_poles
    from zerodyn.analysis.stability import zero_dynamics_study
    from zerodyn.analysis.zero_dynamics import ZeroDynamicsModel
    from zerodyn.params import load_params
    from zerodyn.task import Task

    params = load_params(config)
    zero_dynamics_study(params)                                  # warm-up
    rows = {k: [] for k in ("study", "study_cpu", "along", "poles_ltv", "sampled")}
    for _ in range(runs):
        c0, t0 = time.process_time(), time.perf_counter()
        study = zero_dynamics_study(params)
        rows["study"].append(time.perf_counter() - t0)
        rows["study_cpu"].append(time.process_time() - c0)
        with threadpool_limits(limits=1, user_api="blas"):
            zdm = ZeroDynamicsModel(Task.from_params(params).controller("flexible"))
            t0 = time.perf_counter()
            lin = zdm.along_task(np.linspace(0.0, params.t_end, 201), blocks=("Z2",))
            t1 = time.perf_counter()
            fp = frozen_poles(lin)
            transition_growth(lin.times, lin.Z2)
            t2 = time.perf_counter()
            idx = np.unique(np.linspace(0, 200, 21).round().astype(int))
            sampled_zero_dynamics_poles(zdm, lin, fp, (5e-4, 1e-3, 2e-3), indices=idx)
            t3 = time.perf_counter()
        rows["along"].append(t1 - t0)
        rows["poles_ltv"].append(t2 - t1)
        rows["sampled"].append(t3 - t2)
    out = {k: statistics.median(v) for k, v in rows.items()}
    out.update(ftle_per_s=study.growth.ftle, sampled_max_real_part=study.sampled_max_real_part,
               frequencies_rad_s_at_t0=study.frozen.frequencies_at_t0.tolist())
    return out


def baseline_route(config: str, fraction: float) -> float:
    """Seconds (scaled to the whole task) of z* by solve_ivp of the nonlinear zero
    dynamics, then Z2 on the 201-point grid."""
    from scipy.integrate import solve_ivp

    from zerodyn.analysis.zero_dynamics import ZeroDynamicsModel
    from zerodyn.params import load_params
    from zerodyn.task import Task

    params = load_params(config)
    zdm = ZeroDynamicsModel(Task.from_params(params).controller("flexible"))
    t_end = params.t_end * fraction
    times = np.linspace(0.0, t_end, max(2, int(201 * fraction)))
    start = time.perf_counter()
    sol = solve_ivp(lambda t, z: zdm.rhs_on_reference(t, z), (0.0, t_end), np.zeros(zdm.nz),
                    method="DOP853", rtol=1e-8, atol=1e-12, t_eval=times)
    guess = None
    for t, z in zip(times, sol.y.T):
        guess = zdm.linearize(t, z, guess=guess, blocks=("Z2",)).state
    return (time.perf_counter() - start) / fraction


def other_revision(rev: str):
    """A temporary detached worktree of ``rev`` (a context manager yielding its path)."""
    import contextlib

    @contextlib.contextmanager
    def tree():
        path = Path(tempfile.mkdtemp(prefix="zerodyn-bench-"))
        subprocess.run(["git", "worktree", "add", "--detach", str(path), rev], cwd=REPO,
                       check=True, capture_output=True)
        try:
            yield path
        finally:
            subprocess.run(["git", "worktree", "remove", "--force", str(path)], cwd=REPO,
                           capture_output=True)

    return tree()


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--json", action="store_true")
    ap.add_argument("--runs", type=int, default=3)
    ap.add_argument("--config", choices=CONFIGS, action="append")
    ap.add_argument("--against", metavar="REV", help="also time this git revision")
    ap.add_argument("--baseline-fraction", type=float, default=0.1)
    args = ap.parse_args()
    configs = args.config or list(CONFIGS)
    out = {"load_average_before": list(os.getloadavg()), "cpu_count": os.cpu_count(),
           "arms": {}}
    import contextlib

    with (other_revision(args.against) if args.against else contextlib.nullcontext()) as old:
        for config in configs:
            poles_process(REPO, config)                          # warm the cache
            if old is not None:
                poles_process(old, config)
            ours, theirs = [], []
            for _ in range(args.runs):                           # alternate the two
                ours.append(poles_process(REPO, config))
                if old is not None:
                    theirs.append(poles_process(old, config))
            row = {"poles_process_s": statistics.median(w for w, _ in ours),
                   "poles_study_s": statistics.median(s for _, s in ours),
                   "process_target_s": 0.6}
            if old is not None:
                row["against"] = args.against
                row["against_poles_process_s"] = statistics.median(w for w, _ in theirs)
                row["against_poles_study_s"] = statistics.median(s for _, s in theirs)
            row.update(study_parts(config, args.runs))
            row["baseline_route_s"] = baseline_route(config, args.baseline_fraction)
            row["baseline_over_study"] = row["baseline_route_s"] / row["study"]
            out["arms"][config] = row
    out["load_average_after"] = list(os.getloadavg())
    if args.json:
        print(json.dumps(out, indent=1))
        return 0
    print(f"{out['cpu_count']} cores, load average {out['load_average_before'][0]:.1f} before,"
          f" {out['load_average_after'][0]:.1f} after")
    for config, r in out["arms"].items():
        print(f"[{config}]")
        print(f"  zerodyn poles, process      : {r['poles_process_s']:6.3f} s (target ≤ 0.6 s:"
              f" {'met' if r['poles_process_s'] <= 0.6 else 'missed'}); its study "
              f"{r['poles_study_s']:.3f} s")
        if "against" in r:
            print(f"  the same at {r['against']:<12}   : {r['against_poles_process_s']:6.3f} s "
                  f"(study {r['against_poles_study_s']:.3f} s): "
                  f"{r['against_poles_process_s'] / r['poles_process_s']:.2f}x the process, "
                  f"{r['against_poles_study_s'] / r['poles_study_s']:.2f}x the study")
        print(f"  zero_dynamics_study         : {r['study']:6.3f} s wall, {r['study_cpu']:.3f} s "
              f"CPU: eq (34) along the task {r['along']:.3f} s, frozen poles + transition "
              f"{r['poles_ltv']:.3f} s, sampled poles {r['sampled']:.3f} s")
        print(f"  baseline (z* by solve_ivp)  : {r['baseline_route_s']:6.3f} s (scaled from "
              f"{args.baseline_fraction:g} of the task), {r['baseline_over_study']:.1f}x "
              "the study")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
