"""The compiled kernels of an n-link arm model: which expressions, in which layout.

:func:`kernel_specs` with ``symbolic=False`` returns only the layout (cheap, no
sympy); with ``symbolic=True`` it derives the model of :mod:`zerodyn.symbolic.model`
and fills in the expressions. Every kernel is generated from the symbolic model: the
numerical linear algebra on top of it (Cholesky factorisation, inverse, triangular
solves, the implicit derivatives of M0⁻¹) is written out as straight-line code by
:class:`Program`, so nothing is hand-counted and the layout follows from ``n``.

With ``N = 3n`` coordinates, all kernels take ``q`` (x, shape (N,)) and ``p`` (the
parameter vector of :func:`~zerodyn.symbolic.model.parameter_names`); some take
``qd`` (ẋ).

Kernels
-------
dynamics(q, qd, p)
    M (N, N), h (N,), J (2, N), tip (2,), Jdot_qd (2,) = J̇ẋ — the terms of eq (7).
energy(q, qd, p)
    kinetic (1,) from eq (5) directly, potential (1,) from eq (6).
hybrid(q, p)
    The controller's model under approximation 5 (δ = φ = 0): M0 (N, N) with its
    derivatives dM0 (n, N, N) = ∂M0/∂θk and ddM0 (n, n, N, N) = ∂²M0/∂θk∂θl, and
    J0 (2, N), dJ0 (n, 2, N), ddJ0 (n, n, 2, N) likewise (eq 11).
rigid(q, qd, p)
    The rigid-arm model (θ only, δ = φ = 0) used by the comparison controller:
    Mr (n, n), hr (n,), Jr (2, n), Jr_dot_qd (2,), tip_r (2,).
hybrid_full(q, qd, F, Fdot, p, K)
    The controller's model terms of eqs (11)–(15), as
    :func:`zerodyn.control.flexible.hybrid_terms` defines them: J_F (2, 2),
    J_P (2, N), J_tilde (2, N), v1 (2,), decoupling (2, n) = J̃_P M0⁻¹ D, w (N,),
    g (2,), r3 (2,), M0_inv (N, N), J0 (2, N), and for outputs of the coordinates
    (:mod:`zerodyn.control.outputs`) ẇ (N,), ẅ|ẍ=0,F̈=0 (N,) and ∂w/∂x (N, N) at fixed
    F. ``K`` is the stiffness matrix (N²).
plant_line(q, qd, tau, p, env)
    ẍ of eq (7) with the push-only spring–damper contact behind a straight line
    p(r) = g·r + p0 (|g| = 1): env = [K (N²), C_d (N²), gx, gy, p0, k, c];
    outputs qdd (N,), F (2,), tip (2,), tip_velocity (2,), Jdot_qd (2,), fn (1,),
    pen (1,).

The library also holds the sampled-data closed loop of :mod:`zerodyn.symbolic.loop`
(``run_samples``, ``loop_integrate``, ``loop_controller``), written on top of
``plant_line``, ``dynamics`` and ``hybrid_full``.

M and M0 are symmetric positive definite; both are factorised by Cholesky (a
non-positive pivot gives NaN outputs).
"""

from __future__ import annotations

from zerodyn.symbolic.codegen import KernelSpec

__all__ = ["kernel_specs", "layout", "Program"]


