"""Spring-mass model of a planar n-link flexible arm (paper eqs 1–7), derived with sympy.

The equation of motion is written once, here (eq 7)::

    M(x) ẍ + h(x, ẋ) + K x = D τ − J(x)ᵀ F

with generalised coordinates ``x = [θ1 … θn, δ1 … δn, φ1 … φn]`` (rad, m, rad; for
n = 2 the paper's ``[θ1 θ2 δ1 δ2 φ1 φ2]``), joint torques ``τ = [τ1 … τn]`` (N m), and
``F`` (N, shape (2,)) the force the end effector exerts on the environment, in the
base frame. ``D = [Iₙ; 0₂ₙₓₙ]`` and ``J = ∂rₙ/∂x`` is the 2×3n tip Jacobian.
Structural damping, when modelled, adds ``C_d ẋ`` to the left-hand side; it is a
constant numeric matrix built in :mod:`zerodyn.model` and not part of the symbolic
derivation.

Kinematics (eqs 1–3 for n links): the base of link i turns by
``γi = Σ_{j≤i} θj + Σ_{j<i} φj``, its tip is at ``ri = r(i−1) + li b(γi) + δi a(γi)``
with ``b(γ) = [cos γ, sin γ]`` and ``a`` = ``b`` turned by +90°, and its tip body
(mass mi at ri, inertia Ii) turns by ``γi + φi``. Motor i sits on the tip body of
link i − 1 (on the base for i = 1); its rotor (inertia Imi) turns at the rate of
that body plus ``Ni θ̇i`` (eq 5). The springs of eq (4) couple ``(δi, φi)`` with the
constants ``(Kbi, Kei, Kdi)``; there is no gravity.

Every physical parameter stays a symbol (see :func:`parameter_names`), so one
derivation and one compiled library serve every parameter set and both stiffness
models of eq (4).

References
----------
Paper eqs (1)–(3) kinematics, (4) link stiffness, (5) kinetic energy, (6) potential
energy, (7) equation of motion.
"""

from __future__ import annotations

from dataclasses import dataclass

import sympy as sp

__all__ = ["PARAMETER_NAMES", "COORDINATE_NAMES", "LINK_KEYS", "parameter_names",
           "coordinate_names", "SymbolicModel", "derive", "StateEquation",
           "state_equation"]

#: Per-link symbols of the kinematics and eq (5), in the order of the parameter vector.
LINK_KEYS = ("l", "m", "I", "Im", "N")
#: Per-link spring constants of eq (4).
SPRING_KEYS = ("Kb", "Ke", "Kd")


def parameter_names(n_links: int) -> tuple[str, ...]:
    """Order of the parameter vector taken by every compiled function of ``n_links`` links.

    ``l1 … ln, m1 … mn, I1 … In, Im1 … Imn, N1 … Nn`` followed by ``Kb_i, Ke_i, Kd_i``
    link by link (for n = 2 the order the model has always used).

    Parameters
    ----------
    n_links : int
        Number of links (positive).

    Returns
    -------
    tuple of str
        8n names.

    Raises
    ------
    ValueError
        ``n_links`` is not a positive integer.
    """
    _check_n(n_links)
    names = [f"{k}{i}" for k in LINK_KEYS for i in range(1, n_links + 1)]
    names += [f"{k}{i}" for i in range(1, n_links + 1) for k in SPRING_KEYS]
    return tuple(names)


def coordinate_names(n_links: int) -> tuple[str, ...]:
    """Names of the generalised coordinates ``[θ1 … θn, δ1 … δn, φ1 … φn]``.

    Parameters
    ----------
    n_links : int
        Number of links (positive).

    Returns
    -------
    tuple of str
        ``("theta1", …, "thetan", "delta1", …, "phin")``: 3n names.

    Raises
    ------
    ValueError
        ``n_links`` is not a positive integer.
    """
    _check_n(n_links)
    return tuple(f"{k}{i}" for k in ("theta", "delta", "phi") for i in range(1, n_links + 1))


