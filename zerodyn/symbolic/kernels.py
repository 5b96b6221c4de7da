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

__all__ = ["kernel_specs", "layout", "build_cost"]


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
        "hybrid": ((Q, P), (("M0", (N, N)), ("dM0", (n, N, N)), ("J0", (2, N)),
                            ("dJ0", (n, 2, N)))),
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


#: Cold-build cost model, CPU seconds = FIXED + PER · n^POWER, fitted to whole-process
#: ``zerodyn model`` builds on a 2-core machine (user + system time, the compiler
#: included): n = 2, 4, 6, 8, 10 took 3.5, 6.2, 12.5, 22.7, 42.7 s and peaked at 150,
#: 165, 196, 238, 402 MB; the margin 1.5 covers a machine shared with other work.
_BUILD_FIXED_S, _BUILD_PER_S, _BUILD_POWER, _BUILD_MARGIN = 2.5, 0.1, 2.6, 1.5
_BUILD_FIXED_B, _BUILD_PER_B = 110e6, 3e6


def build_cost(n_links: int) -> tuple[float, float]:
    """Expected wall time and peak memory of the cold build of an n-link arm.

    Parameters
    ----------
    n_links : int
        Number of links n.

    Returns
    -------
    seconds : float
        Expected time of derivation, C generation, compilation and self-check, s
        (the fit of the measurements above, times the margin).
    bytes : float
        Expected peak memory (of the Python process or the compiler), bytes.
    """
    n = float(n_links)
    seconds = _BUILD_MARGIN * (_BUILD_FIXED_S + _BUILD_PER_S * n ** _BUILD_POWER)
    return seconds, _BUILD_FIXED_B + _BUILD_PER_B * n * n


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


def _symbol_matrix(sp, name, rows, cols):
    return sp.Matrix(rows, cols, lambda i, j: sp.Symbol(f"{name}_in_{i}_{j}", real=True))