def layout(n_links: int) -> dict:
    """name -> (args, outputs) of every kernel of an ``n_links``-link arm.

    Parameters
    ----------
    n_links : int
        Number of links n (N = 3n coordinates).

    Returns
    -------
    dict of str -> (tuple, tuple)
        Per generated kernel (``dynamics``, ``energy``, ``hybrid``, ``rigid``,
        ``hybrid_full``, ``plant_line``): its input arrays ``(name, length)`` and its
        output blocks ``(name, shape)``, as :class:`~zerodyn.symbolic.codegen.KernelSpec`
        takes them.
    """
    from zerodyn.symbolic.model import parameter_names

    n = n_links
    N = 3 * n
    Q, QD, P = ("q", N), ("qd", N), ("p", len(parameter_names(n)))
    return {
        "dynamics": ((Q, QD, P), (("M", (N, N)), ("h", (N,)), ("J", (2, N)),
                                  ("tip", (2,)), ("Jdot_qd", (2,)))),
        "energy": ((Q, QD, P), (("kinetic", (1,)), ("potential", (1,)))),
        "hybrid": ((Q, P), (("M0", (N, N)), ("dM0", (n, N, N)), ("ddM0", (n, n, N, N)),
                            ("J0", (2, N)), ("dJ0", (n, 2, N)), ("ddJ0", (n, n, 2, N)))),
        "rigid": ((Q, QD, P), (("Mr", (n, n)), ("hr", (n,)), ("Jr", (2, n)),
                               ("Jr_dot_qd", (2,)), ("tip_r", (2,)))),
        "hybrid_full": ((Q, QD, ("F", 2), ("Fdot", 2), P, ("K", N * N)),
                        (("J_F", (2, 2)), ("J_P", (2, N)), ("J_tilde", (2, N)),
                         ("v1", (2,)), ("decoupling", (2, n)), ("w", (N,)), ("g", (2,)),
                         ("r3", (2,)), ("M0_inv", (N, N)), ("J0", (2, N)),
                         ("w_dot", (N,)), ("w_ddot", (N,)), ("dw_dx", (N, N)))),
        "plant_line": ((Q, QD, ("tau", n), P, ("env", 2 * N * N + 5)),
                       (("qdd", (N,)), ("F", (2,)), ("tip", (2,)), ("tip_velocity", (2,)),
                        ("Jdot_qd", (2,)), ("fn", (1,)), ("pen", (1,)))),
    }


def _flat(*blocks):
    """Row-major flattening of matrices and nested lists of matrices."""
    out = []

    def walk(v):
        if hasattr(v, "tolist"):
            v = v.tolist()
        if isinstance(v, (list, tuple)):
            for w in v:
                walk(w)
        else:
            out.append(v)

    walk(list(blocks))
    return tuple(out)


