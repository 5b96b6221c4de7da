r"""The zero dynamics of a :class:`~zerodyn.symbolic.systems.ControlAffineSystem`, compiled.

With normal-form coordinates Φ(x) = (ξ, η) and the relative degree (r_1, …, r_m),
the input that makes the outputs follow a jet — y_i^(j) = y_d,i^(j) for j < r_i and
y_i^(r_i) = v_i — is u* = A(x)⁻¹ (v − b(x)). On the manifold ξ(x) = ξ_d the
complement then evolves as

.. math::

    \dot\eta = q(\xi_d, \eta, v) = L_f\eta(x) + L_G\eta(x)\,u^*(x),\qquad
    x = \Phi^{-1}(\xi_d, \eta),

the zero dynamics for ξ_d = 0, v = 0, the tracking dynamics otherwise. Its
linearisation is the general form of the paper's eq (34),

.. math::

    \dot\eta \approx Z_1\,\xi_d + Z_2\,\eta + Z_3\,v + Z_4,

with Z1 = ∂q/∂ξ (k × Σr), Z2 = ∂q/∂η (k × k), Z3 = ∂q/∂v (k × m) and Z4 the
remainder that makes it exact at the point. Every block is exact: the Jacobians are
symbolic, compiled to C through :func:`zerodyn.symbolic.codegen.build_or_load` (the
arm's code generation and its checked on-disk cache), and
∂q/∂(ξ, η) = ∂q/∂x · (∂Φ/∂x)⁻¹ on the manifold; x is found from (ξ_d, η) by
Newton's method on Φ(x) = (ξ_d, η) with the exact Jacobian.

References
----------
Isidori (1995), Sec. 4.3 (zero dynamics), 4.5 (tracking), 5.1 (multivariable
normal form); paper eq (34) (the blocks Z1 … Z4 for the flexible arm).
"""

from __future__ import annotations

import hashlib
import re
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import sympy as sp

from zerodyn.errors import InputError, ZeroDynamicsError
from zerodyn.symbolic import normal_form as nf
from zerodyn.symbolic.codegen import KernelSpec, build_or_load

__all__ = ["BACKENDS", "CompiledZeroDynamics", "ZeroDynamicsPoint", "ClosedLoop"]

#: How the kernels of a zero dynamics are evaluated (``CompiledZeroDynamics.backend``).
BACKENDS = {
    "auto": "C when a C compiler is found, else numpy",
    "c": "generated C, compiled and cached on disk (needs a C compiler)",
    "numpy": "the same expressions lambdified to numpy (no compiler; slower per call, "
             "meant for small systems)",
}


class _NumpyKernels:
    """The kernels of a list of KernelSpec evaluated by numpy (``kernel(name)(x, p)``),
    with the argument checks of the compiled library."""

    def __init__(self, specs):
        self.specs = {spec.name: spec for spec in specs}
        self._fns = {spec.name: sp.lambdify([list(a) for a in spec.symbols],
                                            list(spec.exprs), modules="numpy", cse=True)
                     for spec in specs}

    def kernel(self, name):
        spec, fn = self.specs[name], self._fns[name]
        lengths = tuple(k for _, k in spec.args)
        size = spec.size

        def call(*arrays):
            if len(arrays) != len(lengths) or any(a.shape != (k,) for a, k in
                                                  zip(arrays, lengths)):
                raise InputError(f"{name}: arguments of lengths {lengths} expected")
            with np.errstate(all="ignore"):
                values = fn(*arrays)
            out = np.empty(size)
            for i, v in enumerate(values):
                out[i] = float(np.real(v))
            return out

        call.__name__ = name
        return call


