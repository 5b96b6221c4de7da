"""Desired trajectories with exact derivatives, and planar tip constraints.

Two kinds of object live here, both stateless and frozen:

* :class:`Trajectory` -- a desired scalar signal of time (the along-surface position
  :math:`y_{Pd}` or the normal force :math:`f_{Fd}`) that supplies a known number of
  exact time derivatives.  The flexible hybrid controller needs 4 derivatives of the
  position and 2 of the force; a rigid one needs 2 and 0 (paper, text after
  eq (24)).  :func:`require_order` checks this before a run starts.
* :class:`Constraint` -- the planar constraint :math:`p(\\mathbf r) = 0` of eq (21)
  with its companion coordinate :math:`s(\\mathbf r)`, the matrix
  :math:`\\mathbf E` of eqs (20), (22) and its derivatives needed by eqs (18), (19).

Only numpy is imported at module level; sympy is imported inside the functions that
turn expressions into callables (:class:`SympyTrajectory`,
:meth:`Constraint.from_expressions`).

References
----------
The paper is ``/work/shared/paper/hybrid-control-flexible-2dof.md``; equation
numbers below refer to it, read together with its ``ERRATA.md``.
"""

from __future__ import annotations

import abc
import math
from dataclasses import dataclass, field
from typing import Any, Callable, NamedTuple, Sequence

import numpy as np

from zerodyn.errors import InfeasibleTaskError

__all__ = [
    "REQUIRED_ORDERS",
    "CallableTrajectory",
    "Constraint",
    "EDerivatives",
    "InverseTransposeDerivatives",
    "PolynomialTrajectory",
    "SympyTrajectory",
    "Trajectory",
    "inv_T_derivatives",
    "paper_force_trajectory",
    "FRAME_KERNEL",
    "FRAME4_KERNEL",
    "frame_callback",
    "frame4_callback",
    "line_frame4_program",
    "polynomial_program",
    "trajectory_callback",
    "trajectory_data",
    "trajectory_kernel",
    "line_frame_program",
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


#: The ``frame`` kernel a generated controller calls (args, outputs as
#: :func:`zerodyn.symbolic.kernels.layout` gives kernels): the along-surface coordinate
#: s, E and Ė at the tip position r and velocity ṙ; ``line`` = [E (row-major), s
#: offset] describes a straight line (ignored by the frame of another constraint).
FRAME_KERNEL = ((("r", 2), ("rd", 2), ("line", 5)),
                (("s", (1,)), ("E", (2, 2)), ("E_dot", (2, 2))))


def line_frame_program():
    """The frame of a straight line as a generated kernel ``line_frame``: s = E₀·r +
    s_offset, E constant, Ė = 0 (:data:`FRAME_KERNEL`).

    Returns
    -------
    SampleProgram
    """
    import sympy as sp

    from zerodyn.symbolic.layout import Layout
    from zerodyn.symbolic.sample_program import SampleProgram

    args, outs = FRAME_KERNEL
    prog = SampleProgram("line_frame", [(a, Layout(a, ((a, (k,)),))) for a, k in args],
                         Layout("frame", outs), {})
    r, line = prog.inputs["r"]["r"], prog.inputs["line"]["line"]
    prog.output({"s": [line[0] * r[0] + line[1] * r[1] + line[4]],
                 "E": sp.Matrix(2, 2, list(line[:4])), "E_dot": sp.zeros(2, 2)})
    return prog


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

    from zerodyn.symbolic.layout import Layout
    from zerodyn.symbolic.sample_program import SampleProgram

    args, outs = FRAME4_KERNEL
    prog = SampleProgram("line_frame4", [(a, Layout(a, ((a, (k,)),))) for a, k in args],
                         Layout("frame4", outs), {})
    r, line = prog.inputs["r"]["r"], prog.inputs["line"]["line"]
    with sp.evaluate(False):
        s = line[0] * r[0] + line[1] * r[1] + line[8]
    s = prog.let("s", [s], exact=True)[0]
    zero = sp.zeros(2, 2)
    prog.output({"s": s, "E": sp.Matrix(2, 2, list(line[:4])),
                 "E1": zero, "E2": zero, "E3": zero,
                 "Eit": sp.Matrix(2, 2, list(line[4:8])), "Eit1": zero, "Eit2": zero})
    return prog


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
    import ctypes

    ptr = ctypes.POINTER(ctypes.c_double)

    def frame4(r, rd, rdd, rddd, line, out):
        vec = [np.array([v[0], v[1]]) for v in (r, rd, rdd, rddd)]
        Ed = constraint.E_derivatives(*vec)
        Ei = inv_T_derivatives(Ed.E, Ed.E_dot, Ed.E_ddot)
        values = np.concatenate([[constraint.s(vec[0])]] + [np.ravel(m) for m in Ed]
                                + [np.ravel(Ei.E_inv_T), np.ravel(Ei.E_inv_T_dot),
                                   np.ravel(Ei.E_inv_T_ddot)])
        for i, value in enumerate(values):
            out[i] = float(value)

    return ctypes.CFUNCTYPE(None, ptr, ptr, ptr, ptr, ptr, ptr)(frame4)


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
    import ctypes

    ptr = ctypes.POINTER(ctypes.c_double)

    def frame(r, rd, line, out):
        rv = np.array([r[0], r[1]])
        v = np.array([rd[0], rd[1]])
        zero = np.zeros(2)
        E = constraint.E(rv)
        E_dot = constraint.E_derivatives(rv, v, zero, zero).E_dot
        values = np.concatenate([[constraint.s(rv)], E.ravel(), E_dot.ravel()])
        for i, value in enumerate(values):
            out[i] = float(value)

    return ctypes.CFUNCTYPE(None, ptr, ptr, ptr, ptr)(frame)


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
