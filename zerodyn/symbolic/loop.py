"""The sampled-data closed loop in C: generic loop machinery around generated samples.

Every controller has a loop library of its own per number of links
(:func:`load_loop`, cached by :func:`zerodyn.symbolic.codegen.build_or_load`; the arm's
library holds no loop, :func:`native_specs`). It holds the generic machinery, written
once for any ``n`` and any controller: the zero-order hold, DOP853 restarted every
sample (:mod:`zerodyn.symbolic.dop853`) on the arm's generated kernel ``plant_line``
(eq 7 with the line contact), the chunks with their status and state bounds. Every
other part of the loop is generated from its one definition (a
:class:`~zerodyn.symbolic.sample_program.SampleProgram`): the controller's sample and its
initial state (e.g. :func:`zerodyn.control.flexible_sample.sample_program`,
:func:`zerodyn.control.rigid.sample_program`), the measurement
(:func:`zerodyn.plant.measurement_program`), the polynomial desired motions (``poly0``,
``poly2``, ``poly4`` of :func:`zerodyn.trajectories.polynomial_program`) and a straight
line's frames (``line_frame``, ``line_frame4``). They call the arm's kernels
(``plant_line``, ``dynamics``, ``rigid``, ``hybrid_full``) through kernel tables bound
when the library is loaded (``loop_bind``). Sizes and offsets come from the arm's
kernel layouts and the named layouts of :func:`data_layout` and of the programs'
inputs and outputs.

``run_samples(data, state, span, records, info)``
    Advances the loop of :func:`zerodyn.simulation.simulate_sampled` over the samples
    ``k = k0 … k0 + count − 1`` of ``span`` (``last`` is the last sample of the run,
    recorded but not integrated past). Per sample tₖ = kT: measure the plant under the
    held torque, run the controller's generated sample, record, hold the torque and
    integrate the plant over [tₖ, tₖ + T] by DOP853 (:mod:`zerodyn.symbolic.dop853`)
    restarted at tₖ exactly as ``scipy.integrate.solve_ivp`` restarts it: the same
    initial step selection, error norm, step-size control and smallest step; then
    compare ``abs(X)`` with the state bounds. ``state`` (:func:`state_layout`: the
    plant's state, the controller's, the held torque) is updated in place;
    ``records`` receives one row of :func:`record_layout` per sample; ``info`` the
    rows written, the status, the time and condition number of a failed sample and
    the right-hand-side calls. Status 0: the chunk completed; 1: the controller found
    its matrix (J̃_P M0⁻¹ D, E Jr, with the extra rows) singular, its row holds the
    previous torque; 2: the integrator's step fell below 10 ulp of t; 3: the state
    left its bounds after the sample (the state returned is that one); 4: the run's
    last sample was recorded; 5: the controller returned a non-finite torque (its row
    holds the previous torque).
``loop_integrate(data, u, span, X)``
    The plant under the held torque ``u`` from ``t0`` to ``t1`` of ``span``, in
    place; ``fixed`` = 0 for the adaptive DOP853 above, m > 0 for m fixed steps (the
    convergence test of the integrator's order); ``n_rhs`` receives the number of
    right-hand-side calls.
``loop_measure(data, X, u, y)``
    The generated measurement of the plant state ``X`` under the held torque ``u``.
``loop_controller(data, y, xc, out)``
    The controller's sample ``repeat`` times (for timing) at ``t`` from the
    measurement ``y`` and controller state of ``xc``; ``out`` holds τ, the next
    state, the status and the condition number.
``ctl_step(kt, t, y, xc, d[, ext], out)``
    The controller's generated sample alone, with the kernel table ``kt`` and its data
    block ``d``: the Python ``step`` of the controller (:mod:`zerodyn.control.library`).

The ``span``, ``info``, ``xc`` and ``out`` vectors of these entry points are the
named layouts of :func:`entry_layouts`.

The layout of ``data`` is :func:`data_layout`: the loop's own block
(:func:`loop_layout`) and the controller's, which its class defines (``data_block``,
:class:`zerodyn.control.library.GeneratedSample`);
:func:`zerodyn.simulation.compiled_loop_data` packs it by name, the generated sample
reads its block through its input symbols and the loop's body through the offset
macros generated from the same layouts (so do ``state`` and ``records``).
"""