@dataclass(frozen=True)
class ZeroDynamicsPoint:
    """The zero dynamics and its linearisation at one (ξ_d, η, v).

    Attributes
    ----------
    eta : ndarray, shape (k,)
    xi : ndarray, shape (Σr,)
        ξ_d, the output jet held.
    reference_input : ndarray, shape (m,)
        v = (y_d,i^(r_i)).
    state : ndarray, shape (n,)
        x = Φ⁻¹(ξ_d, η).
    input : ndarray, shape (m,)
        u* = A⁻¹(v − b).
    rate : ndarray, shape (k,)
        η' = q(ξ_d, η, v).
    Z1, Z2, Z3 : ndarray, shapes (k, Σr), (k, k), (k, m)
    Z4 : ndarray, shape (k,)
    decoupling_margin : float
        σ_min(A(x)).
    coordinate_margin : float
        σ_min(∂Φ/∂x): how far x ↦ (ξ, η) is from singular.
    exogenous : ndarray, shape (n_w,)
        The exogenous signals w held at the point (empty without them).
    Zw : ndarray, shape (k, n_w)
        ∂q/∂w (empty without exogenous signals); Z4 then contains Zw w.
    """

    eta: np.ndarray
    xi: np.ndarray
    reference_input: np.ndarray
    state: np.ndarray
    input: np.ndarray
    rate: np.ndarray
    Z1: np.ndarray
    Z2: np.ndarray
    Z3: np.ndarray
    Z4: np.ndarray
    decoupling_margin: float
    coordinate_margin: float
    exogenous: np.ndarray | None = None
    Zw: np.ndarray | None = None

    @property
    def poles(self) -> np.ndarray:
        """Eigenvalues of Z2, shape (k,), sorted by imaginary then real part."""
        p = np.linalg.eigvals(self.Z2).astype(complex)
        return p[np.lexsort((p.real, p.imag))]


@dataclass(frozen=True)
class ClosedLoop:
    """The plant under the exact input–output-linearising controller, linearised.

    u = A(x)⁻¹ (v − b(x) − Σ_k c_ik (ξ_ik − ξ_d,ik)), the servo coefficients c from
    the chosen servo poles; δẋ = A_p δx + B_p δu, δu = K δx.

    Attributes
    ----------
    A : ndarray, shape (n, n)
    B : ndarray, shape (n, m)
    K : ndarray, shape (m, n)
    """

    A: np.ndarray
    B: np.ndarray
    K: np.ndarray

    @property
    def poles(self) -> np.ndarray:
        """Eigenvalues of A + B K, shape (n,)."""
        return np.linalg.eigvals(self.A + self.B @ self.K).astype(complex)

    def sampled_poles(self, period: float) -> np.ndarray:
        """s = ln(λ)/T of the one-sample map with u held over each period, shape (n,).

        The map is A_d + B_d K with (A_d, B_d) the zero-order-hold discretisation
        exp([[A, B], [0, 0]] T).

        Parameters
        ----------
        period : float, s
            Sampling period T.

        Returns
        -------
        ndarray, shape (n,), complex, 1/s
            ln(λ)/T of each eigenvalue λ of the map (−inf real part for λ = 0).
        """
        from scipy.linalg import expm

        n, m = self.B.shape
        big = np.zeros((n + m, n + m))
        big[:n, :n], big[:n, n:] = self.A, self.B
        E = expm(big * period)
        lam = np.linalg.eigvals(E[:n, :n] + E[:n, n:] @ self.K).astype(complex)
        with np.errstate(divide="ignore"):
            return np.log(lam) / period


def servo_coefficients(servo_poles, orders) -> np.ndarray:
    """Block-diagonal C (m × Σr) of the output-error feedback Σ_k c_ik (ξ_ik − ξ_d,ik).

    Parameters
    ----------
    servo_poles : sequence of Σr complex, or None
        The first r_1 are the poles of output 1's error chain, and so on; conjugate
        pairs. None: no error feedback (all servo poles at 0).
    orders : tuple of int
    """
    total = sum(orders)
    C = np.zeros((len(orders), total))
    if servo_poles is None:
        return C
    poles = np.asarray(servo_poles, complex).reshape(-1)
    if poles.size != total:
        raise InputError(f"servo_poles must hold Σ r_i = {total} poles (orders {orders}), "
                         f"got {poles.size}")
    start = 0
    for i, r in enumerate(orders):
        coeffs = np.poly(poles[start:start + r])
        if np.max(np.abs(coeffs.imag)) > 1e-9 * np.max(np.abs(coeffs)):
            raise InputError(f"servo_poles of output {i} are not closed under conjugation: "
                             f"{poles[start:start + r]}")
        C[i, start:start + r] = coeffs.real[::-1][:-1]
        start += r
    return C


def _tag(name: str) -> str:
    return "zd-" + (re.sub(r"[^A-Za-z0-9_-]+", "_", name)[:40] or "system")


