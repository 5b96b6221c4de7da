"""Desired trajectories with exact derivatives.

A :class:`Trajectory` is a desired scalar signal of time (the along-surface position
:math:`y_{Pd}` or the normal force :math:`f_{Fd}`), stateless and frozen, that
supplies a known number of exact time derivatives. The flexible hybrid controller
needs 4 derivatives of the position and 2 of the force; a rigid one needs 2 and 0
(paper, text after eq (24)); :func:`require_order` checks this before a run starts.
Polynomial trajectories are also generated code for the compiled loop
(:func:`trajectory_kernel`, :func:`polynomial_program`). The tip constraints are in
:mod:`zerodyn.constraints`.

Only numpy is imported at module level; sympy is imported inside the functions that
turn expressions into callables (:class:`SympyTrajectory`).

References
----------
The paper is ``/work/shared/paper/hybrid-control-flexible-2dof.md``; equation
numbers below refer to it, read together with its ``ERRATA.md``.
"""

from __future__ import annotations

import abc
import math
from dataclasses import dataclass, field
from typing import Any, Callable, Sequence

import numpy as np

from zerodyn.errors import InfeasibleTaskError

__all__ = [
    "REQUIRED_ORDERS",
    "CallableTrajectory",
    "PolynomialTrajectory",
    "SympyTrajectory",
    "Trajectory",
    "paper_force_trajectory",
    "polynomial_program",
    "trajectory_callback",
    "trajectory_data",
    "trajectory_kernel",
    "paper_position_trajectory",
    "polynomial_expressions",
    "require_order",
]

#: Derivatives of the desired trajectories each controller needs, by controller and
#: role (paper, text after eq (24)).
REQUIRED_ORDERS: dict[str, dict[str, int]] = {
    "flexible": {"position": 4, "force": 2},
    "rigid": {"position": 2, "force": 0},
}


# --------------------------------------------------------------------------- helpers
def _check_n(n: Any) -> int:
    if isinstance(n, bool) or not isinstance(n, (int, np.integer)) or n < 0:
        raise ValueError(f"derivative count n must be a non-negative int, got {n!r}")
    return int(n)


def _check_order(order: Any, what: str) -> int | float:
    if order == math.inf:
        return math.inf
    if isinstance(order, bool) or not isinstance(order, (int, np.integer)) or order < 0:
        raise ValueError(f"{what}: order must be a non-negative int or math.inf, got {order!r}")
    return int(order)


def _check_time(t: Any, owner: str) -> float:
    if np.ndim(t) != 0:
        raise ValueError(f"{owner}: t must be a scalar time in s, got shape {np.shape(t)}")
    value = float(t)
    if not math.isfinite(value):
        raise ValueError(f"{owner}: t must be finite, got {value!r}")
    return value


# ----------------------------------------------------------------------- trajectories
class Trajectory(abc.ABC):
    """A desired scalar signal of time with a known number of exact derivatives.

    Subclasses are frozen dataclasses with at least the attributes below and
    implement :meth:`_derivatives`; validation happens here, once.

    Attributes
    ----------
    name : str
        Used in error messages and labels.
    order : int or math.inf
        Number of exact time derivatives available (``derivatives(t, n)`` accepts
        ``n <= order``).  For a held polynomial this is the number of derivatives
        that stay continuous across the ends of its window.
    """

    name: str
    order: int | float

    @abc.abstractmethod
    def _derivatives(self, t: float, n: int) -> Any:
        """Return ``[f(t), ..., f^(n)(t)]`` for validated scalar ``t`` and ``n``."""

    def derivatives(self, t: float, n: int) -> np.ndarray:
        """Value and the first `n` time derivatives at one time.

        Parameters
        ----------
        t : float
            Time, s.
        n : int
            Highest derivative wanted, ``0 <= n <= self.order``.

        Returns
        -------
        ndarray, shape (n+1,)
            ``[f(t), f'(t), ..., f^(n)(t)]`` in the signal's unit per s^k.

        Raises
        ------
        ValueError
            If `n` exceeds :attr:`order`, if `t` is not a finite scalar, or if the
            trajectory returns a wrongly shaped or non-finite result.
        """
        n = _check_n(n)
        if n > self.order:
            raise ValueError(
                f"trajectory {self.name!r} supplies {self.order} derivatives but "
                f"{n} were requested"
            )
        t = _check_time(t, f"trajectory {self.name!r}")
        out = np.asarray(self._derivatives(t, n), dtype=float)
        if out.shape != (n + 1,):
            raise ValueError(
                f"trajectory {self.name!r} returned shape {out.shape} for n={n}; "
                f"expected ({n + 1},)"
            )
        if not np.all(np.isfinite(out)):
            raise ValueError(
                f"trajectory {self.name!r} returned non-finite derivatives {out} at t={t}"
            )
        return out

    def evaluate(self, times: Sequence[float] | np.ndarray, n: int) -> np.ndarray:
        """Value and the first `n` derivatives on an array of times.

        Parameters
        ----------
        times : array_like, shape (m,)
            Times, s.
        n : int
            Highest derivative wanted, ``0 <= n <= self.order``.

        Returns
        -------
        ndarray, shape (n+1, m)
            Row ``k`` holds the k-th derivative at every time.
        """
        times = np.asarray(times, dtype=float)
        if times.ndim != 1:
            raise ValueError(
                f"trajectory {self.name!r}: times must be 1-D, got shape {times.shape}"
            )
        out = np.empty((_check_n(n) + 1, times.size))
        for j, t in enumerate(times):
            out[:, j] = self.derivatives(t, n)
        return out


