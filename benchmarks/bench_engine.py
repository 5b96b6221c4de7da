"""Speed of the zero-dynamics engine on the cart-pole.

Targets (issue 10): relative degree + zero dynamics of the cart-pole, derived and
compiled cold, under 2 s; the zero dynamics along a 200-point trajectory, warm, under
0.2 s.

* cold: a fresh subprocess with a new temporary ``ZERODYN_CACHE_DIR`` builds the
  system, asks its relative degree at upright and its zero dynamics (derivation, C
  code, compile, cache self-check), timed inside the subprocess after the imports.
  Baseline in the same run: the same with the cache filled (load only), so that the
  ratio cold/warm shows what the derivation and compiler cost.
* warm along: ``zero_dynamics_along`` on 200 points of x_d = 0.05 sin 2t over 2 s
  (tracking dynamics integrated, Z blocks, frozen poles, transition matrix), median
  of ``--runs``. Baseline: the same steps written by hand for this system (closed-form
  tracking dynamics l θ̈ = g sin θ − ẍ_d cos θ with the same integrator settings, the
  closed-form Z2 and the same transition-matrix routine); the ratio engine/hand says
  what the generality costs.

* arm chain: the paper's arm through its controller's output chain
  (``ZeroDynamicsModel.output_chain``) along 31 points of the task, about the z*(t)
  of ``ZeroDynamicsModel.along_task`` (Z1 … Z4, Zw, frozen poles, transition matrix),
  median of ``--runs``. Baseline: ``ZeroDynamicsModel.linearize`` (eq 34: the exact
  derivative of the normal-form inverse and single differences of the equation of
  motion) at the same 31 points; both agree to 1e-10, and the ratio says what the
  general route (Newton inside twice-extrapolated differences) costs.

Run: ``python benchmarks/bench_engine.py [--json] [--runs N]``. OpenBLAS threads
compete on a loaded machine (a 2×2 ``scipy.linalg.expm`` then takes ~0.4 ms instead of
~10 µs); ``OPENBLAS_NUM_THREADS=1`` gives stable numbers.
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

CART = {"M": 1.5, "m": 0.2, "l": 0.6, "g": 9.81}

COLD = r"""
import time, sys
import numpy as np, sympy as sp
from zerodyn import MechanicalSystem
start = time.perf_counter()
x, th, xd, thd = sp.symbols("x theta x_dot theta_dot")
M, m, l, g = sp.symbols("M m l g", positive=True)
mass = sp.Matrix([[M + m, m * l * sp.cos(th)], [m * l * sp.cos(th), m * l ** 2]])
c = sp.Matrix([-m * l * thd ** 2 * sp.sin(th), -m * g * l * sp.sin(th)])
sys_ = MechanicalSystem(mass, c, sp.Matrix([1, 0]), [x, th], [x], velocities=[xd, thd],
                        params=dict(M=1.5, m=0.2, l=0.6, g=9.81), name="bench_cart_pole")