class _JetMixin:
    """Reading output jets, η and exogenous signals for a zero-dynamics object.

    The class using it has ``orders``, ``dimension``, ``nexogenous``, ``_s``, ``_m`` and
    ``system.outputs``.
    """

    def jet(self, reference, *, where: str = "reference") -> tuple[np.ndarray, np.ndarray]:
        """(ξ_d (Σr,), v (m,)) from per-output jets (y_d,i, y_d,i', …, y_d,i^(r_i)).

        Parameters
        ----------
        reference : sequence of m sequences, or None
            Entry i holds at least r_i + 1 values (extra derivatives are ignored);
            None is the zero dynamics (all zero) for the ``reference`` argument only:
            a jet from another source (``where`` names it, e.g. a trajectory function)
            that is None is refused, since a function that forgets to return gives None.
        where : str, keyword-only
            Names the argument in error messages.

        Returns
        -------
        xi : ndarray, shape (Σr,)
            ξ_d, output by output.
        v : ndarray, shape (m,)
            The r_i-th derivatives.

        Raises
        ------
        InputError
            None from a named source, a wrong number of outputs, a nesting other than
            one flat sequence of numbers per output, too few or non-finite values.
        """
        m = self._m
        if reference is None:
            if where == "reference":
                return np.zeros(self._s), np.zeros(m)
            raise InputError(f"{where} returned None; expected, per output, the values y, "
                             f"y', …, y^(r) (orders {self.orders}), e.g. [[y, y', …]] for "
                             "one output")
        if isinstance(reference, (str, bytes)) or not hasattr(reference, "__len__"):
            raise InputError(f"{where} must give, per output, a sequence y, y', …, y^(r) "
                             f"of numbers (orders {self.orders}); got {reference!r:.60}")
        rows = []
        for i, r in enumerate(reference):
            try:
                row = np.asarray(r, dtype=float)
            except (TypeError, ValueError):
                raise InputError(f"{where}: output {i} must be a flat sequence of numbers "
                                 f"y, y', …, got {r!r:.60}") from None
            if row.ndim != 1:
                hint = (" (a single output's values must be nested once: [[y, y', …]])"
                        if row.ndim == 0 else "")
                raise InputError(f"{where}: output {i} must be a flat sequence of numbers "
                                 f"y, y', …, got {'a scalar' if row.ndim == 0 else 'shape ' + str(row.shape)}"
                                 f"{hint}")
            rows.append(row)
        if len(rows) != m:
            raise InputError(f"{where} gives {len(rows)} outputs, the system has {m} "
                             f"(orders {self.orders})")
        xi, v = [], []
        for i, (row, r) in enumerate(zip(rows, self.orders)):
            if row.size < r + 1:
                raise InputError(
                    f"{where}: output {self.system.outputs[i]} gives {row.size} value"
                    f"{'s' * (row.size != 1)}, but its relative degree {r} needs y and its "
                    f"first {r} derivatives ({r + 1} values)")
            if not np.all(np.isfinite(row[:r + 1])):
                raise InputError(f"{where}: output {self.system.outputs[i]} has non-finite "
                                 f"values {row[:r + 1]}")
            xi.extend(row[:r])
            v.append(row[r])
        return np.array(xi), np.array(v)

    def _eta(self, eta, *, where: str = "eta") -> np.ndarray:
        if eta is None:
            return np.zeros(self.dimension)
        try:
            e = np.asarray(eta, dtype=float)
        except (TypeError, ValueError):
            raise InputError(f"{where} must be k = {self.dimension} numbers, got "
                             f"{eta!r:.60}") from None
        if e.ndim > 1:
            raise InputError(f"{where} must be a flat sequence of k = {self.dimension} "
                             f"numbers, got shape {e.shape}")
        e = e.reshape(-1)
        if e.size != self.dimension:
            raise InputError(f"{where} must have k = {self.dimension} entries, got {e.size}")
        if not np.all(np.isfinite(e)):
            raise InputError(f"{where} has non-finite entries {e.tolist()}: the zero dynamics "
                             "is evaluated at finite internal coordinates only")
        return e

    def _guess(self, guess) -> np.ndarray | None:
        """A start state for Newton's search, checked (None: the default start)."""
        if guess is None:
            return None
        try:
            g = np.asarray(guess, dtype=float)
        except (TypeError, ValueError):
            raise InputError(f"guess must be n = {self._n} numbers (a state), got "
                             f"{guess!r:.60}") from None
        if g.ndim > 1 or g.size != self._n:
            raise InputError(f"guess must be a state of n = {self._n} entries, got shape "
                             f"{g.shape}")
        if not np.all(np.isfinite(g)):
            raise InputError(f"guess has non-finite entries {g.tolist()}")
        return np.ascontiguousarray(g.reshape(-1))

    def _exogenous(self, w, *, where: str = "exogenous") -> np.ndarray:
        """w as an array of n_w values (None for the ``exogenous`` argument: no exogenous
        signals, or all zero; None from a named source, such as a function of time that
        forgot to return, is refused)."""
        nw = self.nexogenous
        if w is None:
            if where == "exogenous" or nw == 0:
                return np.zeros(nw)
            raise InputError(f"{where} returned None; expected the {nw} exogenous signals")
        try:
            w = np.asarray(w, float).reshape(-1)
        except (TypeError, ValueError):
            raise InputError(f"{where} must be {nw} numbers") from None
        if w.size != nw:
            raise InputError(f"{where} gives {w.size} values, the system has {nw} exogenous "
                             "signals" + (" (none)" if nw == 0 else ""))
        if not np.all(np.isfinite(w)):
            raise InputError(f"{where} has non-finite values {w}")
        return w


