"""The speed targets of the project, each against the straightforward loop of the same run.

For each arm (``--config paper`` and ``--config three-link`` by default) it measures,
with a warm cache:

* whole processes: ``zerodyn simulate``, ``zerodyn poles`` and ``zerodyn report``
  (median of ``--runs``; ``report`` median of ``--report-runs``, with
  ``--report-points`` grid points, after one report that warms what a report loads
  besides the kernels: matplotlib's font cache, the bytecode of the reporting modules);
* in-process: τ* per controller step inside the compiled loop (``controller.step``
  from Python for reference), the 4 s closed loop (:func:`zerodyn.task.simulate_task`,
  the compiled loop; the Python loop with ``solve_ivp`` for reference) and one sweep case
  (:func:`zerodyn.studies.case.run_case` with the default
  :class:`~zerodyn.studies.case.SweepSettings`: task, zero dynamics, sampled poles and
  the simulation; the second of two calls, the first is shown too);

and, in the same run, the straightforward loop of ``bench_control.baseline_loop_s``: the
same model's M, h, J, tip and J̇ẋ from ``sympy.lambdify`` (numpy backend, ``cse=True``),
the same contact law and measurement (the exact force rate under the held torque), the
same controller, ``solve_ivp`` (DOP853, rtol 1e-8, atol 1e-10) restarted every sample,
over the whole 4 s task (``--baseline-t-end`` shortens it; the loop time is then scaled
to 4 s and the output says so). It runs in fresh subprocesses (``--baseline-runs``, 3;
the run of median process time is the baseline, the others are printed), so that its
whole-process time (imports, derivation, ``lambdify``, loop) is measured as well; its
final state is compared with zerodyn's (the largest difference is printed: it is the
same loop).

Each row prints its ratio ``baseline / this`` against the baseline quantity named in the
row: the baseline's whole process for ``simulate``, its 4 s loop for the closed loop and
for the rows that have no straightforward counterpart (``poles``, ``report``, one sweep
case: the ratio then reads "this costs 1/ratio straightforward loops"), and its cost per
sample for τ* (the share of one straightforward sample that τ* costs). The targets are
those of the paper's arm (issue 12); for the three-link arm they are shown for reference.

The machine is printed with the results: cores usable by the process, the load average
before and after, numpy and scipy versions with their BLAS builds, and the thread
variables of the environment. Other load on the machine inflates the times; the ratios
of one run are comparable.

Arms of n links (``--links 2,4,6,8,10``, the default; ``--links ''`` skips them): for each
n, the cold build as a whole process (``zerodyn model --config FILE`` with an empty cache:
wall time, CPU time of the process and its compiler, peak memory) and warm ``zerodyn
simulate`` and ``zerodyn poles`` (median of ``--runs``), each with its ratio to the
paper's 2-link arm measured in the same run. The n-link arms (n ≥ 3) are the three-link
arm's shoulder and forearm followed by n − 2 tool links of 0.175 m (half the three-link
arm's tool; its mass and inertia shared among them, each with a tenth of its rotor
inertia, so that every tip body's effective inertia I_i − (N_{i+1} − 1) Im_{i+1} stays
positive), the joints 1 … n − 2 held (extra outputs: ``zerodyn outputs`` finds no other
regular choice for six links, holding the tool joints makes the decoupling matrix
singular), so the last two tool links carry the task (shorter ones cannot reach along
it: 0.35/(n − 2) m links were refused at t = 2.8 s for n = 8); a command that refuses
the task or diverges is timed all the same and says so. ``--plot FILE.png`` draws these costs against n.

Run: ``python benchmarks/bench_speed.py [--config NAME ...] [--runs N] [--report-runs N]
[--report-points N] [--baseline-runs N] [--baseline-t-end S] [--links LIST] [--skip-configs]
[--plot FILE] [--json] [--check]``. With
the defaults it takes about 6 minutes on a 2-core machine. ``--check`` exits with status 1 when a target of the paper's arm is
missed.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

HERE = Path(__file__).resolve().parent
REPO = HERE.parent
sys.path.insert(0, str(HERE))
sys.path.insert(0, str(REPO))

import numpy as np  # noqa: E402

from bench_control import (compiled_controller_step_us, controller_step_us,  # noqa: E402
                           zerodyn_loop_s)

TASK_S = 4.0

#: issue 12: (row, target, "ratio" (at least) or "s" (at most))
TARGETS = {
    "simulate_process": (20.0, "ratio"),
    "tau_step": (5e-6, "s"),
    "closed_loop": (0.1, "s"),
    "poles_process": (0.6, "s"),
    "report_process": (3.0, "s"),
    "sweep_case": (0.15, "s"),
    "tau_step_python": (None, "s"),
    "closed_loop_python": (None, "s"),
}

_BASELINE = """
import json, sys, time
sys.path[:0] = {paths!r}
from bench_control import baseline_loop_s
from zerodyn.params import load_params
start = time.perf_counter()
loop, t_end, X = baseline_loop_s(load_params({config!r}), {t_end!r})
print(json.dumps({{"loop_s": loop, "t_end_s": t_end, "state": X.tolist(),
                   "setup_s": time.perf_counter() - start - loop}}))
