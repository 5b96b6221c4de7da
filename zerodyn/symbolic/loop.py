"""The sampled-data closed loop in C: generic loop machinery around generated samples.

Every controller has a loop library of its own per number of links
(:func:`load_loop`, cached by :func:`zerodyn.symbolic.codegen.build_or_load`; the arm's
library holds no loop, :func:`native_specs`). It holds the generic machinery, written
once for any ``n`` and any controller: the measurement under the held torque, the
zero-order hold, DOP853 restarted every sample (:mod:`zerodyn.symbolic.dop853`) on
the arm's generated kernel ``plant_line`` (eq 7 with the line contact), the chunks
with their status and state bounds. The controller's sample is generated from its
one definition (a :class:`~zerodyn.symbolic.program.SampleProgram`, e.g.
:func:`zerodyn.control.rigid.sample_program`), and so are its initial state, the
polynomial desired motions (``poly0``, ``poly2``, ``poly4`` of
:func:`zerodyn.trajectories.polynomial_program`) and a straight line's frame
(``line_frame``); it calls the arm's kernels (``rigid``, ``hybrid_full``) through
its kernel table, bound when the library is loaded (``loop_bind``). A controller not
yet written as a program (the flexible hybrid controller) still has its sample
written here by hand. Sizes and offsets come from the arm's kernel layouts and the
named layouts of :func:`data_layout` and of the program's output.

``run_samples(data, state, span, records, info)``
    Advances the loop of :func:`zerodyn.simulation.simulate_sampled` over the samples
    ``k = span[0] … span[0] + span[1] − 1`` (``span[2]`` is the last sample of the
    run, recorded but not integrated past). Per sample tₖ = kT: measure the plant
    under the held torque, run the controller's sample (its generated program, or the
    hand-written flexible hybrid controller: force-rate estimate, the 4th-order
    position servo and 2nd-order force servo of eq 24, eqs 17–19 for a line, the
    servos and rows of the extra outputs of an arm of n ≥ 3 links on ``hybrid_full``)
    — record, hold the torque and integrate the plant over
    [tₖ, tₖ + T] by DOP853 (:mod:`zerodyn.symbolic.dop853`) restarted at tₖ exactly
    as ``scipy.integrate.solve_ivp`` restarts it: the same initial step selection,
    error norm, step-size control and smallest step; then compare ``abs(X)`` with the
    state bounds. ``state = [X (2N), controller state (2), held torque (n)]`` is
    updated in place; ``records`` receives one row ``[t, X, τ, y]`` per sample;
    ``info = [rows written, status, t, condition number, right-hand-side calls]``.
    Status 0: the chunk completed; 1: the controller found its matrix (J̃_P M0⁻¹ D,
    E Jr, with the extra rows) singular, its row holds the previous torque;
    2: the integrator's step fell below 10 ulp of t; 3: the state left its bounds
    after the sample (the state returned is that one); 4: the run's last sample
    was recorded; 5: the controller returned a non-finite torque (its row holds the
    previous torque).
``loop_integrate(data, u, span, X)``
    The plant under the held torque ``u`` from ``span[0]`` to ``span[1]``, in place;
    ``span[2]`` = 0 for the adaptive DOP853 above, m > 0 for m fixed steps (the
    convergence test of the integrator's order); ``span[3]`` receives the number of
    right-hand-side calls.
``loop_controller(data, y, xc, out)``
    One controller step ``xc[2]`` times (for timing) at ``t = xc[3]`` from the
    measurement ``y`` and controller state ``xc[0:2]``: ``out = [τ (n), next state
    (2), status, condition number]``.
``ctl_step(kt, t, y, xc, d, out)``
    The controller's generated sample alone, with the kernel table ``kt`` and its data
    block ``d``: the Python ``step`` of the controller (:mod:`zerodyn.control.library`).

The layout of ``data`` is :func:`data_layout` (one :class:`~zerodyn.symbolic.layout.Layout`
per controller): :func:`zerodyn.simulation.compiled_loop_data` packs it by name and the C
reads it through the offset macros generated from the same layout.
"""

from __future__ import annotations

import functools

from zerodyn.symbolic.codegen import KernelSpec
from zerodyn.symbolic.layout import Layout

__all__ = ["native_specs", "loop_specs", "load_loop", "loop_source", "data_layout",
           "trajectory_layout", "NCOEF", "ARM_KERNELS", "NCMAX", "POLY_ORDERS"]

#: Most coefficients of a polynomial desired motion the compiled loop evaluates.
NCOEF = 16


@functools.lru_cache(maxsize=None)
def trajectory_layout(nder: int) -> Layout:
    """A polynomial desired motion with ``nder`` derivatives in the loop's data.

    Parameters
    ----------
    nder : int
        Highest derivative evaluated.

    Returns
    -------
    Layout
        ``hold`` (1 or 0), ``t_start``, ``t_end``, ``offset``, ``scale`` (u = (t −
        offset)/scale) and ``coeffs`` (nder + 1, :data:`NCOEF`): row k the coefficients
        of the k-th derivative in ascending powers of u, zero-padded.
    """
    return Layout(f"trajectory{nder}", (("hold", ()), ("t_start", ()), ("t_end", ()),
                                        ("offset", ()), ("scale", ()),
                                        ("coeffs", (nder + 1, NCOEF))))


