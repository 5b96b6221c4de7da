r"""Control systems a user brings: control-affine and mechanical, with their structure.

A :class:`ControlAffineSystem` is

.. math::

    \dot x = f(x, p) + G(x, p)\,u, \qquad y = h(x, p),

with n states, m inputs and as many outputs, written in sympy; ``p`` are the
remaining free symbols (parameters), whose values may be given when the system is
built (defaults) or at each evaluation (``params=``). A
:class:`~zerodyn.symbolic.mechanical.MechanicalSystem` is the special case
M(q) q̈ + c(q, q̇) = B(q) u with outputs y(q).

What a system answers:

* :meth:`ControlAffineSystem.relative_degree` — the vector relative degree at a
  state (or generically), with its numeric margin σ_min(A(x0)) and, where it is not
  defined, the cause in plain words (:data:`CAUSES`);
* :meth:`ControlAffineSystem.normal_form` — the coordinates ξ = (h_i, L_f h_i, …,
  L_f^(r_i-1) h_i) and a complement η (chosen among the states when not given);
* :meth:`ControlAffineSystem.zero_dynamics` — the zero dynamics, symbolic where
  an inverse of the coordinate map is linear, always compiled to C
  (:class:`zerodyn.symbolic.compiled.CompiledZeroDynamics`).

Structural facts (an expression vanishes identically, a matrix has full rank) are
decided numerically at seeded random states with the parameters at their values, as
in :mod:`zerodyn.symbolic.normal_form`, never by :func:`sympy.simplify`.

References
----------
A. Isidori, *Nonlinear Control Systems*, 3rd ed., Springer, 1995, Sec. 4.1 (relative
degree, normal form), 4.3 (zero dynamics), 5.1 (vector relative degree, decoupling
matrix). H. K. Khalil, *Nonlinear Systems*, 3rd ed., 2002, Sec. 13.2.
"""

from __future__ import annotations

import functools
import numbers
from collections.abc import Mapping, Sequence
from dataclasses import dataclass

import numpy as np
import sympy as sp
from sympy.core.function import AppliedUndef
from sympy.matrices import MatrixBase

from zerodyn.errors import InputError, InputTypeError
from zerodyn.symbolic import normal_form as nf

__all__ = ["CAUSES", "ROUTES", "ControlAffineSystem", "NormalForm", "LieEntry",
           "RelativeDegreeResult", "RelativeDegreeError"]

#: Why a relative degree is not defined, by name (``RelativeDegreeResult.cause``).
CAUSES = {
    "non_square": "the numbers of inputs and outputs differ",
    "no_input_path": "an output is never reached by the input",
    "singular_decoupling_matrix": "the decoupling matrix has lower rank at every state",
    "vanishing_lie_derivative": "a Lie derivative vanishes at the point but not identically",
    "singular_at_point": "the decoupling matrix is singular at the point only",
}


#: What answers instead when the relative degree is not defined, by cause.
ROUTES = {
    "non_square": "zeros(point) answers through the linearisation (the invariant zeros "
                  "of its system matrix)",
    "no_input_path": "zeros(point) answers through the linearisation; an output the input "
                     "never reaches has no zero dynamics of its own",
    "singular_decoupling_matrix": "zeros(point) answers through the linearisation (the "
                                  "invariant zeros of its system matrix)",
    "vanishing_lie_derivative": "zeros(point) answers through the linearisation, and "
                                "zero_dynamics() where the relative degree is defined",
    "singular_at_point": "zeros(point) answers through the linearisation, and "
                         "zero_dynamics() at points where A is nonsingular",
}


class RelativeDegreeError(InputError):
    """No relative degree where one is needed; ``result`` says why.

    Parameters
    ----------
    result : RelativeDegreeResult
        The search that failed; its ``message`` is the error's text.
    """

    def __init__(self, result: RelativeDegreeResult):
        super().__init__(result.message)
        self.result = result


@dataclass(frozen=True)
class LieEntry:
    """One Lie derivative L_G L_f^k h_i met while the relative degree is sought.

    Attributes
    ----------
    output : int
    k : int
        Number of L_f applied before L_G.
    expression : tuple of sympy.Expr, length m
        The row L_G L_f^k h_i.
    identically_zero : bool
        Zero at every random state (the row that sets r_i is the first that is not).
    norm_at_point : float or None
        ‖L_G L_f^k h_i(x0)‖₂ at the point (None without a point).
    generic_norm : float
        Largest norm at the random states (0 for an identically zero row).
    """

    output: int
    k: int
    expression: tuple
    identically_zero: bool
    norm_at_point: float | None
    generic_norm: float