class Program:
    """Straight-line numerical code built from sympy expressions, block by block.

    :meth:`let` names the entries of a matrix expression (a new block of the kernel's
    ``steps``) and returns the matrix of their symbols, so that the next expression is
    written in terms of them; the generated C evaluates the blocks in order.
    """

    def __init__(self):
        import sympy as sp

        self._sp = sp
        self.blocks = []
        self._names = set()

    def let(self, name: str, value):
        """Name the entries of ``value`` (sympy.Matrix) ``name_i_j``; returns their matrix.

        Parameters
        ----------
        name : str
            Prefix of the new symbols; each name is defined once.
        value : sympy.Matrix or matrix-like
            The expressions to name (an entry that already is its symbol is skipped).

        Returns
        -------
        sympy.Matrix
            The symbols ``name_i_j``, in the shape of ``value``.

        Raises
        ------
        ValueError
            If ``name`` is already defined.
        """
        sp = self._sp
        if name in self._names:
            raise ValueError(f"{name!r} is already defined")
        self._names.add(name)
        value = sp.Matrix(value)
        syms = sp.Matrix(value.rows, value.cols,
                         lambda i, j: sp.Symbol(f"{name}_{i}_{j}", real=True))
        self.blocks.append(tuple((syms[i, j], value[i, j]) for i in range(value.rows)
                                 for j in range(value.cols) if syms[i, j] != value[i, j]))
        return syms

    def cholesky(self, name: str, A):
        """Lower factor L of A = L Lᵀ and the reciprocals of its diagonal, as symbols.

        Parameters
        ----------
        name : str
            Prefix of the blocks it defines.
        A : sympy.Matrix, shape (n, n)
            Symmetric positive definite (a non-positive pivot gives NaN in the C).

        Returns
        -------
        L : sympy.Matrix, shape (n, n)
            Lower triangular, entries symbols of the program.
        inv_d : list of sympy.Symbol, length n
            1 / L[j, j].
        """
        sp = self._sp
        n = A.rows
        L = sp.zeros(n, n)
        inv_d = [None] * n
        for j in range(n):
            d = A[j, j] - sum(L[j, k] ** 2 for k in range(j))
            L[j, j] = self.let(f"{name}d{j}", sp.Matrix([[sp.sqrt(d)]]))[0]
            inv_d[j] = self.let(f"{name}i{j}", sp.Matrix([[1 / L[j, j]]]))[0]
            if j + 1 < n:
                col = sp.Matrix([(A[i, j] - sum(L[i, k] * L[j, k] for k in range(j)))
                                 * inv_d[j] for i in range(j + 1, n)])
                col = self.let(f"{name}c{j}", col)
                for i in range(j + 1, n):
                    L[i, j] = col[i - j - 1]
        return L, inv_d

    def cholesky_solve(self, name: str, L, inv_d, b):
        """x = (L Lᵀ)⁻¹ b by forward and back substitution.

        Parameters
        ----------
        name : str
            Prefix of the blocks it defines.
        L, inv_d
            From :meth:`cholesky`.
        b : sympy.Matrix, shape (n, 1)
            Right-hand side.

        Returns
        -------
        sympy.Matrix, shape (n, 1)
            x, as symbols of the program.
        """
        sp = self._sp
        n = L.rows
        y = [None] * n
        for i in range(n):
            y[i] = self.let(f"{name}f{i}", sp.Matrix([[(b[i] - sum(L[i, k] * y[k]
                                                                for k in range(i)))
                                                        * inv_d[i]]]))[0]
        x = [None] * n
        for i in reversed(range(n)):
            x[i] = self.let(f"{name}b{i}", sp.Matrix([[(y[i] - sum(L[k, i] * x[k]
                                                                for k in range(i + 1, n)))
                                                        * inv_d[i]]]))[0]
        return sp.Matrix(x)

    def spd_inverse(self, name: str, L, inv_d):
        """(L Lᵀ)⁻¹ = L⁻ᵀ L⁻¹, with L⁻¹ by forward substitution.

        Parameters
        ----------
        name : str
            Name of the inverse's block (and prefix of the rows of L⁻¹).
        L, inv_d
            From :meth:`cholesky`.

        Returns
        -------
        sympy.Matrix, shape (n, n)
            The inverse, as symbols ``name_i_j`` of the program.
        """
        sp = self._sp
        n = L.rows
        Li = sp.zeros(n, n)
        for i in range(n):
            Li[i, i] = inv_d[i]
            if i:
                row = sp.Matrix([[-sum(L[i, k] * Li[k, j] for k in range(j, i)) * inv_d[i]
                                  for j in range(i)]])
                row = self.let(f"{name}r{i}", row)
                for j in range(i):
                    Li[i, j] = row[j]
        return self.let(name, sp.Matrix(n, n, lambda i, j: sum(
            Li[k, i] * Li[k, j] for k in range(max(i, j), n))))


def _symbol_matrix(sp, name, rows, cols):
    return sp.Matrix(rows, cols, lambda i, j: sp.Symbol(f"{name}_in_{i}_{j}", real=True))