from __future__ import annotations

import functools
from dataclasses import dataclass

from zerodyn.symbolic.codegen import KernelSpec
from zerodyn.symbolic.layout import Layout

__all__ = ["native_specs", "LoopParts", "loop_layout", "loop_specs", "load_loop",
           "loop_source", "data_layout", "state_layout", "record_layout", "trajectory_layout",
           "NCOEF", "NCMAX"]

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
def data_layout(n_links: int, n_params: int, controller: Layout) -> Layout:
    """The layout of the compiled loop's ``data`` for one controller.

    Parameters
    ----------
    n_links : int
        Number of links n (N = 3n coordinates).
    n_params : int
        Length of the model's parameter vector.
    controller : Layout
        The controller's own block, as its class defines it (``data_block(n,
        n_params)``, e.g. :func:`zerodyn.control.flexible_sample.data_block`).

    Returns
    -------
    Layout
        ``loop`` (:func:`loop_layout`: the sampling period, tolerances, fixed steps,
        state bounds and the plant's parameters and environment), then ``controller``.
    """
    return Layout("data", (("loop", loop_layout(n_links, n_params)),
                           ("controller", controller)))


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


#: Largest controller state the loop holds (``state = [X, xc (NCMAX), u]``).
NCMAX = 2


@dataclass(frozen=True)
class LoopParts:
    """What the generic loop is compiled with: the generated parts of one closed loop.

    Attributes
    ----------
    name : str
        The controller's name (tag of its cache entry).
    data : Layout
        The loop's ``data``: a ``loop`` block (:func:`loop_layout`) then the
        controller's block ``controller``.
    n_states : int
        Length of the controller's state (at most :data:`NCMAX`).
    n_ext : int
        Length of the sample's further input ``ext`` (0: none; the loop passes zeros).
    program : callable
        ``program() -> SampleProgram`` of the controller's sample: inputs ``t``, ``y``,
        ``xc``, ``d`` (its data block) and, with ``n_ext``, ``ext``; its output layout
        has ``tau``, ``xc_next``, ``status`` (0; 1: singular; 2: a non-finite torque)
        and ``cond``.
    init : callable
        ``init() -> SampleProgram`` of its initial state from ``y`` and ``d``.
    measure : callable
        ``measure() -> SampleProgram`` of the measurement from ``X``, ``u`` and the
        plant's ``p`` and ``env`` (the loop block's, consecutive).
    kernels : callable
        ``kernels() -> list of SampleProgram``: the generated kernels the sample's
        table may hold (a line's frame, the polynomial desired motions), exported.
    bind : tuple of (str, str)
        Per kernel of the sample's table (in its order) the function the loop binds:
        an arm kernel's name or one of ``kernels``.
    measure_calls : tuple of str
        The arm kernels the measurement calls, in the order of its table.
    measurement : Layout
        What the measurement writes (``y``, what the sample reads).
    """

    name: str
    data: Layout
    n_states: int
    n_ext: int
    program: object
    init: object
    measure: object
    kernels: object
    bind: tuple
    measure_calls: tuple
    measurement: Layout

    def arm_kernels(self, lay: dict) -> tuple:
        """The arm library's kernels the loop binds, in the order ``loop_bind`` takes
        them: ``plant_line`` (the integrator's right-hand side), the measurement's and
        the sample's.

        Parameters
        ----------
        lay : dict
            The arm library's kernel layouts (name -> (args, outputs)).

        Returns
        -------
        tuple of str
        """
        names = ["plant_line", *self.measure_calls, *(fn for _, fn in self.bind if fn in lay)]
        return tuple(dict.fromkeys(names))


@functools.lru_cache(maxsize=None)
def state_layout(n_links: int) -> Layout:
    """The ``state`` that ``run_samples`` advances in place.

    Parameters
    ----------
    n_links : int
        Number of links n.

    Returns
    -------
    Layout
        ``X`` (6n, the plant's state), ``xc`` (:data:`NCMAX`, the controller's state,
        its first entries used) and ``u`` (n, the torque held since the last sample).
    """
    N = 3 * n_links
    return Layout("state", (("X", (2 * N,)), ("xc", (NCMAX,)), ("u", (n_links,))))


