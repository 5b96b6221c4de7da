"""The flexible hybrid controller's sample, written once: eqs (11)–(24) as a program.

:func:`sample_program` is the one definition of
:class:`~zerodyn.control.flexible.FlexibleHybridController`'s sample (under
approximations 5 and 6, as that class documents them); the compiled loop runs it and
so does the controller's Python ``step``
(:class:`~zerodyn.control.library.GeneratedSample`). Beside it: what it reads
(:func:`data_block`, :func:`input_layout`), what it writes (:func:`output_layout`),
the kernels it calls (:func:`loop_calls`) and its initial state
(:func:`initial_program`).

References
----------
Paper eqs (11)–(24); ERRATA.md.
"""

from __future__ import annotations

import functools

from zerodyn.control.force_rate import estimator_expressions
from zerodyn.plant import measurement_layout

__all__ = ["loop_calls", "data_block", "input_layout", "output_layout", "initial_program",
           "sample_program"]


def loop_calls(n_links: int) -> tuple:
    """The kernels the flexible controller's sample calls, in the order of its table.

    Parameters
    ----------
    n_links : int
        Number of links n.

    Returns
    -------
    tuple of str
        The arm's ``hybrid_full``, the constraint's ``frame4`` and the desired-motion
        kernels ``traj4_position``, ``traj2_force``, ``traj4_extra<j>``.
    """
    return (("hybrid_full", "frame4", "traj4_position", "traj2_force")
            + tuple(f"traj4_extra{j}" for j in range(n_links - 2)))


@functools.lru_cache(maxsize=None)
def data_block(n_links: int, n_params: int):
    """The flexible controller's block of the compiled loop's data
    (:func:`zerodyn.symbolic.loop.data_layout`), what its sample reads as ``d``.

    Parameters
    ----------
    n_links : int
        Number of links n (N = 3n coordinates).
    n_params : int
        Length of the model's parameter vector.

    Returns
    -------
    Layout
        ``max_condition``, ``zero_rtol``, the force-rate estimator (``fr_method``, the
        index in :data:`~zerodyn.control.force_rate.FORCE_RATE_METHODS`, ``cutoff``,
        ``alpha`` = 1 − e^{−ω_c T}, ``fr_period``), ``damped`` and the model's ``p``,
        ``K`` (N, N) and ``Cd`` (N, N), the line's ``E``, ``Eit`` = E⁻ᵀ and ``s_off``,
        the servo ``gains`` (K_Pt, K_Pa, K_Pv, K_Pp, K_Fv, K_Fp) and ``egains`` (K_Ev,
        K_Ep), the desired ``position`` (4 derivatives) and ``force`` (2), and per
        extra output ``extra<j>``: ``degree``, ``c`` (N) and its ``trajectory`` (4).
    """
    from zerodyn.symbolic.layout import Layout
    from zerodyn.symbolic.loop import trajectory_layout

    N = 3 * n_links
    extra = tuple((f"extra{j}", Layout("extra", (("degree", ()), ("c", (N,)),
                                                 ("trajectory", trajectory_layout(4)))))
                  for j in range(n_links - 2))
    return Layout("flexible", (("max_condition", ()), ("zero_rtol", ()),
                               ("fr_method", ()), ("cutoff", ()), ("alpha", ()),
                               ("fr_period", ()), ("damped", ()), ("p", (n_params,)),
                               ("K", (N, N)), ("Cd", (N, N)), ("E", (2, 2)),
                               ("Eit", (2, 2)), ("s_off", ()), ("gains", (6,)),
                               ("egains", (2,)), ("position", trajectory_layout(4)),
                               ("force", trajectory_layout(2))) + extra)


@functools.lru_cache(maxsize=None)
def input_layout(n_links: int):
    """The ``ext`` input of the flexible controller's sample: what a caller may impose.

    Parameters
    ----------
    n_links : int
        Number of links n.

    Returns
    -------
    Layout
        ``use_Fdot`` (1: take ``Fdot`` instead of the estimator's, which then keeps its
        state), ``Fdot`` (2), ``use_servo`` (1: take ``servo`` = (u_P, u_F, one per
        extra output) instead of the servos of eq (24)) and ``servo`` (n).
    """
    from zerodyn.symbolic.layout import Layout

    return Layout("ext", (("use_Fdot", ()), ("Fdot", (2,)), ("use_servo", ()),
                          ("servo", (n_links,))))


