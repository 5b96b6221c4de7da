"""Spring-mass model of the 2-link flexible arm (paper eqs 1–7), derived with sympy.

The equation of motion is written once, here (eq 7)::

    M(x) ẍ + h(x, ẋ) + K x = D τ − J(x)ᵀ F

with generalised coordinates ``x = [θ1 θ2 δ1 δ2 φ1 φ2]`` (rad, rad, m, m, rad, rad),
joint torques ``τ = [τ1 τ2]`` (N m), and ``F`` (N, shape (2,)) the force the end
effector exerts on the environment, in the base frame. ``D = [I₂; 0₄ₓ₂]`` and
``J = ∂r2/∂x`` is the 2×6 tip Jacobian. Structural damping, when modelled, adds
``C_d ẋ`` to the left-hand side; it is a constant numeric matrix built in
:mod:`zerodyn.model` and not part of the symbolic derivation.

Every physical parameter stays a symbol (see :data:`PARAMETER_NAMES`), so one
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

__all__ = ["PARAMETER_NAMES", "COORDINATE_NAMES", "SymbolicModel", "derive", "StateEquation",
           "state_equation"]

#: Order of the parameter vector taken by every compiled function.
PARAMETER_NAMES = ("l1", "l2", "m1", "m2", "I1", "I2", "Im1", "Im2", "N1", "N2",
                   "Kb1", "Ke1", "Kd1", "Kb2", "Ke2", "Kd2")
#: Order of the generalised coordinates.
COORDINATE_NAMES = ("theta1", "theta2", "delta1", "delta2", "phi1", "phi2")


@dataclass(frozen=True)
class SymbolicModel:
    """The symbolic spring-mass model, eq (7).

    Attributes
    ----------
    q, qd : sympy.Matrix, shape (6, 1)
        Generalised coordinates x and velocities ẋ as plain symbols.
    params : tuple of sympy.Symbol
        Parameters in the order of :data:`PARAMETER_NAMES`.
    r1, r2 : sympy.Matrix, shape (2, 1)
        Tip positions of link 1 and link 2, eqs (1)–(2), m.
    M : sympy.Matrix, shape (6, 6)
        Inertia matrix, the Hessian of eq (5) in ẋ.
    h : sympy.Matrix, shape (6, 1)
        Centrifugal and Coriolis vector, h = Ṁẋ − ∂T/∂x.
    K : sympy.Matrix, shape (6, 6)
        Stiffness matrix from eq (6).
    D : sympy.Matrix, shape (6, 2)
        Input matrix [I₂; 0].
    J : sympy.Matrix, shape (2, 6)
        Tip Jacobian ∂r2/∂x.
    kinetic, potential : sympy.Expr
        Energies of eqs (5) and (6).
    """

    q: sp.Matrix
    qd: sp.Matrix
    params: tuple
    r1: sp.Matrix
    r2: sp.Matrix
    M: sp.Matrix
    h: sp.Matrix
    K: sp.Matrix
    D: sp.Matrix
    J: sp.Matrix
    kinetic: sp.Expr
    potential: sp.Expr

    def parameter(self, name: str) -> sp.Symbol:
        """The symbol of parameter ``name`` (one of :data:`PARAMETER_NAMES`)."""
        return self.params[PARAMETER_NAMES.index(name)]


def derive() -> SymbolicModel:
    """Derive the model by Lagrange's method.

    The derivation avoids ``simplify`` on the matrices; expressions are kept in
    expanded trigonometric form and shrink later by common-subexpression
    elimination in :mod:`zerodyn.symbolic.codegen`.

    Returns
    -------
    SymbolicModel
    """
    th1, th2, d1, d2, ph1, ph2 = q_syms = sp.symbols(
        "theta1 theta2 delta1 delta2 phi1 phi2", real=True)
    qd_syms = sp.symbols("theta1_d theta2_d delta1_d delta2_d phi1_d phi2_d", real=True)
    params = sp.symbols(" ".join(PARAMETER_NAMES), real=True)
    l1, l2, m1, m2, I1, I2, Im1, Im2, N1, N2, Kb1, Ke1, Kd1, Kb2, Ke2, Kd2 = params
    q = sp.Matrix(q_syms)
    qd = sp.Matrix(qd_syms)

    # eq (3): unit vectors; link 2 leaves the tip of link 1 rotated by phi1
    a1 = sp.Matrix([-sp.sin(th1), sp.cos(th1)])
    b1 = sp.Matrix([sp.cos(th1), sp.sin(th1)])
    ang2 = th1 + th2 + ph1
    a2 = sp.Matrix([-sp.sin(ang2), sp.cos(ang2)])
    b2 = sp.Matrix([sp.cos(ang2), sp.sin(ang2)])
    # eqs (1)-(2)
    r1 = l1 * b1 + d1 * a1
    r2 = r1 + l2 * b2 + d2 * a2

    J1 = r1.jacobian(q)
    J2 = r2.jacobian(q)
    v1 = J1 * qd
    v2 = J2 * qd
    w1 = qd[0] + qd[4]
    w2 = qd[0] + qd[1] + qd[4] + qd[5]
    wm2 = qd[0] + qd[4] + N2 * qd[1]
    # eq (5)
    kinetic = (m1 * (v1.T * v1)[0] + m2 * (v2.T * v2)[0] + I1 * w1**2 + I2 * w2**2
               + Im1 * (N1 * qd[0])**2 + Im2 * wm2**2) / 2
    # eq (6)
    K = sp.zeros(6, 6)
    for (i_d, i_p), (kb, ke, kd) in (((2, 4), (Kb1, Ke1, Kd1)), ((3, 5), (Kb2, Ke2, Kd2))):
        K[i_d, i_d], K[i_d, i_p], K[i_p, i_d], K[i_p, i_p] = kb, ke, ke, kd
    potential = ((q.T * K * q)[0]) / 2

    # The kinetic energy is quadratic in qd: M is its Hessian, exactly.
    grad_qd = sp.Matrix([sp.diff(kinetic, v) for v in qd])
    M = sp.Matrix(6, 6, lambda i, j: sp.expand(sp.diff(grad_qd[i], qd[j])))
    # h = Mdot qd - dT/dq, with Mdot qd = (d(M qd)/dq) qd
    Mqd = M * qd
    dT_dq = sp.Matrix([sp.diff(kinetic, v) for v in q])
    h = (Mqd.jacobian(q) * qd - dT_dq).applyfunc(sp.expand)
    D = sp.zeros(6, 2)
    D[0, 0] = D[1, 1] = 1
    return SymbolicModel(q=q, qd=qd, params=tuple(params), r1=r1, r2=r2, M=M, h=h,
                         K=K, D=D, J=J2, kinetic=kinetic, potential=potential)


@dataclass(frozen=True)
class StateEquation:
    """Eq (25) in the state X = [x; ẋ], in descriptor form (no symbolic M⁻¹):

        E(x) Ẋ = f(X, F) + B τ,   E = blkdiag(I₆, M(x)),
        f = [ẋ; −(Jᵀ F + K x) − h],  B = [0; D]

    so that Ẋ = E⁻¹ f + E⁻¹ B τ is the paper's eq (25) (which drops h, as
    approximation 6 does: ``coriolis=False``).

    Attributes
    ----------
    X : sympy.Matrix, shape (12, 1)
    F : sympy.Matrix, shape (2, 1)
        Symbols of the contact force.
    E : sympy.Matrix, shape (12, 12)
    f : sympy.Matrix, shape (12, 1)
    B : sympy.Matrix, shape (12, 2)
    """

    X: sp.Matrix
    F: sp.Matrix
    E: sp.Matrix
    f: sp.Matrix
    B: sp.Matrix


def state_equation(model: SymbolicModel, *, coriolis: bool = True) -> StateEquation:
    """The state equation (25) of ``model`` (see :class:`StateEquation`)."""
    F = sp.Matrix(sp.symbols("F_x F_y", real=True))
    E = sp.diag(sp.eye(6), model.M)
    h = model.h if coriolis else sp.zeros(6, 1)
    f = sp.Matrix.vstack(model.qd, -(model.J.T * F + model.K * model.q) - h)
    B = sp.Matrix.vstack(sp.zeros(6, 2), model.D)
    return StateEquation(sp.Matrix.vstack(model.q, model.qd), F, E, f, B)