def _check_n(n_links) -> None:
    if isinstance(n_links, bool) or not isinstance(n_links, int) or n_links < 1:
        raise ValueError(f"n_links = {n_links!r} must be a positive integer")


#: Order of the parameter vector of the paper's 2-link arm.
PARAMETER_NAMES = parameter_names(2)
#: Order of the generalised coordinates of the paper's 2-link arm.
COORDINATE_NAMES = coordinate_names(2)


@dataclass(frozen=True)
class SymbolicModel:
    """The symbolic spring-mass model, eq (7), of an n-link arm.

    Attributes
    ----------
    n_links : int
    q, qd : sympy.Matrix, shape (3n, 1)
        Generalised coordinates x and velocities ẋ as plain symbols.
    params : tuple of sympy.Symbol
        Parameters in the order of :func:`parameter_names`.
    tips : tuple of sympy.Matrix, shape (2, 1) each
        Tip positions r1 … rn of the links, eqs (1)–(2), m.
    M : sympy.Matrix, shape (3n, 3n)
        Inertia matrix, the Hessian of eq (5) in ẋ.
    h : sympy.Matrix, shape (3n, 1)
        Centrifugal and Coriolis vector, h = Ṁẋ − ∂T/∂x.
    K : sympy.Matrix, shape (3n, 3n)
        Stiffness matrix from eq (6).
    D : sympy.Matrix, shape (3n, n)
        Input matrix [Iₙ; 0].
    J : sympy.Matrix, shape (2, 3n)
        Tip Jacobian ∂rₙ/∂x.
    kinetic, potential : sympy.Expr
        Energies of eqs (5) and (6).
    """

    n_links: int
    q: sp.Matrix
    qd: sp.Matrix
    params: tuple
    tips: tuple
    M: sp.Matrix
    h: sp.Matrix
    K: sp.Matrix
    D: sp.Matrix
    J: sp.Matrix
    kinetic: sp.Expr
    potential: sp.Expr

    @property
    def tip(self) -> sp.Matrix:
        """Position of the end effector rₙ, shape (2, 1), m."""
        return self.tips[-1]

    def parameter(self, name: str) -> sp.Symbol:
        """The symbol of parameter ``name`` (one of :func:`parameter_names`).

        Parameters
        ----------
        name : str
            A parameter name of this arm (``"EI2"`` is not one: the stiffness enters
            as ``Kb2``, ``Ke2``, ``Kd2``).

        Returns
        -------
        sympy.Symbol

        Raises
        ------
        ValueError
            ``name`` is not a parameter of the model.
        """
        return self.params[parameter_names(self.n_links).index(name)]


