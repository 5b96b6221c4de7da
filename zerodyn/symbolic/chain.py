r"""Zero dynamics of a user-given output chain, with exogenous signals.

A controller often does not differentiate the outputs along the plant's own vector
field: it uses a model of them (approximate kinematics, a simplified mass matrix, a
force held at its desired value). Its normal-form map is then a *user-given output
chain*

.. math::

    \xi_i = (\xi_{i,0}, \dots, \xi_{i,r_i-1})(x, w), \qquad
    \xi_i^{(r_i)} = a_i(x, w) + b_i(x, w)\,u,

with exogenous signals w (known along the trajectory: a desired contact force and its
derivatives, a known disturbance) and the plant ẋ = f(x, w) + G(x, w) u that really
moves the state. The chain need not be the Lie-derivative chain of the plant: the
engine takes it as the definition of "the outputs follow the reference".

What follows from it, exactly as for a Lie chain:

* the relative degree is (r_1, …, r_m), the decoupling matrix is b(x, w) (row i = b_i)
  and its margin σ_min(b);
* the input of exact tracking is u* = b⁻¹(v − a) with v = (y_d,i^(r_i));
* on the manifold ξ(x, w) = ξ_d, with η = x[eta] the chosen states, the internal
  motion is η' = q(ξ_d, η, v, w) = [f(x, w) + G(x, w) u*]_eta, x = Φ⁻¹(ξ_d, η; w);
* its linearisation η' ≈ Z1 ξ_d + Z2 η + Z3 v + Zw w + (remainder) gives the blocks of
  eq (34) (Z4 is the remainder of Z1 ξ_d + Z2 η + Z3 v, so it contains Zw w).

The chain is given as numeric functions — which may call compiled models such as the
arm's native kernels — or as sympy expressions (:meth:`OutputChain.from_sympy`). The
Jacobians in ξ_d, η and w are central differences extrapolated twice (Richardson,
error O(h⁶)) of the nonlinear map (Z3 = [G b⁻¹]_η is exact: x does not depend on v),
with x recovered by Newton's method at every evaluation (its Jacobian ∂Φ/∂x by
central differences, refreshed at each base point and whenever convergence slows).
They are accurate to about 1e-12 relative for smooth chains: the tests find 1e-14 on
the cart-pole's closed forms and 1e-12 on the arm.

References
----------
Isidori (1995), Sec. 4.3–4.5 and 5.1 (normal form, zero and tracking dynamics);
L. R. Hunt, G. Meyer, "Stable inversion for nonlinear systems", Automatica 33 (1997)
(exogenous reference signals); paper eqs (11), (25)–(34) (the arm's approximate chain).
"""

from __future__ import annotations

import numbers
from collections.abc import Mapping, Sequence

import numpy as np

from zerodyn.errors import InputError, InputTypeError, ZeroDynamicsError
from zerodyn.symbolic.compiled import (ClosedLoop, ZeroDynamicsPoint, _JetMixin,
                                       servo_coefficients)
from zerodyn.symbolic.systems import RelativeDegreeResult

__all__ = ["OutputChain", "ChainZeroDynamics"]

#: Relative step of the central differences (times the scale of each variable).
STEP = 1e-2


def _count(value, where: str, *, minimum: int = 0) -> int:
    if isinstance(value, bool) or not isinstance(value, numbers.Integral) or value < minimum:
        raise InputError(f"{where} must be an integer ≥ {minimum}, got {value!r}")
    return int(value)