@dataclass(frozen=True)
class RelativeDegreeResult:
    """Vector relative degree at a point, its margin, and why it may not be defined.

    Attributes
    ----------
    orders : tuple of int, length m
        r_i = 1 + the first k with L_G L_f^k h_i not identically zero (0 for an output
        the input never reaches).
    is_defined : bool
        The relative degree exists at the point (or generically without a point):
        rows below r_i vanish near the point and A(x0) is nonsingular.
    cause : str or None
        A key of :data:`CAUSES`, None when defined.
    message : str
        The verdict in plain words.
    point : ndarray, shape (n,), or None
    margin : float
        σ_min(A(x0)), the smallest singular value of the decoupling matrix at the point
        (at the first random state without a point). Row i of A maps u to y_i^(r_i),
        so with all r_i = r the margin is in units of y / s^r per unit of u (e.g.
        m/s² per N for a position output of relative degree 2 driven by a force); with
        mixed orders the rows have different units and the margin depends on how the
        outputs are scaled.
    singular_values : ndarray, shape (min(p, m),)
    decoupling_matrix : ndarray, shape (p, m)
        A at the point (or the first random state).
    generic_rank : int
        Rank of A(x) at random states.
    lie_derivatives : tuple of LieEntry
        Every row examined, with its size at the point.
    route : str or None
        Where the relative degree is not defined, what answers instead
        (:data:`ROUTES`); None when defined.
    """

    orders: tuple
    is_defined: bool
    cause: str | None
    message: str
    point: np.ndarray | None
    margin: float
    singular_values: np.ndarray
    decoupling_matrix: np.ndarray
    generic_rank: int
    lie_derivatives: tuple
    route: str | None = None

    @property
    def total(self) -> int:
        """Σ r_i, the number of output coordinates ξ."""
        return sum(self.orders)

    def __str__(self) -> str:
        return self.message

    def to_pandas(self):
        """One row per Lie derivative examined: output, k, identically_zero, norms.

        Returns
        -------
        pandas.DataFrame
            Columns ``output``, ``k``, ``identically_zero``, ``norm_at_point`` and
            ``generic_norm`` (see :class:`LieEntry`).
        """
        import pandas as pd

        return pd.DataFrame([dict(output=e.output, k=e.k, identically_zero=e.identically_zero,
                                  norm_at_point=e.norm_at_point, generic_norm=e.generic_norm)
                             for e in self.lie_derivatives])


@dataclass(frozen=True)
class NormalForm:
    r"""Normal-form coordinates (ξ, η) and the equations in them.

    ξ_i,j' = ξ_i,j+1 for j < r_i, ξ_i,r_i' = b_i(x) + A_i(x) u, and
    η' = L_f η(x) + L_G η(x) u.

    Attributes
    ----------
    states : tuple of sympy.Symbol, length n
    orders : tuple of int, length m
    xi : sympy.ImmutableMatrix, shape (Σ r_i, 1)
        (h_1, L_f h_1, …, L_f^(r_1-1) h_1, h_2, …).
    eta : sympy.ImmutableMatrix, shape (k, 1)
        The complement, k = n − Σ r_i.
    decoupling_matrix : sympy.ImmutableMatrix, shape (m, m)
        A(x), row i = L_G L_f^(r_i-1) h_i.
    drift : sympy.ImmutableMatrix, shape (m, 1)
        b(x), entry i = L_f^(r_i) h_i.
    eta_drift : sympy.ImmutableMatrix, shape (k, 1)
        L_f η.
    eta_input : sympy.ImmutableMatrix, shape (k, m)
        L_G η (zero when η was chosen with L_G η = 0).

    References
    ----------
    Isidori (1995), Sec. 5.1, eq (5.10)-(5.12).
    """

    states: tuple
    orders: tuple
    xi: sp.ImmutableMatrix
    eta: sp.ImmutableMatrix
    decoupling_matrix: sp.ImmutableMatrix
    drift: sp.ImmutableMatrix
    eta_drift: sp.ImmutableMatrix
    eta_input: sp.ImmutableMatrix

    @property
    def mapping(self) -> sp.ImmutableMatrix:
        """Φ(x) = (ξ, η), shape (n, 1)."""
        return sp.ImmutableMatrix.vstack(self.xi, self.eta)


# --------------------------------------------------------------------------
# Input checking
# --------------------------------------------------------------------------


def _expr(value, where: str) -> sp.Expr:
    if isinstance(value, sp.Basic):
        return value
    if isinstance(value, numbers.Real) and not isinstance(value, bool):
        return sp.sympify(value)
    raise InputTypeError(f"{where} is a {type(value).__name__} ({value!r:.60}), not a sympy "
                    "expression")


def _matrix(value, where: str, *, column: bool) -> sp.ImmutableMatrix:
    """A sympy matrix from a Matrix or nested sequences of sympy expressions."""
    if isinstance(value, MatrixBase):
        rows = value.tolist()
    elif isinstance(value, (sp.Basic, numbers.Real)) and column:
        rows = [[value]]
    elif isinstance(value, (Sequence, np.ndarray)) and not isinstance(value, str):
        items = list(value)
        if column:
            rows = [[e] for e in items]
        else:
            rows = [list(r) if isinstance(r, (Sequence, np.ndarray, MatrixBase))
                    and not isinstance(r, str) else [r] for r in items]
    else:
        raise InputTypeError(f"{where} is a {type(value).__name__}, not a sympy matrix or a "
                        "sequence of sympy expressions")
    checked = [[_expr(e, f"{where}[{i}, {j}]" if not column else f"{where}[{i}]")
                for j, e in enumerate(r)] for i, r in enumerate(rows)]
    if column and any(len(r) != 1 for r in checked):
        raise InputError(f"{where} must be a column, got rows of lengths "
                         f"{sorted({len(r) for r in checked})}")
    if len({len(r) for r in checked}) > 1:
        raise InputError(f"{where} has rows of different lengths")
    cols = len(checked[0]) if checked else 0
    return sp.ImmutableMatrix(len(checked), cols, [e for r in checked for e in r])


