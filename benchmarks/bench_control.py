"""Speed of the paper's controller and of the whole 4 s closed-loop simulation.

Measured in one run, as ratios:

* τ*: µs per controller step inside the compiled loop (many steps in one call of the
  generated C; target ≤ 5 µs, issue 12) and, for reference, per
  ``FlexibleHybridController.step`` called from Python;
* the 4 s closed loop (``zerodyn.task.simulate_task``, warm cache: the compiled loop,
  target ≤ 0.1 s; and the Python loop with ``solve_ivp`` for reference) against a
  straightforward implementation of the same loop: the plant's M, h, J from
  ``sympy.lambdify`` (numpy backend, with CSE), the same contact law and measurement
  (exact force rate) and ``scipy.integrate.solve_ivp`` (DOP853, the library's method and
  tolerances) restarted every sample, with the same controller.
  ``benchmarks/bench_speed.py`` uses the same baseline.

Run: ``python benchmarks/bench_control.py [--json] [--baseline-t-end S] [--config NAME]``.
The baseline is slow; by default it runs 1 s of the task and its time is scaled to 4 s
(stated in the output). ``--config three-link`` measures the 3-link arm (targets are
the paper's arm's).
"""

from __future__ import annotations

import argparse
import json
import sys
import time
import timeit
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))   # run from anywhere


def _controller_at_a_task_state(params):
    """The flexible controller of the task and a measurement at t = 1 s in contact."""
    from zerodyn.task import Task

    task = Task.from_params(params)
    plant, ctl = task.plant(), task.controller("flexible")
    X = plant.initial_state()
    k, N = task.arm.n_links, task.arm.nq
    X[k:N] = np.resize([1e-3, 5e-3, 2e-3, 1e-4], N - k)   # the paper's arm: as always
    X[N:] = 0.05
    y = plant.measure(1.0, X, np.zeros(k))
    return plant, ctl, y


def controller_step_us(params, repeats: int = 5, number: int = 2000) -> float:
    """µs per ``FlexibleHybridController.step`` called from Python (the Python loop's
    controller: numpy on top of the generated ``hybrid_full`` kernel)."""
    _, ctl, y = _controller_at_a_task_state(params)
    xc = ctl.initial_state(y)
    times = timeit.repeat(lambda: ctl.step(1.0, xc, y), repeat=repeats, number=number)
    return min(times) / number * 1e6


def compiled_controller_step_us(params, repeats: int = 5, number: int = 20000) -> float:
    """µs per controller step inside the compiled loop: ``number`` steps in one call
    of the generated C (``loop_controller``), so the Python call is spread over them."""
    from zerodyn.simulation import CompiledLoop

    plant, ctl, y = _controller_at_a_task_state(params)
    loop = CompiledLoop(plant, ctl, period=params.sampling_period)
    xc = ctl.initial_state(y)
    want, _ = ctl.step(1.0, xc, y)
    got, _, _ = loop.controller_step(1.0, xc, y)
    if not np.allclose(got, want, rtol=1e-10, atol=0):
        raise RuntimeError(f"the compiled controller gives {got}, the Python one {want}")
    times = timeit.repeat(lambda: loop.controller_step(1.0, xc, y, repeat=number),
                          repeat=repeats, number=1)
    return min(times) / number * 1e6


def zerodyn_loop_s(params, method: str = "auto") -> tuple[float, dict]:
    """Wall time (s) of the 4 s task in this process (the second of two runs, so the
    compiled library is loaded) and its summary."""
    from zerodyn.task import simulate_task

    simulate_task(params, t_end=0.02, method=method)
    start = time.perf_counter()
    res = simulate_task(params, method=method)
    return time.perf_counter() - start, res.summary()