def _richardson(fun, base, scales):
    """∂fun/∂p at ``base`` by central differences at h, h/2, h/4, extrapolated twice.

    Parameters
    ----------
    fun : callable, p -> ndarray of shape (k,)
    base : ndarray, shape (P,)
    scales : ndarray, shape (P,)
        Typical size of a variation of each variable; the step is STEP · scale,
        whatever the variable's value (a step that grew with |p| would leave the
        region where the chain is solvable: 1.2 cm at the tip of an arm reaching
        1.2 m).
    """
    cols = []
    for j in range(base.size):
        h = STEP * scales[j]
        D = []
        for hh in (h, h / 2, h / 4):
            e = np.zeros(base.size)
            e[j] = hh
            D.append((fun(base + e) - fun(base - e)) / (2 * hh))
        R1, R2 = (4 * D[1] - D[0]) / 3, (4 * D[2] - D[1]) / 3
        cols.append((16 * R2 - R1) / 15)
    return np.array(cols).T


def _pair(out, what: str, names: tuple[str, str], shapes: tuple[tuple, tuple]):
    """A user function's pair of arrays (a vector and a matrix), checked against their
    expected shapes; the error names the function and both shapes."""
    try:
        first, second = out
    except (TypeError, ValueError):
        raise InputError(f"{what} must return the pair ({names[0]}, {names[1]})") from None
    first = np.asarray(first, float).reshape(-1)
    second = np.asarray(second, float)
    if first.shape != shapes[0] or second.shape != shapes[1]:
        raise InputError(f"{what} returned {names[0]} of shape {first.shape} and "
                         f"{names[1]} of shape {second.shape}; expected "
                         f"{shapes[0]} and {shapes[1]}")
    return first, second