def _plain_symbols(values, where: str) -> tuple[tuple, dict]:
    """States as plain Symbols; functions of time q(t) become Symbol('q')."""
    out, renames = [], {}
    for i, s in enumerate(values):
        s = _expr(s, f"{where}[{i}]")
        if isinstance(s, AppliedUndef):
            renames[s] = sp.Symbol(s.func.__name__)
            s = renames[s]
        if not isinstance(s, sp.Symbol):
            raise InputTypeError(f"{where}[{i}] = {s} is not a sympy Symbol")
        out.append(s)
    if len(set(out)) != len(out):
        raise InputError(f"{where} contain duplicates: {out}")
    return tuple(out), renames


def _names(names, default: str, count: int, where: str) -> tuple:
    if names is None:
        return tuple(f"{default}[{i}]" for i in range(count))
    names = tuple(str(n) for n in names)
    if len(names) != count:
        raise InputError(f"{where} must name {count} signals, got {len(names)}")
    return names


def _number(value, where: str) -> float:
    """A finite real number, or an InputError naming ``where``."""
    if isinstance(value, bool) or not isinstance(value, (numbers.Real, np.floating,
                                                         np.integer)):
        raise InputError(f"{where} = {value!r:.40} is not a real number")
    value = float(value)
    if not np.isfinite(value):
        raise InputError(f"{where} = {value!r} is not finite")
    return value


# --------------------------------------------------------------------------
# Systems
# --------------------------------------------------------------------------


