"""Planar tip constraints p(r) = 0 and their frames (eqs 20–22).

:class:`Constraint` is the planar constraint :math:`p(\\mathbf r) = 0` of eq (21) with
its companion coordinate :math:`s(\\mathbf r)`, the matrix :math:`\\mathbf E` of
eqs (20), (22) and the derivatives of E and E⁻ᵀ that eqs (18), (19) need
(:class:`EDerivatives`, :class:`InverseTransposeDerivatives`,
:func:`inv_T_derivatives`); a straight line is closed-form, any other curve comes
from sympy expressions (:meth:`Constraint.from_expressions`). The ``frame`` and
``frame4`` kernels are what a generated controller calls for them
(:data:`FRAME_KERNEL`, :data:`FRAME4_KERNEL`: generated for a line,
:func:`line_frame_program`, :func:`line_frame4_program`; Python callbacks for any
other curve, :func:`frame_callback`, :func:`frame4_callback`).

Only numpy is imported at module level; sympy is imported inside the functions that
turn expressions into callables.

References
----------
The paper is ``/work/shared/paper/hybrid-control-flexible-2dof.md``, eqs (18)–(22),
read together with its ``ERRATA.md``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any, Callable, NamedTuple, Sequence

import numpy as np


__all__ = [
    "Constraint",
    "EDerivatives",
    "InverseTransposeDerivatives",
    "inv_T_derivatives",
    "FRAME_KERNEL",
    "FRAME4_KERNEL",
    "frame_callback",
    "frame4_callback",
    "line_frame4_program",
    "line_frame_program",
]


class EDerivatives(NamedTuple):
    """``E`` and its first three time derivatives along a tip path, each shape (2, 2).

    Row 0 is the along-surface direction (paired with u_P), row 1 the normal (paired
    with u_F); units 1/s^k times those of ``E``.

    Attributes
    ----------
    E : ndarray, shape (2, 2)
        ``[∂s/∂r; ∂p/∂r]`` at the tip position.
    E_dot, E_ddot, E_dddot : ndarray, shape (2, 2)
        Its first, second and third time derivatives, 1/s, 1/s², 1/s³.
    """

    E: np.ndarray
    E_dot: np.ndarray
    E_ddot: np.ndarray
    E_dddot: np.ndarray


class InverseTransposeDerivatives(NamedTuple):
    """``E^{-T}`` and its first two time derivatives, each shape (2, 2) (eq (19)).

    Attributes
    ----------
    E_inv_T : ndarray, shape (2, 2)
        ``E^{-T}``, which maps the force F to the frame's (tangential, normal) parts.
    E_inv_T_dot, E_inv_T_ddot : ndarray, shape (2, 2)
        Its first and second time derivatives, 1/s and 1/s².
    """

    E_inv_T: np.ndarray
    E_inv_T_dot: np.ndarray
    E_inv_T_ddot: np.ndarray


def inv_T_derivatives(
    E: np.ndarray, E_dot: np.ndarray, E_ddot: np.ndarray
) -> InverseTransposeDerivatives:
    """Time derivatives of ``E^{-T}`` from those of ``E``.

    Uses ``d(A^-1) = -A^-1 A' A^-1`` and
    ``d2(A^-1) = A^-1 (2 A' A^-1 A' - A'') A^-1``, then transposes.

    Parameters
    ----------
    E, E_dot, E_ddot : ndarray, shape (2, 2)
        ``E`` and its first two time derivatives (e.g. from
        :meth:`Constraint.E_derivatives`).

    Returns
    -------
    InverseTransposeDerivatives
        ``(E^{-T}, d/dt E^{-T}, d2/dt2 E^{-T})``, each shape (2, 2).

    Raises
    ------
    ValueError
        If an input is not a finite (2, 2) array or `E` is singular.

    References
    ----------
    Eq (19), where these appear as Ė^{-T} and Ë^{-T} (ERRATA).
    """
    mats = []
    for label, m in (("E", E), ("E_dot", E_dot), ("E_ddot", E_ddot)):
        m = np.asarray(m, dtype=float)
        if m.shape != (2, 2) or not np.all(np.isfinite(m)):
            raise ValueError(f"{label} must be a finite (2, 2) array, got {m!r}")
        mats.append(m)
    A, A1, A2 = mats
    if np.linalg.cond(A) > 1e12:
        raise ValueError(f"E is singular (p and s are dependent here): E = {A.tolist()}")
    Ai = np.linalg.inv(A)
    Ai1 = -Ai @ A1 @ Ai
    Ai2 = Ai @ (2.0 * A1 @ Ai @ A1 - A2) @ Ai
    return InverseTransposeDerivatives(Ai.T, Ai1.T, Ai2.T)


class _LineGeometry:
    """Closed forms for a straight line; all derivatives of ``E`` vanish."""

    def __init__(self, point: np.ndarray, angle: float, side: float) -> None:
        c, s = math.cos(angle), math.sin(angle)
        self.point = point
        self.rows = np.array([[c, s], [side * s, -side * c]])

    def values(self, r: np.ndarray) -> np.ndarray:
        return self.rows @ (r - self.point)

    def jet(self, r: np.ndarray, k: int) -> np.ndarray:
        return self.rows.copy() if k == 0 else np.zeros((2,) * (k + 2))


class _SymbolicGeometry:
    """Lambdified ``(s, p)`` and derivative tensors of ``E`` up to third order."""

    def __init__(self, values: Callable, jets: tuple[Callable, ...]) -> None:
        self._values = values
        self._jets = jets

    def values(self, r: np.ndarray) -> np.ndarray:
        return np.asarray(self._values(r[0], r[1]), dtype=float).reshape(2)

    def jet(self, r: np.ndarray, k: int) -> np.ndarray:
        return np.asarray(self._jets[k](r[0], r[1]), dtype=float).reshape((2,) * (k + 2))


_SIDES = {"right": 1.0, "left": -1.0}


@dataclass(frozen=True)
class Constraint:
    """A planar tip constraint ``p(r) = 0`` with its along-surface coordinate ``s(r)``.

    Build one with :meth:`line`, :meth:`plane_y` or :meth:`from_expressions`.

    Notes
    -----
    * ``p > 0`` means the tip penetrates the environment; for a line, ``p`` is the
      penetration depth (signed distance, m).
    * ``E`` has ``∂s/∂r`` as its **first** row (the along-surface direction, paired
      with the position servo u_P of eq (18)) and ``∂p/∂r`` as its **second** row (the
      normal, paired with the force servo u_F of eq (19)).  Eqs (20), (22) label these
      the other way round (e_P = ∂p/∂r first); the paper's ERRATA notes the labels are
      inconsistent with the role assignment, and this order is the one under which
      ``[u_P, 0]`` in eq (18) drives motion along the surface.
    * Derivative tensors index ``E`` first: ``dE_dr(r)[i, j, k] = ∂E_ij/∂r_k``,
      ``d2E_dr2(r)[i, j, k, l] = ∂²E_ij/∂r_k∂r_l``, and so on; they are symmetric in
      the trailing indices.

    Attributes
    ----------
    description : str
        Human-readable definition, used in messages.

    References
    ----------
    Eqs (18)-(22).
    """

    description: str
    _geometry: Any = field(repr=False, compare=False)

    # -------------------------------------------------------------- construction
    @classmethod
    def line(
        cls, point: Sequence[float], angle: float, *, environment: str = "right"
    ) -> Constraint:
        """A straight line through `point` with direction `angle`.

        Parameters
        ----------
        point : array_like, shape (2,)
            A point on the line, m; ``s = 0`` there.
        angle : float
            Direction of increasing ``s``, rad from the x axis.
        environment : {"right", "left"}, optional
            Side of the line, seen facing the direction of increasing ``s``, on which
            the environment lies (``p > 0``).  Default ``"right"``: a line at angle 0
            has the environment below it.

        Returns
        -------
        Constraint
            ``s = d·(r - point)``, ``p = n·(r - point)`` with unit direction ``d`` and
            unit normal ``n`` into the environment; ``E = [d; n]`` is constant.
        """
        if environment not in _SIDES:
            raise ValueError(
                f"environment must be one of {tuple(_SIDES)}, got {environment!r}"
            )
        pt = np.asarray(point, dtype=float)
        if pt.shape != (2,) or not np.all(np.isfinite(pt)):
            raise ValueError(f"point must be a finite (2,) array in m, got {point!r}")
        angle = float(angle)
        if not math.isfinite(angle):
            raise ValueError(f"angle must be finite, got {angle!r}")
        return cls(
            f"line through ({pt[0]:g}, {pt[1]:g}) m at {angle:g} rad, "
            f"environment on the {environment}",
            _LineGeometry(pt, angle, _SIDES[environment]),
        )

    @classmethod
    def plane_y(cls, y0: float = -0.3) -> Constraint:
        """The horizontal surface ``y = y0`` with the environment below it.

        ``p = y0 - y`` (penetration depth, m) and ``s = x``; default ``y0 = -0.3`` m is
        the surface of the paper's simulation (section 5).

        Parameters
        ----------
        y0 : float, m
            Height of the surface.

        Returns
        -------
        Constraint
        """
        return cls.line((0.0, y0), 0.0, environment="right")

    @classmethod
    def from_expressions(
        cls,
        p_expr: Any,
        s_expr: Any,
        *,
        reference_point: Sequence[float],
        description: str | None = None,
    ) -> Constraint:
        """A constraint from expressions in the symbols ``x`` and ``y`` (m).

        Gradients and the derivative tensors up to fourth order of ``p`` and ``s`` are
        formed symbolically and lambdified with numpy.

        Parameters
        ----------
        p_expr, s_expr : str or sympy.Expr
            ``p(x, y)`` (positive inside the environment) and ``s(x, y)``.
        reference_point : array_like, shape (2,)
            A point, m, where ``p`` and ``s`` must be mutually independent
            (``det E != 0``), typically the initial tip position.
        description : str, optional
            Label; defaults to the two expressions.

        Raises
        ------
        ValueError
            On unparsable expressions, symbols other than ``x``, ``y``, a non-finite
            evaluation at `reference_point`, or dependent ``p`` and ``s`` there.

        References
        ----------
        Eqs (21), (22) and the independence assumption between them.
        """
        import sympy

        x, y = sympy.Symbol("x"), sympy.Symbol("y")
        exprs = []
        for label, raw in (("p", p_expr), ("s", s_expr)):
            try:
                e = sympy.sympify(raw, locals={"x": x, "y": y})
            except (sympy.SympifyError, SyntaxError, TypeError) as exc:
                raise ValueError(f"cannot parse {label} = {raw!r}: {exc}") from exc
            others = sorted(str(v) for v in e.free_symbols if v.name not in ("x", "y"))
            if others:
                raise ValueError(f"{label} = {raw!r} has symbols {others}; only x, y allowed")
            exprs.append(e.xreplace({v: (x if v.name == "x" else y) for v in e.free_symbols}))
        p, s = exprs
        desc = description or f"p = {p}, s = {s}"

        grads = [sympy.derive_by_array(f, (x, y)) for f in (s, p)]
        jets = []
        for _ in range(4):
            rows = [g.tolist() for g in grads]
            jets.append(sympy.lambdify((x, y), rows, modules="numpy", cse=True))
            grads = [sympy.derive_by_array(g, (x, y)) for g in grads]
        values = sympy.lambdify((x, y), [s, p], modules="numpy")
        constraint = cls(desc, _SymbolicGeometry(values, tuple(jets)))

        E = constraint.E(reference_point)
        norms = np.linalg.norm(E, axis=1)
        if abs(np.linalg.det(E)) <= 1e-9 * norms.prod():
            raise ValueError(
                f"constraint {desc!r}: p and s are not mutually independent at "
                f"{list(np.asarray(reference_point, float))} (det E = 0, E = {E.tolist()})"
            )
        return constraint

    # -------------------------------------------------------------- evaluation
    def _point(self, r: Any, label: str = "r") -> np.ndarray:
        arr = np.asarray(r, dtype=float)
        if arr.shape != (2,) or not np.all(np.isfinite(arr)):
            raise ValueError(
                f"constraint {self.description!r}: {label} must be a finite (2,) array, "
                f"got {r!r}"
            )
        return arr

    def _checked(self, value: np.ndarray, what: str, r: np.ndarray) -> np.ndarray:
        if not np.all(np.isfinite(value)):
            raise ValueError(
                f"constraint {self.description!r}: {what} is not finite at r = {r.tolist()}"
            )
        return value

    def _values(self, r: Any) -> np.ndarray:
        r = self._point(r)
        with np.errstate(all="ignore"):
            return self._checked(self._geometry.values(r), "(s, p)", r)

    def _jet(self, r: Any, k: int) -> np.ndarray:
        r = self._point(r)
        with np.errstate(all="ignore"):
            return self._checked(self._geometry.jet(r, k), ("E", "dE", "d2E", "d3E")[k], r)

    @property
    def is_line(self) -> bool:
        """True for a straight line: E is then constant and its derivatives vanish."""
        return isinstance(self._geometry, _LineGeometry)

    def p(self, r: Sequence[float] | np.ndarray) -> float:
        """Constraint function of eq (21), m for a line; ``> 0`` inside the environment.

        Parameters
        ----------
        r : array_like, shape (2,)
            Tip position (x, y), m.

        Returns
        -------
        float
            p(r): the penetration depth, m for a line (negative off the surface).
        """
        return float(self._values(r)[1])

    def s(self, r: Sequence[float] | np.ndarray) -> float:
        """Along-surface coordinate (the position-controlled y_P), m for a line.

        Parameters
        ----------
        r : array_like, shape (2,)
            Tip position (x, y), m.

        Returns
        -------
        float
            s(r), m for a line.
        """
        return float(self._values(r)[0])

    def surface_coordinates(self, points: Sequence[Sequence[float]] | np.ndarray
                            ) -> np.ndarray:
        """``(s, p)`` at many tip positions at once.

        Parameters
        ----------
        points : array_like, shape (m, 2)
            Tip positions (x, y), m.

        Returns
        -------
        ndarray, shape (m, 2)
            Columns s and p, as :meth:`s` and :meth:`p` give them one point at a time.
        """
        pts = np.asarray(points, dtype=float)
        if pts.ndim != 2 or pts.shape[1] != 2 or not np.all(np.isfinite(pts)):
            raise ValueError(f"constraint {self.description!r}: points must be finite, shape "
                             f"(m, 2), got shape {pts.shape}")
        if self.is_line:
            g = self._geometry
            return (pts - g.point) @ g.rows.T
        return np.array([self._values(r) for r in pts]).reshape(len(pts), 2)

    def E(self, r: Sequence[float] | np.ndarray) -> np.ndarray:
        """``E = [∂s/∂r; ∂p/∂r]``, ndarray shape (2, 2) (eqs (20), (22), rows swapped).

        Parameters
        ----------
        r : array_like, shape (2,)
            Tip position (x, y), m.

        Returns
        -------
        ndarray, shape (2, 2)
            Row 0 the along-surface direction ∂s/∂r, row 1 the normal ∂p/∂r.
        """
        return self._jet(r, 0)

    def dE_dr(self, r: Sequence[float] | np.ndarray) -> np.ndarray:
        """``∂E_ij/∂r_k``, ndarray shape (2, 2, 2), per m.

        Parameters
        ----------
        r : array_like, shape (2,)
            Tip position (x, y), m.

        Returns
        -------
        ndarray, shape (2, 2, 2), 1/m
            Indexed ``[i, j, k]``; zero for a line.
        """
        return self._jet(r, 1)

    def d2E_dr2(self, r: Sequence[float] | np.ndarray) -> np.ndarray:
        """``∂²E_ij/∂r_k∂r_l``, ndarray shape (2, 2, 2, 2), per m².

        Parameters
        ----------
        r : array_like, shape (2,)
            Tip position (x, y), m.

        Returns
        -------
        ndarray, shape (2, 2, 2, 2), 1/m²
            Indexed ``[i, j, k, l]``; zero for a line.
        """
        return self._jet(r, 2)

    def d3E_dr3(self, r: Sequence[float] | np.ndarray) -> np.ndarray:
        """``∂³E_ij/∂r_k∂r_l∂r_m``, ndarray shape (2, 2, 2, 2, 2), per m³.

        Parameters
        ----------
        r : array_like, shape (2,)
            Tip position (x, y), m.

        Returns
        -------
        ndarray, shape (2, 2, 2, 2, 2), 1/m³
            Indexed ``[i, j, k, l, m]``; zero for a line.
        """
        return self._jet(r, 3)

    def E_derivatives(
        self,
        r: Sequence[float] | np.ndarray,
        rdot: Sequence[float] | np.ndarray,
        rddot: Sequence[float] | np.ndarray,
        rdddot: Sequence[float] | np.ndarray,
    ) -> EDerivatives:
        """``E`` and its time derivatives along a tip path, by the chain rule.

        ``Ė = dE·ṙ``, ``Ë = d²E[ṙ, ṙ] + dE·r̈``,
        ``E⃛ = d³E[ṙ, ṙ, ṙ] + 3 d²E[ṙ, r̈] + dE·r⃛``.

        Parameters
        ----------
        r, rdot, rddot, rdddot : array_like, shape (2,)
            Tip position, m, and its first three time derivatives, m/s^k.

        Returns
        -------
        EDerivatives
            ``(E, E_dot, E_ddot, E_dddot)``, each ndarray shape (2, 2).

        References
        ----------
        Eq (18) uses all four, eq (19) the first three via :func:`inv_T_derivatives`.
        """
        r = self._point(r)
        v = self._point(rdot, "rdot")
        a = self._point(rddot, "rddot")
        j = self._point(rdddot, "rdddot")
        E, d1, d2, d3 = (self._jet(r, k) for k in range(4))
        E_dot = d1 @ v
        E_ddot = d2 @ v @ v + d1 @ a
        E_dddot = d3 @ v @ v @ v + 3.0 * (d2 @ a @ v) + d1 @ j
        return EDerivatives(E, E_dot, E_ddot, E_dddot)


#: The ``frame`` kernel a generated controller calls (args, outputs as
#: :func:`zerodyn.symbolic.kernels.layout` gives kernels): the along-surface coordinate
#: s, E and Ė at the tip position r and velocity ṙ; ``line`` = [E (row-major), s
#: offset] describes a straight line (ignored by the frame of another constraint).
FRAME_KERNEL = ((("r", 2), ("rd", 2), ("line", 5)),
                (("s", (1,)), ("E", (2, 2)), ("E_dot", (2, 2))))


def _line_program(name: str, kernel, outputs):
    """A line's frame kernel as a :class:`~zerodyn.symbolic.sample_program.SampleProgram`
    ``name`` with the inputs and outputs of ``kernel``; ``outputs(prog, r, line)`` gives
    the values by output name."""
    from zerodyn.symbolic.layout import Layout
    from zerodyn.symbolic.sample_program import SampleProgram

    args, outs = kernel
    prog = SampleProgram(name, [(a, Layout(a, ((a, (k,)),))) for a, k in args],
                         Layout(name.removeprefix("line_"), outs), {})
    prog.output(outputs(prog, prog.inputs["r"]["r"], prog.inputs["line"]["line"]))
    return prog


def line_frame_program():
    """The frame of a straight line as a generated kernel ``line_frame``: s = E₀·r +
    s_offset, E constant, Ė = 0 (:data:`FRAME_KERNEL`).

    Returns
    -------
    SampleProgram
    """
    import sympy as sp

    return _line_program("line_frame", FRAME_KERNEL, lambda prog, r, line: {
        "s": [line[0] * r[0] + line[1] * r[1] + line[4]],
        "E": sp.Matrix(2, 2, list(line[:4])), "E_dot": sp.zeros(2, 2)})


#: The ``frame4`` kernel of the flexible controller: s and E with its first three time
#: derivatives along (ṙ, r̈, r⃛), and E⁻ᵀ with its first two; ``line`` = [E, E⁻ᵀ
#: (row-major), s offset] describes a straight line.
FRAME4_KERNEL = ((("r", 2), ("rd", 2), ("rdd", 2), ("rddd", 2), ("line", 9)),
                 (("s", (1,)), ("E", (2, 2)), ("E1", (2, 2)), ("E2", (2, 2)),
                  ("E3", (2, 2)), ("Eit", (2, 2)), ("Eit1", (2, 2)), ("Eit2", (2, 2))))


def line_frame4_program():
    """The ``frame4`` kernel of a straight line, generated as ``line_frame4``: s = E₀·r
    + s_offset, E and E⁻ᵀ constant, their derivatives zero (:data:`FRAME4_KERNEL`).

    Returns
    -------
    SampleProgram
    """
    import sympy as sp

    def outputs(prog, r, line):
        with sp.evaluate(False):
            s = line[0] * r[0] + line[1] * r[1] + line[8]
        zero = sp.zeros(2, 2)
        return {"s": prog.let("s", [s], exact=True)[0], "E": sp.Matrix(2, 2, list(line[:4])),
                "E1": zero, "E2": zero, "E3": zero,
                "Eit": sp.Matrix(2, 2, list(line[4:8])), "Eit1": zero, "Eit2": zero}

    return _line_program("line_frame4", FRAME4_KERNEL, outputs)


def _c_callback(n_vectors: int, values):
    """``values(*vectors)`` (each input a 2-vector) as a C-callable kernel
    ``(in_1, …, in_n, line, out)`` writing the flat values into ``out``."""
    import ctypes

    ptr = ctypes.POINTER(ctypes.c_double)

    def kernel(*args):
        *ins, _line, out = args
        for i, value in enumerate(values(*(np.array([v[0], v[1]]) for v in ins))):
            out[i] = float(value)

    return ctypes.CFUNCTYPE(None, *[ptr] * (n_vectors + 2))(kernel)


def frame4_callback(constraint: "Constraint"):
    """The ``frame4`` kernel of any constraint as a C-callable Python function (the
    Python step of the flexible controller on a curved constraint).

    Parameters
    ----------
    constraint : Constraint
        The tip constraint.

    Returns
    -------
    ctypes function
        ``frame4(r, rd, rdd, rddd, line, out)``; keep a reference while it may be called.
    """
    def values(r, rd, rdd, rddd):
        Ed = constraint.E_derivatives(r, rd, rdd, rddd)
        Ei = inv_T_derivatives(Ed.E, Ed.E_dot, Ed.E_ddot)
        return np.concatenate([[constraint.s(r)]] + [np.ravel(m) for m in Ed]
                              + [np.ravel(Ei.E_inv_T), np.ravel(Ei.E_inv_T_dot),
                                 np.ravel(Ei.E_inv_T_ddot)])

    return _c_callback(4, values)


def frame_callback(constraint: "Constraint"):
    """The ``frame`` kernel of any constraint as a C-callable Python function (for the
    Python step on a curved constraint; the compiled loop serves lines only).

    Parameters
    ----------
    constraint : Constraint
        The tip constraint.

    Returns
    -------
    ctypes function
        ``frame(r, rd, line, out)`` writing s, E and Ė = (∂E/∂r) ṙ; keep a reference
        while it may be called.
    """
    def values(r, rd):
        zero = np.zeros(2)
        E_dot = constraint.E_derivatives(r, rd, zero, zero).E_dot
        return np.concatenate([[constraint.s(r)], constraint.E(r).ravel(), E_dot.ravel()])

    return _c_callback(2, values)