class OutputChain:
    r"""A user-given output chain ξ(x, w), its top derivative a + b u, and the plant.

    Parameters
    ----------
    orders : sequence of m int
        r_i, the length of output i's chain (the relative degree it defines).
    coordinates : callable
        ``coordinates(x, w)`` returns ξ, shape (Σ r_i,): output 1's chain
        (ξ_1,0 = y_1, …, ξ_1,r_1-1), then output 2's, and so on.
    top : callable
        ``top(x, w)`` returns (a, b), shapes (m,) and (m, m): ξ_i^(r_i) = a_i + b_i u
        as the controller models it.
    plant : callable
        ``plant(x, w)`` returns (f, G), shapes (n,) and (n, m): the motion
        ẋ = f + G u that drives the internal coordinates.
    eta : sequence of k int, keyword-only
        Indices of the states that form η (k = n − Σ r_i).
    nstates : int, keyword-only
        n.
    nexogenous : int, keyword-only
        n_w, the length of w (0: none).
    scales : Mapping, optional, keyword-only
        Typical sizes for the difference steps: keys ``"xi"`` (Σr,), ``"eta"`` (k,),
        ``"w"`` (n_w,), ``"x"`` (n,); default 1 for each entry.
    guess : array_like, shape (n,), optional, keyword-only
        Where Newton's search for x = Φ⁻¹(ξ_d, η; w) starts when no nearby state is
        known (default zeros); picks the branch (an arm's elbow) and avoids a
        singular start.
    inputs, outputs, exogenous : sequence of str, optional, keyword-only
        Signal names.
    name : str, keyword-only
        Name of the chain (in messages and the names of linearisations).

    Raises
    ------
    TypeError
        A function is not callable.
    ValueError
        Counts that disagree (k ≠ n − Σ r_i, repeated or out-of-range η indices, a
        scale of the wrong length or not positive).

    Examples
    --------
    >>> import numpy as np
    >>> chain = OutputChain([2], lambda x, w: x[:2],
    ...                     lambda x, w: (np.array([-np.sin(x[0])]), np.array([[1.0]])),
    ...                     lambda x, w: (np.array([x[1], -np.sin(x[0]), 0.0]),
    ...                                   np.array([[0.0], [1.0], [1.0]])),
    ...                     eta=[2], nstates=3)
    >>> chain.relative_degree([0.1, 0.0, 0.0]).orders
    (2,)
    """

    def __init__(self, orders, coordinates, top, plant, *, eta, nstates, nexogenous=0,
                 scales=None, guess=None, inputs=None, outputs=None, exogenous=None,
                 name: str = "chain"):
        if isinstance(orders, (str, bytes)) or not isinstance(orders, Sequence) or not orders:
            raise InputError(f"orders must be a non-empty sequence of integers, got {orders!r}")
        self.orders = tuple(_count(r, f"orders[{i}]", minimum=1) for i, r in enumerate(orders))
        for label, fn in (("coordinates", coordinates), ("top", top), ("plant", plant)):
            if not callable(fn):
                raise InputTypeError(f"{label} must be a callable (x, w) -> arrays, got "
                                f"{type(fn).__name__}")
        self._coordinates, self._top, self._plant_fn = coordinates, top, plant
        n = _count(nstates, "nstates", minimum=1)
        self.nstates, self.nexogenous = n, _count(nexogenous, "nexogenous")
        m, s = len(self.orders), sum(self.orders)
        idx = [_count(i, f"eta[{j}]") for j, i in enumerate(eta)]
        if len(idx) != n - s:
            raise InputError(f"eta must name n − Σ r_i = {n} − {s} = {n - s} states, got "
                             f"{len(idx)}")
        if len(set(idx)) != len(idx) or any(i >= n for i in idx):
            raise InputError(f"eta = {idx} must be distinct state indices below {n}")
        self.eta = tuple(idx)
        self.guess = np.zeros(n) if guess is None else self._state(guess, "guess")
        self.ninputs = m
        self.inputs = self._names(inputs, "u", m, "inputs")
        self.outputs = self._names(outputs, "y", m, "outputs")
        self.exogenous = self._names(exogenous, "w", self.nexogenous, "exogenous")
        self.name = str(name)
        sizes = {"xi": s, "eta": n - s, "w": self.nexogenous, "x": n}
        scales = {} if scales is None else scales
        if not isinstance(scales, Mapping):
            raise InputTypeError("scales must be a mapping such as {'xi': [...], 'eta': [...]}")
        unknown = set(scales) - set(sizes)
        if unknown:
            raise InputError(f"scales: unknown keys {sorted(unknown)} (known: "
                             f"{', '.join(sizes)})")
        self.scales = {}
        for key, size in sizes.items():
            value = np.ones(size) if key not in scales else np.asarray(scales[key], float)
            if value.shape != (size,) or not np.all(np.isfinite(value)) or np.any(value <= 0):
                raise InputError(f"scales[{key!r}] must be {size} positive numbers, got "
                                 f"{scales[key]!r}")
            self.scales[key] = value

    @staticmethod
    def _names(names, default, count, where):
        if names is None:
            return tuple(f"{default}[{i}]" for i in range(count))
        names = tuple(str(v) for v in names)
        if len(names) != count:
            raise InputError(f"{where} must name {count} signals, got {len(names)}")
        return names

    def __repr__(self) -> str:
        return (f"<OutputChain {self.name!r}: {self.nstates} states, orders {self.orders}, "
                f"{self.nexogenous} exogenous signals>")

    # ------------------------------------------------------------ evaluation
    def _state(self, x, where="point") -> np.ndarray:
        try:
            x = np.asarray(x, dtype=float)
        except (TypeError, ValueError):
            raise InputError(f"{where} must be {self.nstates} numbers (one per state), got "
                             f"{x!r:.60}") from None
        if x.ndim > 1:
            raise InputError(f"{where} must be a flat sequence of {self.nstates} numbers, "
                             f"got shape {x.shape}")
        x = x.reshape(-1)
        if x.size != self.nstates:
            raise InputError(f"{where} must have {self.nstates} entries (one per state), "
                             f"got {x.size}")
        if not np.all(np.isfinite(x)):
            raise InputError(f"{where} has non-finite entries: {x}")
        return x

    def _xi(self, x, w) -> np.ndarray:
        xi = np.asarray(self._coordinates(x, w), float).reshape(-1)
        if xi.size != sum(self.orders):
            raise InputError(f"coordinates(x, w) returned {xi.size} values, the orders "
                             f"{self.orders} need Σ r_i = {sum(self.orders)}")
        return xi

    def _ab(self, x, w):
        m = self.ninputs
        return _pair(self._top(x, w), "top(x, w)", ("a", "b"), ((m,), (m, m)))

    def _fG(self, x, w):
        n, m = self.nstates, self.ninputs
        return _pair(self._plant_fn(x, w), "plant(x, w)", ("f", "G"), ((n,), (n, m)))

    def _w(self, w) -> np.ndarray:
        if w is None:
            if self.nexogenous:
                raise InputError(f"the chain has {self.nexogenous} exogenous signals "
                                 f"({', '.join(self.exogenous)}): give exogenous=")
            return np.zeros(0)
        try:
            w = np.asarray(w, dtype=float).reshape(-1)
        except (TypeError, ValueError):
            raise InputError(f"exogenous must be {self.nexogenous} numbers, got "
                             f"{w!r:.60}") from None
        if w.size != self.nexogenous:
            raise InputError(f"exogenous gives {w.size} values, the chain has "
                             f"{self.nexogenous}")
        if not np.all(np.isfinite(w)):
            raise InputError(f"exogenous has non-finite values {w}")
        return w

    # ------------------------------------------------------------ structure
    def relative_degree(self, point, *, exogenous=None, tol: float = 1e-9
                        ) -> RelativeDegreeResult:
        """The relative degree the chain defines, its decoupling matrix and margin.

        Parameters
        ----------
        point : array_like, shape (n,)
            The state x0.
        exogenous : array_like, shape (n_w,), keyword-only
            w at the point (required when the chain has exogenous signals).
        tol : float, keyword-only
            b(x0, w) is singular when σ_min ≤ ``tol`` σ_max.

        Returns
        -------
        RelativeDegreeResult
            ``orders`` are the chain's lengths; ``decoupling_matrix`` is b(x0, w),
            ``margin`` its σ_min; ``generic_rank`` is the rank at the point (a numeric
            chain has no random-state test); ``cause`` is ``"singular_at_point"``
            when b is singular there. No Lie derivatives are examined.
        """
        x0, w = self._state(point), self._w(exogenous)
        _, b = self._ab(x0, w)
        s = np.linalg.svd(b, compute_uv=False)
        rank = int(np.sum(s > tol * max(s[0], 1e-300)))
        m = self.ninputs
        if s[-1] > tol * s[0]:
            cause = None
            message = (f"relative degree {self.orders} of the user-given chain at this point "
                       f"(Σ r = {sum(self.orders)}, zero dynamics of dimension "
                       f"{self.nstates - sum(self.orders)}); margin σ_min(b) = {s[-1]:.6g}")
        else:
            cause = "singular_at_point"
            message = (f"relative degree not defined: the decoupling matrix b(x, w) of the "
                       f"user-given chain has rank {rank} < {m} at this point "
                       f"(σ_min = {s[-1]:.3g}, σ_max = {s[0]:.3g})")
        return RelativeDegreeResult(
            orders=self.orders, is_defined=cause is None, cause=cause, message=message,
            point=x0, margin=float(s[-1]), singular_values=s, decoupling_matrix=b,
            generic_rank=rank, lie_derivatives=(),
            route=None if cause is None else "the chain's zero dynamics at points where b is "
                                             "nonsingular")

    def zero_dynamics(self) -> ChainZeroDynamics:
        """The zero and tracking dynamics of the chain (see :class:`ChainZeroDynamics`).

        Returns
        -------
        ChainZeroDynamics
            Of this chain.
        """
        return ChainZeroDynamics(self)

    # ------------------------------------------------------------ from sympy
    @classmethod
    def from_sympy(cls, states, coordinates, drift, input_matrix, f, G, *, orders, eta,
                   exogenous=(), params=None, inputs=None, outputs=None, scales=None,
                   guess=None, name: str = "chain"):
        """A chain written in sympy, evaluated by :func:`sympy.lambdify`.

        Parameters
        ----------
        states : sequence of n sympy Symbols
            The state x.
        coordinates : sequence of Σ r_i sympy expressions
            ξ in the order of :class:`OutputChain` (output by output).
        drift : sequence of m sympy expressions
            a(x, w).
        input_matrix : sympy Matrix, shape (m, m)
            b(x, w).
        f : sequence of n sympy expressions
            Drift f(x, w) of the plant.
        G : sympy Matrix, shape (n, m)
            Input matrix G(x, w) of the plant.
        orders, eta : keyword-only
            As for :class:`OutputChain`.
        exogenous : sequence of n_w sympy Symbols, keyword-only
            The exogenous signals w (default none).
        params : Mapping, keyword-only
            A value (float) for every other free symbol.
        inputs, outputs, scales, guess, name : keyword-only
            As for :class:`OutputChain`.

        Returns
        -------
        OutputChain
            Its functions evaluate the lambdified expressions.

        Raises
        ------
        TypeError
            A non-sympy entry.
        ValueError
            A free symbol without a value (named), or wrong shapes.
        """
        import sympy as sp

        from zerodyn.symbolic.systems import _matrix, _plain_symbols

        x, ren = _plain_symbols(states, "states")
        w, ren_w = _plain_symbols(exogenous, "exogenous") if len(exogenous) else ((), {})
        ren.update(ren_w)
        xi = _matrix(coordinates, "coordinates", column=True).xreplace(ren)
        a = _matrix(drift, "drift", column=True).xreplace(ren)
        b = _matrix(input_matrix, "input_matrix", column=False).xreplace(ren)
        fm = _matrix(f, "f", column=True).xreplace(ren)
        Gm = _matrix(G, "G", column=False).xreplace(ren)
        found = set().union(*(e.free_symbols for e in (*xi, *a, *b, *fm, *Gm))) - set(x) \
            - set(w)
        values = {str(k): v for k, v in (params or {}).items()}
        missing = sorted(str(s) for s in found if str(s) not in values)
        if missing:
            raise InputError(f"free symbols without values: {', '.join(missing)} (give them "
                             "in params=, or list signals in exogenous=)")
        subs = {s: sp.Float(values[str(s)]) for s in found}
        args = (list(x), list(w))

        def compile_(expr, shape):
            fn = sp.lambdify(args, expr.xreplace(subs), modules="numpy", cse=True)
            return lambda X, W: np.asarray(fn(X, W), float).reshape(shape)

        m, n = b.rows, len(x)
        xi_f = compile_(xi, (-1,))
        a_f, b_f = compile_(a, (m,)), compile_(b, (m, m))
        f_f, G_f = compile_(fm, (n,)), compile_(Gm, (n, Gm.cols))
        return cls(orders, xi_f, lambda X, W: (a_f(X, W), b_f(X, W)),
                   lambda X, W: (f_f(X, W), G_f(X, W)), eta=eta, nstates=n,
                   nexogenous=len(w), exogenous=[str(s) for s in w], inputs=inputs,
                   outputs=outputs, scales=scales, guess=guess, name=name)