def derive(n_links: int = 2) -> SymbolicModel:
    """Derive the model of an ``n_links``-link arm by Lagrange's method.

    The derivation avoids ``simplify`` on the matrices; expressions are kept in
    expanded trigonometric form and shrink later by common-subexpression
    elimination in :mod:`zerodyn.symbolic.codegen`.

    Parameters
    ----------
    n_links : int
        Number of links (the paper's arm: 2).

    Returns
    -------
    SymbolicModel
    """
    n = n_links
    names = coordinate_names(n)
    q = sp.Matrix(sp.symbols(" ".join(names), real=True))
    qd = sp.Matrix(sp.symbols(" ".join(f"{v}_d" for v in names), real=True))
    params = sp.symbols(" ".join(parameter_names(n)), real=True)
    per_link = {k: params[j * n:(j + 1) * n] for j, k in enumerate(LINK_KEYS)}
    springs = [params[5 * n + 3 * i:5 * n + 3 * i + 3] for i in range(n)]
    th, de, ph = q[:n], q[n:2 * n], q[2 * n:]
    thd, phd = qd[:n], qd[2 * n:]

    tips, r = [], sp.zeros(2, 1)
    gamma = 0
    for i in range(n):
        gamma = gamma + th[i] + (ph[i - 1] if i > 0 else 0)      # base angle of link i
        b = sp.Matrix([sp.cos(gamma), sp.sin(gamma)])
        a = sp.Matrix([-sp.sin(gamma), sp.cos(gamma)])         # b turned by +90 degrees
        r = r + per_link["l"][i] * b + de[i] * a               # eqs (1)-(2)
        tips.append(r)

    # eq (5): tip masses, tip-body rotations, rotors
    kinetic = 0
    body_rate = 0                                              # rate of the tip body i-1
    for i in range(n):
        v = tips[i].jacobian(q) * qd
        rotor_rate = body_rate + per_link["N"][i] * thd[i]
        body_rate = body_rate + thd[i] + phd[i]
        kinetic += (per_link["m"][i] * (v.T * v)[0] + per_link["I"][i] * body_rate**2
                    + per_link["Im"][i] * rotor_rate**2)
    kinetic = kinetic / 2
    # eq (6)
    K = sp.zeros(3 * n, 3 * n)
    for i, (kb, ke, kd) in enumerate(springs):
        i_d, i_p = n + i, 2 * n + i
        K[i_d, i_d], K[i_d, i_p], K[i_p, i_d], K[i_p, i_p] = kb, ke, ke, kd
    potential = ((q.T * K * q)[0]) / 2

    # The kinetic energy is quadratic in qd: M is its Hessian, exactly.
    grad_qd = sp.Matrix([sp.diff(kinetic, v) for v in qd])
    M = sp.Matrix(3 * n, 3 * n, lambda i, j: sp.expand(sp.diff(grad_qd[i], qd[j])))
    # h = Mdot qd - dT/dq, with Mdot qd = (d(M qd)/dq) qd
    Mqd = M * qd
    dT_dq = sp.Matrix([sp.diff(kinetic, v) for v in q])
    h = (Mqd.jacobian(q) * qd - dT_dq).applyfunc(sp.expand)
    D = sp.zeros(3 * n, n)
    for i in range(n):
        D[i, i] = 1
    return SymbolicModel(n_links=n, q=q, qd=qd, params=tuple(params), tips=tuple(tips),
                         M=M, h=h, K=K, D=D, J=tips[-1].jacobian(q), kinetic=kinetic,
                         potential=potential)


@dataclass(frozen=True)
class StateEquation:
    """Eq (25) in the state X = [x; ẋ], in descriptor form (no symbolic M⁻¹):

        E(x) Ẋ = f(X, F) + B τ,   E = blkdiag(I₃ₙ, M(x)),
        f = [ẋ; −(Jᵀ F + K x) − h],  B = [0; D]

    so that Ẋ = E⁻¹ f + E⁻¹ B τ is the paper's eq (25) (which drops h, as
    approximation 6 does: ``coriolis=False``).

    Attributes
    ----------
    X : sympy.Matrix, shape (6n, 1)
    F : sympy.Matrix, shape (2, 1)
        Symbols of the contact force.
    E : sympy.Matrix, shape (6n, 6n)
    f : sympy.Matrix, shape (6n, 1)
    B : sympy.Matrix, shape (6n, n)
    """

    X: sp.Matrix
    F: sp.Matrix
    E: sp.Matrix
    f: sp.Matrix
    B: sp.Matrix


def state_equation(model: SymbolicModel, *, coriolis: bool = True) -> StateEquation:
    """The state equation (25) of ``model`` (see :class:`StateEquation`).

    Parameters
    ----------
    model : SymbolicModel
        The derived arm (:func:`derive`).
    coriolis : bool
        Keep the Coriolis and centrifugal vector h in f; False drops it as the
        paper's eq (25) does (approximation 6).

    Returns
    -------
    StateEquation
    """
    nq = 3 * model.n_links
    F = sp.Matrix(sp.symbols("F_x F_y", real=True))
    E = sp.diag(sp.eye(nq), model.M)
    h = model.h if coriolis else sp.zeros(nq, 1)
    f = sp.Matrix.vstack(model.qd, -(model.J.T * F + model.K * model.q) - h)
    B = sp.Matrix.vstack(sp.zeros(nq, model.n_links), model.D)
    return StateEquation(sp.Matrix.vstack(model.q, model.qd), F, E, f, B)