def require_order(
    trajectory: Trajectory, needed: int, role: str, *, consumer: str = "the controller"
) -> None:
    """Fail early when a trajectory is not smooth enough for its consumer.

    Parameters
    ----------
    trajectory : Trajectory
        The desired trajectory.
    needed : int
        Derivatives the consumer uses, e.g. ``REQUIRED_ORDERS["flexible"]["position"]``.
    role : str
        What the trajectory is for (``"position"`` or ``"force"``), for the message.
    consumer : str, optional
        Who needs it, for the message, e.g. ``"the flexible controller"``.

    Raises
    ------
    InfeasibleTaskError
        (a ``ValueError``) ``"position trajectory 'foo' supplies 2 derivatives but
        the flexible controller needs 4"``.

    References
    ----------
    Paper, text after eq (24): 4 / 2 derivatives for the flexible controller,
    2 / 0 for a rigid one.
    """
    needed = _check_n(needed)
    if trajectory.order < needed:
        raise InfeasibleTaskError(
            f"{role} trajectory {trajectory.name!r} supplies {trajectory.order} "
            f"derivatives but {consumer} needs {needed}"
        )


_ARGUMENTS = ("normalised", "time")


def _derivative(c: np.ndarray) -> np.ndarray:
    """Coefficients (lowest power first) of the derivative of the polynomial ``c``, as
    ``numpy.polynomial.polynomial.polyder`` gives them (a constant gives ``[0]``)."""
    if c.size == 1:
        return np.zeros(1)
    return c[1:] * np.arange(1, c.size)