@functools.lru_cache(maxsize=None)
def data_layout(n_links: int, n_params: int, controller: str) -> Layout:
    """The layout of the compiled loop's ``data`` for one controller.

    Parameters
    ----------
    n_links : int
        Number of links n (N = 3n coordinates).
    n_params : int
        Length of the model's parameter vector.
    controller : {'flexible', 'rigid'}
        The controller's name.

    Returns
    -------
    Layout
        ``loop`` (the sampling period, tolerances, fixed steps, state bounds and the
        plant's parameters and environment) and
        ``controller`` (its model parameters, gains, constraint frame and desired
        motions; the n − 2 extra outputs as ``extra0`` …).
    """
    n, N = n_links, 3 * n_links
    loop = Layout("loop", (("T", ()), ("rtol", ()), ("atol", ()), ("fixed", ()),
                           ("bounds", (2 * N,)), ("p", (n_params,)),
                           ("env", (2 * N * N + 5,))))
    if controller == "flexible":
        extra = tuple((f"extra{j}", Layout("extra", (("degree", ()), ("c", (N,)),
                                                     ("trajectory", trajectory_layout(4)))))
                      for j in range(n - 2))
        ctl = Layout("flexible", (("max_condition", ()), ("zero_rtol", ()),
                                  ("fr_method", ()), ("cutoff", ()), ("alpha", ()),
                                  ("fr_period", ()), ("damped", ()), ("p", (n_params,)),
                                  ("K", (N, N)), ("Cd", (N, N)), ("E", (2, 2)),
                                  ("Eit", (2, 2)), ("s_off", ()), ("gains", (6,)),
                                  ("egains", (2,)), ("position", trajectory_layout(4)),
                                  ("force", trajectory_layout(2))) + extra)
    elif controller == "rigid":
        extra = tuple((f"extra{j}", Layout("extra", (("row", (n,)),
                                                     ("trajectory", trajectory_layout(2)))))
                      for j in range(n - 2))
        ctl = Layout("rigid", (("max_condition", ()), ("gains", (5,)), ("use_tip", ()),
                               ("period", ()), ("p", (n_params,)), ("E", (2, 2)),
                               ("s_off", ()), ("position", trajectory_layout(2)),
                               ("force", trajectory_layout(0))) + extra)
    else:
        raise ValueError(f"controller = {controller!r} is not one of flexible, rigid")
    return Layout("data", (("loop", loop), ("controller", ctl)))

STATUS = {0: "chunk", 1: "controller", 2: "integrator", 3: "bounds", 4: "last",
          5: "nonfinite"}


def native_specs(lay: dict, n_links: int, *, symbolic: bool) -> list[KernelSpec]:
    """The loop functions the arm's library holds: none (the loop has a library of its
    own per controller, :func:`load_loop`).

    Parameters
    ----------
    lay : dict
        :func:`zerodyn.symbolic.kernels.layout` of the arm.
    n_links : int
        Number of links n.
    symbolic : bool, keyword-only
        Whether the arm's library is being built.

    Returns
    -------
    list of KernelSpec
        Empty.
    """
    return []


#: The arm library's kernels the loop calls, in the order ``loop_bind`` takes them.
ARM_KERNELS = ("plant_line", "dynamics", "rigid", "hybrid_full")
#: Largest controller state the loop holds (``state = [X, xc (NCMAX), u]``).
NCMAX = 2
#: Derivative counts of the generated polynomial kernels ``poly<k>``.
POLY_ORDERS = (0, 2, 4)


def loop_specs(lay: dict, n_links: int, controller: str, program=None, init=None, *,
               symbolic: bool, n_states: int = 2) -> list[KernelSpec]:
    """The functions of the loop library of one controller.

    Parameters
    ----------
    lay : dict
        The arm library's kernel layouts (name -> (args, outputs)).
    n_links : int
        Number of links n.
    controller : str
        The controller's name (its data layout, :func:`data_layout`).
    program, init : callable, optional
        ``program(kernels) -> SampleProgram`` of its sample and ``init() ->
        SampleProgram`` of its initial state (None: the controller's hand-written C,
        for a controller not yet defined as a program).
    symbolic : bool, keyword-only
        Generate the C source (for a build); False gives the layout only.
    n_states : int, keyword-only
        Length of the controller's state.

    Returns
    -------
    list of KernelSpec
        All native: ``run_samples`` (holding the source), ``loop_integrate``,
        ``loop_controller``, ``loop_bind(arm kernels)``, and with a program
        ``ctl_step(kt, t, y, xc, d, out)`` (its sample with the kernel table ``kt``)
        and ``line_frame``.
    """
    n = n_links
    source = loop_source(lay, n, controller, program, init) if symbolic else ""
    specs = [KernelSpec("run_samples", (("data", 0), ("state", 0), ("span", 3),
                                        ("records", 0)), (("info", (5,)),),
                        source=source, native=True),
             KernelSpec("loop_integrate", (("data", 0), ("u", n), ("span", 4)),
                        (("X", (6 * n,)),), native=True),
             KernelSpec("loop_controller", (("data", 0), ("y", 6 * n + 8), ("xc", 4)),
                        (("out", (n + 4,)),), native=True),
             KernelSpec("loop_bind", (), (("arm", (len(ARM_KERNELS),)),), native=True)]
    if program is not None:
        specs += [KernelSpec("ctl_step", (("kt", 0), ("t", 1), ("y", 6 * n + 8),
                                          ("xc", n_states), ("d", 0)), (("out", (0,)),),
                             native=True),
                  KernelSpec("line_frame", (("r", 2), ("rd", 2), ("line", 5)),
                             (("frame", (9,)),), native=True)]
        specs += [KernelSpec(f"poly{k}", (("t", 1), ("block", 0)), (("d", (k + 1,)),),
                             native=True) for k in POLY_ORDERS]
    return specs