class ControlAffineSystem:
    r"""ẋ = f(x, p) + G(x, p) u, y = h(x, p): a square control-affine system in sympy.

    Parameters
    ----------
    f : sympy Matrix or sequence of n sympy expressions
        Drift vector field.
    G : sympy Matrix, shape (n, m), or nested sequences
        Input vector fields as columns.
    h : sympy Matrix or sequence of m sympy expressions
        Outputs; as many as inputs, each depending on the state.
    states : sequence of n sympy Symbols
        The order of x. Functions of time ``q(t)`` are renamed to plain symbols.
    inputs, outputs : sequence of str, optional, keyword-only
        Signal names (default ``u[i]``, ``y[i]``), as in python-control.
    params : Mapping, optional, keyword-only
        Default values of parameters (symbol or its name -> float); every other free
        symbol is a parameter whose value must come with each evaluation.
    name : str, keyword-only
        Names the cache entry of the compiled kernels.
    zero_tol : float, keyword-only
        A Lie derivative counts as identically zero when its modulus at every random
        state is at most ``zero_tol``; the default suits exact coefficients, raise it
        (e.g. 1e-9) for floating-point coefficients that cancel only to rounding.

    Raises
    ------
    TypeError
        An entry is not a sympy expression (strings and callables are refused).
    ValueError
        Shapes disagree, the numbers of inputs and outputs differ, an output does not
        depend on the state, a default value is not a finite number or names no
        parameter.

    Examples
    --------
    >>> import sympy as sp
    >>> x1, x2, a = sp.symbols("x1 x2 a")
    >>> sys = ControlAffineSystem([x2, -a * sp.sin(x1)], [[0], [1]], [x1], [x1, x2],
    ...                           params={a: 2.0})
    >>> sys.relative_degree([0.1, 0.0]).orders
    (2,)
    """

    def __init__(self, f, G, h, states, *, inputs=None, outputs=None, params=None,
                 name: str = "system", zero_tol: float = 1e-20):
        states, renames = _plain_symbols(states, "states")
        n = len(states)
        if n == 0:
            raise InputError("states must hold at least one symbol")
        f = _matrix(f, "f", column=True).xreplace(renames)
        G = _matrix(G, "G", column=False).xreplace(renames)
        h = _matrix(h, "h", column=True).xreplace(renames)
        if f.rows != n:
            raise InputError(f"f has {f.rows} entries for {n} states")
        if G.rows != n and G.rows == 1 and G.cols == n:
            raise InputError(f"G must have shape (n, m) = ({n}, m); got (1, {n}): a single "
                             "input field is a column")
        if G.rows != n:
            raise InputError(f"G has {G.rows} rows for {n} states")
        m, p = G.cols, h.rows
        if m == 0:
            raise InputError("G has no columns: the system has no input")
        if p == 0:
            raise InputError("h has no entries: the system has no output")
        for i, hi in enumerate(h):
            if not hi.free_symbols & set(states):
                raise InputError(f"output h[{i}] = {hi} does not depend on the state")
        if not np.isfinite(zero_tol) or zero_tol <= 0:
            raise InputError(f"zero_tol must be a positive number, got {zero_tol!r}")
        self.f, self.G, self.h, self.states = f, G, h, states
        self.inputs = _names(inputs, "u", m, "inputs")
        self.outputs = _names(outputs, "y", p, "outputs")
        found = set().union(*(e.free_symbols for e in (*f, *G, *h))) - set(states)
        self.parameters = tuple(sorted(found, key=str))
        self.name = str(name)
        self.zero_tol = float(zero_tol)
        self.params = self._check_params(params, "params")

    # ------------------------------------------------------------ properties
    @property
    def nstates(self) -> int:
        """n, the number of states."""
        return len(self.states)

    @property
    def ninputs(self) -> int:
        """m, the number of inputs."""
        return self.G.cols

    @property
    def noutputs(self) -> int:
        """p, the number of outputs."""
        return self.h.rows

    def __repr__(self) -> str:
        return (f"<{type(self).__name__} {self.name!r}: {self.nstates} states, "
                f"{self.ninputs} inputs, parameters {[str(s) for s in self.parameters]}>")

    @classmethod
    def from_statespace(cls, sys, *, name: str = "linear", zero_tol: float = 1e-9):
        """The linear system ẋ = A x + B u, y = C x as a control-affine system.

        Parameters
        ----------
        sys : control.StateSpace
            D must be zero (a nonzero D is relative degree 0, no zero dynamics here).
        name : str, keyword-only
            Name of the system.
        zero_tol : float, keyword-only
            Floating-point entries cancel only to rounding, hence 1e-9.

        Returns
        -------
        ControlAffineSystem
            States ``x0 … x(n-1)``; signal names from ``sys``.
        """
        A, B, C, D = (np.asarray(getattr(sys, k), float) for k in "ABCD")
        if np.any(D != 0):
            raise InputError("D is not zero: the output depends directly on the input "
                             "(relative degree 0)")
        x = sp.symbols(f"x0:{A.shape[0]}")
        X = sp.Matrix(x)
        return cls(sp.Matrix(A) * X, sp.Matrix(B), sp.Matrix(C) * X, x,
                   inputs=sys.input_labels, outputs=sys.output_labels, name=name,
                   zero_tol=zero_tol)

    # ------------------------------------------------------------ parameters
    def _check_params(self, params, where: str) -> dict:
        if params is None:
            return {}
        if not isinstance(params, Mapping):
            raise InputTypeError(f"{where} must be a mapping of parameter -> value, got "
                            f"{type(params).__name__}")
        by_name = {str(s): s for s in self.parameters}
        out = {}
        for key, value in params.items():
            sym = by_name.get(str(key)) if isinstance(key, (str, sp.Symbol)) else None
            if sym is None:
                raise InputError(f"{where}: {key!r} is not a parameter of this system "
                                 f"(parameters: {', '.join(by_name) or 'none'})")
            if isinstance(value, bool) or not isinstance(value, numbers.Real) or \
                    not np.isfinite(float(value)):
                raise InputError(f"{where}[{key}] = {value!r} is not a finite real number")
            out[sym] = float(value)
        return out

    def parameter_values(self, params=None) -> dict:
        """Every parameter's value: the defaults updated by ``params``.

        Parameters
        ----------
        params : mapping of str or sympy.Symbol to float, optional
            Values that replace the system's defaults, by parameter (symbol or name).

        Returns
        -------
        dict of sympy.Symbol to float
            A value for every free parameter of the system.

        Raises
        ------
        TypeError
            ``params`` is not a mapping.
        ValueError
            Naming the free symbols that have no value.
        """
        values = {**self.params, **self._check_params(params, "params")}
        missing = [str(s) for s in self.parameters if s not in values]
        if missing:
            raise InputError(f"free symbols without values: {', '.join(missing)} (give them "
                             "in params=, or as defaults when building the system)")
        return values

    def _point(self, point, where: str = "point") -> np.ndarray:
        if isinstance(point, Mapping):
            by_name = {str(s): i for i, s in enumerate(self.states)}
            x = np.full(self.nstates, np.nan)
            for key, value in point.items():
                if str(key) not in by_name:
                    raise InputError(f"{where}: {key!r} is not a state (states: "
                                     f"{', '.join(by_name)})")
                x[by_name[str(key)]] = _number(value, f"{where}[{key}]")
            if np.isnan(x).any():
                missing = [str(s) for s, v in zip(self.states, x) if np.isnan(v)]
                raise InputError(f"{where}: no value for the states {', '.join(missing)}")
            return x
        if point is None or isinstance(point, (str, bytes)):
            raise InputError(f"{where} must be {self.nstates} numbers (one per state), got "
                             f"{point!r:.60}")
        try:
            x = np.asarray(point, dtype=float)
        except (TypeError, ValueError):
            raise InputError(f"{where} must be {self.nstates} numbers (one per state), got "
                             f"{point!r:.60}") from None
        if x.ndim > 1:
            raise InputError(f"{where} must be a flat sequence of {self.nstates} numbers, got "
                             f"shape {x.shape}")
        x = x.reshape(-1)
        if x.size != self.nstates:
            raise InputError(f"{where} must have {self.nstates} entries (one per state), got "
                             f"{x.size}")
        if not np.all(np.isfinite(x)):
            raise InputError(f"{where} has non-finite entries: {x}")
        return x

    # ------------------------------------------------------------ linearisation
    @functools.cached_property
    def _linear_functions(self):
        """numpy functions (x, u, p) -> (∂(f + G u)/∂x, G, ∂h/∂x, f + G u)."""
        u = sp.symbols(f"_u0:{self.ninputs}", cls=sp.Dummy)
        F = self.f + self.G * sp.Matrix(u)
        exprs = [F.jacobian(self.states), self.G, self.h.jacobian(self.states), F]
        return sp.lambdify([list(self.states), list(u), list(self.parameters)], exprs,
                           modules="numpy", cse=True)

    def _input(self, value, where: str = "input") -> np.ndarray:
        if value is None:
            return np.zeros(self.ninputs)
        try:
            u = np.asarray(value, dtype=float).reshape(-1)
        except (TypeError, ValueError):
            raise InputError(f"{where} must be {self.ninputs} numbers, got {value!r:.60}") \
                from None
        if u.size != self.ninputs:
            raise InputError(f"{where} must have {self.ninputs} entries (one per input), "
                             f"got {u.size}")
        if not np.all(np.isfinite(u)):
            raise InputError(f"{where} has non-finite entries: {u}")
        return u

    def linear_matrices(self, point, *, input=None, params=None) -> tuple:
        """A, B, C, D of the linearisation at (x0, u0) and the rate f(x0) + G(x0) u0.

        Parameters
        ----------
        point : array_like, shape (n,), or Mapping state -> value
            The state x0.
        input : array_like, shape (m,), optional, keyword-only
            The input u0 held at the point (default zeros); an equilibrium needs
            f(x0) + G(x0) u0 = 0.
        params : Mapping, optional, keyword-only
            Parameter values (override the defaults); all must be known.

        Returns
        -------
        tuple
            A (n, n) = ∂(f + G u0)/∂x, B (n, m) = G(x0), C (p, n) = ∂h/∂x, D (p, m) = 0,
            and the rate ẋ(x0, u0), shape (n,) (zero at an equilibrium).

        Raises
        ------
        InputError
            A point, input or parameter that is missing, of the wrong length or not
            finite, or a point where the system is undefined.
        """
        values = self.parameter_values(params)
        x0, u0 = self._point(point), self._input(input)
        p = [values[s] for s in self.parameters]
        with np.errstate(all="ignore"):
            A, B, C, rate = (np.asarray(e, dtype=float) for e in
                             self._linear_functions(x0, u0, p))
        A, B = A.reshape(self.nstates, self.nstates), B.reshape(self.nstates, self.ninputs)
        C, rate = C.reshape(self.noutputs, self.nstates), rate.reshape(-1)
        if not all(np.all(np.isfinite(M)) for M in (A, B, C, rate)):
            raise InputError(f"point: the system is undefined at x = {x0.tolist()} (a "
                             "Jacobian entry is not finite there)")
        return A, B, C, np.zeros((self.noutputs, self.ninputs)), rate

    def linearize(self, point, *, input=None, params=None):
        """The linearisation at (x0, u0) as a ``control.StateSpace`` with signal names.

        Parameters
        ----------
        point : array_like, shape (n,), or Mapping state -> value
            The state x0.
        input : array_like, shape (m,), optional, keyword-only
            The input u0 (default zeros).
        params : Mapping, optional, keyword-only
            Parameter values (override the defaults).

        Returns
        -------
        control.StateSpace
            δẋ = A δx + B δu, δy = C δx: n states named as ``states``, m inputs named
            ``inputs``, p outputs named ``outputs`` (see :meth:`linear_matrices`).
        """
        import control

        A, B, C, D, _ = self.linear_matrices(point, input=input, params=params)
        return control.ss(A, B, C, D, states=[str(s) for s in self.states],
                          inputs=list(self.inputs), outputs=list(self.outputs),
                          name=f"{self.name} linearised")

    def zeros(self, point=None, *, input=None, params=None):
        """The zeros at a point, for every shape of system, and which route answers.

        The zeros are the finite invariant zeros of the linearisation at (x0, u0)
        (:func:`zerodyn.symbolic.zeros.linear_zeros`: the Rosenbrock system-matrix
        pencil, reduced and deflated). Where the vector relative degree is defined at
        the point (square systems with a nonsingular decoupling matrix), at an
        equilibrium these are the poles of the linearised zero dynamics; where it is
        not (non-square, singular decoupling matrix, a vanishing Lie derivative), the
        linearisation still answers and ``cause`` says why the zero dynamics does not.

        Parameters
        ----------
        point : array_like, shape (n,), or Mapping state -> value
            The state x0 (usually an equilibrium).
        input : array_like, shape (m,), optional, keyword-only
            The input u0 held there (default zeros); an equilibrium needs
            f(x0) + G(x0) u0 = 0.
        params : Mapping, optional, keyword-only
            Parameter values (override the defaults).

        Returns
        -------
        zerodyn.symbolic.zeros.PointZeros
            ``zeros`` (s-plane, a set), ``kinds``, ``route``, ``cause``, ``message``,
            the named ``linearization``.

        Raises
        ------
        InputError
            No point, or a point, input or parameter of the wrong length, not finite or
            where the system is undefined.
        """
        import control

        from zerodyn.symbolic.zeros import PointZeros, linear_zeros

        if point is None:
            raise InputError("point: the zeros are those of the linearisation at a state; "
                             f"give point (n = {self.nstates} values, e.g. an equilibrium)")
        A, B, C, D, rate = self.linear_matrices(point, input=input, params=params)
        x0, u0 = self._point(point), self._input(input)
        rd = self.relative_degree(x0, params=params)
        lin = linear_zeros((A, B, C, D))
        residual = float(np.linalg.norm(rate))
        scale = np.linalg.norm(A, 2) * (1.0 + np.linalg.norm(x0)) + \
            np.linalg.norm(B, 2) * (1.0 + np.linalg.norm(u0))
        equilibrium = residual <= 1e-9 * max(scale, 1e-300)
        zs = ", ".join(f"{z.real:.6g}{z.imag:+.6g}j" if z.imag else f"{z.real:.6g}"
                       for z in lin.zeros) or "none"
        if rd.is_defined:
            route = "zero_dynamics"
            how = ("the relative degree is defined here: "
                   + ("they are the poles of the linearised zero dynamics at this "
                      "equilibrium" if equilibrium else "this is no equilibrium "
                      f"(|ẋ| = {residual:.3g}), so they describe the linearisation only"))
        else:
            route = "linearisation"
            how = (f"from the linearisation's system matrix: the relative degree is not "
                   f"defined here ({CAUSES[rd.cause]})")
        message = (f"zeros at this point: {zs} ({lin.zeros.size} of a system with "
                   f"{self.nstates} states, {self.ninputs} inputs, {self.noutputs} "
                   f"outputs), {how}")
        names = dict(states=[str(s) for s in self.states], inputs=list(self.inputs),
                     outputs=list(self.outputs), name=f"{self.name} linearised")
        return PointZeros(zeros=lin.zeros, kinds=lin.kinds, error_bounds=lin.error_bounds,
                          linear=lin, linearization=control.ss(A, B, C, D, **names),
                          point=x0, input=u0, equilibrium_residual=residual,
                          relative_degree=rd, route=route,
                          cause=None if rd.is_defined else rd.cause, message=message)

    # ------------------------------------------------------------ structure
    @functools.cached_property
    def _fields(self) -> sp.ImmutableMatrix:
        return self.f.row_join(self.G)

    @functools.lru_cache(maxsize=None)
    def _chain(self, i: int, k: int):
        """L_f^k h_i."""
        if k == 0:
            return self.h[i]
        return nf.lie_row(self._chain(i, k - 1), self.f, self.states)[0]

    @functools.lru_cache(maxsize=None)
    def _lie_g(self, i: int, k: int) -> tuple:
        """(L_f^(k+1) h_i, L_G L_f^k h_i as a tuple of m expressions)."""
        row = nf.lie_row(self._chain(i, k), self._fields, self.states)
        return row[0], tuple(row[1:])

    def _sampler(self, values: dict) -> nf.GenericPoints:
        """Random states (seeded) with the parameters at ``values`` (others random)."""
        return self._samplers(tuple(values.get(s) for s in self.parameters))

    @functools.lru_cache(maxsize=8)
    def _samplers(self, key) -> nf.GenericPoints:
        fixed = {s: v for s, v in zip(self.parameters, key) if v is not None}
        return nf.GenericPoints(self.states, [*self.f, *self.G, *self.h], params=fixed,
                           n_points=4, seed=0, dps=30, zero_tol=self.zero_tol)

    def _at(self, exprs, x, values) -> np.ndarray:
        """Values of ``exprs`` at state x with the parameters at ``values``."""
        variables = tuple(self.states) + tuple(values)
        out = nf.evaluate_at_points(list(exprs), variables, [[*x.tolist(), *values.values()]], 30)[0]
        if not np.all(np.isfinite(out)):
            raise InputError(f"an expression is undefined at the point {x.tolist()}")
        return nf.real_if_close(out)

    def relative_degree(self, point=None, *, params=None, tol: float = 1e-9
                        ) -> RelativeDegreeResult:
        """The vector relative degree at a state, its margin, or why it is not defined.

        Parameters
        ----------
        point : array_like, shape (n,), or Mapping state -> value, optional
            The state x0. Without it the relative degree on an open dense set of
            states (generic) is returned, decided at random states.
        params : Mapping, optional, keyword-only
            Parameter values (override the defaults). With a point all must be known;
            without one, parameters left without a value are drawn at random.
        tol : float, keyword-only
            A row vanishes at the point when its norm is at most ``tol`` times its
            largest norm at the random states; A(x0) is singular when
            σ_min ≤ ``tol`` σ_max.

        Returns
        -------
        RelativeDegreeResult
            ``is_defined``, ``orders``, ``margin`` = σ_min(A(x0)), ``cause`` and a
            plain ``message``.

        References
        ----------
        Isidori (1995), Sec. 4.1 (SISO: a row that vanishes at x0 but not nearby leaves
        the relative degree undefined at x0) and Sec. 5.1 (vector relative degree).
        """
        if isinstance(tol, bool) or not isinstance(tol, numbers.Real) or \
                not (0 < tol < 1):
            raise InputError(f"tol must be a number between 0 and 1 (a relative threshold), "
                             f"got {tol!r}")
        if point is None:
            values = {**self.params, **self._check_params(params, "params")}
            x0 = None
        else:
            values = self.parameter_values(params)
            x0 = self._point(point)
        sampler = self._sampler(values)
        n, m, q = self.nstates, self.ninputs, self.noutputs
        orders, entries, first_rows = [], [], []
        cause, detail = None, ""
        for i in range(q):
            for k in range(n):
                _, row = self._lie_g(i, k)
                zero = all(sampler.is_zero(row))
                generic = 0.0 if zero else float(np.max(np.linalg.norm(
                    sampler.values(list(row)), axis=1)))
                at = None if x0 is None else float(np.linalg.norm(self._at(row, x0, values)))
                entries.append(LieEntry(i, k, row, zero, at, generic))
                if not zero:
                    orders.append(k + 1)
                    first_rows.append(row)
                    if (cause is None and at is not None and at <= tol * generic):
                        cause = "vanishing_lie_derivative"
                        expr = "(" + ", ".join(map(str, row)) + ")"
                        expr = expr if len(expr) <= 80 else "its row"
                        detail = (f"L_G L_f^{k} h of output {self.outputs[i]} = {expr} is "
                                  f"not identically zero (norm up to {generic:.3g} at other "
                                  f"states) but vanishes at this point (norm {at:.3g}): it is "
                                  "zero only on a set through the point, so the relative "
                                  f"degree is not defined here; off that set it is {k + 1}")
                    break
            else:
                orders.append(0)
                cause = "no_input_path"
                detail = (f"output {self.outputs[i]} is never reached by the input: "
                          f"L_G L_f^k h vanishes identically for k = 0 … {n - 1}, so it has "
                          "no relative degree (the input does not move it)")
                break
        orders = tuple(orders) + (0,) * (q - len(orders))
        if cause == "no_input_path":
            A_sym = None
            rank = 0
        else:
            A_sym = sp.ImmutableMatrix([list(r) for r in first_rows])
            rank = sampler.rank(A_sym)
        if A_sym is None:
            A0 = np.zeros((q, m))
        elif x0 is None:
            A0 = nf.real_if_close(sampler.values(list(A_sym))[0]).reshape(q, m)
        else:
            A0 = np.asarray(self._at(A_sym, x0, values)).reshape(q, m)
        s = np.linalg.svd(A0, compute_uv=False)
        if q != m and cause != "no_input_path":
            cause = "non_square"
            detail = (f"the system has {m} input{'s' * (m > 1)} and {q} output"
                      f"{'s' * (q > 1)} (orders of the outputs {orders}): a vector relative "
                      "degree and a zero dynamics need as many outputs as inputs")
        elif A_sym is not None and rank < m:
            cause = "singular_decoupling_matrix"
            detail = (f"the decoupling matrix A(x) (row i = L_G L_f^(r_i-1) h_i, orders "
                      f"{orders}) has rank {rank} < {m} at every state: no vector relative "
                      "degree exists. A dynamic extension (integrators in front of some "
                      "inputs) or other outputs can give one")
        elif cause is None and x0 is not None and not (s[-1] > tol * s[0]):
            cause = "singular_at_point"
            detail = (f"the decoupling matrix is singular at this point (σ_min = {s[-1]:.3g}, "
                      f"σ_max = {s[0]:.3g}) though of rank {m} at other states: the "
                      "relative degree is not defined here")
        where = "at this point" if x0 is not None else "at generic states"
        if cause is None:
            message = (f"relative degree {orders} {where} (Σ r = {sum(orders)}, zero dynamics "
                       f"of dimension {n - sum(orders)}); margin σ_min(A) = {s[-1]:.6g} "
                       f"{self._margin_units(orders)}")
        else:
            message = ("relative degree not defined: " + detail + "; " + ROUTES[cause])
        return RelativeDegreeResult(
            orders=orders, is_defined=cause is None, cause=cause, message=message, point=x0,
            margin=float(s[-1]) if s.size else 0.0, singular_values=s, decoupling_matrix=A0,
            generic_rank=rank, lie_derivatives=tuple(entries),
            route=None if cause is None else ROUTES[cause])

    def _margin_units(self, orders) -> str:
        """The units of σ_min(A): [y_i] / s^(r_i) per [u], in words."""
        if len(set(orders)) == 1:
            return (f"(units of y/s^{orders[0]} per unit of u: A maps u to the "
                    f"{orders[0]}-th output derivatives)")
        return ("(units of y_i/s^(r_i) per unit of u, row by row: A maps u to the "
                "r_i-th output derivatives; with mixed orders scale the outputs before "
                "comparing margins)")

    def _generic_orders(self, params) -> tuple:
        result = self.relative_degree(None, params=params)
        if not result.is_defined:
            raise RelativeDegreeError(result)
        return result.orders

    def normal_form(self, *, eta=None, params=None) -> NormalForm:
        """Normal-form coordinates (ξ, η) with the equations in them.

        Parameters
        ----------
        eta : sequence of k sympy expressions in the states, optional, keyword-only
            The complement; default: k states chosen in order such that x ↦ (ξ, η)
            has a nonsingular Jacobian at random states.
        params : Mapping, optional, keyword-only
            Values for the structural tests (missing ones are drawn at random).

        Returns
        -------
        NormalForm

        Raises
        ------
        RelativeDegreeError
            When the relative degree is not defined at generic states.
        """
        orders = self._generic_orders(params)
        m = self.ninputs
        xi = [self._chain(i, k) for i in range(m) for k in range(orders[i])]
        rows = [self._lie_g(i, orders[i] - 1) for i in range(m)]
        k = self.nstates - len(xi)
        manifold = self._manifold_points(xi, params)
        if eta is None:
            eta_m = self._choose_eta(xi, params, manifold)
        else:
            eta_m = _matrix(eta, "eta", column=True)
            if eta_m.rows != k:
                raise InputError(f"eta must have n - Σ r_i = {k} entries, got {eta_m.rows}")
            unknown = set().union(*(e.free_symbols for e in eta_m)) - set(self.states) - \
                set(self.parameters)
            if unknown:
                raise InputError(f"eta: {', '.join(sorted(map(str, unknown)))} are neither "
                                 "states nor parameters of the system")
            self._check_eta(xi, eta_m, params, manifold)
        lie = [nf.lie_row(e, self._fields, self.states) for e in eta_m]
        return NormalForm(
            states=self.states, orders=orders, xi=sp.ImmutableMatrix(len(xi), 1, xi),
            eta=eta_m, decoupling_matrix=sp.ImmutableMatrix([list(r[1]) for r in rows]),
            drift=sp.ImmutableMatrix(m, 1, [r[0] for r in rows]),
            eta_drift=sp.ImmutableMatrix(k, 1, [row[0] for row in lie]),
            eta_input=sp.ImmutableMatrix(k, m, [e for row in lie for e in row[1:]]))

    def _values_for_checks(self, params) -> dict:
        """Parameter values for numeric checks: given ones, the rest seeded U(0.5, 1.5)."""
        values = {**self.params, **self._check_params(params, "params")}
        rng = np.random.default_rng(17)
        return {s: values[s] if s in values else float(rng.uniform(0.5, 1.5))
                for s in self.parameters}

    def _manifold_points(self, xi, params, count: int = 3) -> list:
        """Up to ``count`` states on ξ(x) = 0, each the Gauss–Newton projection
        (minimum-norm steps) of a seeded random state in [−0.5, 0.5]ⁿ."""
        if not xi:
            return []
        values = self._values_for_checks(params)
        X = sp.ImmutableMatrix(xi)
        fn = sp.lambdify([list(self.states), list(values)], [X, X.jacobian(self.states)],
                         modules="numpy", cse=True)
        p = list(values.values())
        rng = np.random.default_rng(29)
        points = []
        for _ in range(count):
            x = rng.uniform(-0.5, 0.5, self.nstates)
            with np.errstate(all="ignore"):
                for _ in range(60):
                    r, J = (np.asarray(a, float) for a in fn(x, p))
                    r, J = r.reshape(-1), J.reshape(len(xi), self.nstates)
                    if not (np.all(np.isfinite(r)) and np.all(np.isfinite(J))):
                        break
                    if np.max(np.abs(r)) <= 1e-12 * (1.0 + np.max(np.abs(x))):
                        points.append((x.copy(), J))
                        break
                    x = x - np.linalg.lstsq(J, r, rcond=None)[0]
        return points

    def _eta_rows(self, eta_m, params, x) -> np.ndarray:
        values = self._values_for_checks(params)
        jac = sp.ImmutableMatrix(eta_m).jacobian(self.states)
        fn = sp.lambdify([list(self.states), list(values)], jac, modules="numpy")
        with np.errstate(all="ignore"):
            return np.asarray(fn(x, list(values.values())), float).reshape(eta_m.rows,
                                                                               self.nstates)

    @staticmethod
    def _independent(rows) -> bool:
        s = np.linalg.svd(rows, compute_uv=False)
        return bool(s.size) and np.all(np.isfinite(s)) and s[-1] > 1e-9 * s[0]

    def _greedy_states(self, dxi) -> list:
        chosen = []
        for j in range(self.nstates):
            trial = np.vstack([dxi, np.eye(self.nstates)[chosen + [j]]])
            if np.linalg.matrix_rank(trial, tol=1e-9 * max(1.0, np.abs(trial).max())) == \
                    trial.shape[0]:
                chosen.append(j)
        return chosen

    def _choose_eta(self, xi, params, manifold=()) -> sp.ImmutableMatrix:
        """k states completing ξ: at a point of ξ(x) = 0 when one is found (so that η
        parametrises the zero-dynamics manifold), else at a random state."""
        if manifold:
            rows = manifold[0][1]
        else:
            values = {**self.params, **self._check_params(params, "params")}
            sampler = nf.GenericPoints(self.states, [*self.f, *self.G, *self.h],
                                       params=values, n_points=1, seed=3, dps=30,
                                       zero_tol=self.zero_tol)
            jac = sp.ImmutableMatrix(xi).jacobian(self.states) if xi else sp.zeros(0, 1)
            rows = (nf.real_if_close(sampler.values(list(jac))[0]).reshape(len(xi), -1)
                    if xi else np.zeros((0, self.nstates)))
        chosen = self._greedy_states(rows)
        return sp.ImmutableMatrix(len(chosen), 1, [self.states[j] for j in chosen])

    def _check_eta(self, xi, eta_m, params, manifold) -> None:
        """Refuse an η with which x ↦ (ξ, η) is singular at every manifold point found."""
        if not manifold or not eta_m.rows:
            return
        for x, dxi in manifold:
            if self._independent(np.vstack([dxi, self._eta_rows(eta_m, params, x)])):
                return
        x, dxi = manifold[0]
        better = [str(self.states[j]) for j in self._greedy_states(dxi)]
        raise InputError(
            f"eta = ({', '.join(map(str, eta_m))}) does not parametrise the zero-dynamics "
            f"manifold ξ(x) = 0: x ↦ (ξ, η) is singular at each of its {len(manifold)} "
            f"points tried (e.g. x = {np.round(x, 6).tolist()}); states that do: "
            f"({', '.join(better)})")

    def zero_dynamics(self, *, eta=None, params=None, symbolic: bool = True,
                      backend: str = "auto"):
        """The zero dynamics, compiled; symbolic in η where the inverse map is linear.

        Built once per system and arguments within a process (a second call returns the
        same object); across processes the compiled kernels come from the on-disk cache.

        Parameters
        ----------
        eta : sequence of sympy expressions, optional, keyword-only
            The complement η(x) (see :meth:`normal_form`).
        params : Mapping, optional, keyword-only
            Values for the structural tests; evaluation takes its own ``params``.
        symbolic : bool, keyword-only
            Also form u* and η' = q(η) in sympy (small systems); the compiled kernels
            never need it.
        backend : {"auto", "c", "numpy"}, keyword-only
            C kernels (compiled and cached) or numpy; ``"auto"`` uses C when a compiler
            is found (:data:`zerodyn.symbolic.compiled.BACKENDS`).

        Returns
        -------
        zerodyn.symbolic.compiled.CompiledZeroDynamics
        """
        from zerodyn.symbolic.compiled import CompiledZeroDynamics

        key = (None if eta is None else sp.srepr(tuple(_matrix(eta, "eta", column=True))),
               None if params is None else tuple(sorted(
                   (str(k), v) for k, v in self._check_params(params, "params").items())),
               bool(symbolic), backend)
        cache = self.__dict__.setdefault("_zero_dynamics_cache", {})
        if key not in cache:
            cache[key] = CompiledZeroDynamics(self, self.normal_form(eta=eta, params=params),
                                              symbolic=symbolic, backend=backend)
        return cache[key]
