"""Speed of the zero-dynamics analysis: 200 frozen-time pole evaluations along the task
plus the transition-matrix measure (target: under 2 s warm).

Baseline in the same run: the straightforward route — integrate the nonlinear zero
dynamics ż = g(t, z) with ``solve_ivp`` (DOP853) for z*(t) instead of zerodyn's
two-pass affine scheme, then the same frozen poles. It is slow, so it runs over the
first ``--baseline-fraction`` of the task and is scaled.

Run: ``python benchmarks/bench_zero_dynamics.py [--json]``.
"""

from __future__ import annotations

import argparse
import json
import time

import numpy as np


def setup():
    from zerodyn.analysis.zero_dynamics import ZeroDynamicsModel
    from zerodyn.control.flexible import FlexibleHybridController
    from zerodyn.model import ArmModel
    from zerodyn.trajectories import paper_force_trajectory, paper_position_trajectory

    arm = ArmModel()
    ctl = FlexibleHybridController(arm, paper_position_trajectory(), paper_force_trajectory())
    return ZeroDynamicsModel(ctl)


def zerodyn_route(zdm, n=200):
    from zerodyn.analysis.ltv import transition_growth
    from zerodyn.analysis.poles import frozen_poles

    start = time.perf_counter()
    lin = zdm.along_task(np.linspace(0, 4, n), blocks=("Z2",))
    fp = frozen_poles(lin)
    g = transition_growth(lin.times, lin.Z2)
    return time.perf_counter() - start, fp, g


def baseline_route(zdm, n=200, fraction=0.1):
    from scipy.integrate import solve_ivp

    from zerodyn.analysis.poles import frozen_poles
    from zerodyn.analysis.zero_dynamics import LinearizedZeroDynamics

    t_end = 4.0 * fraction
    times = np.linspace(0, t_end, max(2, int(n * fraction)))
    start = time.perf_counter()
    sol = solve_ivp(lambda t, z: zdm.rhs_on_reference(t, z), (0, t_end), np.zeros(4),
                    method="DOP853", rtol=1e-8, atol=1e-12, t_eval=times)
    rows = [zdm.linearize(t, z, blocks=("Z2",)) for t, z in zip(times, sol.y.T)]
    Z2 = np.array([r[1] for r in rows])
    nan = np.full((len(times), 4, 8), np.nan)
    lin = LinearizedZeroDynamics(times, nan, Z2, nan[:, :, :2], nan[:, :, 0], sol.y.T,
                                 np.array([r[4] for r in rows]), np.array([r[5] for r in rows]),
                                 np.array([r[6] for r in rows]))
    frozen_poles(lin)
    return (time.perf_counter() - start) / fraction, sol.y.T


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--json", action="store_true")
    ap.add_argument("--baseline-fraction", type=float, default=0.1)
    args = ap.parse_args()
    zdm = setup()
    zerodyn_route(zdm, 20)                       # warm-up (imports)
    ours, fp, g = zerodyn_route(zdm)
    base, _ = baseline_route(zdm, fraction=args.baseline_fraction)
    out = {"points": 200, "wall_s": ours, "target_s": 2.0, "target_met": ours < 2.0,
           "baseline_scaled_s": base, "speedup_vs_baseline": base / ours,
           "max_real_part": fp.max_real_part, "ftle_per_s": g.ftle}
    if args.json:
        print(json.dumps(out, indent=1))
    else:
        print(f"200 frozen poles + transition matrix : {ours:6.2f} s (target < 2 s: "
              f"{'met' if out['target_met'] else 'missed'})")
        print(f"baseline (nonlinear z* by solve_ivp) : {base:6.2f} s (scaled from "
              f"{args.baseline_fraction:g} of the task)")
        print(f"speed-up                             : {base / ours:6.1f} x")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