def load_loop(n_links: int, arm_library, controller: str, *, sources: str, program=None,
              init=None, n_states: int = 2, progress=None):
    """The compiled loop library of one controller, built on first use and cached
    (:func:`zerodyn.symbolic.codegen.build_or_load`), its kernels bound to the arm's.

    Parameters
    ----------
    n_links : int
        Number of links n.
    arm_library : CompiledLibrary
        The arm's kernels (:func:`zerodyn.model.load_kernels`).
    controller : str
        The controller's name (tag of the cache entry, its data layout).
    sources : str, keyword-only
        The text of every module that defines the controller's sample; part of the
        cache key with this module's, the generator's and the arm's kernel layouts.
    program, init : callable, optional, keyword-only
        As :func:`loop_specs`.
    n_states : int, keyword-only
        Length of the controller's state.
    progress : callable, optional, keyword-only
        ``progress(done, total, message=None)`` of a cold build.

    Returns
    -------
    CompiledLibrary
    """
    import ctypes
    import functools
    import importlib.util
    from pathlib import Path

    from zerodyn.symbolic import codegen

    lay = {name: (spec.args, spec.outputs) for name, spec in arm_library.specs.items()}
    own = [Path(importlib.util.find_spec(f"zerodyn.symbolic.{m}").origin).read_text(
        encoding="utf-8") for m in ("loop", "dop853", "program", "layout")]
    definition = "\n".join([f"sampled-data loop, n_links = {n_links}, {controller}",
                             repr(sorted(lay.items())), sources] + own)
    lib = codegen.build_or_load(
        f"loop{n_links}-{controller}", definition,
        functools.partial(loop_specs, lay, n_links, controller, program, init,
                          n_states=n_states), progress=progress)
    table = (ctypes.c_void_p * len(ARM_KERNELS))(*[
        ctypes.cast(arm_library.function(k), ctypes.c_void_p).value for k in ARM_KERNELS])
    bind = lib.function("loop_bind")
    bind.argtypes = [ctypes.c_void_p]
    bind(table)
    lib.bound = table               # the pointers stay valid with the arm's library
    return lib


def _offsets(outputs) -> dict:
    out, start = {}, 0
    for name, shape in outputs:
        size = 1
        for d in shape:
            size *= d
        out[name] = start
        start += size
    out["_size"] = start
    return out


def loop_source(lay: dict, n_links: int, controller: str = "flexible", program=None,
                init=None) -> str:
    """The C source of the loop library of one controller for an ``n_links``-link arm.

    Parameters
    ----------
    lay : dict
        The arm library's kernel layouts (sizes and offsets of the kernels the loop
        calls), name -> (args, outputs).
    n_links : int
        Number of links n.
    controller : str
        The controller's name.
    program, init : callable, optional
        As :func:`loop_specs`.

    Returns
    -------
    str
        C: the size and offset macros, the DOP853 tables, the numeric helper, the
        generated programs and the loop's body.
    """
    from zerodyn.symbolic import dop853
    from zerodyn.symbolic.program import HELPERS
    from zerodyn.trajectories import FRAME_KERNEL, line_frame_program, polynomial_program

    n, N = n_links, 3 * n_links
    pl, hf, dy, rg = (_offsets(lay[k][1])
                      for k in ("plant_line", "hybrid_full", "dynamics", "rigid"))
    args = {name: length for name, length in lay["plant_line"][0]}
    defs = [f"#define NL {n}", f"#define NQ {N}", f"#define NX {2 * N}",
            f"#define NY {2 * N + 8}", f"#define NP {args['p']}",
            f"#define NENV {args['env']}", f"#define NCMAX {NCMAX}"]
    defs += [f"#define PL_{k.upper()} {v}" for k, v in pl.items() if k != "_size"]
    defs += [f"#define HF_{k.upper()} {v}" for k, v in hf.items() if k != "_size"]
    defs += [f"#define RG_{k.upper()} {v}" for k, v in rg.items() if k != "_size"]
    defs += [f"#define RG_SIZE {rg['_size']}"]
    defs += [f"#define PL_SIZE {pl['_size']}", f"#define HF_SIZE {hf['_size']}",
             f"#define DY_SIZE {dy['_size']}", f"#define DY_J {dy['J']}"]
    defs += [f"#define NCOEF {NCOEF}"]
    # the hand-written flexible controller reads its data through these macros
    lay_d = data_layout(n, args["p"], "flexible")
    defs += lay_d.c_defines("DF")
    extras = [str(lay_d.offset(f"controller.extra{j}")) for j in range(n - 2)]
    defs.append(f"static const int DF_EXTRA[] = {{{', '.join(extras) or '0'}}};")
    if n > 2:
        defs += lay_d.block("controller.extra0").c_defines("DFX")
    defs += trajectory_layout(0).c_defines("TR")

    def table(name, rows):
        if isinstance(rows[0], tuple):
            body = ",\n".join("  {" + ", ".join(repr(x) for x in r) + "}" for r in rows)
            return f"static const double {name}[{len(rows)}][{len(rows[0])}] = {{\n{body}}};"
        return f"static const double {name}[{len(rows)}] = {{{', '.join(map(repr, rows))}}};"

    tables = [table("RK_A", dop853.A), table("RK_B", dop853.B), table("RK_C", dop853.C),
              table("RK_E3", dop853.E3), table("RK_E5", dop853.E5)]
    generated, bind = [], []
    if program is not None:
        kernels = dict(lay, frame=FRAME_KERNEL)
        prog, first = program(kernels), init()
        out = prog.output_layout
        generated = ([HELPERS, line_frame_program().c_source()]
                     + [polynomial_program(k).c_source() for k in POLY_ORDERS]
                     + [prog.c_source(), first.c_source()])
        defs += out.c_defines("ZD_OUT")
        defs += [f"#define ZD_PROGRAM {prog.name}", f"#define ZD_INIT {first.name}",
                 f"#define ZD_NC {first.output_layout.size}",
                 f"#define ZD_DATA {data_layout(n, args['p'], controller).offset('controller')}",
                 f"static const void *ZD_KT[{max(len(prog.calls), 1)}];"]
        for i, k in enumerate(prog.calls):
            fn = ("line_frame" if k == "frame" else f"poly{k[4:].split('_')[0]}"
                  if k.startswith("traj") else k)
            bind.append(f"  ZD_KT[{i}] = (const void *){fn};")
        generated.append(f"""void ctl_step(const void *const *kt, const double *t, const double *y,
              const double *xc, const double *d, double *out) {{
  {prog.name}(kt, t, y, xc, d, out);
}}""")
    binder = ["void loop_bind(const void **arm) {"]
    binder += [f"  *(const void **)&{k} = arm[{i}];" for i, k in enumerate(ARM_KERNELS)]
    binder += bind + ["}"]
    return "\n".join(["/* ---- the sampled-data closed loop (zerodyn.symbolic.loop) ---- */",
                      "#include <string.h>"] + defs + tables + [_BODY_HEAD] + generated
                     + [_BODY] + binder)