@functools.lru_cache(maxsize=None)
def output_layout(n_links: int):
    """What the flexible controller's sample writes.

    Parameters
    ----------
    n_links : int
        Number of links n.

    Returns
    -------
    Layout
        ``tau`` (n), ``xc_next`` (2), ``status`` (0; 1: the decoupling matrix is
        singular or τ not finite), ``cond`` and ``signals``: the servo signals of
        :meth:`~zerodyn.control.flexible.FlexibleHybridController.servo_signals` and, per extra output, its
        measured derivatives ``e`` (4, the first ``degree`` used), desired ``e_d`` (5),
        servo input ``u`` and ``degree``.
    """
    from zerodyn.symbolic.layout import Layout

    m = n_links - 2
    sig = Layout("signals", (("y_P", (4,)), ("y_Pd", (5,)), ("f_F", (2,)), ("f_Fd", (3,)),
                             ("u_P", ()), ("u_F", ()), ("Fdot", (2,)), ("r", (2,)),
                             ("rd", (2,)), ("rdd", (2,)), ("rddd", (2,)), ("E", (2, 2)),
                             ("E1", (2, 2)), ("E2", (2, 2)), ("E3", (2, 2)),
                             ("Eit", (2, 2)), ("Eit1", (2, 2)), ("Eit2", (2, 2)),
                             ("e", (m, 4)), ("e_d", (m, 5)), ("u", (m,)),
                             ("degree", (m,))))
    return Layout("out", (("tau", (n_links,)), ("xc_next", (2,)), ("status", ()),
                          ("cond", ()), ("signals", sig)))


def initial_program(n_links: int, n_params: int):
    """The flexible controller's initial state as a program: the force-rate
    estimator's (the first force sample; unused by the ``ideal`` estimator).

    Parameters
    ----------
    n_links : int
        Number of links n.
    n_params : int
        Length of the model's parameter vector.

    Returns
    -------
    SampleProgram
        ``ctl_flexible_init(y, d, xc)``.
    """
    from zerodyn.symbolic.layout import Layout
    from zerodyn.symbolic.sample_program import SampleProgram

    data = data_block(n_links, n_params)
    prog = SampleProgram("ctl_flexible_init", [("y", measurement_layout(n_links).vector),
                                               ("d", data)],
                         Layout("xc", (("xe", (2,)),)), {})
    prog.output({"xe": prog.inputs["y"]["force"]})
    return prog