"""


def _env() -> dict:
    """The subprocesses' environment: the checkout on the path, and bytecode caching on
    (``PYTHONDONTWRITEBYTECODE`` dropped) as for an installed package, whose modules pip
    byte-compiles at install: otherwise every process would compile zerodyn's sources
    again (about 40 ms), which no installed copy does; the baseline's sympy and scipy
    are byte-compiled in site-packages either way."""
    env = dict(os.environ)
    env.pop("PYTHONDONTWRITEBYTECODE", None)
    env["PYTHONPATH"] = os.pathsep.join(filter(None, [str(REPO), env.get("PYTHONPATH")]))
    return env


def _blas(mod) -> str:
    try:
        b = mod.show_config(mode="dicts")["Build Dependencies"]["blas"]
        return f"{b.get('name')} {b.get('version')} ({b.get('openblas configuration', '')})"
    except Exception as exc:    # a build without the dict form
        return f"unknown ({type(exc).__name__})"


def machine() -> dict:
    """The machine the numbers come from."""
    import numpy
    import scipy

    return {
        "cpu_count": os.cpu_count(),
        "usable_cores": len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity")
        else os.cpu_count(),
        "load_average": list(os.getloadavg()),
        "processor": platform.processor() or platform.machine(),
        "python": platform.python_version(),
        "numpy": f"{numpy.__version__}, BLAS {_blas(numpy)}",
        "scipy": f"{scipy.__version__}, BLAS {_blas(scipy)}",
        "thread_env": {k: os.environ[k] for k in
                       ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS")
                       if k in os.environ},
    }


def _run(cmd: list[str], failures: list | None = None) -> float:
    """Wall time (s) of ``cmd``; a non-zero exit status is appended to ``failures`` as
    ``"<command>: exit N: <last line of stderr>"`` (raised when ``failures`` is None)."""
    start = time.perf_counter()
    p = subprocess.run(cmd, cwd=REPO, env=_env(), stdout=subprocess.DEVNULL,
                       stderr=subprocess.PIPE, text=True)
    wall = time.perf_counter() - start
    if p.returncode:
        last = (p.stderr.strip().splitlines() or [""])[-1]
        what = f"zerodyn {' '.join(cmd[3:5])}: exit {p.returncode}: {last}"
        if failures is None:
            raise RuntimeError(what)
        failures.append(what)
    return wall


def process_s(argv: list[str], runs: int, failures: list) -> float:
    """Median wall time (s) of ``python -m zerodyn.cli ARGV`` (warm cache)."""
    return statistics.median(_run([sys.executable, "-m", "zerodyn.cli", *argv], failures)
                             for _ in range(runs))


def baseline(config: str | None, t_end: float, runs: int = 1) -> dict:
    """The straightforward loop in fresh subprocesses: its whole-process time and its
    loop time, both for the 4 s task (the loop scaled when ``t_end`` < 4 s); with
    ``runs`` > 1 the run of median process time."""
    if runs > 1:
        done = sorted((baseline(config, t_end) for _ in range(runs)),
                      key=lambda b: b["process_s"])
        return {**done[len(done) // 2], "process_runs_s": [b["process_s"] for b in done]}
    code = _BASELINE.format(paths=[str(HERE), str(REPO)], config=config, t_end=t_end)
    start = time.perf_counter()
    out = subprocess.run([sys.executable, "-c", code], cwd=REPO, env=_env(), check=True,
                         capture_output=True, text=True).stdout
    wall = time.perf_counter() - start
    d = json.loads(out.strip().splitlines()[-1])
    loop4 = d["loop_s"] * TASK_S / d["t_end_s"]
    return {"measured_t_end_s": d["t_end_s"], "loop_measured_s": d["loop_s"],
            "setup_s": d["setup_s"], "loop_4s_s": loop4,
            "process_s": wall - d["loop_s"] + loop4, "final_state": d["state"]}


def sweep_case_s(params) -> tuple[float, float]:
    """Wall time (s) of the first and of the second ``run_case`` in this process."""
    from zerodyn.studies.case import SweepSettings, run_case

    times = []
    for _ in range(2):
        start = time.perf_counter()
        rec = run_case(params, SweepSettings())
        times.append(time.perf_counter() - start)
        if rec["status"] != "ok":
            raise RuntimeError(f"the sweep case failed: {rec['error']}")
    return times[0], times[1]


def measure(config: str, *, runs: int, report_runs: int, report_points: int,
            baseline_t_end: float, baseline_runs: int, say) -> dict:
    from zerodyn.params import load_params

    name = None if config == "paper" else config
    cfg = ["--config", config]
    params = load_params(name)
    say(f"[{config}] warming the cache")
    _run([sys.executable, "-m", "zerodyn.cli", "simulate", *cfg, "--json"])
    _run([sys.executable, "-m", "zerodyn.cli", "poles", *cfg, "--json"])
    say(f"[{config}] the straightforward loop (t_end {baseline_t_end:g} s, "
        f"{baseline_runs} process{'es' if baseline_runs > 1 else ''})")
    base = baseline(name, baseline_t_end, baseline_runs)
    say(f"[{config}] zerodyn simulate / poles ({runs} runs each)")
    failures = []
    sim = process_s(["simulate", *cfg, "--json"], runs, failures)
    poles = process_s(["poles", *cfg, "--json"], runs, failures)
    say(f"[{config}] zerodyn report --points {report_points} (1 warm-up + {report_runs})")
    with tempfile.TemporaryDirectory() as out:
        argv = ["report", *cfg, "--points", str(report_points), "--out", out]
        _run([sys.executable, "-m", "zerodyn.cli", *argv], failures)
        report = process_s(argv, report_runs, failures)
    say(f"[{config}] in-process: tau*, the 4 s loop, one sweep case")
    tau = compiled_controller_step_us(params) * 1e-6
    tau_python = controller_step_us(params) * 1e-6
    from zerodyn.task import simulate_task

    loop, _ = zerodyn_loop_s(params)
    loop_python, _ = zerodyn_loop_s(params, method="DOP853")
    res = simulate_task(params)
    k = int(round(base["measured_t_end_s"] / params.sampling_period))
    base["max_state_difference"] = float(np.max(np.abs(
        np.asarray(base.pop("final_state")) - res.states[k])))
    case_first, case = sweep_case_s(params)
    per_sample = base["loop_4s_s"] / round(TASK_S / params.sampling_period)
    rows = {
        "simulate_process": (sim, base["process_s"]),
        "poles_process": (poles, base["loop_4s_s"]),
        "report_process": (report, base["loop_4s_s"]),
        "tau_step": (tau, per_sample),
        "closed_loop": (loop, base["loop_4s_s"]),
        "sweep_case": (case, base["loop_4s_s"]),
        "tau_step_python": (tau_python, per_sample),
        "closed_loop_python": (loop_python, base["loop_4s_s"]),
    }
    result = {"config": config, "n_links": params.n_links, "baseline": base,
              "report_points": report_points, "report_runs": report_runs,
              "closed_loop_completed": bool(res.completed),
              "sweep_case_first_s": case_first, "failed_commands": failures, "rows": {}}
    for key, (value, ref) in rows.items():
        target, kind = TARGETS[key]
        ratio = ref / value
        met = None if target is None else ratio >= target if kind == "ratio" \
            else value <= target
        result["rows"][key] = {"s": value, "baseline_s": ref, "ratio": ratio,
                               "target": target, "target_kind": kind, "target_met": met}
    return result


LABELS = {
    "simulate_process": ("zerodyn simulate, process", "baseline process"),
    "poles_process": ("zerodyn poles, process", "baseline 4 s loop"),
    "report_process": ("zerodyn report, process", "baseline 4 s loop"),
    "tau_step": ("tau* per step", "baseline per sample"),
    "closed_loop": ("4 s closed loop, in-process", "baseline 4 s loop"),
    "sweep_case": ("one sweep case, in-process", "baseline 4 s loop"),
    "tau_step_python": ("tau*, controller.step (Python)", "baseline per sample"),
    "closed_loop_python": ("4 s loop, Python + solve_ivp", "baseline 4 s loop"),
}


def _fmt_s(v: float) -> str:
    return f"{v * 1e6:8.1f} us" if v < 1e-3 else f"{v:8.3f} s "


def print_table(m: dict, results: list[dict]) -> None:
    print(f"machine: {m['usable_cores']} usable cores of {m['cpu_count']} ({m['processor']}), "
          f"load average {m['load_average'][0]:.2f} before, "
          f"{m['load_average_after'][0]:.2f} after; Python {m['python']}")
    print(f"  numpy {m['numpy']}")
    print(f"  scipy {m['scipy']}")
    print(f"  thread variables: {m['thread_env'] or 'none set'}")
    for r in results:
        b = r["baseline"]
        scaled = "" if b["measured_t_end_s"] >= TASK_S else \
            f" (measured over {b['measured_t_end_s']:g} s, scaled to 4 s)"
        print(f"\n{r['config']} ({r['n_links']} links): straightforward loop "
              f"{b['loop_4s_s']:.2f} s for the 4 s task{scaled}, its process "
              f"{b['process_s']:.2f} s (derivation + lambdify {b['setup_s']:.2f} s); its "
              f"state at {b['measured_t_end_s']:g} s differs from zerodyn's by "
              f"{b['max_state_difference']:.1e} at most")
        if "process_runs_s" in b:
            print("  (median of its processes: "
                  + ", ".join(f"{x:.2f}" for x in b["process_runs_s"]) + " s)")
        print(f"  {'what':30s} {'time':>11s}  {'ratio':>8s}  {'against':20s} target")
        for key, row in r["rows"].items():
            what, against = LABELS[key]
            if row["target"] is None:
                print(f"  {what:30s} {_fmt_s(row['s'])}  {row['ratio']:7.2f}x  "
                      f"{against:20s} (for reference)")
                continue
            if row["target_kind"] == "ratio":
                tgt = f">= {row['target']:g}x"
            else:
                tgt = f"<= {_fmt_s(row['target']).strip()}"
            note = "" if r["config"] == "paper" else " (paper's target)"
            print(f"  {what:30s} {_fmt_s(row['s'])}  {row['ratio']:7.2f}x  {against:20s} "
                  f"{tgt}: {'met' if row['target_met'] else 'missed'}{note}")
        print(f"  (report with --points {r['report_points']}, median of {r['report_runs']} after "
              f"a warm-up; first sweep case of the process "
              f"{r['sweep_case_first_s']:.2f} s; closed loop completed: "
              f"{r['closed_loop_completed']})")
        for what in r["failed_commands"]:
            print(f"  command failed (timed all the same): {what}")


def nlink_config(n: int, folder: Path) -> str:
    """``paper`` for n = 2, else a TOML file of the n-link arm of the module docstring."""
    if n == 2:
        return "paper"
    k = n - 2
    links = ([dict(l=0.6, m=3.0, EI=288.8, I=1.2e-2, Im=1e-4, N=75.0),
              dict(l=0.5, m=1.5, EI=120.0, I=1.0e-2, Im=1e-4, N=75.0)]
             + [dict(l=0.175, m=0.8 / k, EI=41.4, I=2.22e-3 / k, Im=1e-5, N=50.0)
                for _ in range(k)])
    text = '[arm]\nstiffness_model = "decoupled"\n'
    text += "".join("\n[[arm.links]]\n" + "".join(f"{a} = {b!r}\n" for a, b in L.items())
                    for L in links)
    held = ", ".join(f'"theta{i}"' for i in range(1, n - 1))
    joints = ", ".join(["-0.15"] * (n - 3) + ["0.6"])
    text += (f"\n[task]\nextra_outputs = [{held}]\nextra_changes = "
             f"[{', '.join(['0.0'] * (n - 2))}]\ninitial_joints = [{joints}]\n")
    path = folder / f"arm{n}.toml"
    path.write_text(text)
    return str(path)


def _child_usage(cmd: list[str], env: dict) -> dict:
    """Wall time, CPU time (the process and its compiler) and peak memory of ``cmd``.

    The process is reaped with :func:`os.wait4`, whose resource usage is that of this
    one child and the children it waited for (the compiler), so the peak memory is
    this command's own, not the largest of every command run before it.
    """
    import tempfile

    with tempfile.TemporaryFile("w+") as err:
        start = time.perf_counter()
        p = subprocess.Popen(cmd, cwd=REPO, env=env, stdout=subprocess.DEVNULL,
                             stderr=err)
        _, status, usage = os.wait4(p.pid, 0)
        wall = time.perf_counter() - start
        p.returncode = os.waitstatus_to_exitcode(status)
        err.seek(0)
        last = (err.read().strip().splitlines() or [""])[-1]
    return {"s": wall, "cpu_s": usage.ru_utime + usage.ru_stime,
            "peak_bytes": usage.ru_maxrss * 1024.0, "exit": p.returncode,
            "message": last if p.returncode else ""}


def measure_links(ns, *, runs: int, say) -> dict:
    """Cold build, warm simulate and warm poles per number of links (module docstring)."""
    rows = {}
    with tempfile.TemporaryDirectory() as folder:
        folder = Path(folder)
        for n in ns:
            cfg = nlink_config(n, folder)
            cache = folder / f"cache{n}"
            env = {**_env(), "ZERODYN_CACHE_DIR": str(cache)}
            say(f"[{n} links] cold build")
            build = _child_usage([sys.executable, "-m", "zerodyn.cli", "model", "--config",
                                  cfg], env)
            row = {"n_links": n, "build": build, "load_average": os.getloadavg()[0]}
            for command in ("simulate", "poles"):
                say(f"[{n} links] warm {command} ({runs} runs)")
                done = [_child_usage([sys.executable, "-m", "zerodyn.cli", command,
                                      "--config", cfg, "--json"], env) for _ in range(runs)]
                row[command] = {"s": statistics.median(d["s"] for d in done),
                                "exit": done[-1]["exit"], "message": done[-1]["message"]}
            rows[n] = row
    if 2 in rows:
        ref = rows[2]
        for row in rows.values():
            row["ratio_to_2_links"] = {
                "build_s": row["build"]["s"] / ref["build"]["s"],
                "build_cpu_s": row["build"]["cpu_s"] / ref["build"]["cpu_s"],
                "simulate_s": row["simulate"]["s"] / ref["simulate"]["s"],
                "poles_s": row["poles"]["s"] / ref["poles"]["s"]}
    return rows


def print_links(rows: dict) -> None:
    print("\narms of n links (cold build: empty cache, whole process `zerodyn model`; warm: "
          "median process; ratios to the paper's 2-link arm in this run)")
    print(f"  {'n':>3s} {'build s':>8s} {'CPU s':>7s} {'peak MB':>8s} {'ratio':>6s} "
          f"{'CPU ratio':>9s} {'simulate s':>10s} {'ratio':>6s} {'poles s':>8s} {'ratio':>6s}  "
          "load")
    for n, r in rows.items():
        q = r.get("ratio_to_2_links", {})
        print(f"  {n:3d} {r['build']['s']:8.2f} {r['build']['cpu_s']:7.2f} "
              f"{r['build']['peak_bytes'] / 1e6:8.0f} {q.get('build_s', float('nan')):6.2f} "
              f"{q.get('build_cpu_s', float('nan')):9.2f} {r['simulate']['s']:10.3f} "
              f"{q.get('simulate_s', float('nan')):6.2f} {r['poles']['s']:8.3f} "
              f"{q.get('poles_s', float('nan')):6.2f}  {r['load_average']:.2f}")
        for what in ("build", "simulate", "poles"):
            if r[what]["exit"]:
                print(f"      {what}: exit {r[what]['exit']}: {r[what]['message'][:150]}")


def plot_links(rows: dict, path: str) -> None:
    """Cost against n: cold build (wall and CPU) and the warm commands, log scale."""
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    ns = sorted(rows)
    fig, ax = plt.subplots(figsize=(6, 4))
    ax.plot(ns, [rows[n]["build"]["s"] for n in ns], "o-", label="cold build, wall")
    ax.plot(ns, [rows[n]["build"]["cpu_s"] for n in ns], "s--", label="cold build, CPU")
    ax.plot(ns, [rows[n]["simulate"]["s"] for n in ns], "^-", label="warm simulate")
    ax.plot(ns, [rows[n]["poles"]["s"] for n in ns], "v-", label="warm poles")
    from zerodyn.symbolic.kernels import build_cost

    ax.plot(ns, [build_cost(n)[0] for n in ns], ":", color="gray",
            label="build estimate (cost model)")
    ax.set_yscale("log")
    ax.set_xlabel("links n")
    ax.set_ylabel("s")
    ax.set_xticks(ns)
    ax.grid(True, which="both", alpha=0.3)
    ax.legend(fontsize=8)
    ax.set_title("zerodyn: cost against the number of links")
    fig.tight_layout()
    fig.savefig(path, dpi=110)


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--config", action="append", metavar="NAME|FILE",
                    help="arm to measure, repeatable (default: paper and three-link)")
    ap.add_argument("--runs", type=int, default=3,
                    help="runs of each whole-process simulate and poles (median)")
    ap.add_argument("--baseline-runs", type=int, default=3,
                    help="processes of the straightforward loop (the median process is "
                         "the baseline)")
    ap.add_argument("--report-runs", type=int, default=3,
                    help="runs of the whole-process report after its warm-up (median)")
    ap.add_argument("--report-points", type=int, default=201,
                    help="--points of zerodyn report (default 201, the command's own)")
    ap.add_argument("--baseline-t-end", type=float, default=TASK_S,
                    help="simulated time of the straightforward loop (s; default the "
                         "whole 4 s task)")
    ap.add_argument("--links", default="2,4,6,8,10",
                    help="numbers of links of the n-link rows, comma-separated ('' skips)")
    ap.add_argument("--skip-configs", action="store_true",
                    help="only the n-link rows")
    ap.add_argument("--plot", metavar="FILE.png", help="draw the n-link rows against n")
    ap.add_argument("--json", action="store_true")
    ap.add_argument("--check", action="store_true",
                    help="exit status 1 when a target of the paper's arm is missed")
    args = ap.parse_args()
    if (min(args.runs, args.report_runs, args.baseline_runs) < 1 or args.report_points < 2
            or not 0 < args.baseline_t_end <= TASK_S):
        ap.error("--runs, --report-runs and --baseline-runs >= 1, --report-points >= 2 "
                 "and 0 < --baseline-t-end <= 4")

    def say(msg):
        print(msg, file=sys.stderr, flush=True)

    m = machine()
    results = [] if args.skip_configs else [
        measure(c, runs=args.runs, report_runs=args.report_runs,
                baseline_runs=args.baseline_runs, report_points=args.report_points,
                baseline_t_end=args.baseline_t_end, say=say)
        for c in (args.config or ["paper", "three-link"])]
    ns = [int(v) for v in args.links.split(",") if v.strip()]
    links = measure_links(ns, runs=args.runs, say=say) if ns else {}
    m["load_average_after"] = list(os.getloadavg())
    if args.json:
        print(json.dumps({"machine": m, "results": results, "links": links}, indent=1))
    else:
        print_table(m, results)
        if links:
            print_links(links)
    if args.plot and links:
        plot_links(links, args.plot)
    missed = [k for r in results if r["config"] == "paper"
              for k, row in r["rows"].items() if row["target_met"] is False]
    return 1 if args.check and missed else 0


if __name__ == "__main__":
    raise SystemExit(main())