class CompiledZeroDynamics(_JetMixin):
    """Zero dynamics of a square control-affine system, compiled to C.

    Built by :meth:`zerodyn.symbolic.systems.ControlAffineSystem.zero_dynamics`.

    Attributes
    ----------
    system : ControlAffineSystem
    normal_form : NormalForm
    orders : tuple of int
    dimension : int
        k = n − Σ r_i.
    backend : {"c", "numpy"}
        Which evaluation runs (see :data:`BACKENDS`).
    input_law : sympy.ImmutableMatrix, shape (m, 1), or None
        u*(x) = −A⁻¹ b of the zero dynamics (None with ``symbolic=False``).
    rhs : sympy.ImmutableMatrix, shape (k, 1), or None
        η' as a function of x on the manifold ξ(x) = 0.
    eta_symbols : tuple of sympy.Symbol or None
        The coordinates of ``rhs_eta`` (the chosen states when η is a set of states).
    rhs_eta : sympy.ImmutableMatrix, shape (k, 1), or None
        η' = q(η) in η, when ξ(x) = 0 is linear in the states outside η (else None).

    Parameters
    ----------
    system : ControlAffineSystem
        The system.
    normal_form : NormalForm
        Its normal form (the output chains and η).
    symbolic : bool, keyword-only
        Also derive ``input_law``, ``rhs``, ``eta_symbols`` and ``rhs_eta`` in sympy
        (they are None otherwise).
    backend : {"auto", "c", "numpy"}, keyword-only
        How the kernels run (:data:`BACKENDS`): ``"auto"`` compiles to C when a C
        compiler is found (``CC``, ``cc`` or ``gcc``) and otherwise evaluates the same
        expressions with numpy; the attribute ``backend`` says which ran.
    """

    def __init__(self, system, normal_form, *, symbolic: bool = True,
                 backend: str = "auto"):
        self.system = system
        self.normal_form = normal_form
        self.orders = tuple(normal_form.orders)
        self.dimension = normal_form.eta.rows
        self.nexogenous = 0
        self._n, self._m = system.nstates, system.ninputs
        self._s = sum(self.orders)
        self.input_law = self.rhs = self.eta_symbols = self.rhs_eta = None
        if backend not in BACKENDS:
            raise InputError(f"backend = {backend!r} is not one of {', '.join(BACKENDS)}")
        if backend == "auto":
            from zerodyn.symbolic.codegen import CodegenError, _compiler

            try:
                _compiler()
                backend = "c"
            except CodegenError:
                backend = "numpy"
        self.backend = backend
        if symbolic:
            self._symbolic()
        if backend == "c":
            self._lib = build_or_load(_tag(system.name), self._definition(), self._specs)
        else:
            self._lib = _NumpyKernels(self._specs(symbolic=True))
        self._coords = self._lib.kernel("coords")
        self._terms = self._lib.kernel("terms")
        self._plant = self._lib.kernel("plant")

    def __repr__(self) -> str:
        return (f"<CompiledZeroDynamics of {self.system.name!r}: orders {self.orders}, "
                f"dimension {self.dimension}>")

    # ---------------------------------------------------------------- symbolic
    def _symbolic(self) -> None:
        form, system = self.normal_form, self.system
        sampler = system._sampler(system.params)
        u = nf.solve_linear(form.decoupling_matrix, -form.drift, lambda: sampler)
        self.input_law = u
        self.rhs = sp.ImmutableMatrix(form.eta_drift + form.eta_input * u)
        eta_states = [e for e in form.eta if e in system.states]
        if len(eta_states) != self.dimension:
            return
        rest = [s for s in system.states if s not in eta_states]
        try:
            M, rhs = sp.linear_eq_to_matrix(list(form.xi), rest) if rest else (None, None)
        except (sp.polys.polyerrors.PolynomialError, ValueError):
            return
        if rest:
            if sampler.rank(sp.ImmutableMatrix(M)) < len(rest):
                return
            sol = M.LUsolve(rhs)
            inverse = dict(zip(rest, sol))
        else:
            inverse = {}
        rhs_eta = self.rhs.xreplace(inverse)
        if sp.count_ops(rhs_eta) < 400:
            rhs_eta = rhs_eta.applyfunc(sp.simplify)
        self.eta_symbols = tuple(eta_states)
        self.rhs_eta = sp.ImmutableMatrix(rhs_eta)

    # ---------------------------------------------------------------- kernels
    def _definition(self) -> str:
        system, form = self.system, self.normal_form
        text = sp.srepr((tuple(system.states), tuple(system.parameters), system.f, system.G,
                         system.h, form.eta, self.orders))
        return hashlib.sha256(text.encode()).hexdigest() + Path(__file__).read_text()

    def _specs(self, symbolic: bool):
        n, m, k, s = self._n, self._m, self.dimension, self._s
        P = max(len(self.system.parameters), 1)
        args = (("x", n), ("p", P))
        layout = [
            ("coords", (("phi", (n,)), ("dphi", (n, n)))),
            ("terms", (("A", (m, m)), ("b", (m,)), ("dA", (m, m, n)), ("db", (m, n)),
                       ("Lf_eta", (k,)), ("LG_eta", (k, m)), ("dLf_eta", (k, n)),
                       ("dLG_eta", (k, m, n)), ("dxi", (s, n)))),
            ("plant", (("f", (n,)), ("G", (n, m)), ("df", (n, n)), ("dG", (n, m, n)))),
        ]
        if not symbolic:
            return [KernelSpec(name, args, outs) for name, outs in layout]
        system, form = self.system, self.normal_form
        x = system.states
        params = tuple(system.parameters) or (sp.Dummy("unused"),)
        phi = form.mapping
        A, b = form.decoupling_matrix, form.drift

        def jac3(T, rows, cols):
            return [T[i, j].diff(xl) for i in range(rows) for j in range(cols) for xl in x]

        exprs = {
            "coords": [*phi, *phi.jacobian(x)],
            "terms": [*A, *b, *jac3(A, m, m), *b.jacobian(x), *form.eta_drift,
                      *form.eta_input,
                      *(form.eta_drift.jacobian(x) if k else []),
                      *jac3(form.eta_input, k, m),
                      *(form.xi.jacobian(x) if s else [])],
            "plant": [*system.f, *system.G, *system.f.jacobian(x), *jac3(system.G, n, m)],
        }
        return [KernelSpec(name, args, outs, symbols=(tuple(x), params),
                           exprs=tuple(exprs[name])) for name, outs in layout]

    # ---------------------------------------------------------------- numerics
    def parameter_array(self, params=None) -> np.ndarray:
        """The kernels' parameter vector, shape (max(1, P),), from defaults and ``params``.

        Parameters
        ----------
        params : mapping of str or sympy.Symbol to float, optional
            Values that replace the system's defaults, by parameter (symbol or name).

        Returns
        -------
        ndarray, shape (max(1, P),)
            The values in the order of ``system.parameters`` ([0.0] when there are
            none).
        """
        values = self.system.parameter_values(params)
        return np.array([values[s] for s in self.system.parameters] or [0.0])

    def solve_state(self, xi, eta, p, guess=None) -> tuple[np.ndarray, np.ndarray]:
        """x with Φ(x) = (ξ, η) by Newton's method, and ∂Φ/∂x there.

        Parameters
        ----------
        xi : ndarray, shape (Σr,)
            Output jet ξ.
        eta : ndarray, shape (k,)
            Internal coordinates η.
        p : ndarray
            From :meth:`parameter_array`.
        guess : ndarray, shape (n,), optional
            Start (default zeros); picks the branch where Φ is not globally invertible.

        Returns
        -------
        x : ndarray, shape (n,)
            The state.
        dphi : ndarray, shape (n, n)
            ∂Φ/∂x at the last iterate (a copy).

        Raises
        ------
        ZeroDynamicsError
            If ∂Φ/∂x is singular or Newton does not converge in 50 steps.
        """
        n = self._n
        target = np.concatenate([xi, eta])
        x = np.zeros(n) if guess is None else self._guess(guess).copy()
        scale = 1.0 + np.max(np.abs(target), initial=0.0)
        for _ in range(50):
            out = self._coords(x, p)
            res = out[:n] - target
            dphi = out[n:].reshape(n, n)
            if np.max(np.abs(res), initial=0.0) <= 1e-13 * scale:
                return x, dphi.copy()
            try:
                step = np.linalg.solve(dphi, res)
            except np.linalg.LinAlgError:
                raise ZeroDynamicsError(f"x ↦ (ξ, η) is singular at x = {x.tolist()}; "
                                        "choose another eta") from None
            x = x - step
            if not np.all(np.isfinite(x)):
                break
        raise ZeroDynamicsError(f"no state with (ξ, η) = ({xi.tolist()}, {eta.tolist()}) "
                                "found by Newton's method; give a guess near the manifold")

    def _unpack(self, flat) -> dict:
        """The blocks of the ``terms`` kernel's output, by name (copies)."""
        n, m, k, s = self._n, self._m, self.dimension, self._s
        parts, i = {}, 0
        for name, shape in (("A", (m, m)), ("b", (m,)), ("dA", (m, m, n)), ("db", (m, n)),
                            ("Lf", (k,)), ("LG", (k, m)), ("dLf", (k, n)), ("dLG", (k, m, n)),
                            ("dxi", (s, n))):
            size = int(np.prod(shape))
            parts[name] = flat[i:i + size].reshape(shape).copy()
            i += size
        return parts

    def _rate(self, xi, eta, v, p, guess=None, w=None) -> tuple[np.ndarray, np.ndarray]:
        """(η', x) without the Jacobians: the integrator's right-hand side.

        ``w`` must be empty: a control-affine system has no exogenous signals.
        """
        self._exogenous(w)
        x, _ = self.solve_state(xi, eta, p, guess)
        t = self._unpack(self._terms(x, p))
        try:
            u = np.linalg.solve(t["A"], v - t["b"])
        except np.linalg.LinAlgError:
            raise ZeroDynamicsError(f"the decoupling matrix is singular at x = {x.tolist()}: "
                                    "u* is not defined there") from None
        return t["Lf"] + t["LG"] @ u, x

    def _point(self, xi, eta, v, p, guess=None, w=None) -> ZeroDynamicsPoint:
        n, s = self._n, self._s
        w = self._exogenous(w)
        x, dphi = self.solve_state(xi, eta, p, guess)
        parts = self._unpack(self._terms(x, p))
        A = parts["A"]
        sv_A = np.linalg.svd(A, compute_uv=False)
        if not sv_A[-1] > 1e-12 * max(sv_A[0], 1e-300):
            raise ZeroDynamicsError(f"the decoupling matrix is singular at x = {x.tolist()} "
                                    f"(σ = {sv_A.tolist()}): u* is not defined there")
        Ainv = np.linalg.inv(A)
        u = Ainv @ (v - parts["b"])
        rate = parts["Lf"] + parts["LG"] @ u
        du = -Ainv @ (np.einsum("ijn,j->in", parts["dA"], u) + parts["db"])
        dq = parts["dLf"] + np.einsum("kmn,m->kn", parts["dLG"], u) + parts["LG"] @ du
        W = np.linalg.solve(dphi, np.eye(n))
        Z1, Z2, Z3 = dq @ W[:, :s], dq @ W[:, s:], parts["LG"] @ Ainv
        Z4 = rate - Z1 @ xi - Z2 @ eta - Z3 @ v
        sv_phi = np.linalg.svd(dphi, compute_uv=False)
        return ZeroDynamicsPoint(eta, xi, v, x, u, rate, Z1, Z2, Z3, Z4, float(sv_A[-1]),
                                 float(sv_phi[-1]), w, np.zeros((self.dimension, 0)))

    def at(self, eta=None, *, reference=None, params=None, guess=None) -> ZeroDynamicsPoint:
        """The zero (or tracking) dynamics and its linearisation at η.

        Parameters
        ----------
        eta : array_like, shape (k,), optional
            Default zeros.
        reference : sequence of m sequences, optional, keyword-only
            Output jets (y_d,i, …, y_d,i^(r_i)); default the zero dynamics.
        params : mapping of str or sympy.Symbol to float, optional, keyword-only
            Parameter values that replace the defaults (:meth:`parameter_array`).
        guess : array_like, shape (n,), optional, keyword-only
            Start of the Newton search for x.

        Returns
        -------
        ZeroDynamicsPoint
        """
        xi, v = self.jet(reference)
        return self._point(xi, self._eta(eta), v, self.parameter_array(params),
                           self._guess(guess))

    def vector_field(self, eta, *, reference=None, params=None, guess=None) -> np.ndarray:
        """η' = q(ξ_d, η, v), shape (k,) (see :meth:`at`).

        Parameters
        ----------
        eta : array_like, shape (k,)
            Internal coordinates η.
        reference, params, guess : keyword-only
            As for :meth:`at`.

        Returns
        -------
        ndarray, shape (k,)
            η'.
        """
        return self.at(eta, reference=reference, params=params, guess=guess).rate

    def linearize(self, eta=None, *, reference=None, params=None, guess=None):
        """The linearised zero dynamics as ``control.ss(Z2, Z3, I, 0)``.

        Inputs are v (the highest output derivatives), outputs η.

        Parameters
        ----------
        eta, reference, params, guess
            As for :meth:`at`.

        Returns
        -------
        control.StateSpace
            k states η, m inputs v, outputs η.
        """
        import control

        pt = self.at(eta, reference=reference, params=params, guess=guess)
        k = self.dimension
        names = [str(e) for e in self.normal_form.eta]
        return control.ss(pt.Z2, pt.Z3, np.eye(k), np.zeros((k, self._m)),
                          inputs=[f"{y}^({r})" for y, r in zip(self.system.outputs,
                                                               self.orders)],
                          outputs=names, states=names, name=f"{self.system.name} zero dynamics")

    def poles(self, eta=None, *, reference=None, params=None, guess=None) -> np.ndarray:
        """Eigenvalues of Z2 at η, shape (k,), sorted by imaginary then real part.

        Parameters
        ----------
        eta, reference, params, guess
            As for :meth:`at`.

        Returns
        -------
        ndarray, shape (k,), complex
            The poles of the (tracking) zero dynamics at η.
        """
        return self.at(eta, reference=reference, params=params, guess=guess).poles

    def closed_loop(self, point: ZeroDynamicsPoint, params=None, *, servo_poles=None
                    ) -> ClosedLoop:
        """Linearisation of the plant under the exact input–output-linearising controller.

        Parameters
        ----------
        point : ZeroDynamicsPoint
            From :meth:`at`: the state x* and input u* about which to linearise.
        params : mapping of str or sympy.Symbol to float, optional
            Parameter values that replace the defaults (:meth:`parameter_array`).
        servo_poles : sequence of Σr complex, optional, keyword-only
            Poles of the output-error chains (see :func:`servo_coefficients`).

        Returns
        -------
        ClosedLoop
        """
        n, m = self._n, self._m
        p = self.parameter_array(params)
        x, u = point.state, point.input
        t = self._plant(x, p)
        G = t[n:n + n * m].reshape(n, m)
        df = t[n + n * m:n + n * m + n * n].reshape(n, n)
        dG = t[n + n * m + n * n:].reshape(n, m, n)
        terms = self._unpack(self._terms(x, p))
        A, dA, db, dxi = terms["A"], terms["dA"], terms["db"], terms["dxi"]
        C = servo_coefficients(servo_poles, self.orders)
        K = -np.linalg.solve(A, np.einsum("ijn,j->in", dA, u) + db + C @ dxi)
        Ap = df + np.einsum("nmk,m->nk", dG, u)
        return ClosedLoop(Ap, G.copy(), K)