def sample_program(n_links: int, n_params: int, kernels: dict):
    """The flexible hybrid controller's sample, written once
    (:class:`~zerodyn.symbolic.sample_program.SampleProgram`): eqs (11)–(24) under
    approximations 5 and 6 as
    :class:`~zerodyn.control.flexible.FlexibleHybridController` documents them.

    Inputs ``t``, ``y`` (the measurement), ``xc`` (the force-rate estimator's state),
    ``d`` (:func:`data_block`) and ``ext`` (:func:`input_layout`); it calls
    ``hybrid_full``, the constraint's ``frame4`` and the desired motions, and writes
    :func:`output_layout`. Every expression is evaluated in the order it is written
    here (``exact``): the rounding is that of the formulas as written.

    Parameters
    ----------
    n_links : int
        Number of links n.
    n_params : int
        Length of the model's parameter vector.
    kernels : dict
        The kernels it may call (name -> (args, outputs)).

    Returns
    -------
    SampleProgram
    """
    import sympy as sp

    from zerodyn.symbolic.layout import Layout
    from zerodyn.symbolic.sample_program import (SampleProgram, block_entries, dot, isfinite,
                                                 not_le)
    from zerodyn.constraints import FRAME4_KERNEL
    from zerodyn.trajectories import trajectory_kernel

    n, N = n_links, 3 * n_links
    m = n - 2
    data = data_block(n, n_params)
    kernels = dict(kernels, frame4=FRAME4_KERNEL, traj4_position=trajectory_kernel(4),
                   traj2_force=trajectory_kernel(2),
                   **{f"traj4_extra{j}": trajectory_kernel(4) for j in range(m)})
    prog = SampleProgram("ctl_flexible",
                         [("t", Layout("t", (("t", ()),))),
                          ("y", measurement_layout(n).vector),
                          ("xc", Layout("xc", (("xe", (2,)),))), ("d", data),
                          ("ext", input_layout(n))],
                         output_layout(n), kernels, loop_calls(n))
    t = prog.inputs["t"]["t"][0]
    y, d, ext = prog.inputs["y"], prog.inputs["d"], prog.inputs["ext"]
    xe = prog.inputs["xc"]["xe"]
    x, xd, r, rd, F = (list(y[k]) for k in ("x", "xd", "tip", "tip_velocity", "force"))
    G, Ge = list(d["gains"]), list(d["egains"])
    method = d["fr_method"][0]
    # the force-rate estimator (zerodyn.control.force_rate); a given Fdot (ext) leaves
    # its state alone
    est, est_next = estimator_expressions(method, F, list(y["force_rate"]), list(xe),
                                          d["fr_period"][0], d["cutoff"][0], d["alpha"][0])
    with sp.evaluate(False):
        given = ext["use_Fdot"][0] > 0.5
        Fdot = prog.let("Fdot", [sp.Piecewise((ext["Fdot"][i], given), (est[i], True))
                                 for i in range(2)], exact=True)
        xc_next = prog.let("xcn", [sp.Piecewise((xe[i], given), (est_next[i], True))
                                   for i in range(2)], exact=True)
    o = prog.call("hybrid_full", x, xd, F, list(Fdot), d["p"], d["K"])
    JF, Jt, v1, dec, w0 = o["J_F"], o["J_tilde"], o["v1"], o["decoupling"], o["w"]
    g, r3, Mi, J0, wd, wdd, dw = (o["g"], o["r3"], o["M0_inv"], o["J0"], o["w_dot"],
                                  o["w_ddot"], o["dw_dx"])
    fr = prog.call("frame4", r, rd, list(g), list(r3),
                   list(d["E"]) + list(d["Eit"]) + [d["s_off"][0]])
    s, E, E1, E2, E3 = fr["s"][0], fr["E"], fr["E1"], fr["E2"], fr["E3"]
    Ei, Ei1, Ei2 = fr["Eit"], fr["Eit1"], fr["Eit2"]
    yd = prog.call("traj4_position", [t], block_entries(d, "position"))["d"]
    fd = prog.call("traj2_force", [t], block_entries(d, "force"))["d"]
    use_servo = ext["use_servo"][0] > 0.5
    with sp.evaluate(False):
        yv = prog.let("yv", [
            s, dot(E[0, :], rd), dot(E[0, :], g) + dot(E1[0, :], rd),
            dot(E[0, :], r3) + (2 * dot(E1[0, :], g) + dot(E2[0, :], rd))], exact=True)
        u_P = yd[4] + G[0] * (yd[3] - yv[3]) + G[1] * (yd[2] - yv[2]) \
            + G[2] * (yd[1] - yv[1]) + G[3] * (yd[0] - yv[0])
        f1 = dot(Ei[1, :], F)
        fdot1 = dot(Ei1[1, :], F) + dot(Ei[1, :], Fdot)
        f = prog.let("f", [f1, fdot1], exact=True)
        u_F = fd[2] + G[4] * (fd[1] - f[1]) + G[5] * (fd[0] - f[0])
        u = prog.let("u", [sp.Piecewise((ext["servo"][0], use_servo), (u_P, True)),
                           sp.Piecewise((ext["servo"][1], use_servo), (u_F, True))],
                     exact=True)
        # eqs (18)-(19): r2d⁽⁴⁾ from E r⁽⁴⁾ + 3Ė r⃛ + 3Ë r̈ + E⃛ ṙ = [u_P, 0], and F̈_d
        c = [u[0] - (3 * dot(E1[0, :], r3) + (3 * dot(E2[0, :], g) + dot(E3[0, :], rd))),
             sp.Float(0.0) - (3 * dot(E1[1, :], r3) + (3 * dot(E2[1, :], g)
                                                       + dot(E3[1, :], rd)))]
        det = E[0, 0] * E[1, 1] - E[0, 1] * E[1, 0]
        r4d = prog.let("r4d", [(E[1, 1] * c[0] - E[0, 1] * c[1]) / det,
                               (E[0, 0] * c[1] - E[1, 0] * c[0]) / det], exact=True)
        h = [sp.Float(0.0) - (dot(Ei2[0, :], F) + 2 * dot(Ei1[0, :], Fdot)),
             u[1] - (dot(Ei2[1, :], F) + 2 * dot(Ei1[1, :], Fdot))]
        Fdd = prog.let("Fdd", [dot(E[:, 0], h), dot(E[:, 1], h)], exact=True)
        damped = d["damped"][0] > 0.5
        cx = [dot(d["Cd"][i, :], xd) for i in range(N)]
        w = prog.let("w", [sp.Piecewise((w0[i] + dot(Mi[i, :], cx), damped), (w0[i], True))
                           for i in range(N)], exact=True)
        b = [r4d[rr] - dot(JF[rr, :], Fdd) + dot(Jt[rr, :], w) - v1[rr] for rr in range(2)]
    rows, extra = [list(dec[0, :]), list(dec[1, :])], {"e": [], "e_d": [], "u": [],
                                                       "degree": []}
    bad_degree = []
    if m:
        with sp.evaluate(False):
            scale = prog.let("scale", [sp.sqrt(dot([Mi[i, j] for i in range(N)
                                                    for j in range(n)],
                                                   [Mi[i, j] for i in range(N)
                                                    for j in range(n)]))], exact=True)[0]
    for e in range(m):
        ce = list(d[f"extra{e}.c"])
        deg = d[f"extra{e}.degree"][0]
        ed = prog.call(f"traj4_extra{e}", [t],
                       block_entries(d, f"extra{e}.trajectory"))["d"]
        with sp.evaluate(False):
            ev = prog.let(f"ev{e}", [dot(ce, x), dot(ce, xd), -dot(ce, w0), -dot(ce, wd)],
                          exact=True)
            u2 = ed[2] + Ge[0] * (ed[1] - ev[1]) + Ge[1] * (ed[0] - ev[0])
            u4 = ed[4] + G[0] * (ed[3] - ev[3]) + G[1] * (ed[2] - ev[2]) \
                + G[2] * (ed[1] - ev[1]) + G[3] * (ed[0] - ev[0])
            ue = prog.let(f"ue{e}", [sp.Piecewise((ext["servo"][2 + e], use_servo),
                                                  (u2, deg < 3), (u4, True))],
                          exact=True)[0]
            row2 = prog.let(f"rowa{e}", [dot(ce, Mi[:, j]) for j in range(n)], exact=True)
            nc = sp.sqrt(dot(ce, ce))
            measured2 = prog.let(f"deg{e}", [sp.Piecewise(
                (1, sp.sqrt(dot(row2, row2)) > d["zero_rtol"][0] * nc * scale),
                (0, True))], exact=True)[0]
            dG = prog.let(f"dG{e}", [-dot(ce, dw[:, j]) for j in range(N)], exact=True)
            cMi = [dot(ce, Mi[:, j]) for j in range(N)]
            row4 = [dot(dG, Mi[:, j]) for j in range(n)]
            two = measured2 > 0.5
            rows.append([sp.Piecewise((row2[j], two), (row4[j], True)) for j in range(n)])
            drift = sp.Piecewise((-dot(ce, w), two),
                                 (-dot(dG, w0) - dot(ce, wdd), True))
            Fr = [sp.Piecewise((0, two), (-dot(cMi, J0[k, :]), True)) for k in range(2)]
            b.append(ue - drift - (Fr[0] * Fdd[0] + Fr[1] * Fdd[1]))
            bad_degree.append(sp.Or(sp.And(two, deg > 3), sp.And(sp.Not(two), deg < 3)))
        extra["e"].append(list(ev))
        extra["e_d"].append(list(ed))
        extra["u"].append(ue)
        extra["degree"].append(sp.Piecewise((2, measured2 > 0.5), (4, True)))
    if m == 0:
        A = dec
        with sp.evaluate(False):
            fro2 = A[0, 0] * A[0, 0] + A[0, 1] * A[0, 1] + A[1, 0] * A[1, 0] \
                + A[1, 1] * A[1, 1]
            detA = sp.Abs(A[0, 0] * A[1, 1] - A[0, 1] * A[1, 0])
            fr2 = prog.let("fro", [fro2, detA], exact=True)
            xq = fr2[0] * fr2[0] - sp.Float(4.0) * fr2[1] * fr2[1]
            cond = prog.let("cond", [sp.Piecewise(
                (sp.oo, sp.Or(sp.Eq(fr2[1], 0), sp.Not(isfinite(fr2[0])))),
                ((fr2[0] + sp.sqrt(sp.Piecewise((xq, xq > 0), (sp.Float(0.0), True))))
                 / (sp.Float(2.0) * fr2[1]), True))], exact=True)[0]
            bb = prog.let("b", b, exact=True)
            dd = A[0, 0] * A[1, 1] - A[0, 1] * A[1, 0]
            tau = prog.let("tau", [(A[1, 1] * bb[0] - A[0, 1] * bb[1]) / dd,
                                   (A[0, 0] * bb[1] - A[1, 0] * bb[0]) / dd], exact=True)
        singular = not_le(cond, d["max_condition"][0])
    else:
        with sp.evaluate(False):
            tau, cond = prog.solve("tau", sp.Matrix(rows), sp.Matrix(b), scale_rows=True,
                                   exact=True)
        singular = sp.Or(not_le(cond, d["max_condition"][0]), *bad_degree)
        cond = sp.Piecewise((sp.oo, sp.Or(*bad_degree)), (cond, True))
    status = sp.Piecewise((1, singular), (1, sp.Not(sp.And(*[isfinite(v) for v in tau]))),
                          (0, True))
    out = {"tau": tau, "xc_next": xc_next, "status": status, "cond": cond,
           "signals.y_P": yv, "signals.y_Pd": yd, "signals.f_F": f, "signals.f_Fd": fd,
           "signals.u_P": u[0], "signals.u_F": u[1], "signals.Fdot": Fdot,
           "signals.r": r, "signals.rd": rd, "signals.rdd": g, "signals.rddd": r3,
           "signals.E": E, "signals.E1": E1, "signals.E2": E2, "signals.E3": E3,
           "signals.Eit": Ei, "signals.Eit1": Ei1, "signals.Eit2": Ei2}
    for key in ("e", "e_d", "u", "degree"):
        out[f"signals.{key}"] = extra[key] if m else []
    prog.output(out)
    return prog