@functools.lru_cache(maxsize=None)
def record_layout(n_links: int, measurement: Layout) -> Layout:
    """One row of the ``records`` that ``run_samples`` writes per sample.

    Parameters
    ----------
    n_links : int
        Number of links n.
    measurement : Layout
        The measurement's layout.

    Returns
    -------
    Layout
        ``t``, ``X`` (6n), ``tau`` (n: the torque of the sample, or the held one when
        the controller failed) and ``y`` (the measurement).
    """
    N = 3 * n_links
    return Layout("record", (("t", ()), ("X", (2 * N,)), ("tau", (n_links,)),
                             ("y", (measurement.size,))))


@functools.lru_cache(maxsize=None)
def entry_layouts(n_links: int) -> dict:
    """The small vectors the loop's entry points take and fill, by name.

    Parameters
    ----------
    n_links : int
        Number of links n.

    Returns
    -------
    dict of str -> Layout
        ``run`` (the ``span`` of ``run_samples``: ``k0``, ``count``, ``last``),
        ``info`` (what it reports: ``rows``, ``status``, ``t``, ``condition``,
        ``n_rhs``), ``interval`` (the ``span`` of ``loop_integrate``: ``t0``, ``t1``,
        ``fixed``; ``n_rhs`` written back, −1 for a failed step), ``step_in`` and
        ``step_out`` (``loop_controller``: ``xc`` (:data:`NCMAX`), ``repeat``, ``t``;
        ``tau`` (n), ``xc_next`` (:data:`NCMAX`), ``status``, ``condition``).
    """
    def scalars(name, *keys):
        return Layout(name, tuple((k, ()) for k in keys))

    return dict(
        run=scalars("run", "k0", "count", "last"),
        info=scalars("info", "rows", "status", "t", "condition", "n_rhs"),
        interval=scalars("interval", "t0", "t1", "fixed", "n_rhs"),
        step_in=Layout("step_in", (("xc", (NCMAX,)), ("repeat", ()), ("t", ()))),
        step_out=Layout("step_out", (("tau", (n_links,)), ("xc_next", (NCMAX,)),
                                     ("status", ()), ("condition", ()))))


def loop_layout(n_links: int, n_params: int) -> Layout:
    """The loop's own block of ``data``.

    Parameters
    ----------
    n_links : int
        Number of links n.
    n_params : int
        Length of the model's parameter vector.

    Returns
    -------
    Layout
        ``T``, ``rtol``, ``atol``, ``fixed``, ``bounds`` (6n) and the plant's ``p`` and
        ``env`` (of ``plant_line``).
    """
    N = 3 * n_links
    return Layout("loop", (("T", ()), ("rtol", ()), ("atol", ()), ("fixed", ()),
                           ("bounds", (2 * N,)), ("p", (n_params,)),
                           ("env", (2 * N * N + 5,))))