def kernel_specs(symbolic: bool = True, *, n_links: int = 2) -> list[KernelSpec]:
    """The kernel specifications of an ``n_links``-link arm (layout only unless
    ``symbolic``).

    Parameters
    ----------
    symbolic : bool
        Derive the expressions (imports sympy); False gives the layout only, enough
        to load a cached library.
    n_links : int, keyword-only
        Number of links n.

    Returns
    -------
    list of KernelSpec
        The kernels of :func:`layout`, then the native sampled-data loop kernels of
        :func:`zerodyn.symbolic.loop.native_specs`.
    """
    from zerodyn.symbolic.loop import native_specs

    lay = layout(n_links)
    loop = native_specs(lay, n_links, symbolic=symbolic)
    if not symbolic:
        return [KernelSpec(name, args, outs) for name, (args, outs) in lay.items()] + loop
    import sympy as sp

    from zerodyn.symbolic.model import derive

    n = n_links
    N = 3 * n
    m = derive(n)
    q, qd, p = list(m.q), list(m.qd), list(m.params)
    th = q[:n]
    thd = sp.Matrix(qd[:n])
    zero_defl = {v: 0 for v in q[n:]}

    M = m.M
    Jdot_qd = (m.J * m.qd).jacobian(m.q) * m.qd
    specs = {"dynamics": (_flat(M, m.h, m.J, m.tip, Jdot_qd), (q, qd, p), ()),
             "energy": ((m.kinetic, m.potential), (q, qd, p), ())}

    M0 = M.xreplace(zero_defl)
    J0 = m.J.xreplace(zero_defl)
    dM0 = [M0.diff(t) for t in th]
    ddM0 = [[d.diff(t) for t in th] for d in dM0]
    dJ0 = [J0.diff(t) for t in th]
    ddJ0 = [[d.diff(t) for t in th] for d in dJ0]
    specs["hybrid"] = (_flat(M0, dM0, ddM0, J0, dJ0, ddJ0), (q, p), ())

    # rigid model: eq (5) with every elastic coordinate and rate held at zero
    rigid_subs = dict(zero_defl)
    rigid_subs.update({v: 0 for v in qd[n:]})
    qth = sp.Matrix(th)
    T_r = m.kinetic.xreplace(rigid_subs)
    Mr = sp.hessian(T_r, thd).applyfunc(sp.expand)
    hr = ((Mr * thd).jacobian(qth) * thd
          - sp.Matrix([T_r.diff(t) for t in th])).applyfunc(sp.expand)
    tip_r = m.tip.xreplace(zero_defl)
    Jr = tip_r.jacobian(qth)
    Jr_dot_qd = (Jr * thd).jacobian(qth) * thd
    specs["rigid"] = (_flat(Mr, hr, Jr, Jr_dot_qd, tip_r), (q, qd, p), ())

    specs["hybrid_full"] = _hybrid_full(sp, n, q, qd, p, M0, dM0, J0, dJ0)
    specs["plant_line"] = _plant_line(sp, n, q, qd, p, M, m.h, m.J, m.tip, Jdot_qd)
    return [KernelSpec(name, args, outs, tuple(tuple(s) for s in specs[name][1]),
                       specs[name][0], steps=specs[name][2])
            for name, (args, outs) in lay.items()] + loop


def _hybrid_full(sp, n, q, qd, p, M0e, dM0e, J0e, dJ0e):
    """Eqs (11)–(15) under approximations 5 and 6, by implicit differentiation of
    M0 w = J0ᵀF + Kx (see :func:`zerodyn.control.flexible.hybrid_terms`)."""
    N = 3 * n
    F = sp.Matrix(sp.symbols("F_in_0 F_in_1", real=True))
    Fd = sp.Matrix(sp.symbols("Fd_in_0 Fd_in_1", real=True))
    K = _symbol_matrix(sp, "K", N, N)
    qv, qdv = sp.Matrix(q), sp.Matrix(qd)
    th, a = q[:n], qd[:n]
    # directional derivatives along θ̇ of M0 and J0 (they depend on θ only)
    dMe = sum((a[k] * dM0e[k] for k in range(n)), sp.zeros(N, N))
    dJe = sum((a[k] * dJ0e[k] for k in range(n)), sp.zeros(2, N))
    ddMe = sum((a[k] * dMe.diff(th[k]) for k in range(n)), sp.zeros(N, N))
    ddJe = sum((a[k] * dJe.diff(th[k]) for k in range(n)), sp.zeros(2, N))

    prog = Program()
    model = prog.blocks
    names = ("M0", "J0", "dM", "dJ", "ddM", "ddJ") + tuple(
        f"dM0{k}" for k in range(n)) + tuple(f"dJ0{k}" for k in range(n))
    values = (M0e, J0e, dMe, dJe, ddMe, ddJe) + tuple(dM0e) + tuple(dJ0e)
    syms = {}
    block = []
    for name, value in zip(names, values):
        S = sp.Matrix(value.rows, value.cols, lambda i, j: sp.Symbol(f"{name}_{i}_{j}"))
        syms[name] = S
        block += [(S[i, j], value[i, j]) for i in range(value.rows)
                  for j in range(value.cols)]
    model.append(tuple(block))          # one block: the model's expressions share CSE
    M0, J0, dM, dJ, ddM, ddJ = (syms[k] for k in names[:6])

    L, inv_d = prog.cholesky("L", M0)
    Mi = prog.spd_inverse("Mi", L, inv_d)
    J0M = prog.let("J0M", J0 * Mi)
    w = prog.let("w", Mi * (J0.T * F + K * qv))
    J_P = prog.let("JP", -J0M * K)
    # ∂w/∂x at fixed F: M0⁻¹K, with the θ columns adding M0⁻¹(∂J0ᵀ/∂θj F − ∂M0/∂θj w)
    dw = Mi * K
    Jt = sp.Matrix(J_P)
    for j in range(n):
        u = prog.let(f"u{j}", syms[f"dJ0{j}"].T * F - syms[f"dM0{j}"] * w)
        dw[:, j] = dw[:, j] + Mi * u
        Jt[:, j] = Jt[:, j] - syms[f"dJ0{j}"] * w - J0M * u
    dw = prog.let("dw", dw)
    Jt = prog.let("Jt", Jt)
    wd = prog.let("wd", Mi * (dJ.T * F + J0.T * Fd + K * qdv - dM * w))
    wdd = prog.let("wdd", Mi * (ddJ.T * F + 2 * dJ.T * Fd - 2 * dM * wd - ddM * w))
    outputs = dict(
        J_F=-J0M * J0.T, J_P=J_P, J_tilde=Jt, v1=-ddJ * w - 2 * dJ * wd - J0 * wdd,
        decoupling=Jt * Mi[:, :n], w=w, g=-J0 * w, r3=-dJ * w - J0 * wd, M0_inv=Mi, J0=J0,
        w_dot=wd, w_ddot=wdd, dw_dx=dw)
    exprs = _flat(*outputs.values())
    return exprs, (q, qd, list(F), list(Fd), p, list(K)), tuple(prog.blocks)


