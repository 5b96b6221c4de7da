"""An anchor for the closed loop's speed: the same 4 s task written in CasADi.

What it measures
----------------
The paper's task as :func:`zerodyn.task.simulate_task` runs it — the real nonlinear arm
of eq (7) against the spring–damper environment behind the straight contact line, the
measurement with the exact force rate under the held torque (the default ``ideal``
estimator), the flexible hybrid controller's τ* of eqs (8)–(24) (4th-order position
servo, 2nd-order force servo, approximations 5 and 6) on the desired motions of
eqs (31)–(32), sampled every T with zero-order hold — written the way a CasADi user
would write it:

* M, h, J and the tip position are the project's sympy expressions
  (:func:`zerodyn.symbolic.model.derive`) turned into CasADi SX by
  ``sympy.lambdify`` with a CasADi namespace; J̇ẋ and every derivative the
  controller's model needs (J̃_P = ∂g/∂x, r⃛2, v1 = d²g/dt² at ẍ = 0, F̈ = 0) come
  from CasADi's algorithmic differentiation of g(x, F) = −J0 M0⁻¹ (J0ᵀF + Kx), M0 and
  J0 at zero deflection (through the linear solves; no symbolic inverse);
* one sample (measure, τ*, then ``--steps`` fixed RK4 steps of the held-torque plant
  over [tₖ, tₖ + T]) is one SX function; ``Function.mapaccum`` runs it over the
  ⌊t_end/T⌋ samples, and a last measurement at t_end closes the record, so the whole
  loop is one CasADi function (inputs: initial state, sample times, parameters);
* the linear solves with M (plant) and M0 (controller) are built twice
  (``--solver``): ``qr``, the plain ``casadi.solve`` (a symbolic QR), and ``ldl``,
  the symbolic LDLᵀ of the symmetric positive definite mass matrix
  (``casadi.ldl``/``casadi.ldl_solve``, which also skips M's structural zeros) — half
  the SX instructions per sample, and the same errors to about 1e-12;
* that function is written out as C by CasADi's code generator, compiled and loaded
  with ``casadi.external``, once per ``--cflags`` variant (default two: ``-O2``, the
  flags of zerodyn's own generated kernels, and ``-O3 -march=native``, what one would
  use for speed), so four variants by default. Generation and compilation are timed
  once and reported apart; the loop time is the call of the loaded function with its
  numeric inputs (initial state, sample times, parameters) plus the max of |e_P|,
  |e_F| over its record.

It checks that the CasADi loop gives the same max |e_P| and max |e_F| as
``simulate_task(params)`` to 4 significant digits (relative difference < 5e-5), then
times both in this process, alternately, ``--runs`` times each (warm: zerodyn's cache
is loaded and CasADi's library is compiled before the first timed run) and prints the
best and the median of each, in wall-clock and in CPU time (``time.process_time``,
steadier on a shared machine), and the ratios ``simulate_task / CasADi`` (issue 19's
target: at most 1.5). To state the compiled loop's share of ``simulate_task``, every
round also runs ``simulate_task`` once more with the calls of
``zerodyn.simulation.CompiledLoop.run`` (the generated C loop and its ctypes call)
timed; where that public class is absent (the loop's internals are being rewritten)
the share is reported as unavailable.

``--breakdown`` also compiles and times the CasADi loop with 0 RK4 steps per sample
(the measurement and τ* alone; CasADi's ``if_else`` evaluates both branches, so the
cost does not depend on the state) to split its time into controller and integrator.
``--convergence`` also runs the CasADi loop with 1, 2, 4, 8, 16 RK4 steps per sample
(in-process CasADi virtual machine, no compilation) to show how its errors converge
to zerodyn's adaptive DOP853 (rtol 1e-8) result.

How to run
----------
``python benchmarks/bench_casadi.py [--runs N] [--steps M] [--config NAME|FILE]
[--cflags FLAGS ...] [--solver qr|ldl ...] [--bake] [--no-cse] [--convergence]
[--breakdown] [--json]`` from the repository (or with it on ``PYTHONPATH``); about a
minute with the defaults (20 runs, four compiled variants of 2–8 s of compilation
each); give flags that start with a dash as ``--cflags=-O2``. ``--no-cse`` leaves
out the ``cse`` option of the SX functions (CasADi ≥ 3.6). ``--bake`` builds the
functions with the parameter values as constants instead of an input vector (CasADi
folds the zeros and ones; zerodyn's loop reads them at run time, so the default keeps
them an input).

What it needs
-------------
``casadi >= 3.6`` (the ``bench`` extra: ``pip install -e .[bench]``), sympy, a C
compiler (``cc``, or ``CC``), and zerodyn's model cache (built on first use). Only
the paper's kind of task is written here: straight contact line, no extra outputs
(n = 2), undamped controller model (``damping_in = 'plant'``), ``ideal`` force rate;
the controller's condition check and the divergence guards of ``simulate_task`` are
left out (they do not fire on the paper's task).
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import shutil
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))   # run from anywhere
sys.path.insert(0, str(Path(__file__).resolve().parent))       # bench_control

#: Relative agreement of the max errors required ("4 significant digits").
AGREE_RTOL = 5e-5
#: Target of issue 19: simulate_task in-process within this factor of the CasADi loop.
TARGET_RATIO = 1.5
#: Compiled variants timed by default: zerodyn's own flags, and the usual flags for speed.
DEFAULT_CFLAGS = ("-O2", "-O3 -march=native")
#: How the CasADi expressions solve with M and M0 (see :func:`build_loop`).
SOLVERS = ("qr", "ldl")


# --------------------------------------------------------------------- the model
def casadi_model(n_links: int = 2):
    """M, h, J, tip of the project's sympy model as a CasADi function.

    Returns
    -------
    (casadi.Function, sympy model, float)
        ``dyn(q, qd, p) -> (M, h, J, tip, K)`` in SX, the sympy model, and the time (s)
        the derivation and conversion took.
    """
    import casadi as ca
    import sympy as sp

    from zerodyn.symbolic.model import derive

    start = time.perf_counter()
    m = derive(n_links)
    N = 3 * n_links
    args = (list(m.q), list(m.qd), list(m.params))
    exprs = list(m.M) + list(m.h) + list(m.J) + list(m.tip) + list(m.K)
    f = sp.lambdify(args, exprs, modules=[{"sin": ca.sin, "cos": ca.cos}], cse=True)
    q, qd = ca.SX.sym("q", N), ca.SX.sym("qd", N)
    p = ca.SX.sym("p", len(m.params))
    out = [ca.SX(v) for v in f(ca.vertsplit(q), ca.vertsplit(qd), ca.vertsplit(p))]
    i = 0

    def take(rows, cols):
        nonlocal i
        block = ca.vertcat(*out[i:i + rows * cols])
        i += rows * cols
        return ca.reshape(block, cols, rows).T        # sympy's order is row-major

    M, h, J, tip, K = take(N, N), take(N, 1), take(2, N), take(2, 1), take(N, N)
    dyn = ca.Function("dyn", [q, qd, p], [M, h, J, tip, K],
                      ["q", "qd", "p"], ["M", "h", "J", "tip", "K"])
    return dyn, m, time.perf_counter() - start


def _polynomial(tr, t, nder: int):
    """[y, y', …, y⁽ⁿᵈᵉʳ⁾] of a PolynomialTrajectory at the SX time ``t`` (held
    outside its window: the end value, zero derivatives), from its public fields."""
    import casadi as ca

    if tr.argument == "normalised":
        offset, scale = tr.t_start, tr.t_end - tr.t_start
    else:
        offset, scale = 0.0, 1.0

    def horner(c, u):
        acc = ca.SX(0.0)
        for ck in reversed(list(c)):
            acc = acc * u + ck
        return acc

    coeffs = [np.asarray(tr.coeffs, float)]
    for _ in range(nder):
        c = coeffs[-1]
        coeffs.append(c[1:] * np.arange(1, len(c)) if len(c) > 1 else np.zeros(1))
    u = (t - offset) / scale
    inside = [horner(c, u) / scale ** k for k, c in enumerate(coeffs)]
    if not tr.hold:
        return inside
    tc = ca.fmin(ca.fmax(t, tr.t_start), tr.t_end)
    held = [horner(coeffs[0], (tc - offset) / scale)] + [ca.SX(0.0)] * nder
    within = ca.logic_and(t >= tr.t_start, t <= tr.t_end)
    return [ca.if_else(within, a, b) for a, b in zip(inside, held)]


def build_loop(params, *, steps: int = 2, bake: bool = False, cse: bool = True,
               solver: str = "qr", t_end: float | None = None):
    """The whole sampled loop of the paper's task as one CasADi function.

    Parameters
    ----------
    params : Params
        The arm (2 links, straight contact line).
    steps : int
        Fixed RK4 steps per sample.
    bake : bool
        Parameter values as constants of the expressions instead of an input.
    cse : bool
        CasADi's common-subexpression elimination on the SX functions.
    solver : {'qr', 'ldl'}
        How M and M0 are solved: ``casadi.solve`` (symbolic QR) or the symbolic
        LDLᵀ of the symmetric positive definite mass matrix (``casadi.ldl``,
        ``casadi.ldl_solve``).
    t_end : float, optional
        Duration (default ``params.t_end``).

    Returns
    -------
    dict
        ``loop`` (casadi.Function ``(S0, times, p) -> (errors 2×(K+1), X_end)``),
        ``args`` (its numeric inputs), ``sample`` (the one-sample SX function),
        ``times`` (K + 1 sample times), ``build_s`` (derivation, conversion and
        graph construction), ``instructions`` (of one sample).
    """
    import casadi as ca

    from zerodyn.task import Task

    start = time.perf_counter()
    task = Task.from_params(params)
    arm, con = task.arm, task.constraint
    if arm.n_links != 2 or not con.is_line or task.extra:
        raise ValueError("this benchmark writes the paper's kind of task only "
                         "(2 links, straight contact line, no extra outputs)")
    dyn, _, _ = casadi_model(arm.n_links)
    N, n = arm.nq, arm.n_links
    T = params.sampling_period
    t_end = params.t_end if t_end is None else t_end
    n_samples = int(np.floor(t_end / T * (1 + 1e-12)))
    zero = np.zeros(2)
    E = con.E(zero)                          # rows: along the line, normal into it
    s_off, p_off = con.s(zero), con.p(zero)
    E_inv_T = np.linalg.inv(E).T
    normal = E[1]
    k_env, c_env = params.env_stiffness, params.env_damping
    Cd = np.asarray(arm.damping_matrix, float)   # the plant's structural damping
    D = np.zeros((N, n))
    D[:n, :n] = np.eye(n)
    gains = (params.K_Pt, params.K_Pa, params.K_Pv, params.K_Pp, params.K_Fv,
             params.K_Fp)

    if solver not in ("qr", "ldl"):
        raise ValueError(f"solver = {solver!r} is not one of qr, ldl")

    def solve_spd(A, b):
        if solver == "qr":
            return ca.solve(A, b)
        Dl, LT, perm = ca.ldl(A)
        return ca.ldl_solve(b, Dl, LT, perm)

    p_sym = ca.SX.sym("p", len(arm.p))
    p_use = ca.SX(ca.DM(arm.p)) if bake else p_sym

    def plant(X, u):
        """(Ẋ, tip, tip velocity, F, f_n, q̈, J) under the held torque u."""
        q, qd = X[:N], X[N:]
        M, h, J, tip, K = dyn(q, qd, p_use)
        v = J @ qd
        pen = ca.dot(normal, tip) + p_off
        rate = ca.dot(normal, v)
        fn = ca.if_else(pen > 0, ca.fmax(0, k_env * pen + c_env * rate), 0)
        F = fn * normal
        rhs = D @ u - h - K @ q - J.T @ F
        if np.any(Cd):
            rhs = rhs - Cd @ qd
        qdd = solve_spd(M, rhs)
        return ca.vertcat(qd, qdd), tip, v, F, fn, rate, qdd, J

    def measure(X, u):
        """[tip, tip velocity, F, Ḟ] (the exact force rate under the held torque)."""
        q, qd = X[:N], X[N:]
        _, tip, v, F, fn, rate, qdd, J = plant(X, u)
        Jdot_qd = ca.jtimes(J @ qd, q, qd)
        acc = ca.dot(normal, J @ qdd + Jdot_qd)
        Fdot = ca.if_else(fn > 0, (k_env * rate + c_env * acc) * normal, ca.DM.zeros(2))
        return tip, v, F, Fdot

    def controller_function():
        """τ*(X, t, tip, v, F, Ḟ) of eq (17) on a line (eqs 18–19 without E
        derivatives), with the errors e_P, e_F of the sample."""
        X, t = ca.SX.sym("X", 2 * N), ca.SX.sym("t")
        tip, v = ca.SX.sym("tip", 2), ca.SX.sym("v", 2)
        F, Fdot = ca.SX.sym("F", 2), ca.SX.sym("Fdot", 2)
        x, xd = X[:N], X[N:]
        x0 = ca.vertcat(x[:n], ca.SX.zeros(N - n))           # approximation 5
        M0, _, J0, _, K = dyn(x0, ca.SX.zeros(N), p_sym)
        w = solve_spd(M0, J0.T @ F + K @ x)
        g = -J0 @ w                                        # eq (11)
        z, zd = ca.vertcat(x, F), ca.vertcat(xd, Fdot)
        J_t = ca.jacobian(g, x)                            # J̃_P
        J_F = ca.jacobian(g, F)
        r3 = ca.jtimes(g, z, zd)                           # eq (12)
        v1 = ca.jtimes(r3, z, zd)                          # eq (14) at ẍ = 0, F̈ = 0
        dec = J_t @ solve_spd(M0, ca.SX(ca.DM(D)))
        yd = _polynomial(task.position, t, 4)
        fd = _polynomial(task.force, t, 2)
        e = E[0]
        yv = [ca.dot(e, tip) + s_off, ca.dot(e, v), ca.dot(e, g), ca.dot(e, r3)]
        K_Pt, K_Pa, K_Pv, K_Pp, K_Fv, K_Fp = gains
        u_P = (yd[4] + K_Pt * (yd[3] - yv[3]) + K_Pa * (yd[2] - yv[2])
               + K_Pv * (yd[1] - yv[1]) + K_Pp * (yd[0] - yv[0]))
        f = ca.dot(E_inv_T[1], F)
        fdot = ca.dot(E_inv_T[1], Fdot)
        u_F = fd[2] + K_Fv * (fd[1] - fdot) + K_Fp * (fd[0] - f)
        r4d = ca.solve(ca.DM(E), ca.vertcat(u_P, 0))       # eq (18)
        Fdd_d = E[1] * u_F                                  # eq (19)
        rhs = r4d - J_F @ Fdd_d + J_t @ w - v1
        tau = ca.solve(dec, rhs)                            # eq (17)
        e_P = yd[0] - (ca.dot(e, tip) + s_off)
        e_F = fd[0] - f
        return ca.Function("tau", [X, t, tip, v, F, Fdot, p_sym],
                           [tau, ca.vertcat(e_P, e_F)])

    S = ca.SX.sym("S", 2 * N + n)          # [X, held torque]
    t = ca.SX.sym("t")
    X, u_held = S[:2 * N], S[2 * N:]
    tip, v, F, Fdot = measure(X, u_held)
    tau, err = controller_function()(X, t, tip, v, F, Fdot, p_use)
    h = T / max(steps, 1)          # steps = 0: no integration (for cost studies)
    Xk = X
    for _ in range(steps):                 # RK4 under the held torque
        k1 = plant(Xk, tau)[0]
        k2 = plant(Xk + h / 2 * k1, tau)[0]
        k3 = plant(Xk + h / 2 * k2, tau)[0]
        k4 = plant(Xk + h * k3, tau)[0]
        Xk = Xk + h / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
    ins = [S, t] + ([] if bake else [p_sym])
    opts = {"cse": cse}
    sample = ca.Function("sample", ins, [ca.vertcat(Xk, tau), err], opts)
    last = ca.Function("last", ins, [err], opts)

    loop_n = sample.mapaccum("samples", n_samples)
    S0 = ca.MX.sym("S0", 2 * N + n)
    times = ca.MX.sym("times", 1, n_samples + 1)
    pm = ca.MX.sym("p", len(arm.p))
    rest = [] if bake else [pm]
    states, errs = loop_n(S0, times[:, :n_samples], *rest)
    S_end = states[:, -1]
    e_last = last(S_end, times[:, n_samples], *rest)
    loop = ca.Function("zd_loop", [S0, times] + rest,
                       [ca.horzcat(errs, e_last), S_end[:2 * N]],
                       ["S0", "times"] + (["p"] if not bake else []), ["errors", "X_end"])
    S0v = np.concatenate([task.plant().initial_state(), np.zeros(n)])
    tv = np.arange(n_samples + 1) * T
    args = [S0v, tv.reshape(1, -1)] + ([] if bake else [np.asarray(arm.p, float)])
    return dict(loop=loop, args=args, sample=sample, times=tv,
                build_s=time.perf_counter() - start, instructions=sample.n_instructions())


def compile_loop(loop, workdir: Path, cflags: str = "-O2"):
    """C code of ``loop`` (CasADi's generator), compiled and loaded.

    Returns
    -------
    (casadi.Function, float, float)
        The loaded function and the seconds of generation and of compilation.
    """
    import casadi as ca

    cc = os.environ.get("CC") or shutil.which("cc") or shutil.which("gcc")
    if not cc:
        raise RuntimeError("no C compiler found (set CC)")
    start = time.perf_counter()
    cg = ca.CodeGenerator("zd_loop.c", {"with_header": False})
    cg.add(loop)
    cg.generate(str(workdir) + os.sep)
    gen = time.perf_counter() - start
    start = time.perf_counter()
    so = workdir / "zd_loop.so"
    subprocess.run([cc, *cflags.split(), "-shared", "-fPIC", "-o", str(so),
                    str(workdir / "zd_loop.c"), "-lm"], check=True)
    comp = time.perf_counter() - start
    return ca.external("zd_loop", str(so)), gen, comp


def casadi_run(f, args):
    """One call of the loop: (max |e_P|, max |e_F|, X_end)."""
    errors, X_end = f(*args)
    e = np.abs(np.asarray(errors))
    return float(e[0].max()), float(e[1].max()), np.asarray(X_end).ravel()


# ------------------------------------------------------------------ measurement
def zerodyn_run(params):
    """``simulate_task(params)``: (max |e_P|, max |e_F|, final state)."""
    from zerodyn.task import simulate_task

    r = simulate_task(params)
    return (float(np.max(np.abs(r.position_error))), float(np.max(np.abs(r.force_error))),
            r.states[-1])


def zerodyn_breakdown(params) -> dict:
    """Right-hand-side calls per sample of zerodyn's loop (``SampledRun.n_rhs``) and µs
    per τ* inside its generated C (``bench_control.compiled_controller_step_us``;
    None where that is not available)."""
    from zerodyn.simulation import simulate_sampled
    from zerodyn.task import Task

    task = Task.from_params(params)
    T = params.sampling_period
    run = simulate_sampled(task.plant(), task.controller("flexible"), t_end=params.t_end,
                           period=T)
    samples = len(run.time) - 1
    try:
        from bench_control import compiled_controller_step_us

        tau_us = compiled_controller_step_us(params)
    except Exception:                           # the loop's internals are changing
        tau_us = None
    return {"method": run.method, "rhs_per_sample": run.n_rhs / samples,
            "tau_step_us": tau_us, "samples": samples}


class LoopTimer:
    """Times the calls of ``zerodyn.simulation.CompiledLoop.run`` (the generated C loop
    and its Python call) while active: ``with timer: simulate_task(params)`` leaves the
    seconds spent there in ``timer.spent``. ``available`` is False where that public
    class or method is absent (the loop's internals are being rewritten)."""

    def __init__(self):
        import zerodyn.simulation as sim

        self.cls = getattr(sim, "CompiledLoop", None)
        self.available = self.cls is not None and hasattr(self.cls, "run")
        self.spent = self.spent_cpu = 0.0

    def __enter__(self):
        self.spent = self.spent_cpu = 0.0
        if self.available:
            original = self.original = self.cls.run

            def timed(loop, *a, **kw):
                t0, c0 = time.perf_counter(), time.process_time()
                try:
                    return original(loop, *a, **kw)
                finally:
                    self.spent += time.perf_counter() - t0
                    self.spent_cpu += time.process_time() - c0

            self.cls.run = timed
        return self

    def __exit__(self, *exc):
        if self.available:
            self.cls.run = self.original
        return False


def _timed(fn, *args):
    """(wall, CPU) seconds of one call."""
    t0, c0 = time.perf_counter(), time.process_time()
    fn(*args)
    return time.perf_counter() - t0, time.process_time() - c0


def _stats(pairs) -> dict:
    walls, cpus = [w for w, _ in pairs], [c for _, c in pairs]
    return {"best_wall_s": min(walls), "median_wall_s": statistics.median(walls),
            "best_cpu_s": min(cpus), "median_cpu_s": statistics.median(cpus),
            "wall_s": walls, "cpu_s": cpus}


def _sig(x: float, digits: int = 4) -> str:
    return f"{x:.{digits - 1}e}"


def _load(avg) -> str:
    return "n/a" if avg is None else " ".join(f"{a:.2f}" for a in avg)


def machine() -> dict:
    try:
        cores = len(os.sched_getaffinity(0))
    except AttributeError:
        cores = os.cpu_count()
    return {"python": platform.python_version(), "cores": cores,
            "load_average": os.getloadavg() if hasattr(os, "getloadavg") else None}


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--runs", type=int, default=20, help="timed runs of each (default 20)")
    ap.add_argument("--steps", type=int, default=2, help="RK4 steps per sample (default 2)")
    ap.add_argument("--config", metavar="NAME|FILE", default=None,
                    help="the arm (default the paper's)")
    ap.add_argument("--cflags", action="append", default=None,
                    help="compiler flags of one compiled variant; repeat for several "
                         f"(default: {' and '.join(repr(f) for f in DEFAULT_CFLAGS)})")
    ap.add_argument("--solver", action="append", default=None, choices=SOLVERS,
                    help="how M and M0 are solved in the CasADi expressions; repeat for "
                         "several (default: both, qr = casadi.solve, ldl = casadi.ldl)")
    ap.add_argument("--bake", action="store_true",
                    help="parameter values as constants, not an input")
    ap.add_argument("--no-cse", action="store_true",
                    help="without CasADi's common-subexpression elimination")
    ap.add_argument("--convergence", action="store_true",
                    help="errors with 1, 2, 4, 8, 16 RK4 steps per sample (no timing)")
    ap.add_argument("--breakdown", action="store_true",
                    help="also time the loop without integration (measurement and tau* "
                         "alone) per compiled variant")
    ap.add_argument("--json", action="store_true")
    args = ap.parse_args()
    import casadi as ca

    from zerodyn.params import load_params

    params = load_params(args.config)
    cflags = args.cflags or list(DEFAULT_CFLAGS)
    solvers = args.solver or list(SOLVERS)
    opts = dict(bake=args.bake, cse=not args.no_cse)
    load_before = machine()["load_average"]

    ref_P, ref_F, ref_X = zerodyn_run(params)          # warms zerodyn's cache
    N = 3 * params.n_links
    out = {"config": args.config or "paper", "rk4_steps_per_sample": args.steps,
           "bake": args.bake, "cse": not args.no_cse, "casadi_version": ca.__version__,
           "zerodyn_max_eP_m": ref_P, "zerodyn_max_eF_n": ref_F}

    def compare(eP, eF, X):
        return {"max_eP_m": eP, "max_eF_n": eF, "rel_diff_eP": eP / ref_P - 1,
                "rel_diff_eF": eF / ref_F - 1,
                "agree_4_digits": bool(abs(eP / ref_P - 1) < AGREE_RTOL
                                       and abs(eF / ref_F - 1) < AGREE_RTOL),
                "X_end_diff_x": float(np.max(np.abs(X[:N] - ref_X[:N]))),
                "X_end_diff_xd": float(np.max(np.abs(X[N:] - ref_X[N:])))}

    if args.convergence:
        rows = []
        for m in (1, 2, 4, 8, 16):
            b = build_loop(params, steps=m, solver=solvers[0], **opts)
            rows.append({"steps": m, **compare(*casadi_run(b["loop"], b["args"]))})
        out["convergence"] = rows

    builds = {sv: build_loop(params, steps=args.steps, solver=sv, **opts) for sv in solvers}
    out["casadi_builds"] = {sv: {"build_s": b["build_s"], "instructions": b["instructions"]}
                            for sv, b in builds.items()}
    variants = []
    with tempfile.TemporaryDirectory(prefix="zd-casadi-") as tmp:
        for sv in solvers:
            for flags in cflags:
                d = Path(tmp) / f"v{len(variants)}"
                d.mkdir()
                f, gen_s, comp_s = compile_loop(builds[sv]["loop"], d, flags)
                variants.append({"solver": sv, "cflags": flags,
                                 "name": f"{sv}, {flags}", "function": f,
                                 "args": builds[sv]["args"], "codegen_s": gen_s,
                                 "compile_s": comp_s, "times": [],
                                 **compare(*casadi_run(f, builds[sv]["args"]))})
        t_z, inside, whole = [], [], []
        timer = LoopTimer()
        for _ in range(args.runs):                          # alternate them all
            t_z.append(_timed(zerodyn_run, params))
            for v in variants:
                v["times"].append(_timed(casadi_run, v["function"], v["args"]))
            with timer:                                     # and once with the timer
                whole.append(_timed(zerodyn_run, params))
            inside.append((timer.spent, timer.spent_cpu))
        if args.breakdown:                  # the same loop with 0 RK4 steps per sample
            b0s = {sv: build_loop(params, steps=0, solver=sv, **opts) for sv in solvers}
            for j, v in enumerate(variants):
                d = Path(tmp) / f"b{j}"
                d.mkdir()
                b0 = b0s[v["solver"]]
                f0, _, _ = compile_loop(b0["loop"], d, v["cflags"])
                v["no_integration"] = _stats([_timed(casadi_run, f0, b0["args"])
                                              for _ in range(args.runs)])
                v["no_integration_instructions"] = b0["instructions"]
            out["zerodyn_breakdown"] = zerodyn_breakdown(params)
        for v in variants:
            del v["function"], v["args"]
    share = None
    if timer.available and any(w for w, _ in inside):
        share = {k: (statistics.median(r[j] for r in inside),
                     statistics.median(r[j] for r in whole))
                 for j, k in enumerate(("wall", "cpu"))}
    z = _stats(t_z)
    out.update({"simulate_task": z})
    for v in variants:
        v.update(_stats(v.pop("times")))
        for k in ("wall", "cpu"):
            v[f"ratio_best_{k}"] = z[f"best_{k}_s"] / v[f"best_{k}_s"]
            v[f"ratio_median_{k}"] = z[f"median_{k}_s"] / v[f"median_{k}_s"]
            v[f"target_met_{k}"] = v[f"ratio_median_{k}"] <= TARGET_RATIO
    out.update({
        "casadi": variants, "target_ratio": TARGET_RATIO,
        "compiled_loop": ({k: {"in_loop_s": a, "whole_s": b, "share": a / b}
                           for k, (a, b) in share.items()} if share else None),
        "runs": args.runs, "load_average_before": load_before,
        "load_average_after": machine()["load_average"], "machine": machine()})
    if args.json:
        print(json.dumps(out, indent=1))
        return 0
    print(f"simulate_task(params):      max |e_P| {_sig(ref_P, 6)} m            "
          f"max |e_F| {_sig(ref_F, 6)} N")
    for v in variants:
        print(f"CasADi {v['name']:<20}: max |e_P| {_sig(v['max_eP_m'], 6)} m "
              f"({v['rel_diff_eP']:+.1e})  max |e_F| {_sig(v['max_eF_n'], 6)} N "
              f"({v['rel_diff_eF']:+.1e})  4 digits: "
              f"{'agree' if v['agree_4_digits'] else 'DISAGREE'}")
    v0 = variants[0]
    print(f"final states differ by {v0['X_end_diff_x']:.1e} (x) and "
          f"{v0['X_end_diff_xd']:.1e} (xd) at most ({v0['name']})")
    if args.convergence:
        print(f"RK4 steps/sample ({solvers[0]})  max|e_P| rel.diff  max|e_F| rel.diff  "
              f"|x_end diff|  |xd_end diff|")
        for r in out["convergence"]:
            print(f"  {r['steps']:3d}                   {r['rel_diff_eP']:+.2e}         "
                  f"{r['rel_diff_eF']:+.2e}         {r['X_end_diff_x']:.1e}       "
                  f"{r['X_end_diff_xd']:.1e}")
    for sv, b in out["casadi_builds"].items():
        print(f"CasADi {sv}: {args.steps} RK4 steps per sample, {b['instructions']} SX "
              f"instructions per sample, built in {b['build_s']:.2f} s (task, derivation, "
              f"lambdify, graph)")
    print("per variant, not in the loop time:")
    for v in variants:
        print(f"  {v['name']:<20}: code generation {v['codegen_s']:.2f} s, "
              f"compile {v['compile_s']:.2f} s")
    print(f"4 s loop, {args.runs} runs of each, alternately (best / median, wall and "
          f"CPU):")

    def row(name, d):
        return (f"  {name:<30}{d['best_wall_s'] * 1e3:7.2f} / "
                f"{d['median_wall_s'] * 1e3:7.2f} ms wall   {d['best_cpu_s'] * 1e3:7.2f} / "
                f"{d['median_cpu_s'] * 1e3:7.2f} ms CPU")

    print(row("simulate_task(params)", z))
    for v in variants:
        print(row(f"CasADi {v['name']}", v))
    for v in variants:
        verdict = {k: "met" if v[f"target_met_{k}"] else "missed" for k in ("wall", "cpu")}
        print(f"  simulate_task / CasADi {v['name']:<20}: wall "
              f"{v['ratio_best_wall']:.2f} / {v['ratio_median_wall']:.2f}, CPU "
              f"{v['ratio_best_cpu']:.2f} / {v['ratio_median_cpu']:.2f} (target <= "
              f"{TARGET_RATIO} on the medians: {verdict['wall']} (wall), "
              f"{verdict['cpu']} (CPU))")
    if share:
        (a, b), (c, d) = share["wall"], share["cpu"]
        print(f"  of simulate_task: {a * 1e3:.2f} of {b * 1e3:.2f} ms wall "
              f"({100 * a / b:.0f} %), {c * 1e3:.2f} of {d * 1e3:.2f} ms CPU "
              f"({100 * c / d:.0f} %) in the compiled loop (CompiledLoop.run; medians of "
              f"{args.runs} more runs, interleaved)")
    else:
        print("  compiled loop's share of simulate_task: not measurable here")
    zb = out.get("zerodyn_breakdown")
    if zb:
        tau = (f"tau* {zb['tau_step_us']:.2f} us per step in its C "
               f"({zb['tau_step_us'] * (zb['samples'] + 1) * 1e-3:.2f} ms per run)"
               if zb["tau_step_us"] else "tau* per step not measurable")
        print(f"  zerodyn's loop ({zb['method']}): {zb['rhs_per_sample']:.1f} plant "
              f"right-hand sides per sample (adaptive DOP853), {tau}")
    for v in variants:
        if "no_integration" in v:
            a, b = v["no_integration"]["median_cpu_s"], v["median_cpu_s"]
            print(f"  CasADi {v['name']}: measurement + tau* alone (0 RK4 steps, "
                  f"{v['no_integration_instructions']} instructions per sample) "
                  f"{a * 1e3:.2f} ms CPU of {b * 1e3:.2f} ms; {args.steps} RK4 steps "
                  f"per sample {(b - a) * 1e3:.2f} ms (medians)")
    print(f"load average before {_load(load_before)}, after "
          f"{_load(out['load_average_after'])}; {out['machine']['cores']} usable cores")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
