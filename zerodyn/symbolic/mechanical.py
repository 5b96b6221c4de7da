r"""Mechanical systems M(q) q̈ + c(q, q̇) = B(q) u with outputs y(q).

Given directly, or taken from a :mod:`sympy.physics.mechanics` ``LagrangesMethod``
(M q̈ = forcing) or ``KanesMethod`` (with generalized speeds u = q̇). The result is a
:class:`~zerodyn.symbolic.systems.ControlAffineSystem` with state x = (q, q̇) and
everything it answers (relative degree, normal form, zero dynamics).

References
----------
sympy's ``sympy.physics.mechanics`` documentation (``LagrangesMethod``,
``KanesMethod``: the forms ``mass_matrix`` · q̈ = ``forcing``).
"""

from __future__ import annotations

import sympy as sp
from sympy.core.function import AppliedUndef

from zerodyn.errors import InputError
from zerodyn.symbolic.systems import ControlAffineSystem, _expr, _matrix, _plain_symbols

__all__ = ["MechanicalSystem"]


class MechanicalSystem(ControlAffineSystem):
    r"""M(q) q̈ + c(q, q̇) = B(q) u with outputs y(q), as a control-affine system.

    The state is x = (q, q̇); f = (q̇, −M⁻¹c), G = (0, M⁻¹B) with M⁻¹ applied by a
    symbolic LU solve.

    Parameters
    ----------
    mass_matrix : sympy Matrix, shape (N, N)
        M(q), symmetric positive definite.
    forces : sympy column, shape (N, 1)
        c(q, q̇): Coriolis, centrifugal, gravity, springs, damping.
    input_matrix : sympy Matrix, shape (N, m)
        B(q).
    coordinates : sequence of N sympy Symbols
        q.
    outputs : sequence of m sympy expressions in q
        The outputs y = h(q), one per input.
    velocities : sequence of N sympy Symbols, optional, keyword-only
        q̇ (default ``<q>_dot``).
    inputs, output_names, params, name, zero_tol
        As for :class:`ControlAffineSystem` (``output_names`` is its ``outputs``).
    """

    def __init__(self, mass_matrix, forces, input_matrix, coordinates, outputs, *,
                 velocities=None, inputs=None, output_names=None, params=None,
                 name: str = "mechanical", zero_tol: float = 1e-20):
        q, renames = _plain_symbols(coordinates, "coordinates")
        N = len(q)
        if velocities is None:
            qd = tuple(sp.Symbol(f"{s}_dot") for s in q)
        else:
            qd, more = _plain_symbols(velocities, "velocities")
            renames.update(more)
        if len(qd) != N:
            raise InputError(f"{len(qd)} velocities for {N} coordinates")
        M = _matrix(mass_matrix, "mass_matrix", column=False).xreplace(renames)
        c = _matrix(forces, "forces", column=True).xreplace(renames)
        B = _matrix(input_matrix, "input_matrix", column=False).xreplace(renames)
        y = _matrix(outputs, "outputs", column=True).xreplace(renames)
        if M.shape != (N, N):
            raise InputError(f"mass_matrix must be ({N}, {N}), got {M.shape}")
        if c.rows != N or B.rows != N:
            raise InputError(f"forces and input_matrix need {N} rows, got {c.rows} and "
                             f"{B.rows}")
        if M.free_symbols & set(qd) or B.free_symbols & set(qd):
            raise InputError("mass_matrix and input_matrix may depend on q only, not q̇")
        for i, yi in enumerate(y):
            if yi.free_symbols & set(qd):
                raise InputError(f"outputs[{i}] = {yi} depends on velocities; a mechanical "
                                 "system's outputs are functions y(q)")
        solved = M.LUsolve(sp.Matrix(c).row_join(sp.Matrix(B)))
        f = sp.Matrix.vstack(sp.Matrix(qd), -solved[:, 0])
        G = sp.Matrix.vstack(sp.zeros(N, B.cols), solved[:, 1:])
        super().__init__(f, G, y, (*q, *qd), inputs=inputs, outputs=output_names,
                         params=params, name=name, zero_tol=zero_tol)
        self.mass_matrix, self.forces, self.input_matrix = M, c, B
        self.coordinates, self.velocities = q, qd

    @classmethod
    def from_lagrange(cls, method, inputs, outputs, *, output_names=None, params=None,
                      name: str = "lagrange"):
        """From a ``sympy.physics.mechanics.LagrangesMethod`` (M q̈ = forcing).

        Parameters
        ----------
        method : LagrangesMethod
            With ``form_lagranges_equations()`` already called; no constraints.
        inputs : sequence of m symbols or dynamicsymbols
            The inputs, which must enter the forcing affinely.
        outputs : sequence of m expressions in the coordinates q(t)
            The outputs y = h(q), one per input.
        output_names, params, name
            As for :class:`MechanicalSystem`.
        """
        if getattr(method, "coneqs", None):
            raise InputError("LagrangesMethod with constraints is not supported")
        q = list(method.q)
        t = sp.Symbol("t")
        qd = [s.diff(t) for s in q]
        return cls._from_method(method, q, qd, inputs, outputs, output_names, params, name)

    @classmethod
    def from_kane(cls, method, inputs, outputs, *, output_names=None, params=None,
                  name: str = "kane"):
        """From a ``sympy.physics.mechanics.KanesMethod`` whose speeds are u = q̇.

        Parameters
        ----------
        method : KanesMethod
            With ``kanes_equations()`` already called and kinematic equations q̇_i = u_i.
        inputs, outputs, output_names, params, name
            As for :meth:`from_lagrange`.
        """
        q, u = list(method.q), list(method.u)
        kin = method.kindiffdict()
        t = sp.Symbol("t")
        for qi, ui in zip(q, u):
            if sp.simplify(kin.get(qi.diff(t), sp.nan) - ui) != 0:
                raise InputError(f"the generalized speeds must be u = q̇; got "
                                 f"{qi.diff(t)} = {kin.get(qi.diff(t))}")
        return cls._from_method(method, q, u, inputs, outputs, output_names, params, name)

    @classmethod
    def _from_method(cls, method, q, qd, inputs, outputs, output_names, params, name):
        inputs = [_expr(u, f"inputs[{i}]") for i, u in enumerate(inputs)]
        t = sp.Symbol("t")
        # the velocity symbols are replaced first, so that q(t) inside Derivative(q(t), t)
        # is not renamed on its own
        vel = {v: sp.Symbol(f"{v.func.__name__}_dot") if isinstance(v, AppliedUndef)
               else sp.Symbol(f"{v.args[0].func.__name__}_dot") for v in qd}
        pos = {s: sp.Symbol(s.func.__name__) for s in q}
        ins = {u: sp.Dummy(f"u{i}") for i, u in enumerate(inputs)}
        M = sp.Matrix(method.mass_matrix).xreplace(vel).xreplace(pos)
        F = sp.Matrix(method.forcing).xreplace(vel).xreplace(ins).xreplace(pos)
        dummies = list(ins.values())
        B = F.jacobian(dummies)
        if B.free_symbols & set(dummies):
            raise InputError("the inputs do not enter the equations affinely")
        if any(a.has(t) for a in (*M, *F)):
            raise InputError("the equations contain functions of time other than q, q̇ "
                             "and the inputs: list every input in inputs=")
        c = -F.xreplace({d: 0 for d in dummies})
        y = [_expr(e, f"outputs[{i}]") for i, e in enumerate(outputs)]
        y = [sp.sympify(e).xreplace(pos) for e in y]
        names = [str(u.func.__name__) if isinstance(u, AppliedUndef) else str(u)
                 for u in inputs]
        return cls(M, c, B, list(pos.values()), y, velocities=list(vel.values()),
                   inputs=names, output_names=output_names, params=params, name=name)