@dataclass(frozen=True)
class PolynomialTrajectory(Trajectory):
    """A polynomial on a time window, optionally held at its end values outside it.

    Parameters
    ----------
    coeffs : sequence of float, shape (d+1,)
        Coefficients in ascending powers of the argument ``u`` (signal unit).
    t_end : float
        End of the window, s.
    t_start : float, optional
        Start of the window, s; default 0.
    name : str, optional
        Label used in messages.
    hold : bool, optional
        If True (default) the signal is held at its end values outside
        ``[t_start, t_end]``: the value is frozen and every derivative is zero.
    argument : {"normalised", "time"}, optional
        ``"normalised"`` (default): ``u = (t - t_start) / (t_end - t_start)``, as in
        eqs (31), (32) with ``s = t/4``; ``"time"``: ``u = t`` in s.

    Attributes
    ----------
    order : int or math.inf
        With ``hold=False``, ``math.inf``.  With ``hold=True``, the largest ``k`` such
        that derivatives ``1..k`` of the polynomial vanish at both ends: the held
        signal is then exactly ``k`` times differentiable (derivative ``k + 1``
        jumps at an end).  For eq (31) this is 4 and for eq (32) it is 2, exactly what
        the flexible controller needs.  Use ``hold=False`` for higher derivatives
        inside the window.

    References
    ----------
    Eqs (31), (32).
    """

    coeffs: tuple[float, ...]
    t_end: float
    t_start: float = 0.0
    name: str = "polynomial"
    hold: bool = True
    argument: str = "normalised"
    order: int | float = field(init=False)

    def __post_init__(self) -> None:
        coeffs = np.atleast_1d(np.asarray(self.coeffs, dtype=float))
        if coeffs.ndim != 1 or coeffs.size == 0 or not np.all(np.isfinite(coeffs)):
            raise ValueError(
                f"polynomial trajectory {self.name!r}: coeffs must be a non-empty 1-D "
                f"sequence of finite numbers, got {self.coeffs!r}"
            )
        if self.argument not in _ARGUMENTS:
            raise ValueError(
                f"polynomial trajectory {self.name!r}: argument must be one of "
                f"{_ARGUMENTS}, got {self.argument!r}"
            )
        t0, t1 = float(self.t_start), float(self.t_end)
        if not (math.isfinite(t0) and math.isfinite(t1) and t1 > t0):
            raise ValueError(
                f"polynomial trajectory {self.name!r}: need finite t_start < t_end, "
                f"got {t0!r}, {t1!r}"
            )
        object.__setattr__(self, "coeffs", tuple(float(c) for c in coeffs))
        object.__setattr__(self, "t_start", t0)
        object.__setattr__(self, "t_end", t1)
        object.__setattr__(self, "order", self._held_order() if self.hold else math.inf)

    def _affine(self) -> tuple[float, float]:
        """``(offset, scale)`` with ``u = (t - offset) / scale``."""
        if self.argument == "normalised":
            return self.t_start, self.t_end - self.t_start
        return 0.0, 1.0

    def _held_order(self) -> int | float:
        c = np.asarray(self.coeffs)
        offset, scale = self._affine()
        ends = [(t - offset) / scale for t in (self.t_start, self.t_end)]
        k = 0
        while True:
            c = _derivative(c)
            if not np.any(c):
                return math.inf
            for u in ends:
                terms = c * u ** np.arange(c.size)
                if abs(terms.sum()) > 1e-9 * max(np.abs(terms).sum(), 1.0):
                    return k
            k += 1

    def derivatives(self, t: float, n: int) -> np.ndarray:
        """Value and the first `n` time derivatives at one time (see
        :meth:`Trajectory.derivatives`); the polynomial's output is finite and of the
        right shape by construction, so only the arguments are checked.

        Parameters
        ----------
        t : float
            Time, s (outside the window of a held trajectory: the end value, zero
            derivatives).
        n : int
            Highest derivative wanted, ``0 <= n <= self.order``.

        Returns
        -------
        ndarray, shape (n+1,)
            ``[f(t), f'(t), ..., f^(n)(t)]`` in the signal's unit per s^k.
        """
        if type(n) is not int or type(t) not in (float, int):
            return super().derivatives(t, n)
        if not 0 <= n <= self.order:
            return super().derivatives(t, n)           # raises with the full message
        if not math.isfinite(t):
            return super().derivatives(t, n)
        return self._derivatives(float(t), n)

    def _derivatives(self, t: float, n: int) -> np.ndarray:
        # scalar fast path (controllers call this every sample): Horner on the
        # precomputed derivative coefficients
        if self.hold and (t < self.t_start or t > self.t_end):
            t = min(max(t, self.t_start), self.t_end)
            out = np.zeros(n + 1)
            out[0] = self._derivatives(t, 0)[0]
            return out
        offset, scale = self._affine()
        u = (t - offset) / scale
        out = np.empty(n + 1)
        for k, c in enumerate(self._derivative_coeffs(n)):
            acc = 0.0
            for ck in reversed(c):
                acc = acc * u + ck
            out[k] = acc / scale**k
        return out

    def loop_data(self, nder: int) -> dict:
        """The blocks of this desired motion in a generated loop's data
        (:func:`zerodyn.symbolic.loop.trajectory_layout`, read by
        :func:`polynomial_expressions`).

        Parameters
        ----------
        nder : int
            Highest derivative the controller evaluates.

        Returns
        -------
        dict
            ``hold``, ``t_start``, ``t_end``, ``offset``, ``scale`` and ``coeffs``
            (nder + 1, NCOEF): the coefficients of each derivative, zero-padded.

        Raises
        ------
        ValueError
            If the polynomial has more coefficients than the loop's ``NCOEF``.
        """
        from zerodyn.symbolic.loop import NCOEF

        rows = self._derivative_coeffs(nder)
        if len(rows[0]) > NCOEF:
            raise ValueError(f"the trajectory {self.name!r} has {len(rows[0])} "
                             f"coefficients, more than the compiled loop's {NCOEF}")
        coeffs = np.zeros((nder + 1, NCOEF))
        for k, c in enumerate(rows):
            coeffs[k, :len(c)] = c
        offset, scale = self._affine()
        return dict(hold=float(self.hold), t_start=self.t_start, t_end=self.t_end,
                    offset=offset, scale=scale, coeffs=coeffs)

    def _derivative_coeffs(self, n: int) -> tuple:
        cache = self.__dict__.setdefault("_dcoeffs", [tuple(self.coeffs)])
        while len(cache) <= n:
            prev = cache[-1]
            cache.append(tuple(i * prev[i] for i in range(1, len(prev))) or (0.0,))
        return cache[: n + 1]

    def evaluate(self, times: Sequence[float] | np.ndarray, n: int) -> np.ndarray:
        """Vectorised :meth:`Trajectory.evaluate`.

        Parameters
        ----------
        times : array_like, shape (m,)
            Times, s.
        n : int
            Highest derivative wanted, ``0 <= n <= self.order``.

        Returns
        -------
        ndarray, shape (n+1, m)
            Row ``k`` holds the k-th derivative at every time.
        """
        n = _check_n(n)
        if n > self.order:
            raise ValueError(
                f"trajectory {self.name!r} supplies {self.order} derivatives but "
                f"{n} were requested"
            )
        times = np.asarray(times, dtype=float)
        if times.ndim != 1 or not np.all(np.isfinite(times)):
            raise ValueError(
                f"trajectory {self.name!r}: times must be a 1-D array of finite s, "
                f"got shape {times.shape}"
            )
        offset, scale = self._affine()
        tc = np.clip(times, self.t_start, self.t_end) if self.hold else times
        u = (tc - offset) / scale
        out = np.zeros((n + 1, times.size))
        c = np.asarray(self.coeffs)
        for k in range(n + 1):
            if k > 0:
                c = _derivative(c)
            out[k] = np.polyval(c[::-1], u) / scale**k
        if self.hold:
            outside = (times < self.t_start) | (times > self.t_end)
            out[1:, outside] = 0.0
        return out