def baseline_loop_s(params, t_end: float, *, cse: bool = True,
                    method: str = "DOP853") -> tuple[float, float, np.ndarray]:
    """The same loop with lambdified M, h, J and ``solve_ivp`` restarted every sample.

    Parameters
    ----------
    params : Params
        The arm.
    t_end : float
        Simulated time (s) of the loop; the derivation and ``lambdify`` are not timed.
    cse : bool
        ``lambdify(..., cse=True)``: common subexpressions computed once per call.
    method : str
        ``solve_ivp`` method; rtol 1e-8 and atol 1e-10 as in
        :func:`zerodyn.simulation.simulate`.

    Returns
    -------
    (float, float, ndarray)
        Wall time (s) of the loop, ``t_end``, and the state (6n,) at ``t_end`` (to
        check that the loop is the same as :func:`zerodyn.task.simulate_task`).
    """
    import sympy as sp
    from scipy.integrate import solve_ivp

    from zerodyn.control.flexible import FlexibleHybridController
    from zerodyn.model import ArmModel
    from zerodyn.symbolic.model import derive
    from zerodyn.trajectories import paper_force_trajectory, paper_position_trajectory

    arm = ArmModel(params)
    if params.damping_ratio:
        raise ValueError("the straightforward loop models the undamped arm only")
    m = derive(arm.n_links)
    args = list(m.q) + list(m.qd) + list(m.params)
    Jdot_qd = (m.J * m.qd).jacobian(m.q) * m.qd
    fM = sp.lambdify(args, m.M, "numpy", cse=cse)
    fh = sp.lambdify(args, m.h, "numpy", cse=cse)
    fJ = sp.lambdify(args, m.J, "numpy", cse=cse)
    fr = sp.lambdify(args, m.tip, "numpy", cse=cse)
    fJd = sp.lambdify(args, Jdot_qd, "numpy", cse=cse)
    pv = list(arm.p)
    K = arm.K
    N, n = arm.nq, arm.n_links
    k, c, y0 = arm.params.env_stiffness, arm.params.env_damping, arm.params.surface_y

    def evaluate(X, tau):
        """qdd, and the contact with the line y = y0 (normal (0, -1)) under torque tau."""
        q, qd = X[:N], X[N:]
        a = list(q) + list(qd) + pv
        M = np.asarray(fM(*a), float)
        h = np.asarray(fh(*a), float).ravel()
        J = np.asarray(fJ(*a), float)
        r = np.asarray(fr(*a), float).ravel()
        v = J @ qd
        pen, rate = y0 - r[1], -v[1]
        fn = max(0.0, k * pen + c * rate) if pen > 0 else 0.0
        F = np.array([0.0, -fn])
        f = -h - K @ q - J.T @ F
        f[:n] += tau
        return np.linalg.solve(M, f), F, fn, r, v, J, a

    def rhs(t, X, tau):
        return np.concatenate([X[N:], evaluate(X, tau)[0]])

    def measure(X, tau):
        """[x, xd, r, v, F, Fdot] with the exact force rate under the held torque."""
        qdd, F, fn, r, v, J, a = evaluate(X, tau)
        Fdot = np.zeros(2)
        if fn > 0.0:
            acc = J @ qdd + np.asarray(fJd(*a), float).ravel()
            Fdot[1] = -(k * -v[1] + c * -acc[1])
        return np.concatenate([X, r, v, F, Fdot])

    ctl = FlexibleHybridController(arm, paper_position_trajectory(), paper_force_trajectory())
    X = np.concatenate([arm.x0, np.zeros(N)])
    T = arm.params.sampling_period
    tau = np.zeros(n)
    xc = None
    start = time.perf_counter()
    for kstep in range(int(round(t_end / T))):
        t = kstep * T
        y = measure(X, tau)
        if xc is None:
            xc = ctl.initial_state(y)
        tau, xc = ctl.step(t, xc, y)
        X = solve_ivp(rhs, (t, t + T), X, method=method, rtol=1e-8, atol=1e-10,
                      args=(tau,)).y[:, -1]
    return time.perf_counter() - start, t_end, X


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--json", action="store_true")
    ap.add_argument("--baseline-t-end", type=float, default=1.0)
    ap.add_argument("--config", metavar="NAME|FILE", default=None,
                    help="the arm to measure (default: the paper's)")
    args = ap.parse_args()
    from zerodyn.params import load_params

    params = load_params(args.config)
    step = compiled_controller_step_us(params)
    step_py = controller_step_us(params)
    ours, summary = zerodyn_loop_s(params)
    python_loop, _ = zerodyn_loop_s(params, method="DOP853")
    base, base_t, _ = baseline_loop_s(params, args.baseline_t_end)
    base4 = base * 4.0 / base_t
    out = {
        "config": args.config or "paper",
        "n_links": params.n_links,
        "controller_step_us": step,
        "controller_step_python_us": step_py,
        "controller_step_fraction_of_period": step * 1e-6 / params.sampling_period,
        "controller_target_us": 5.0,
        "controller_target_met": step <= 5.0,
        "closed_loop_4s_wall_s": ours,
        "closed_loop_python_4s_wall_s": python_loop,
        "closed_loop_target_s": 0.1,
        "closed_loop_target_met": ours <= 0.1,
        "closed_loop_completed": summary["completed"],
        "baseline_measured_s": base,
        "baseline_measured_t_end_s": base_t,
        "baseline_scaled_to_4s_s": base4,
        "speedup_vs_baseline": base4 / ours,
        "python_loop_speedup_vs_baseline": base4 / python_loop,
    }
    if args.json:
        print(json.dumps(out, indent=1))
    else:
        print(f"controller step (tau*), C   : {step:8.2f} us  "
              f"({100 * out['controller_step_fraction_of_period']:.3f} % of the sampling "
              f"period; target <= 5 us: {'met' if out['controller_target_met'] else 'missed'})")
        print(f"controller.step from Python : {step_py:8.2f} us")
        print(f"4 s closed loop, compiled   : {ours:8.3f} s   (target <= 0.1 s: "
              f"{'met' if out['closed_loop_target_met'] else 'missed'})")
        print(f"4 s closed loop, Python loop: {python_loop:8.3f} s   (solve_ivp DOP853)")
        print(f"baseline lambdify+solve_ivp : {base:8.2f} s for {base_t:g} s of the task "
              f"-> {base4:.2f} s for 4 s")
        print(f"speed-up                    : {base4 / ours:8.1f} x compiled, "
              f"{base4 / python_loop:.1f} x Python loop")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