rd = sys_.relative_degree(np.zeros(4))
zd = sys_.zero_dynamics()
poles = zd.poles()
print(time.perf_counter() - start)
"""


def cold_and_warm_build() -> tuple[float, float]:
    with tempfile.TemporaryDirectory() as cache:
        env = dict(os.environ, ZERODYN_CACHE_DIR=cache,
                   PYTHONPATH=os.pathsep.join(filter(None, [str(ROOT),
                                                            os.environ.get("PYTHONPATH")])))
        times = [float(subprocess.run([sys.executable, "-c", COLD], env=env, check=True,
                                      capture_output=True, text=True).stdout)
                 for _ in range(2)]
    return times[0], times[1]


def trajectory(t):
    return [[0.05 * np.sin(2 * t), 0.1 * np.cos(2 * t), -0.2 * np.sin(2 * t)]]


def engine_along(zd, times):
    from zerodyn import zero_dynamics_along

    start = time.perf_counter()
    res = zero_dynamics_along(zd, trajectory, times, eta0=[0.01, 0.0])
    return time.perf_counter() - start, res


def hand_along(times):
    from scipy.integrate import solve_ivp

    from zerodyn.analysis.ltv import transition_growth

    g, l = CART["g"], CART["l"]
    start = time.perf_counter()

    def rhs(t, z):
        xdd = trajectory(t)[0][2]
        return [z[1], (g * np.sin(z[0]) - xdd * np.cos(z[0])) / l]

    sol = solve_ivp(rhs, (times[0], times[-1]), [0.01, 0.0], t_eval=times, method="DOP853",
                    rtol=1e-9, atol=1e-12)
    th = sol.y[0]
    xdd = np.array([trajectory(t)[0][2] for t in times])
    Z2 = np.zeros((times.size, 2, 2))
    Z2[:, 0, 1] = 1.0
    Z2[:, 1, 0] = (g * np.cos(th) + xdd * np.sin(th)) / l
    np.linalg.eigvals(Z2)
    growth = transition_growth(times, Z2)
    return time.perf_counter() - start, growth


def arm_chain_along(runs: int) -> tuple[float, float]:
    """(engine, eq 34) median seconds for 31 points of the arm's task."""
    from zerodyn import zero_dynamics_along
    from zerodyn.analysis.zero_dynamics import ZeroDynamicsModel
    from zerodyn.control.flexible import FlexibleHybridController
    from zerodyn.model import ArmModel
    from zerodyn.params import Params
    from zerodyn.trajectories import paper_force_trajectory, paper_position_trajectory

    ctl = FlexibleHybridController(ArmModel(Params()), paper_position_trajectory(),
                                   paper_force_trajectory())
    zm = ZeroDynamicsModel(ctl)
    times = np.linspace(0.0, 3.0, 31)
    zs = zm.along_task(times).z
    chain = zm.output_chain()

    def engine():
        start = time.perf_counter()
        zero_dynamics_along(chain, lambda t: zm.reference(t).per_output(), times,
                            eta_reference=zs, exogenous=lambda t: zm.reference(t).exogenous)
        return time.perf_counter() - start

    def eq34():
        start = time.perf_counter()
        guess = None
        for t, z in zip(times, zs):
            guess = zm.linearize(t, z, guess=guess).state
        return time.perf_counter() - start

    return (float(np.median([engine() for _ in range(runs)])),
            float(np.median([eq34() for _ in range(runs)])))


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--json", action="store_true")
    ap.add_argument("--runs", type=int, default=5)
    args = ap.parse_args()
    cold, warm_build = cold_and_warm_build()

    sys.path.insert(0, str(ROOT / "tests"))
    from test_systems import cart_pole

    zd = cart_pole().zero_dynamics()
    times = np.linspace(0.0, 2.0, 200)
    engine_along(zd, times)                                  # warm-up (imports)
    ours = [engine_along(zd, times) for _ in range(args.runs)]
    hand = [hand_along(times) for _ in range(args.runs)]
    t_ours = float(np.median([r[0] for r in ours]))
    t_hand = float(np.median([r[0] for r in hand]))
    agree = float(np.max(np.abs(ours[0][1].growth.log_norms - hand[0][1].log_norms)))
    t_chain, t_eq34 = arm_chain_along(args.runs)
    out = {"cold_build_s": cold, "cold_target_s": 2.0, "cold_target_met": cold < 2.0,
           "warm_build_s": warm_build, "cold_over_warm_build": cold / warm_build,
           "along_200_s": t_ours, "along_target_s": 0.2, "along_target_met": t_ours < 0.2,
           "hand_written_s": t_hand, "engine_over_hand": t_ours / t_hand,
           "max_log_norm_difference": agree, "arm_chain_31_s": t_chain,
           "arm_eq34_31_s": t_eq34, "arm_chain_over_eq34": t_chain / t_eq34}
    if args.json:
        print(json.dumps(out, indent=1))
    else:
        print(f"cart-pole relative degree + zero dynamics, cold : {cold:6.3f} s "
              f"(target < 2 s: {'met' if out['cold_target_met'] else 'missed'}); "
              f"cache filled {warm_build:.3f} s, ratio {cold / warm_build:.1f}")
        print(f"zero dynamics along 200 points, warm          : {t_ours:6.3f} s "
              f"(target < 0.2 s: {'met' if out['along_target_met'] else 'missed'}); "
              f"hand-written {t_hand:.3f} s, ratio {t_ours / t_hand:.2f}")
        print(f"transition growth, engine vs hand-written      : max |Δ ln‖Φ‖| = {agree:.2e}")
        print(f"arm through its output chain, 31 points      : {t_chain:6.3f} s; eq (34) "
              f"linearize {t_eq34:.3f} s, ratio {t_chain / t_eq34:.2f}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