def loop_specs(lay: dict, n_links: int, parts: LoopParts, *, symbolic: bool,
               exported=()) -> list[KernelSpec]:
    """The functions of the loop library of one controller.

    Parameters
    ----------
    lay : dict
        The arm library's kernel layouts (name -> (args, outputs)).
    n_links : int
        Number of links n.
    parts : LoopParts
        The generated parts.
    symbolic : bool, keyword-only
        Generate the C source (for a build); False gives the layout only.
    exported : sequence of (str, tuple, tuple), keyword-only
        The generated kernels' names and layouts (known without building them).

    Returns
    -------
    list of KernelSpec
        All native: ``run_samples`` (holding the source), ``loop_integrate``,
        ``loop_controller``, ``loop_bind(arm kernels)``, ``ctl_step(kt, t, y, xc, d[,
        ext], out)`` (the sample with the kernel table ``kt``) and the exported
        kernels.
    """
    n, ny = n_links, parts.measurement.size
    source = loop_source(lay, n, parts) if symbolic else ""
    ext = (("ext", parts.n_ext),) if parts.n_ext else ()
    io = entry_layouts(n)
    return ([KernelSpec("run_samples", (("data", 0), ("state", 0), ("span", io["run"].size),
                                        ("records", 0)), (("info", (io["info"].size,)),),
                        source=source, native=True),
             KernelSpec("loop_integrate", (("data", 0), ("u", n),
                                           ("span", io["interval"].size)),
                        (("X", (6 * n,)),), native=True),
             KernelSpec("loop_controller", (("data", 0), ("y", ny),
                                            ("xc", io["step_in"].size)),
                        (("out", (io["step_out"].size,)),), native=True),
             KernelSpec("loop_measure", (("data", 0), ("X", 6 * n), ("u", n)),
                        (("y", (ny,)),), native=True),
             KernelSpec("loop_bind", (), (("arm", (len(parts.arm_kernels(lay)),)),),
                        native=True),
             KernelSpec("ctl_step", (("kt", 0), ("t", 1), ("y", ny),
                                     ("xc", parts.n_states), ("d", 0)) + ext,
                        (("out", (0,)),), native=True)]
            + [KernelSpec(name, args, outs, native=True) for name, args, outs in exported])