def polynomial_expressions(block: dict, t, n: int, *, let=None) -> list:
    """The value and ``n`` derivatives of a polynomial desired motion as sympy
    expressions of its data block: the one definition the generated loop evaluates
    (:meth:`PolynomialTrajectory._derivatives` step by step: the held value outside the
    window, Horner on each derivative's coefficients, divided by scale^k).

    Parameters
    ----------
    block : dict of str -> sympy.Matrix
        The symbols of a ``trajectory_layout`` block (``hold``, ``t_start``, ``t_end``,
        ``offset``, ``scale``, ``coeffs``), as :meth:`Layout.symbols` names them
        relative to the block.
    t : sympy.Expr
        Time, s.
    n : int
        Highest derivative.
    let : callable, optional, keyword-only
        ``let(name, expr) -> Matrix`` of the program the expressions go into: the
        argument u is named there once, so that it is rounded once, as in Python.

    Returns
    -------
    list of sympy.Expr, length n + 1
    """
    import sympy as sp

    hold, t0, t1 = block["hold"][0], block["t_start"][0], block["t_end"][0]
    offset, scale = block["offset"][0], block["scale"][0]
    coeffs = block["coeffs"]
    with sp.evaluate(False):
        held = sp.And(hold > 0.5, sp.Or(t < t0, t > t1))
        tc = sp.Piecewise((sp.Min(sp.Max(t, t0), t1), held), (t, True))
        u = (tc - offset) / scale
    if let is not None:
        u = let("u", u, exact=True)[0]
    out = []
    for k in range(n + 1):
        with sp.evaluate(False):
            acc = coeffs[k, coeffs.cols - 1]
            for i in reversed(range(coeffs.cols - 1)):
                acc = acc * u + coeffs[k, i]
            value = acc if k == 0 else acc / scale if k == 1 else acc / sp.Pow(scale, k)
            out.append(value if k == 0 else sp.Piecewise((0, held), (value, True)))
    if let is not None:
        out = list(let("traj", out, exact=True))
    return out


def trajectory_kernel(nder: int) -> tuple:
    """The layout of a desired-motion kernel ``traj<nder>_<role>`` a generated
    controller calls: ``(t (1), block (trajectory_layout(nder))) -> d (nder + 1)``, the
    value and derivatives at t.

    Parameters
    ----------
    nder : int
        Highest derivative.

    Returns
    -------
    tuple
        (args, outputs) as :func:`zerodyn.symbolic.kernels.layout` gives kernels.
    """
    from zerodyn.symbolic.loop import trajectory_layout

    return ((("t", 1), ("block", trajectory_layout(nder).size)), (("d", (nder + 1,)),))