def _plant_line(sp, n, q, qd, p, Me, he, Je, tipe, Jdqde):
    """ẍ of eq (7) with the line contact, solved by Cholesky."""
    N = 3 * n
    tau = sp.Matrix(sp.symbols(" ".join(f"tau_in_{i}" for i in range(n)), real=True))
    K = _symbol_matrix(sp, "K", N, N)
    C = _symbol_matrix(sp, "C", N, N)
    gx, gy, p0, k, c = env_tail = sp.symbols("gx gy p0 kenv cenv", real=True)
    qv, qdv = sp.Matrix(q), sp.Matrix(qd)

    prog = Program()
    block, syms = [], {}
    for name, value in (("M", Me), ("h", he), ("J", Je), ("r", tipe), ("Jdqd", Jdqde)):
        S = sp.Matrix(value.rows, value.cols, lambda i, j: sp.Symbol(f"{name}_{i}_{j}"))
        syms[name] = S
        block += [(S[i, j], value[i, j]) for i in range(value.rows)
                  for j in range(value.cols)]
    prog.blocks.append(tuple(block))
    M, h, J, r, Jdqd = (syms[k] for k in ("M", "h", "J", "r", "Jdqd"))
    v = prog.let("v", J * qdv)
    pen, rate = prog.let("pen", sp.Matrix([[gx * r[0] + gy * r[1] + p0,
                                            gx * v[0] + gy * v[1]]]))
    fn = prog.let("fn", sp.Matrix([[sp.Piecewise((sp.Max(0, k * pen + c * rate), pen > 0),
                                                  (0, True))]]))[0]
    Fv = sp.Matrix([fn * gx, fn * gy])
    rhs = -h - K * qv - C * qdv - J.T * Fv
    for i in range(n):
        rhs[i] += tau[i]
    rhs = prog.let("rhs", rhs)
    L, inv_d = prog.cholesky("L", M)
    qdd = prog.cholesky_solve("x", L, inv_d, rhs)
    exprs = _flat(qdd, Fv, r, v, Jdqd, sp.Matrix([fn]), sp.Matrix([pen]))
    env = list(K) + list(C) + list(env_tail)
    return exprs, (q, qd, list(tau), p, env), tuple(prog.blocks)