def load_loop(n_links: int, arm_library, parts: LoopParts, *, sources: str, exported=(),
              progress=None):
    """The compiled loop library of one controller, built on first use and cached
    (:func:`zerodyn.symbolic.codegen.build_or_load`), its kernels bound to the arm's.

    Parameters
    ----------
    n_links : int
        Number of links n.
    arm_library : CompiledLibrary
        The arm's kernels (:func:`zerodyn.model.load_kernels`).
    parts : LoopParts
        The generated parts.
    sources : str, keyword-only
        The text of every module that defines the parts; part of the cache key with
        this module's, the generator's and the arm's kernel layouts.
    exported : sequence of (str, tuple, tuple), keyword-only
        As :func:`loop_specs`.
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
        encoding="utf-8") for m in ("loop", "dop853", "sample_program", "layout")]
    definition = "\n".join([f"sampled-data loop, n_links = {n_links}, {parts.name}",
                             repr(sorted(lay.items())), repr(parts.bind),
                             parts.data.describe(), sources] + own)
    lib = codegen.build_or_load(
        f"loop{n_links}-{parts.name}", definition,
        functools.partial(loop_specs, lay, n_links, parts, exported=tuple(exported)),
        progress=progress)
    arm = parts.arm_kernels(lay)
    table = (ctypes.c_void_p * len(arm))(*[
        ctypes.cast(arm_library.function(k), ctypes.c_void_p).value for k in arm])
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


def loop_source(lay: dict, n_links: int, parts: LoopParts) -> str:
    """The C source of the loop library of one controller for an ``n_links``-link arm.

    Parameters
    ----------
    lay : dict
        The arm library's kernel layouts (sizes and offsets of the kernels the loop
        calls), name -> (args, outputs).
    n_links : int
        Number of links n.
    parts : LoopParts
        The generated parts.

    Returns
    -------
    str
        C: the size and offset macros, the DOP853 tables, the numeric helper, the
        generated programs and the loop's generic body.
    """
    from zerodyn.symbolic import dop853
    from zerodyn.symbolic.sample_program import HELPERS

    n, N = n_links, 3 * n_links
    pl = _offsets(lay["plant_line"][1])
    args = {name: length for name, length in lay["plant_line"][0]}
    meas, prog, first = parts.measure(), parts.program(), parts.init()
    defs = [f"#define NL {n}", f"#define NQ {N}", f"#define NX {2 * N}",
            f"#define NY {parts.measurement.size}", f"#define NCMAX {NCMAX}",
            f"#define PL_QDD {pl['qdd']}", f"#define PL_SIZE {pl['_size']}"]
    defs += parts.data.block("loop").c_defines("DL")
    defs += state_layout(n).c_defines("ST") + record_layout(n, parts.measurement).c_defines(
        "REC")
    for name, prefix in (("run", "RUN"), ("info", "INFO"), ("interval", "IV"),
                         ("step_in", "SI"), ("step_out", "SO")):
        defs += entry_layouts(n)[name].c_defines(prefix)
    if parts.data.block("loop").size != parts.data.offset("controller") or \
            dict(parts.data.block("loop").leaves)["env"][1] != (args["env"],):
        raise ValueError("the loop's data must start with loop_layout")

    def table(name, rows):
        if isinstance(rows[0], tuple):
            body = ",\n".join("  {" + ", ".join(repr(x) for x in r) + "}" for r in rows)
            return f"static const double {name}[{len(rows)}][{len(rows[0])}] = {{\n{body}}};"
        return f"static const double {name}[{len(rows)}] = {{{', '.join(map(repr, rows))}}};"

    tables = [table("RK_A", dop853.A), table("RK_B", dop853.B), table("RK_C", dop853.C),
              table("RK_E3", dop853.E3), table("RK_E5", dop853.E5)]
    if meas.output_layout != parts.measurement:
        raise ValueError("the measurement program does not write the declared layout")
    if tuple(meas.calls) != tuple(parts.measure_calls):
        raise ValueError(f"the measurement's kernel table {meas.calls} is not the declared "
                         f"{list(parts.measure_calls)}")
    arm = parts.arm_kernels(lay)
    # the arm's kernels as function pointers, declared from their layouts
    pointers = ["/* the arm library's kernels, bound by loop_bind */"] + [
        f"static void (*{k})({', '.join(['const double *'] * len(lay[k][0]) + ['double *'])});"
        for k in arm]
    if first.output_layout.size != parts.n_states or parts.n_states > NCMAX:
        raise ValueError(f"{parts.name}: the initial state has {first.output_layout.size} "
                         f"entries, the controller's state {parts.n_states} (at most {NCMAX})")
    if tuple(prog.calls) != tuple(k for k, _ in parts.bind):
        raise ValueError(f"{parts.name}: the sample's kernel table {prog.calls} is not the "
                         f"declared {[k for k, _ in parts.bind]}")
    n_ext = parts.n_ext
    generated = [HELPERS] + [k.c_source() for k in parts.kernels()] + [
        meas.c_source(), prog.c_source(), first.c_source()]
    defs += prog.output_layout.c_defines("ZD_OUT")
    ext_arg = ", ext" if n_ext else ""
    defs += [f"#define ZD_INIT {first.name}", f"#define ZD_NC {parts.n_states}",
             f"#define ZD_NEXT {max(n_ext, 1)}",
             f"#define ZD_DATA {parts.data.offset('controller')}",
             f"#define ZD_MEASURE {meas.name}",
             f"#define ZD_CALL(kt, t, y, xc, d, ext, out) {prog.name}(kt, t, y, xc, d"
             f"{ext_arg}, out)",
             f"static const void *ZD_KT[{max(len(prog.calls), 1)}];",
             f"static const void *ZD_KT_MEASURE[{max(len(meas.calls), 1)}];"]
    bind = [f"  ZD_KT[{i}] = (const void *){fn};" for i, (_, fn) in enumerate(parts.bind)]
    bind += [f"  ZD_KT_MEASURE[{i}] = (const void *){k};" for i, k in enumerate(meas.calls)]
    generated.append(f"""void ctl_step(const void *const *kt, const double *t, const double *y,
              const double *xc, const double *d{', const double *ext' if n_ext else ''},
              double *out) {{
  {prog.name}(kt, t, y, xc, d{ext_arg}, out);
}}""")
    binder = ["void loop_bind(const void **arm) {"]
    binder += [f"  *(const void **)&{k} = arm[{i}];" for i, k in enumerate(arm)]
    binder += bind + ["}"]
    return "\n".join(["/* ---- the sampled-data closed loop (zerodyn.symbolic.loop) ---- */",
                      "#include <string.h>"] + defs + tables + pointers + generated
                     + [_BODY] + binder)


_BODY = r"""
typedef struct {
  double T, rtol, atol;
  int fixed;
  const double *bounds, *p, *env, *plant;
} loop_t;