class ChainZeroDynamics(_JetMixin):
    """Zero and tracking dynamics of an :class:`OutputChain`.

    The same interface as :class:`~zerodyn.symbolic.compiled.CompiledZeroDynamics`
    (:meth:`at`, :meth:`poles`, :meth:`linearize`, :meth:`closed_loop`), with the
    exogenous signals w as a further argument; accepted by
    :func:`zerodyn.analysis.along.zero_dynamics_along`.

    Attributes
    ----------
    system : OutputChain
    orders : tuple of int
    dimension : int
        k = n − Σ r_i.
    nexogenous : int

    Parameters
    ----------
    chain : OutputChain
        The chain (kept as ``system``).
    """

    def __init__(self, chain: OutputChain):
        self.system = chain
        self.orders = chain.orders
        self.dimension = len(chain.eta)
        self.nexogenous = chain.nexogenous
        self._n, self._m, self._s = chain.nstates, chain.ninputs, sum(chain.orders)
        self._eta_idx = np.array(chain.eta, int)
        self._last_dphi = None

    def __repr__(self) -> str:
        return (f"<ChainZeroDynamics of {self.system.name!r}: orders {self.orders}, "
                f"dimension {self.dimension}>")

    def parameter_array(self, params=None) -> np.ndarray:
        """A chain's parameters live in its functions: ``params`` must be None.

        Parameters
        ----------
        params : None
            Accepted for the interface of
            :class:`~zerodyn.symbolic.compiled.CompiledZeroDynamics`.

        Returns
        -------
        ndarray, shape (1,)
            Zeros (a placeholder).

        Raises
        ------
        ValueError
            If ``params`` is not None.
        """
        if params is not None:
            raise InputError("a user-given chain takes no params=: its functions hold "
                             "their parameter values")
        return np.zeros(1)

    # ---------------------------------------------------------------- numerics
    def _phi(self, x, w) -> np.ndarray:
        return np.concatenate([self.system._xi(x, w), x[self._eta_idx]])

    def _dphi(self, x, w) -> np.ndarray:
        sx = self.system.scales["x"]
        h = 1e-7 * np.maximum(sx, np.abs(x))
        out = np.empty((self._n, self._n))
        for j in range(self._n):
            e = np.zeros(self._n)
            e[j] = h[j]
            out[:, j] = (self._phi(x + e, w) - self._phi(x - e, w)) / (2 * h[j])
        return out

    def solve_state(self, xi, eta, w, guess=None, dphi=None):
        """x with Φ(x, w) = (ξ, η) by Newton's method; returns (x, ∂Φ/∂x last used).

        Parameters
        ----------
        xi : ndarray, shape (Σr,)
            Output jet ξ.
        eta : ndarray, shape (k,)
            Internal coordinates η.
        w : ndarray, shape (n_w,)
            Exogenous signals.
        guess : ndarray, shape (n,), optional
            Start (default: the chain's ``guess``, with η in place).
        dphi : ndarray, shape (n, n), optional
            A Jacobian to start iterating with (chord steps); it is refreshed by
            differences whenever the residual falls by less than half in a step.

        Returns
        -------
        x : ndarray, shape (n,)
            The state.
        dphi : ndarray, shape (n, n)
            The Jacobian ∂Φ/∂x the last step used (by differences or the one given).

        Raises
        ------
        ZeroDynamicsError
            If ∂Φ/∂x is singular or Newton finds no state in 60 steps.
        """
        try:
            return self._newton(xi, eta, w, guess, dphi)
        except ZeroDynamicsError:
            if dphi is None:
                raise
            return self._newton(xi, eta, w, guess, None)   # the given Jacobian misled it

    def _newton(self, xi, eta, w, guess, dphi):
        n = self._n
        target = np.concatenate([xi, eta])
        x = np.array(self.system.guess if guess is None else guess, float)
        x[self._eta_idx] = eta
        scale = 1.0 + np.max(np.abs(target), initial=0.0)
        J = self._dphi(x, w) if dphi is None else dphi
        # rounding floor of the residual: the chain's terms may cancel (size ‖J‖ ‖x‖)
        floor = 1e-9 * (scale + np.max(np.abs(J)) * (1.0 + np.max(np.abs(x))))
        previous = np.inf
        for _ in range(60):
            res = self._phi(x, w) - target
            size = np.max(np.abs(res), initial=0.0)
            if size <= 1e-14 * scale:
                return x, J
            if size > 0.5 * previous and size > floor:
                J = self._dphi(x, w)
            previous = size
            try:
                step = np.linalg.solve(J, res)
            except np.linalg.LinAlgError:
                raise ZeroDynamicsError(f"x ↦ (ξ, η) is singular at x = {x.tolist()}; "
                                        "choose other eta states") from None
            x = x - step
            if not np.all(np.isfinite(x)):
                break
            # converged to rounding: the step is below the resolution of x
            if np.max(np.abs(step)) <= 1e-12 * (1.0 + np.max(np.abs(x))) and size <= floor:
                return x, J
        raise ZeroDynamicsError(f"no state with (ξ, η) = ({xi.tolist()}, {eta.tolist()}) "
                                "found by Newton's method; give a guess near the manifold")

    def _evaluate(self, x, w, v):
        chain = self.system
        a, b = chain._ab(x, w)
        try:
            u = np.linalg.solve(b, v - a)
        except np.linalg.LinAlgError:
            raise ZeroDynamicsError(f"the decoupling matrix b(x, w) is singular at x = "
                                    f"{x.tolist()}: u* is not defined there") from None
        f, G = chain._fG(x, w)
        return (f + G @ u)[self._eta_idx], u, b

    def _rate(self, xi, eta, v, p, guess=None, w=None):
        """(η', x): the integrator's right-hand side.

        From a guess (the previous state of an integration) the previous Jacobian
        ∂Φ/∂x is reused; Newton refreshes it when it no longer converges fast.
        """
        w = self._exogenous(w)
        x, self._last_dphi = self.solve_state(
            xi, eta, w, guess, None if guess is None else self._last_dphi)
        return self._evaluate(x, w, v)[0], x

    def _point(self, xi, eta, v, p, guess=None, w=None) -> ZeroDynamicsPoint:
        w = self._exogenous(w)
        s, k, m, nw = self._s, self.dimension, self._m, self.nexogenous
        x, _ = self.solve_state(xi, eta, w, guess,
                                None if guess is None else self._last_dphi)
        dphi = self._dphi(x, w)
        x, _ = self.solve_state(xi, eta, w, x, dphi)
        self._last_dphi = dphi
        rate, u, b = self._evaluate(x, w, v)
        sv_b = np.linalg.svd(b, compute_uv=False)
        if not sv_b[-1] > 1e-12 * max(sv_b[0], 1e-300):
            raise ZeroDynamicsError(f"the decoupling matrix b(x, w) is singular at x = "
                                    f"{x.tolist()} (σ = {sv_b.tolist()}): u* is not "
                                    "defined there")

        def q(pv):
            xx, _ = self.solve_state(pv[:s], pv[s:s + k], pv[s + k + m:], x, dphi)
            return self._evaluate(xx, pv[s + k + m:], pv[s + k:s + k + m])[0]

        base = np.concatenate([xi, eta, v, w])
        sc = self.system.scales
        # x does not depend on v and q is affine in v: Z3 = [G b⁻¹]_η exactly
        keep = np.r_[0:s + k, s + k + m:s + k + m + nw]
        D = _richardson(lambda pv: q(np.insert(pv, s + k, v)), base[keep],
                        np.concatenate([sc["xi"], sc["eta"], sc["w"]])).reshape(k, s + k + nw)
        Z1, Z2, Zw = D[:, :s], D[:, s:s + k], D[:, s + k:]
        Z3 = self.system._fG(x, w)[1][self._eta_idx] @ np.linalg.inv(b)
        Z4 = rate - Z1 @ xi - Z2 @ eta - Z3 @ v
        sv_phi = np.linalg.svd(dphi, compute_uv=False)
        return ZeroDynamicsPoint(eta, xi, v, x, u, rate, Z1, Z2, Z3, Z4, float(sv_b[-1]),
                                 float(sv_phi[-1]), w, Zw)

    def at(self, eta=None, *, reference=None, exogenous=None, guess=None
           ) -> ZeroDynamicsPoint:
        """The zero (or tracking) dynamics of the chain and its linearisation at η.

        Parameters
        ----------
        eta : array_like, shape (k,), optional
            Default zeros.
        reference : sequence of m sequences, optional, keyword-only
            Output jets (y_d,i, …, y_d,i^(r_i)); default all zero.
        exogenous : array_like, shape (n_w,), keyword-only
            w at the point (required when the chain has exogenous signals).
        guess : array_like, shape (n,), optional, keyword-only
            Start of the Newton search for x.

        Returns
        -------
        ZeroDynamicsPoint
            With ``Zw`` = ∂q/∂w.
        """
        xi, v = self.jet(reference)
        w = self.system._w(exogenous)
        return self._point(xi, self._eta(eta), v, None, self._guess(guess), w)

    def vector_field(self, eta, *, reference=None, exogenous=None, guess=None) -> np.ndarray:
        """η' = q(ξ_d, η, v, w), shape (k,) (see :meth:`at`).

        Parameters
        ----------
        eta : array_like, shape (k,)
            Internal coordinates η.
        reference, exogenous, guess : keyword-only
            As for :meth:`at`.

        Returns
        -------
        ndarray, shape (k,)
            η'.
        """
        xi, v = self.jet(reference)
        w = self.system._w(exogenous)
        return self._rate(xi, self._eta(eta), v, None, self._guess(guess), w)[0]

    def poles(self, eta=None, *, reference=None, exogenous=None, guess=None) -> np.ndarray:
        """Eigenvalues of Z2 at η, shape (k,), sorted by imaginary then real part.

        Parameters
        ----------
        eta, reference, exogenous, guess
            As for :meth:`at`.

        Returns
        -------
        ndarray, shape (k,), complex
            The poles of the (tracking) zero dynamics at η.
        """
        return self.at(eta, reference=reference, exogenous=exogenous, guess=guess).poles

    def linearize(self, eta=None, *, reference=None, exogenous=None, guess=None):
        """``control.ss(Z2, Z3, I, 0)`` at η: inputs v, outputs η.

        Parameters
        ----------
        eta, reference, exogenous, guess
            As for :meth:`at`.

        Returns
        -------
        control.StateSpace
            k states η (named ``x[i]`` by their state index), m inputs v (named
            ``<output>^(r)``), outputs η.
        """
        import control

        pt = self.at(eta, reference=reference, exogenous=exogenous, guess=guess)
        k = self.dimension
        names = [f"x[{i}]" for i in self.system.eta]
        return control.ss(pt.Z2, pt.Z3, np.eye(k), np.zeros((k, self._m)),
                          inputs=[f"{y}^({r})" for y, r in zip(self.system.outputs,
                                                               self.orders)],
                          outputs=names, states=names,
                          name=f"{self.system.name} zero dynamics")

    def closed_loop(self, point: ZeroDynamicsPoint, params=None, *, servo_poles=None
                    ) -> ClosedLoop:
        """The plant under u = b⁻¹(v − a − C(ξ − ξ_d)), linearised about the point.

        A = ∂(f + G u)/∂x at u = u*, B = G, K = ∂u/∂x (differences as for the Z
        blocks); see :class:`~zerodyn.symbolic.compiled.ClosedLoop`.

        Parameters
        ----------
        point : ZeroDynamicsPoint
            From :meth:`at`: the state x*, input u* and w about which to linearise.
        params : None
            Must be None (:meth:`parameter_array`).
        servo_poles : sequence of Σr complex, optional, keyword-only
            Poles of the output-error chains (see
            :func:`~zerodyn.symbolic.compiled.servo_coefficients`; default none).

        Returns
        -------
        ClosedLoop
            A = ∂(f + G u*)/∂x, B = G, K = ∂u/∂x at x*.
        """
        self.parameter_array(params)
        chain = self.system
        x, u, w = point.state, point.input, point.exogenous
        C = servo_coefficients(servo_poles, self.orders)

        def law(xx):
            a, b = chain._ab(xx, w)
            return np.linalg.solve(b, point.reference_input - a
                                   - C @ (chain._xi(xx, w) - point.xi))

        def motion(xx):
            f, G = chain._fG(xx, w)
            return f + G @ u

        sx = chain.scales["x"]
        A = _richardson(motion, x, sx)
        K = _richardson(law, x, sx)
        return ClosedLoop(A, chain._fG(x, w)[1], K)