class _Arm:
    """The symbols of an n-link arm and its kinematics as blocks of a :class:`Program`.

    Eqs (1)–(3): the base of link i turns by γi = Σ_{j≤i} θj + Σ_{j<i} φj, the link
    vector is dᵢ = lᵢ b(γᵢ) + δᵢ a(γᵢ) and the tip rᵢ = Σ_{k≤i} dₖ. The Jacobians,
    velocities and accelerations are forward-mode derivatives of these blocks.
    """

    def __init__(self, sp, n):
        from zerodyn.symbolic.model import coordinate_names, parameter_names

        self.sp, self.n, self.N = sp, n, 3 * n
        names = coordinate_names(n)
        self.q = list(sp.symbols(" ".join(names), real=True))
        self.qd = list(sp.symbols(" ".join(f"{v}_d" for v in names), real=True))
        self.p = list(sp.symbols(" ".join(parameter_names(n)), real=True))
        n_ = n
        self.l, self.m, self.I, self.Im, self.gear = (
            self.p[k * n_:(k + 1) * n_] for k in range(5))
        self.springs = [self.p[5 * n + 3 * i:5 * n + 3 * i + 3] for i in range(n)]
        from zerodyn.symbolic.program import Program

        self.prog = Program()

    def tips(self):
        """Named tip positions r1 … rn (list of 2×1 matrices of symbols)."""
        sp, n, q, prog = self.sp, self.n, self.q, self.prog
        th, de, ph = q[:n], q[n:2 * n], q[2 * n:]
        gamma, rows = 0, []
        for i in range(n):
            gamma = gamma + th[i] + (ph[i - 1] if i > 0 else 0)
            rows.append([sp.cos(gamma), sp.sin(gamma)])
        cs = prog.let("cs", sp.Matrix(rows))
        d = prog.let("d", sp.Matrix([[self.l[i] * cs[i, 0] - de[i] * cs[i, 1],
                                      self.l[i] * cs[i, 1] + de[i] * cs[i, 0]]
                                     for i in range(n)]))
        # rᵢ = rᵢ₋₁ + dᵢ, one block per body, so that every derivative of rᵢ is one
        # addition to that of rᵢ₋₁ instead of a sum over the links
        tips, prev = [], sp.zeros(2, 1)
        for i in range(n):
            prev = prog.let(f"r{i}", prev + d[i, :].T)
            tips.append(prev)
        return tips

    def jacobians(self, tips, columns):
        """Per body, the 2×N Jacobian ∂rᵢ/∂x (columns not in ``columns`` left zero)."""
        sp, N = self.sp, self.N
        J = [sp.zeros(2, N) for _ in tips]
        for a in columns:
            cols = self.prog.derivative(sp.Matrix.hstack(*tips), {self.q[a]: 1}, f"x{a}")
            for i in range(len(tips)):
                J[i][:, a] = cols[:, i]
        return J

    def rotation_rows(self):
        """Rate rows of the tip bodies (θ̇ and φ̇ of the links up to i) and of the
        rotors (the body the motor sits on plus Nᵢθ̇ᵢ), eq (5)."""
        n, N = self.n, self.N
        body, rotor, prev = [], [], [0] * N
        for i in range(n):
            u = list(prev)
            u[i] = u[i] + self.gear[i]
            rotor.append(u)
            b = list(prev)
            b[i], b[2 * n + i] = b[i] + 1, b[2 * n + i] + 1
            body.append(b)
            prev = b
        return body, rotor

    def stack(self, J, size=None):
        """The per-body 2×N blocks stacked, (2n, size), and the body masses twice
        each (2n, 1): Σ mᵢ AᵢᵀBᵢ = stackᵀ diag(w) stack."""
        sp = self.sp
        size = self.N if size is None else size
        S = sp.Matrix.vstack(*[Ji[:, :size] for Ji in J])
        w = sp.Matrix([self.m[i // 2] for i in range(2 * self.n)])
        return S, w

    def rotational(self, size):
        """Σ Iᵢ wᵢᵀwᵢ + Σ Imᵢ uᵢᵀuᵢ of eq (5), the leading size × size block."""
        sp = self.sp
        body, rotor = self.rotation_rows()
        return sp.Matrix(size, size, lambda a, b: sp.Add(
            *[self.I[i] * body[i][a] * body[i][b] + self.Im[i] * rotor[i][a] * rotor[i][b]
              for i in range(self.n)]))

    def mass_matrix(self, name, J, size):
        """M = Σ mᵢ JᵢᵀJᵢ + Σ Iᵢ wᵢᵀwᵢ + Σ Imᵢ uᵢᵀuᵢ (eq 5's Hessian), the leading
        ``size`` × ``size`` block (exactly symmetric)."""
        sp = self.sp
        S, w = self.stack(J, size)
        G = self.prog.op("gram", f"{name}g", S, w)
        R = self.rotational(size)
        lower = sp.Matrix(size, size, lambda a, b: G[a, b] + R[a, b] if b <= a else 0)
        L = self.prog.let(name, lower)
        return sp.Matrix(size, size, lambda a, b: L[max(a, b), min(a, b)])

    def rates(self, tips, direction, tag):
        """Velocities Jᵢ v and accelerations J̇ᵢ v along the rates ``direction``."""
        sp = self.sp
        R = sp.Matrix.hstack(*tips)
        V = self.prog.derivative(R, direction, f"v{tag}")
        A = self.prog.derivative(V, direction, f"a{tag}")
        return ([V[:, i] for i in range(len(tips))], [A[:, i] for i in range(len(tips))])


def kernel_specs(symbolic: bool = True, *, n_links: int = 2) -> list[KernelSpec]:
    """The kernel specifications of an ``n_links``-link arm (layout only unless
    ``symbolic``).

    The kernels are generated from the body-by-body form of eqs (1)–(7): the tips rᵢ
    as small blocks, their Jacobians, velocities and J̇ᵢẋ by forward-mode
    derivatives (:meth:`Program.derivative`), M = Σ mᵢ JᵢᵀJᵢ + the constant
    rotational terms of eq (5), h = Σ mᵢ Jᵢᵀ(J̇ᵢẋ) (the rotations' Jacobians are
    constant, so they add nothing to h), and the linear algebra as array steps. Nothing
    is expanded; the cost grows as a power of n instead of geometrically.
    :func:`zerodyn.symbolic.model.derive` is the paper's Lagrangian derivation of the
    same equation, which the tests hold these kernels to.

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

    builders = {"dynamics": _dynamics, "energy": _energy, "hybrid": _hybrid,
                "rigid": _rigid, "hybrid_full": _hybrid_full, "plant_line": _plant_line}
    specs = []
    for name, (args, outs) in lay.items():
        exprs, symbols, steps = builders[name](sp, n_links)
        specs.append(KernelSpec(name, args, outs, tuple(tuple(s) for s in symbols),
                                tuple(exprs), steps=tuple(steps)))
    return specs + loop


def _dynamics(sp, n):
    arm = _Arm(sp, n)
    tips = arm.tips()
    J = arm.jacobians(tips, range(arm.N))
    M = arm.mass_matrix("M", J, arm.N)
    _, acc = arm.rates(tips, dict(zip(arm.q, arm.qd)), "")
    S, w = arm.stack(J)
    wacc = sp.Matrix([w[i] * acc[i // 2][i % 2] for i in range(2 * n)])
    h = arm.prog.op("matmul", "h", S.T, wacc)
    return (_flat(M, h, J[-1], tips[-1], acc[-1]), (arm.q, arm.qd, arm.p),
            arm.prog.blocks)


def _energy(sp, n):
    arm = _Arm(sp, n)
    tips = arm.tips()
    vel = arm.prog.derivative(sp.Matrix.hstack(*tips), dict(zip(arm.q, arm.qd)), "v")
    body, rotor = arm.rotation_rows()
    qd = sp.Matrix(arm.qd)
    kinetic = sp.Add(*[arm.m[i] * (vel[0, i] ** 2 + vel[1, i] ** 2)
                       + arm.I[i] * (sp.Matrix([body[i]]) * qd)[0] ** 2
                       + arm.Im[i] * (sp.Matrix([rotor[i]]) * qd)[0] ** 2
                       for i in range(n)]) / 2
    q = arm.q
    potential = sp.Add(*[kb * q[n + i] ** 2 + 2 * ke * q[n + i] * q[2 * n + i]
                         + kd * q[2 * n + i] ** 2
                         for i, (kb, ke, kd) in enumerate(arm.springs)]) / 2
    return (kinetic, potential), (arm.q, arm.qd, arm.p), arm.prog.blocks


def _zero_deflection(arm):
    """δ = φ = 0 in every block (approximation 5), after the derivatives are taken."""
    arm.prog.substitute({v: 0 for v in arm.q[arm.n:]})


def _hybrid(sp, n):
    arm = _Arm(sp, n)
    tips = arm.tips()
    J = arm.jacobians(tips, range(arm.N))
    M0 = arm.mass_matrix("M", J, arm.N)
    S, w = arm.stack(J)
    dM0, dJ0 = [], []
    for k in range(n):
        # ∂M0/∂θk = Σ mᵢ (∂Jᵢ/∂θkᵀ Jᵢ + Jᵢᵀ ∂Jᵢ/∂θk): the rotational part is constant
        dS = arm.prog.derivative(S, {arm.q[k]: 1}, f"x{k}")
        dM0.append(arm.prog.op("symgram", f"dM{k}", dS, S, w))
        dJ0.append(dS[-2:, :])
    _zero_deflection(arm)
    zero = {v: 0 for v in arm.q[n:]}
    exprs = [sp.sympify(e).xreplace(zero) for e in _flat(M0, dM0, J[-1], dJ0)]
    return exprs, (arm.q, arm.p), arm.prog.blocks


def _rigid(sp, n):
    arm = _Arm(sp, n)
    tips = arm.tips()
    J = arm.jacobians(tips, range(n))
    Mr = arm.mass_matrix("M", J, n)
    _, acc = arm.rates(tips, dict(zip(arm.q[:n], arm.qd[:n])), "")
    hr = arm.prog.let("hr", sp.Matrix([sp.Add(*[arm.m[i] * (J[i][:, a].T * acc[i])[0]
                                                 for i in range(n)]) for a in range(n)]))
    _zero_deflection(arm)
    zero = {v: 0 for v in arm.q[n:]}
    exprs = [sp.sympify(e).xreplace(zero)
             for e in _flat(Mr, hr, J[-1][:, :n], acc[-1], tips[-1])]
    return exprs, (arm.q, arm.qd, arm.p), arm.prog.blocks


def _hybrid_full(sp, n):
    """Eqs (11)–(15) under approximations 5 and 6, by implicit differentiation of
    M0 w = J0ᵀF + Kx (see :func:`zerodyn.control.flexible.hybrid_terms`)."""
    arm = _Arm(sp, n)
    N, prog = arm.N, arm.prog
    F = sp.Matrix(sp.symbols("F_in_0 F_in_1", real=True))
    Fd = sp.Matrix(sp.symbols("Fd_in_0 Fd_in_1", real=True))
    K = _symbol_matrix(sp, "K", N, N)
    qv, qdv = sp.Matrix(arm.q), sp.Matrix(arm.qd)
    # M0, ∂M0/∂θk, J0, ∂J0/∂θk from the hybrid kernel
    hyb = prog.op("call", "hyb", qv, sp.Matrix(arm.p), kernel="hybrid",
                  shape=(N * N * (n + 1) + 2 * N * (n + 1), 1))
    flat = list(hyb)
    M0 = sp.Matrix(N, N, flat[:N * N])
    dM0 = [sp.Matrix(N, N, flat[N * N * (k + 1):N * N * (k + 2)]) for k in range(n)]
    off = N * N * (n + 1)
    J0 = sp.Matrix(2, N, flat[off:off + 2 * N])
    dJ0 = [sp.Matrix(2, N, flat[off + 2 * N * (k + 1):off + 2 * N * (k + 2)])
           for k in range(n)]
    # first and second derivatives along θ̇ of M0(θ) and J0(θ), from those of the
    # per-body Jacobians (forward mode): Ṁ0 = Σ mᵢ(J̇ᵢᵀJᵢ + JᵢᵀJ̇ᵢ),
    # M̈0 = Σ mᵢ(J̈ᵢᵀJᵢ + JᵢᵀJ̈ᵢ + 2J̇ᵢᵀJ̇ᵢ)
    tips = arm.tips()
    S, wm = arm.stack(arm.jacobians(tips, range(N)))
    along = dict(zip(arm.q[:n], arm.qd[:n]))
    dS = prog.derivative(S, along, "a")
    ddS = prog.derivative(dS, along, "a")
    _zero_deflection(arm)
    zero = {v: 0 for v in arm.q[n:]}
    S, dS, ddS = (X.xreplace(zero) for X in (S, dS, ddS))
    dM = prog.op("symgram", "dM", dS, S, wm)
    G2 = prog.op("gram", "G2", dS, wm)
    G1 = prog.op("symgram", "G1", ddS, S, wm)
    ddM = prog.let("ddM", G1 + 2 * G2)
    dJ, ddJ = dS[-2:, :], ddS[-2:, :]

    Mi = prog.op("spd_inverse", "Mi", M0)
    J0M = prog.op("matmul", "J0M", J0, Mi)
    Kq = prog.op("matmul", "Kq", K, qv)
    Kqd = prog.op("matmul", "Kqd", K, qdv)
    w = prog.op("matmul", "w", Mi, prog.let("wr", J0.T * F + Kq))
    JPK = prog.op("matmul", "JPK", J0M, K)
    dMw = prog.op("matmul", "dMw", sp.Matrix.vstack(*dM0), w)
    # u_j = ∂J0ᵀ/∂θj F − ∂M0/∂θj w, the columns of U
    U = prog.let("U", sp.Matrix.hstack(*[dJ0[j].T * F - dMw[j * N:(j + 1) * N, :]
                                         for j in range(n)]))
    MiK = prog.op("matmul", "MiK", Mi, K)
    MiU = prog.op("matmul", "MiU", Mi, U)
    J0MU = prog.op("matmul", "J0MU", J0M, U)
    # ∂w/∂x at fixed F: M0⁻¹K, with the θ columns adding M0⁻¹ u_j
    dw = sp.Matrix(MiK)
    Jt = -sp.Matrix(JPK)
    dJw = prog.op("matmul", "dJw", sp.Matrix.vstack(*dJ0), w)
    for j in range(n):
        dw[:, j] = dw[:, j] + MiU[:, j]
        Jt[:, j] = Jt[:, j] - dJw[2 * j:2 * j + 2, :] - J0MU[:, j]
    dw = prog.let("dw", dw)
    Jt = prog.let("Jt", Jt)
    dMw_a = prog.op("matmul", "dMwa", dM, w)
    wd = prog.op("matmul", "wd", Mi, prog.let("wdr", dJ.T * F + J0.T * Fd + Kqd - dMw_a))
    dMwd = prog.op("matmul", "dMwd", dM, wd)
    ddMw = prog.op("matmul", "ddMw", ddM, w)
    wdd = prog.op("matmul", "wdd", Mi, prog.let("wddr", ddJ.T * F + 2 * dJ.T * Fd
                                                  - 2 * dMwd - ddMw))
    decoupling = prog.op("matmul", "dec", Jt, Mi[:, :n])
    outputs = dict(
        J_F=-J0M * J0.T, J_P=-JPK, J_tilde=Jt, v1=-ddJ * w - 2 * dJ * wd - J0 * wdd,
        decoupling=decoupling, w=w, g=-J0 * w, r3=-dJ * w - J0 * wd, M0_inv=Mi, J0=J0,
        w_dot=wd, w_ddot=wdd, dw_dx=dw)
    exprs = _flat(*outputs.values())
    return exprs, (arm.q, arm.qd, list(F), list(Fd), arm.p, list(K)), prog.blocks


def _plant_line(sp, n):
    """ẍ of eq (7) with the line contact, solved by Cholesky."""
    arm = _Arm(sp, n)
    N, prog = arm.N, arm.prog
    tau = sp.Matrix(sp.symbols(" ".join(f"tau_in_{i}" for i in range(n)), real=True))
    K = _symbol_matrix(sp, "K", N, N)
    C = _symbol_matrix(sp, "C", N, N)
    gx, gy, p0, k, c = env_tail = sp.symbols("gx gy p0 kenv cenv", real=True)
    qv, qdv = sp.Matrix(arm.q), sp.Matrix(arm.qd)
    dyn = list(prog.op("call", "dyn", qv, qdv, sp.Matrix(arm.p), kernel="dynamics",
                       shape=(N * N + N + 2 * N + 4, 1)))
    M = sp.Matrix(N, N, dyn[:N * N])
    h = sp.Matrix(dyn[N * N:N * N + N])
    J = sp.Matrix(2, N, dyn[N * N + N:N * N + 3 * N])
    r = dyn[N * N + 3 * N:N * N + 3 * N + 2]
    Jdqd = sp.Matrix(dyn[N * N + 3 * N + 2:])
    v = prog.let("v", J * qdv)
    pen, rate = prog.let("pen", sp.Matrix([[gx * r[0] + gy * r[1] + p0,
                                            gx * v[0] + gy * v[1]]]))
    fn = prog.let("fn", sp.Matrix([[sp.Piecewise((sp.Max(0, k * pen + c * rate), pen > 0),
                                                  (0, True))]]))[0]
    Fv = sp.Matrix([fn * gx, fn * gy])
    rhs = -h - prog.op("matmul", "Kq", K, qv) - prog.op("matmul", "Cqd", C, qdv) - J.T * Fv
    for i in range(n):
        rhs[i] += tau[i]
    qdd = prog.op("spd_solve", "x", M, prog.let("rhs", rhs))
    exprs = _flat(qdd, Fv, sp.Matrix(r), v, Jdqd, sp.Matrix([fn]), sp.Matrix([pen]))
    env = list(K) + list(C) + list(env_tail)
    return exprs, (arm.q, arm.qd, list(tau), arm.p, env), prog.blocks