static void parse(const double *d, loop_t *L) {
  L->T = d[DL_T]; L->rtol = d[DL_RTOL]; L->atol = d[DL_ATOL]; L->fixed = (int)d[DL_FIXED];
  L->bounds = d + DL_BOUNDS; L->p = d + DL_P; L->env = d + DL_ENV; L->plant = d + DL_P;
}

/* ------------------------------------------------------------------ plant */
static void rhs(const loop_t *L, const double *X, const double *u, double *dX) {
  double o[PL_SIZE];
  plant_line(X, X + NQ, u, L->p, L->env, o);
  for (int i = 0; i < NQ; i++) { dX[i] = X[NQ + i]; dX[NQ + i] = o[PL_QDD + i]; }
}

/* y under the held torque: the generated measurement (plant.measurement_program) */
static void measure(const loop_t *L, const double *X, const double *u, double *y) {
  ZD_MEASURE(ZD_KT_MEASURE, X, u, L->plant, y);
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
/* the controller's generated sample (its SampleProgram): 0, 1 (singular; *cond set)
   or 2 (a non-finite torque) */
static int controller(const loop_t *L, const double *data, double t, const double *y,
                      const double *xc, double *xc_next, double *tau, double *cond) {
  (void)L;
  double out[ZD_OUT_SIZE], tv[1] = {t}, ext[ZD_NEXT] = {0.0};
  ZD_CALL(ZD_KT, tv, y, xc, data + ZD_DATA, ext, out);
  for (int i = 0; i < NL; i++) tau[i] = out[ZD_OUT_TAU + i];
  for (int i = 0; i < ZD_NC; i++) xc_next[i] = out[ZD_OUT_XC_NEXT + i];
  *cond = out[ZD_OUT_COND];
  return (int)out[ZD_OUT_STATUS];
}

/* ------------------------------------------------------------- entry points */
void run_samples(const double *data, double *state, const double *span, double *rec,
                 double *info) {
  loop_t L;
  parse(data, &L);
  double *X = state + ST_X, *xc = state + ST_XC, *u_held = state + ST_U;
  long k0 = (long)span[RUN_K0], count = (long)span[RUN_COUNT], last = (long)span[RUN_LAST];
  long nrhs = 0;
  int status = 0;
  long written = 0;
  double t_fail = 0.0, cond = 0.0;
  for (long k = k0; k < k0 + count; k++) {
    double t = k * L.T, y[NY], tau[NL], xc_next[NCMAX] = {0.0};
    double *out = rec + written * REC_SIZE;
    measure(&L, X, u_held, y);
    if (k == 0) ZD_INIT(y, data + ZD_DATA, xc);    /* the controller's initial state */
    int bad = controller(&L, data, t, y, xc, xc_next, tau, &cond);
    out[REC_T] = t;
    memcpy(out + REC_X, X, NX * sizeof(double));
    memcpy(out + REC_TAU, bad ? u_held : tau, NL * sizeof(double));
    memcpy(out + REC_Y, y, NY * sizeof(double));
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
  info[INFO_ROWS] = (double)written; info[INFO_STATUS] = status; info[INFO_T] = t_fail;
  info[INFO_CONDITION] = cond; info[INFO_N_RHS] = (double)nrhs;
}

void loop_integrate(const double *data, const double *u, double *span, double *X) {
  loop_t L;
  long nrhs = 0;
  parse(data, &L);
  int status = integrate(&L, span[IV_T0], span[IV_T1], X, u, (int)span[IV_FIXED], &nrhs);
  span[IV_N_RHS] = status ? -1.0 : (double)nrhs;
}

void loop_measure(const double *data, const double *X, const double *u, double *y) {
  loop_t L;
  parse(data, &L);
  measure(&L, X, u, y);
}

void loop_controller(const double *data, const double *y, const double *xc, double *out) {
  loop_t L;
  parse(data, &L);
  long reps = (long)xc[SI_REPEAT];
  double cond = 0.0;
  int bad = 0;
  for (long i = 0; i < reps; i++)
    bad = controller(&L, data, xc[SI_T], y, xc + SI_XC, out + SO_XC_NEXT, out + SO_TAU,
                     &cond);
  out[SO_STATUS] = bad;
  out[SO_CONDITION] = cond;
}
"""