def polynomial_program(nder: int):
    """A polynomial desired motion as the generated kernel ``poly<nder>``
    (:func:`trajectory_kernel`; the arithmetic of :func:`polynomial_expressions`).

    Parameters
    ----------
    nder : int
        Highest derivative.

    Returns
    -------
    SampleProgram
    """
    from zerodyn.symbolic.layout import Layout
    from zerodyn.symbolic.loop import trajectory_layout
    from zerodyn.symbolic.sample_program import SampleProgram

    block = trajectory_layout(nder)
    prog = SampleProgram(f"poly{nder}", [("t", Layout("t", (("t", ()),))),
                                         ("block", block)],
                         Layout("d", (("d", (nder + 1,)),)), {})
    d = polynomial_expressions(prog.inputs["block"], prog.inputs["t"]["t"][0], nder,
                               let=prog.let)
    prog.output({"d": d})
    return prog


def trajectory_data(tr: Trajectory, nder: int) -> dict:
    """The data block of desired motion ``tr`` for a generated controller: its
    :meth:`PolynomialTrajectory.loop_data`, zeros for another kind of trajectory
    (which the Python step evaluates through :func:`trajectory_callback`).

    Parameters
    ----------
    tr : Trajectory
        The desired motion.
    nder : int
        Highest derivative the controller evaluates.

    Returns
    -------
    dict
    """
    if type(tr) is PolynomialTrajectory:
        return tr.loop_data(nder)
    from zerodyn.symbolic.loop import trajectory_layout

    return trajectory_layout(nder).unpack(np.zeros(trajectory_layout(nder).size))


def trajectory_callback(tr: Trajectory, nder: int):
    """Desired motion ``tr`` as a C-callable kernel of :func:`trajectory_kernel` (the
    Python step of a generated controller on a trajectory that is not a polynomial).

    Parameters
    ----------
    tr : Trajectory
        The desired motion.
    nder : int
        Highest derivative.

    Returns
    -------
    ctypes function
        Keep a reference while it may be called.
    """
    import ctypes

    ptr = ctypes.POINTER(ctypes.c_double)

    def kernel(t, block, out):
        for k, value in enumerate(tr.derivatives(float(t[0]), nder)):
            out[k] = float(value)

    return ctypes.CFUNCTYPE(None, ptr, ptr, ptr)(kernel)


def paper_position_trajectory() -> PolynomialTrajectory:
    """Desired along-surface tip position of eq (31), m.

    ``y_Pd = 1.2 - 0.15 (70 s^9 - 315 s^8 + 540 s^7 - 420 s^6 + 126 s^5)`` with
    ``s = t / 4``, on ``0 <= t <= 4`` s: 1.2 m to 1.05 m with derivatives 1..4 zero at
    both ends; held at those values outside the window (``order`` 4).

    Returns
    -------
    PolynomialTrajectory
        y_Pd(t), m, named ``"eq (31) position"``.

    References
    ----------
    Eq (31); the text before it gives the vanishing end derivatives.
    """
    inner = np.array([0, 0, 0, 0, 0, 126, -420, 540, -315, 70], dtype=float)
    coeffs = -0.15 * inner + 0.0  # + 0.0 turns -0.0 into 0.0 for a clean repr
    coeffs[0] = 1.2
    return PolynomialTrajectory(
        tuple(coeffs), t_end=4.0, t_start=0.0, name="eq (31) position"
    )


def paper_force_trajectory() -> PolynomialTrajectory:
    """Desired normal contact force of eq (32), N.

    ``f_Fd = 10 (-64 s^6 + 192 s^5 - 192 s^4 + 64 s^3)`` with ``s = t / 4``, on
    ``0 <= t <= 4`` s: 0 N, 10 N at t = 2 s, 0 N at 4 s, derivatives 1..2 zero at
    both ends; held at 0 N outside the window (``order`` 2).

    Returns
    -------
    PolynomialTrajectory
        f_Fd(t), N, named ``"eq (32) force"``.

    References
    ----------
    Eq (32).
    """
    coeffs = 10.0 * np.array([0, 0, 0, 64, -192, 192, -64], dtype=float)
    return PolynomialTrajectory(tuple(coeffs), t_end=4.0, t_start=0.0, name="eq (32) force")