_BODY_HEAD = r"""
/* the arm library's kernels, bound by loop_bind */
static void (*plant_line)(const double *, const double *, const double *, const double *,
                          const double *, double *);
static void (*dynamics)(const double *, const double *, const double *, double *);
static void (*rigid)(const double *, const double *, const double *, double *);
static void (*hybrid_full)(const double *, const double *, const double *, const double *,
                           const double *, const double *, double *);
"""

_BODY = r"""
typedef struct {
  int hold;
  double t0, t1, off, scale;
  const double *c;          /* rows of NCOEF: the coefficients of each derivative */
} traj_t;

typedef struct {
  double T, rtol, atol, maxcond, zero_rtol, cutoff, alpha;
  int fr_method, fixed, damped, nextra;
  const double *bounds, *p, *pc, *env, *K, *Cd, *E, *Eit, *gains, *egains;
  double s_off, fr_period;
  traj_t pos, frc;
  int edeg[NL];
  const double *ec[NL];
  traj_t ext[NL];
} loop_t;

/* a block of trajectory_layout (its fields sit at the same offsets for any nder) */
static void read_traj(const double *d, traj_t *tr) {
  tr->hold = (int)d[TR_HOLD]; tr->t0 = d[TR_T_START]; tr->t1 = d[TR_T_END];
  tr->off = d[TR_OFFSET]; tr->scale = d[TR_SCALE]; tr->c = d + TR_COEFFS;
}

static void parse(const double *d, loop_t *L) {
  L->T = d[DF_LOOP_T]; L->rtol = d[DF_LOOP_RTOL]; L->atol = d[DF_LOOP_ATOL];
  L->fixed = (int)d[DF_LOOP_FIXED];
  L->bounds = d + DF_LOOP_BOUNDS; L->p = d + DF_LOOP_P; L->env = d + DF_LOOP_ENV;
  L->nextra = NL - 2;
#ifdef ZD_PROGRAM
  return;                       /* the generated sample reads its own block */
#endif
  L->maxcond = d[DF_CONTROLLER_MAX_CONDITION]; L->zero_rtol = d[DF_CONTROLLER_ZERO_RTOL];
  L->fr_method = (int)d[DF_CONTROLLER_FR_METHOD]; L->cutoff = d[DF_CONTROLLER_CUTOFF];
  L->alpha = d[DF_CONTROLLER_ALPHA]; L->fr_period = d[DF_CONTROLLER_FR_PERIOD];
  L->damped = (int)d[DF_CONTROLLER_DAMPED];
  L->pc = d + DF_CONTROLLER_P; L->K = d + DF_CONTROLLER_K; L->Cd = d + DF_CONTROLLER_CD;
  L->E = d + DF_CONTROLLER_E; L->Eit = d + DF_CONTROLLER_EIT;
  L->s_off = d[DF_CONTROLLER_S_OFF];
  L->gains = d + DF_CONTROLLER_GAINS; L->egains = d + DF_CONTROLLER_EGAINS;
  read_traj(d + DF_CONTROLLER_POSITION, &L->pos);
  read_traj(d + DF_CONTROLLER_FORCE, &L->frc);
#if NL > 2
  for (int j = 0; j < L->nextra; j++) {
    const double *e = d + DF_EXTRA[j];
    L->edeg[j] = (int)e[DFX_DEGREE];
    L->ec[j] = e + DFX_C;
    read_traj(e + DFX_TRAJECTORY, &L->ext[j]);
  }
#endif
}

/* value and n derivatives, as PolynomialTrajectory._derivatives computes them */
static void traj_eval(const traj_t *tr, double t, int n, double *out) {
  if (tr->hold && (t < tr->t0 || t > tr->t1)) {
    double tc = t > tr->t0 ? t : tr->t0;
    tc = tc < tr->t1 ? tc : tr->t1;
    double v;
    traj_eval(tr, tc, 0, &v);
    for (int k = 0; k <= n; k++) out[k] = 0.0;
    out[0] = v;
    return;
  }
  double u = (t - tr->off) / tr->scale;
  for (int k = 0; k <= n; k++) {
    const double *c = tr->c + k * NCOEF;
    double acc = 0.0;
    for (int i = NCOEF - 1; i >= 0; i--) acc = acc * u + c[i];
    out[k] = acc / pow(tr->scale, (double)k);
  }
}

/* ------------------------------------------------------------------ plant */
static void rhs(const loop_t *L, const double *X, const double *u, double *dX) {
  double o[PL_SIZE];
  plant_line(X, X + NQ, u, L->p, L->env, o);
  for (int i = 0; i < NQ; i++) { dX[i] = X[NQ + i]; dX[NQ + i] = o[PL_QDD + i]; }
}

/* y = [X, tip, tip velocity, F, Fdot] under the held torque (ArmPlant.measure) */
static void measure(const loop_t *L, const double *X, const double *u, double *y) {
  double o[PL_SIZE];
  plant_line(X, X + NQ, u, L->p, L->env, o);
  for (int i = 0; i < NX; i++) y[i] = X[i];
  const double *g = L->env + 2 * NQ * NQ;
  double kenv = L->env[2 * NQ * NQ + 3], cenv = L->env[2 * NQ * NQ + 4];
  for (int i = 0; i < 2; i++) {
    y[NX + i] = o[PL_TIP + i]; y[NX + 2 + i] = o[PL_TIP_VELOCITY + i];
    y[NX + 4 + i] = o[PL_F + i]; y[NX + 6 + i] = 0.0;
  }
  double fn = o[PL_FN];
  if (fn > 0.0) {
    double d[DY_SIZE];
    dynamics(X, X + NQ, L->p, d);
    const double *J = d + DY_J, *qdd = o + PL_QDD, *v = o + PL_TIP_VELOCITY;
    double a[2];
    for (int r = 0; r < 2; r++) {
      double s = 0.0;
      for (int i = 0; i < NQ; i++) s += J[r * NQ + i] * qdd[i];
      a[r] = s + o[PL_JDOT_QD + r];
    }
    double acc = g[0] * a[0] + g[1] * a[1];
    double rate = g[0] * v[0] + g[1] * v[1];
    double fn_dot = kenv * rate + cenv * acc;
    y[NX + 6] = fn_dot * g[0];
    y[NX + 7] = fn_dot * g[1];
  }
}

/* ------------------------------------------------------------- DOP853 */
static double rms(const double *x, int n) {
  double s = 0.0;
  for (int i = 0; i < n; i++) s += x[i] * x[i];
  return sqrt(s) / sqrt((double)n);
}

static void rk_step(const loop_t *L, const double *y, const double *f, double h,
                    const double *u, double K[13][NX], double *ynew, long *nrhs) {
  double ys[NX];
  for (int i = 0; i < NX; i++) K[0][i] = f[i];
  for (int s = 1; s < 12; s++) {
    for (int i = 0; i < NX; i++) {
      double dy = 0.0;
      for (int j = 0; j < s; j++) dy += K[j][i] * RK_A[s][j];
      ys[i] = y[i] + dy * h;
    }
    rhs(L, ys, u, K[s]);
  }
  for (int i = 0; i < NX; i++) {
    double b = 0.0;
    for (int j = 0; j < 12; j++) b += K[j][i] * RK_B[j];
    ynew[i] = y[i] + h * b;
  }
  rhs(L, ynew, u, K[12]);
  *nrhs += 12;
}

static double error_norm(double K[13][NX], double h, const double *scale) {
  double e5 = 0.0, e3 = 0.0;
  for (int i = 0; i < NX; i++) {
    double a = 0.0, b = 0.0;
    for (int j = 0; j < 13; j++) { a += K[j][i] * RK_E5[j]; b += K[j][i] * RK_E3[j]; }
    a /= scale[i]; b /= scale[i];
    e5 += a * a; e3 += b * b;
  }
  if (e5 == 0.0 && e3 == 0.0) return 0.0;
  return fabs(h) * e5 / sqrt((e5 + 0.01 * e3) * NX);
}

/* y(t1) from y(t0) under held u; fixed > 0: that many equal steps without control.
   Returns 0, or 2 when the step size fell below the spacing of the numbers. */
static int integrate(const loop_t *L, double t0, double t1, double *y, const double *u,
                     int fixed, long *nrhs) {
  double f[NX], K[13][NX], ynew[NX], scale[NX];
  rhs(L, y, u, f);
  *nrhs += 1;
  if (fixed > 0) {
    double h = (t1 - t0) / fixed;
    for (int m = 0; m < fixed; m++) {
      rk_step(L, y, f, h, u, K, ynew, nrhs);
      memcpy(y, ynew, sizeof ynew);
      memcpy(f, K[12], sizeof f);
    }
    return 0;
  }
  /* select_initial_step (error estimator order 7) */
  double interval = fabs(t1 - t0), h_abs;
  {
    double a[NX], b[NX], y1[NX], f1[NX];
    for (int i = 0; i < NX; i++) {
      scale[i] = L->atol + fabs(y[i]) * L->rtol;
      a[i] = y[i] / scale[i]; b[i] = f[i] / scale[i];
    }
    double d0 = rms(a, NX), d1 = rms(b, NX), h0;
    h0 = (d0 < 1e-5 || d1 < 1e-5) ? 1e-6 : 0.01 * d0 / d1;
    if (interval < h0) h0 = interval;
    for (int i = 0; i < NX; i++) y1[i] = y[i] + h0 * f[i];
    rhs(L, y1, u, f1);
    *nrhs += 1;
    for (int i = 0; i < NX; i++) a[i] = (f1[i] - f[i]) / scale[i];
    double d2 = rms(a, NX) / h0, h1;
    if (d1 <= 1e-15 && d2 <= 1e-15) h1 = fmax(1e-6, h0 * 1e-3);
    else h1 = pow(0.01 / (d1 > d2 ? d1 : d2), 1.0 / 8.0);
    h_abs = 100 * h0;
    if (h1 < h_abs) h_abs = h1;
    if (interval < h_abs) h_abs = interval;
  }
  double t = t0;
  if (t == t1) return 0;
  for (;;) {
    double min_step = 10 * fabs(nextafter(t, INFINITY) - t);
    if (h_abs < min_step) h_abs = min_step;
    int accepted = 0, rejected = 0;
    double t_new = t;
    while (!accepted) {
      if (h_abs < min_step) return 2;
      double h = h_abs;
      t_new = t + h;
      if (t_new - t1 > 0) t_new = t1;
      h = t_new - t;
      h_abs = fabs(h);
      rk_step(L, y, f, h, u, K, ynew, nrhs);
      for (int i = 0; i < NX; i++)
        scale[i] = L->atol + fmax(fabs(y[i]), fabs(ynew[i])) * L->rtol;
      double err = error_norm(K, h, scale);
      if (err < 1) {
        double factor = err == 0 ? 10.0 : fmin(10.0, 0.9 * pow(err, -1.0 / 8.0));
        if (rejected) factor = fmin(1.0, factor);
        h_abs *= factor;
        accepted = 1;
      } else {
        double factor = 0.9 * pow(err, -1.0 / 8.0);
        h_abs *= (factor > 0.2 ? factor : 0.2);
        rejected = 1;
      }
    }
    t = t_new;
    memcpy(y, ynew, sizeof ynew);
    memcpy(f, K[12], sizeof f);
    if (t - t1 >= 0) return 0;
  }
}

/* ------------------------------------------------------------- controller */
static double cond_2x2(const double *A) {
  double fro2 = A[0] * A[0] + A[1] * A[1] + A[2] * A[2] + A[3] * A[3];
  double det = fabs(A[0] * A[3] - A[1] * A[2]);
  if (det == 0.0 || !isfinite(fro2)) return INFINITY;
  double x = fro2 * fro2 - 4.0 * det * det;
  double root = sqrt(x > 0.0 ? x : 0.0);
  return (fro2 + root) / (2.0 * det);
}

static void solve_2x2(const double *A, const double *b, double *x) {
  double det = A[0] * A[3] - A[1] * A[2];
  x[0] = (A[3] * b[0] - A[1] * b[1]) / det;
  x[1] = (A[0] * b[1] - A[2] * b[0]) / det;
}

/* 2-norm condition number of an n x n matrix (one-sided Jacobi SVD; A destroyed) */
static double cond_nxn(double *A) {
  for (int i = 0; i < NL * NL; i++) if (!isfinite(A[i])) return NAN;
  for (int sweep = 0; sweep < 60; sweep++) {
    int rotated = 0;
    for (int p = 0; p < NL - 1; p++)
      for (int q = p + 1; q < NL; q++) {
        double al = 0, be = 0, ga = 0;
        for (int i = 0; i < NL; i++) {
          al += A[i * NL + p] * A[i * NL + p]; be += A[i * NL + q] * A[i * NL + q];
          ga += A[i * NL + p] * A[i * NL + q];
        }
        if (ga == 0.0 || fabs(ga) <= 1e-17 * sqrt(al * be)) continue;
        rotated = 1;
        double zeta = (be - al) / (2 * ga);
        double tt = (zeta >= 0 ? 1.0 : -1.0) / (fabs(zeta) + sqrt(1 + zeta * zeta));
        double c = 1 / sqrt(1 + tt * tt), s = c * tt;
        for (int i = 0; i < NL; i++) {
          double ap = A[i * NL + p], aq = A[i * NL + q];
          A[i * NL + p] = c * ap - s * aq; A[i * NL + q] = s * ap + c * aq;
        }
      }
    if (!rotated) break;
  }
  double smax = 0, smin = INFINITY;
  for (int j = 0; j < NL; j++) {
    double s = 0;
    for (int i = 0; i < NL; i++) s += A[i * NL + j] * A[i * NL + j];
    s = sqrt(s);
    if (s > smax) smax = s;
    if (s < smin) smin = s;
  }
  return smin == 0.0 ? INFINITY : smax / smin;
}

/* x = A^-1 b by LU with partial pivoting (A, b destroyed) */
static void solve_nxn(double *A, double *b, double *x) {
  for (int k = 0; k < NL; k++) {
    int piv = k;
    for (int i = k + 1; i < NL; i++) if (fabs(A[i * NL + k]) > fabs(A[piv * NL + k])) piv = i;
    if (piv != k) {
      for (int j = 0; j < NL; j++) {
        double tmp = A[k * NL + j]; A[k * NL + j] = A[piv * NL + j]; A[piv * NL + j] = tmp;
      }
      double tmp = b[k]; b[k] = b[piv]; b[piv] = tmp;
    }
    for (int i = k + 1; i < NL; i++) {
      double m = A[i * NL + k] / A[k * NL + k];
      for (int j = k; j < NL; j++) A[i * NL + j] -= m * A[k * NL + j];
      b[i] -= m * b[k];
    }
  }
  for (int i = NL - 1; i >= 0; i--) {
    double s = b[i];
    for (int j = i + 1; j < NL; j++) s -= A[i * NL + j] * x[j];
    x[i] = s / A[i * NL + i];
  }
}

static double dot(const double *a, const double *b, int n) {
  double s = 0.0;
  for (int i = 0; i < n; i++) s += a[i] * b[i];
  return s;
}

/* FlexibleHybridController.step for a line: returns 0, or 1 (singular; *cond set) */
static int flexible_controller(const loop_t *L, double t, const double *y, const double *xc,
                      double *xc_next, double *tau, double *cond) {
  const double *x = y, *xd = y + NQ, *r = y + NX, *rd = y + NX + 2, *F = y + NX + 4;
  double Fdot[2];
  xc_next[0] = xc[0]; xc_next[1] = xc[1];
  if (L->fr_method == 0) { Fdot[0] = y[NX + 6]; Fdot[1] = y[NX + 7]; }
  else if (L->fr_method == 1) {
    for (int i = 0; i < 2; i++) { Fdot[i] = (F[i] - xc[i]) / L->fr_period; xc_next[i] = F[i]; }
  } else {
    for (int i = 0; i < 2; i++) {
      Fdot[i] = L->cutoff * (F[i] - xc[i]); xc_next[i] = xc[i] + L->alpha * (F[i] - xc[i]);
    }
  }
  double o[HF_SIZE];
  hybrid_full(x, xd, F, Fdot, L->pc, L->K, o);
  const double *JF = o + HF_J_F, *Jt = o + HF_J_TILDE, *v1 = o + HF_V1,
               *dec = o + HF_DECOUPLING, *w0 = o + HF_W, *g = o + HF_G, *r3 = o + HF_R3,
               *Mi = o + HF_M0_INV, *J0 = o + HF_J0, *wd = o + HF_W_DOT,
               *wdd = o + HF_W_DDOT, *dw = o + HF_DW_DX;
  *cond = 0.0;
  if (L->nextra == 0) {
    *cond = cond_2x2(dec);
    if (!(*cond <= L->maxcond)) return 1;
  }
  const double *E = L->E, *Ei = L->Eit, *G = L->gains;
  double yv[4] = {E[0] * r[0] + E[1] * r[1] + L->s_off, E[0] * rd[0] + E[1] * rd[1],
                  E[0] * g[0] + E[1] * g[1], E[0] * r3[0] + E[1] * r3[1]};
  double yd[5], fd[3];
  traj_eval(&L->pos, t, 4, yd);
  double u_P = (yd[4] + G[0] * (yd[3] - yv[3]) + G[1] * (yd[2] - yv[2])
                + G[2] * (yd[1] - yv[1]) + G[3] * (yd[0] - yv[0]));
  double f1 = Ei[2] * F[0] + Ei[3] * F[1];
  double fdot1 = Ei[2] * Fdot[0] + Ei[3] * Fdot[1];
  traj_eval(&L->frc, t, 2, fd);
  double u_F = fd[2] + G[4] * (fd[1] - fdot1) + G[5] * (fd[0] - f1);
  double r4d[2], bP[2] = {u_P, 0.0};
  solve_2x2(E, bP, r4d);
  double Fdd[2] = {E[2] * u_F, E[3] * u_F};
  double w[NQ];
  for (int i = 0; i < NQ; i++) w[i] = w0[i];
  if (L->damped) {
    double cx[NQ];
    for (int i = 0; i < NQ; i++) cx[i] = dot(L->Cd + i * NQ, xd, NQ);
    for (int i = 0; i < NQ; i++) w[i] = w0[i] + dot(Mi + i * NQ, cx, NQ);
  }
  double b[NL];
  for (int rr = 0; rr < 2; rr++)
    b[rr] = r4d[rr] - (JF[2 * rr] * Fdd[0] + JF[2 * rr + 1] * Fdd[1])
            + dot(Jt + rr * NQ, w, NQ) - v1[rr];
  if (L->nextra == 0) {
    solve_2x2(dec, b, tau);
  } else {
    double A[NL * NL], An[NL * NL];
    for (int j = 0; j < 2 * NL; j++) A[j] = dec[j];
    double scale = 0.0;
    for (int i = 0; i < NQ; i++)
      for (int j = 0; j < NL; j++) scale += Mi[i * NQ + j] * Mi[i * NQ + j];
    scale = sqrt(scale);
    const double *Ge = L->egains;
    for (int e = 0; e < L->nextra; e++) {
      const double *c = L->ec[e];
      int deg = L->edeg[e];
      double ed[5], u;
      traj_eval(&L->ext[e], t, deg, ed);
      if (deg == 2) {
        double ev0 = dot(c, x, NQ), ev1 = dot(c, xd, NQ);
        u = ed[2] + Ge[0] * (ed[1] - ev1) + Ge[1] * (ed[0] - ev0);
      } else {
        double ev[4] = {dot(c, x, NQ), dot(c, xd, NQ), -dot(c, w0, NQ), -dot(c, wd, NQ)};
        u = (ed[4] + G[0] * (ed[3] - ev[3]) + G[1] * (ed[2] - ev[2])
             + G[2] * (ed[1] - ev[1]) + G[3] * (ed[0] - ev[0]));
      }
      double row2[NL], n2 = 0.0, nc = sqrt(dot(c, c, NQ));
      for (int j = 0; j < NL; j++) {
        double s = 0.0;
        for (int i = 0; i < NQ; i++) s += c[i] * Mi[i * NQ + j];
        row2[j] = s; n2 += s * s;
      }
      double *row = A + (2 + e) * NL, drift, Fr[2] = {0.0, 0.0};
      int degree;
      if (sqrt(n2) > L->zero_rtol * nc * scale) {
        degree = 2;
        for (int j = 0; j < NL; j++) row[j] = row2[j];
      } else {
        degree = 4;
        double dG[NQ], cMi[NQ];
        for (int j = 0; j < NQ; j++) {
          double s = 0.0, s2 = 0.0;
          for (int i = 0; i < NQ; i++) { s += c[i] * dw[i * NQ + j]; s2 += c[i] * Mi[i * NQ + j]; }
          dG[j] = -s; cMi[j] = s2;
        }
        for (int j = 0; j < NL; j++) {
          double s = 0.0;
          for (int i = 0; i < NQ; i++) s += dG[i] * Mi[i * NQ + j];
          row[j] = s;
        }
        drift = -dot(dG, w0, NQ) - dot(c, wdd, NQ);
        for (int k = 0; k < 2; k++) Fr[k] = -dot(cMi, J0 + k * NQ, NQ);
      }
      if (degree != deg) { *cond = INFINITY; return 1; }
      if (degree == 2) drift = -dot(c, w, NQ);
      b[2 + e] = u - drift - (Fr[0] * Fdd[0] + Fr[1] * Fdd[1]);
    }
    for (int i = 0; i < NL; i++) {
      double s = 0.0;
      for (int j = 0; j < NL; j++) s += A[i * NL + j] * A[i * NL + j];
      s = sqrt(s);
      for (int j = 0; j < NL; j++) An[i * NL + j] = A[i * NL + j] / s;
    }
    *cond = cond_nxn(An);
    if (!(*cond <= L->maxcond)) return 1;
    solve_nxn(A, b, tau);
  }
  for (int i = 0; i < NL; i++) if (!isfinite(tau[i])) return 1;
  return 0;
}

static int controller(const loop_t *L, const double *data, double t, const double *y,
                      const double *xc, double *xc_next, double *tau, double *cond) {
#ifdef ZD_PROGRAM
  /* the controller's generated sample (its SampleProgram) */
  double out[ZD_OUT_SIZE], tv[1] = {t};
  ZD_PROGRAM(ZD_KT, tv, y, xc, data + ZD_DATA, out);
  for (int i = 0; i < NL; i++) tau[i] = out[ZD_OUT_TAU + i];
  for (int i = 0; i < ZD_NC; i++) xc_next[i] = out[ZD_OUT_XC_NEXT + i];
  *cond = out[ZD_OUT_COND];
  return (int)out[ZD_OUT_STATUS];
#else
  (void)data;
  return flexible_controller(L, t, y, xc, xc_next, tau, cond);
#endif
}

/* ------------------------------------------------------------- entry points */
void run_samples(const double *data, double *state, const double *span, double *rec,
                 double *info) {
  loop_t L;
  parse(data, &L);
  double *X = state, *xc = state + NX, *u_held = state + NX + 2;
  long k0 = (long)span[0], count = (long)span[1], last = (long)span[2], nrhs = 0;
  const int row = 1 + NX + NL + NY;
  int status = 0;
  long written = 0;
  double t_fail = 0.0, cond = 0.0;
  for (long k = k0; k < k0 + count; k++) {
    double t = k * L.T, y[NY], tau[NL], xc_next[NCMAX] = {0.0};
    double *out = rec + written * row;
    measure(&L, X, u_held, y);
    if (k == 0) {               /* the controller's initial state */
#ifdef ZD_PROGRAM
      ZD_INIT(y, data + ZD_DATA, xc);
#else
      xc[0] = y[NX + 4]; xc[1] = y[NX + 5];     /* the force */
#endif
    }
    int bad = controller(&L, data, t, y, xc, xc_next, tau, &cond);
    out[0] = t;
    memcpy(out + 1, X, NX * sizeof(double));
    memcpy(out + 1 + NX, bad ? u_held : tau, NL * sizeof(double));
    memcpy(out + 1 + NX + NL, y, NY * sizeof(double));
    written++;
    if (bad) { status = bad == 1 ? 1 : 5; t_fail = t; break; }
    if (k == last) { status = 4; break; }
    for (int i = 0; i < NCMAX; i++) xc[i] = xc_next[i];
    memcpy(u_held, tau, NL * sizeof(double));
    double Xn[NX];
    memcpy(Xn, X, sizeof Xn);
    if (integrate(&L, t, t + L.T, Xn, u_held, L.fixed, &nrhs)) {
      status = 2; t_fail = t; break;
    }
    memcpy(X, Xn, sizeof Xn);
    int out_of_bounds = 0;
    for (int i = 0; i < NX; i++) if (!(fabs(X[i]) <= L.bounds[i])) out_of_bounds = 1;
    if (out_of_bounds) { status = 3; t_fail = t; break; }
  }
  info[0] = (double)written; info[1] = status; info[2] = t_fail; info[3] = cond;
  info[4] = (double)nrhs;
}

void loop_integrate(const double *data, const double *u, double *span, double *X) {
  loop_t L;
  long nrhs = 0;
  parse(data, &L);
  int status = integrate(&L, span[0], span[1], X, u, (int)span[2], &nrhs);
  span[3] = status ? -1.0 : (double)nrhs;
}

void loop_controller(const double *data, const double *y, const double *xc, double *out) {
  loop_t L;
  parse(data, &L);
  long reps = (long)xc[2];
  double cond = 0.0;
  int bad = 0;
  for (long i = 0; i < reps; i++)
    bad = controller(&L, data, xc[3], y, xc, out + NL, out, &cond);
  out[NL + 2] = bad;
  out[NL + 3] = cond;
}
"""