@dataclass(frozen=True)
class CallableTrajectory(Trajectory):
    """A trajectory given by a user function.

    Parameters
    ----------
    func : callable
        ``func(t, n) -> sequence of n+1 floats`` ``[f(t), ..., f^(n)(t)]`` for scalar
        ``t`` in s and ``0 <= n <= order``.  Its output is checked for shape
        ``(n+1,)`` and finiteness on every call.
    order : int or math.inf
        Number of exact derivatives `func` can supply.
    name : str, optional
        Label used in messages.
    """

    func: Callable[[float, int], Sequence[float]]
    order: int | float
    name: str = "callable"

    def __post_init__(self) -> None:
        if not callable(self.func):
            raise ValueError(f"callable trajectory {self.name!r}: func is not callable")
        object.__setattr__(
            self, "order", _check_order(self.order, f"callable trajectory {self.name!r}")
        )

    def _derivatives(self, t: float, n: int) -> Any:
        return self.func(t, n)


@dataclass(frozen=True)
class SympyTrajectory(Trajectory):
    """A trajectory from a symbolic expression in time, differentiated exactly.

    Parameters
    ----------
    expression : str or sympy.Expr
        The signal as a function of `t_symbol`, e.g. ``"1.2 - 0.05*sin(2*t)"``.
    order : int
        Number of derivatives to prepare (differentiated symbolically once, at
        construction, then lambdified with numpy).
    t_symbol : str, optional
        Name of the time symbol, default ``"t"``; no other free symbol is allowed.
    name : str, optional
        Label; defaults to the expression's text.
    """

    expression: Any
    order: int
    t_symbol: str = "t"
    name: str = ""
    _funcs: tuple[Callable[[Any], Any], ...] = field(
        init=False, repr=False, compare=False
    )

    def __post_init__(self) -> None:
        import sympy

        label = self.name or str(self.expression)
        object.__setattr__(self, "name", label)
        order = _check_order(self.order, f"sympy trajectory {label!r}")
        if order == math.inf:
            raise ValueError(f"sympy trajectory {label!r}: order must be finite")
        t = sympy.Symbol(self.t_symbol)
        try:
            expr = sympy.sympify(self.expression, locals={self.t_symbol: t})
        except (sympy.SympifyError, SyntaxError, TypeError) as exc:
            raise ValueError(f"sympy trajectory {label!r}: cannot parse: {exc}") from exc
        others = {s for s in expr.free_symbols if s.name != self.t_symbol}
        if others:
            raise ValueError(
                f"sympy trajectory {label!r}: free symbols {sorted(map(str, others))} "
                f"besides {self.t_symbol!r}"
            )
        expr = expr.xreplace({s: t for s in expr.free_symbols})
        funcs = []
        for _ in range(order + 1):
            funcs.append(sympy.lambdify(t, expr, modules="numpy"))
            expr = sympy.diff(expr, t)
        object.__setattr__(self, "order", order)
        object.__setattr__(self, "_funcs", tuple(funcs))

    def _derivatives(self, t: float, n: int) -> np.ndarray:
        # numpy scalars turn a pole into inf (caught by the caller), not an exception
        with np.errstate(all="ignore"):
            return np.array([float(f(np.float64(t))) for f in self._funcs[: n + 1]])

    def evaluate(self, times: Sequence[float] | np.ndarray, n: int) -> np.ndarray:
        """Vectorised :meth:`Trajectory.evaluate`.

        Parameters
        ----------
        times : array_like, shape (m,)
            Times, s.
        n : int
            Highest derivative wanted, ``0 <= n <= self.order``.

        Returns
        -------
        ndarray, shape (n+1, m)
            Row ``k`` holds the k-th derivative at every time.
        """
        times = np.asarray(times, dtype=float)
        n = _check_n(n)
        if times.ndim != 1 or n > self.order or not np.all(np.isfinite(times)):
            return super().evaluate(times, n)  # raises the standard message
        with np.errstate(all="ignore"):
            out = np.array(
                [np.broadcast_to(f(times), times.shape) for f in self._funcs[: n + 1]],
                dtype=float,
            ).reshape(n + 1, times.size)
        if not np.all(np.isfinite(out)):
            raise ValueError(f"trajectory {self.name!r} returned non-finite derivatives")
        return out


# ------------------------------------------------------------------------ constraints
