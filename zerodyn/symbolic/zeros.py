r"""Invariant and transmission zeros of a linear system of any shape.

The zeros of ẋ = A x + B u, y = C x + D u (n states, m inputs, p outputs) are the
finite values s where the Rosenbrock system matrix

.. math::

    P(s) = \begin{pmatrix} A - sI & B \\ C & D \end{pmatrix}

loses rank below its normal rank (its rank at almost every s). For a square system
with an invertible D they are the eigenvalues of A − B D⁻¹ C; in general P(s) is a
rectangular pencil whose infinite and Kronecker structure must be removed first.
:func:`linear_zeros` does this as Emami-Naeini and Van Dooren (1982) do, with
orthogonal transformations only:

1. *reduce*: while D has not full row rank, the rows of [C D] with zero D part are
   compressed onto the states they see; those states are eliminated (a unimodular
   transformation of P(s), which keeps its finite zeros), the rest of their rows
   become outputs. It ends with D of full row rank; the same reduction of the dual
   (transposed) system ends with D square and invertible;
2. *deflate*: an orthogonal column transformation W with [C D] W = [0 R] splits off
   the invertible block R; the finite zeros are the generalised eigenvalues of the
   square pencil left, computed by QZ (:func:`scipy.linalg.eig`).

Every rank decision counts the singular values above ``tol`` = (n + p)(n + m) ε ‖P‖
(ε the machine epsilon, ‖P‖ the largest singular value of [[A, B], [C, D]]), the
default of SLICOT's AB08ND: each step of the reduction adds rounding of order ε times
the norm of the current matrices, so a row that is zero in exact arithmetic comes out
at a few (n + p) ε ‖P‖ after several steps and must still count as zero. A generalised eigenvalue (α, β) of the final pencil, scaled to unit norm in
each matrix, counts as infinite when |β| ≤ 10 n ε |(α, β)| (QZ is backward stable, so a
β of that size is indistinguishable from zero); after the reduction none should be.

Each zero carries an error estimate ε κ, κ = (‖M‖ + |λ| ‖N‖) / |yᴴ N x| the condition
number of the simple eigenvalue λ of the final pencil M − λN (right and left
eigenvectors x, y of unit norm); the copies of a zero of multiplicity k scatter by
about (ε ‖P‖)^(1/k) and their κ is correspondingly large (about 1e8 for k = 2).

A zero is also labelled as a decoupling zero when it is an uncontrollable mode
(rank [A − zI, B] < n) or an unobservable one (rank [A − zI; C] < n), decided with
the threshold 100 (n + m) ε max(1, κ) ‖P‖; the transmission zeros (the zeros of the
transfer matrix) are the invariant zeros of a minimal realisation: for a minimal
(A, B, C, D) every zero is a transmission zero.

References
----------
A. Emami-Naeini, P. Van Dooren, "Computation of zeros of linear multivariable
systems", Automatica 18(4), 1982, 415–430 (the reduction and the deflation).
H. H. Rosenbrock, *State-space and Multivariable Theory*, Nelson, 1970 (the system
matrix). E. J. Davison, S. H. Wang, "Properties and calculation of transmission zeros
of linear multivariable systems", Automatica 10, 1974 (zeros of non-square systems).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from zerodyn.errors import ComputationError, InputError

__all__ = ["LinearZeros", "PointZeros", "ZERO_KINDS", "linear_zeros", "system_matrices"]

#: The kinds of an invariant zero (``LinearZeros.kinds``).
ZERO_KINDS = {
    "transmission": "a zero of the transfer matrix (neither uncontrollable nor "
                    "unobservable)",
    "input_decoupling": "an uncontrollable mode: rank [A - zI, B] < n",
    "output_decoupling": "an unobservable mode: rank [A - zI; C] < n",
    "input_output_decoupling": "a mode both uncontrollable and unobservable",
}

_EPS = np.finfo(float).eps


@dataclass(frozen=True)
class LinearZeros:
    """The invariant zeros of a linear system, their kinds and error estimates.

    Attributes
    ----------
    zeros : ndarray of complex, shape (q,), 1/s (or the z-plane for a discrete system)
        The finite invariant zeros, in no particular order (compare them as a set).
    kinds : tuple of str, length q
        Per zero, a key of :data:`ZERO_KINDS`.
    error_bounds : ndarray, shape (q,)
        ε κ, the first-order error estimate of each zero (large for a multiple zero).
    normal_rank : int
        The rank of P(s) at almost every s.
    shape : tuple of int
        (n, m, p): states, inputs, outputs.
    tolerance : float
        The rank threshold (n + p)(n + m) ε ‖P‖ used by the reduction.
    message : str
        One line: how many zeros, of which kinds, and the normal rank.
    """

    zeros: np.ndarray
    kinds: tuple
    error_bounds: np.ndarray
    normal_rank: int
    shape: tuple
    tolerance: float
    message: str

    @property
    def transmission_zeros(self) -> np.ndarray:
        """The zeros labelled ``"transmission"``, shape (q_t,), complex."""
        return self.zeros[[k == "transmission" for k in self.kinds]]

    def __str__(self) -> str:
        return self.message


@dataclass(frozen=True)
class PointZeros:
    """The zeros of a nonlinear system's linearisation at a point, and which route
    answered.

    Built by :meth:`zerodyn.symbolic.systems.ControlAffineSystem.zeros`.

    Attributes
    ----------
    zeros : ndarray of complex, shape (q,), 1/s
        The finite invariant zeros of the linearisation (a set: compare by matching).
    kinds : tuple of str, length q
        Per zero, a key of :data:`ZERO_KINDS`.
    error_bounds : ndarray, shape (q,)
        ε κ of each zero (see :class:`LinearZeros`).
    linear : LinearZeros
        The full answer for the linearisation (normal rank, tolerance, message).
    linearization : control.StateSpace
        δẋ = A δx + B δu, δy = C δx with the system's state, input and output names.
    point : ndarray, shape (n,)
        x0.
    input : ndarray, shape (m,)
        u0, the input held at the point.
    equilibrium_residual : float
        ‖f(x0) + G(x0) u0‖₂, in state units per second (zero at an equilibrium).
    relative_degree : RelativeDegreeResult
        The nonlinear system's relative degree at the point.
    route : {"zero_dynamics", "linearisation"}
        ``"zero_dynamics"``: the relative degree is defined at the point, and at an
        equilibrium the zeros are the poles of the linearised zero dynamics
        (``zero_dynamics().poles``); ``"linearisation"``: it is not (see ``cause``),
        and the zeros come from the system matrix of the linearisation alone.
    cause : str or None
        Why the zero-dynamics route does not answer: a key of
        :data:`zerodyn.symbolic.systems.CAUSES`, None when it does.
    message : str
        One line: the zeros found, the route, and the cause.
    """

    zeros: np.ndarray
    kinds: tuple
    error_bounds: np.ndarray
    linear: LinearZeros
    linearization: object
    point: np.ndarray
    input: np.ndarray
    equilibrium_residual: float
    relative_degree: object
    route: str
    cause: str | None
    message: str

    @property
    def transmission_zeros(self) -> np.ndarray:
        """The zeros labelled ``"transmission"``, shape (q_t,), complex."""
        return self.zeros[[k == "transmission" for k in self.kinds]]

    @property
    def is_minimum_phase(self) -> bool:
        """Every zero has a negative real part (a zero on the axis is not minimum phase)."""
        return bool(np.all(self.zeros.real < 0))

    def __str__(self) -> str:
        return self.message


def system_matrices(system) -> tuple:
    """(A, B, C, D) as float arrays from a ``control.StateSpace`` or a 4-tuple.

    Parameters
    ----------
    system : control.StateSpace, control.TransferFunction, or tuple (A, B, C, D)
        Shapes (n, n), (n, m), (p, n), (p, m); a transfer function is realised by
        ``control.ss``.

    Returns
    -------
    tuple of ndarray
        A (n, n), B (n, m), C (p, n), D (p, m).

    Raises
    ------
    InputError
        Shapes that disagree, non-finite entries, or an object of another type.
    """
    if isinstance(system, tuple):
        if len(system) != 4:
            raise InputError(f"system: a tuple must be (A, B, C, D), got {len(system)} "
                             "entries")
        mats = system
    elif all(hasattr(system, k) for k in "ABCD"):
        mats = tuple(getattr(system, k) for k in "ABCD")
    elif hasattr(system, "num") and hasattr(system, "den"):
        import control

        ss = control.ss(system)
        mats = (ss.A, ss.B, ss.C, ss.D)
    else:
        raise InputError(f"system: expected a control.StateSpace, a TransferFunction or "
                         f"a tuple (A, B, C, D), got {type(system).__name__}")
    try:
        A, B, C, D = (np.atleast_2d(np.asarray(M, dtype=float)) for M in mats)
    except (TypeError, ValueError):
        raise InputError("system: A, B, C and D must be real matrices") from None
    n = A.shape[0]
    if A.shape != (n, n) or B.shape[0] != n or C.shape[1] != n or \
            D.shape != (C.shape[0], B.shape[1]):
        raise InputError(f"system: shapes A {A.shape}, B {B.shape}, C {C.shape}, D "
                         f"{D.shape} do not fit (n, n), (n, m), (p, n), (p, m)")
    for name, M in zip("ABCD", (A, B, C, D)):
        if not np.all(np.isfinite(M)):
            raise InputError(f"system: {name} has non-finite entries")
    return A, B, C, D


def _rank(s: np.ndarray, tol: float) -> int:
    return int(np.sum(s > tol))


def _reduce(A, B, C, D, tol):
    """Emami-Naeini–Van Dooren reduction: the same finite zeros, D of full row rank.

    Returns (A, B, C, D) of the reduced system.
    """
    while True:
        n, p = A.shape[0], C.shape[0]
        if p == 0:
            return A, B, C, D
        U, s, _ = np.linalg.svd(D, full_matrices=True) if D.size else \
            (np.eye(p), np.zeros(0), None)
        rho = _rank(s, tol)
        if rho == p:
            return A, B, C, D
        Ct, Dt = U.T @ C, U.T @ D
        C1, D1, C2 = Ct[:rho], Dt[:rho], Ct[rho:]
        if n == 0:
            return A, B, C1, D1           # the other rows of P(s) are zero
        _, s2, V2h = np.linalg.svd(C2, full_matrices=True)
        mu = _rank(s2, tol)
        if mu == 0:
            return A, B, C1, D1           # rows of P(s) at rounding level: dropped
        # states seen by C2 last: C2 V = [0, C22], C22 of full column rank mu
        V = np.hstack([V2h[mu:].T, V2h[:mu].T])
        At, Bt, C1t = V.T @ A @ V, V.T @ B, C1 @ V
        k = n - mu
        A, B = At[:k, :k], Bt[:k]
        C = np.vstack([At[k:, :k], C1t[:, :k]])
        D = np.vstack([Bt[k:], D1])


def _normal_rank(A, B, C, D, tol) -> int:
    """Rank of P(s) at two random complex s (the larger: a zero hit by chance is
    excluded by the second)."""
    n = A.shape[0]
    rng = np.random.default_rng(12345)
    ranks = []
    scale = 1.0 + np.linalg.norm(A, 2) if n else 1.0
    for _ in range(2):
        s0 = scale * (rng.normal() + 1j * rng.normal())
        P = np.block([[A - s0 * np.eye(n), B], [C, D]]).astype(complex)
        sv = np.linalg.svd(P, compute_uv=False) if P.size else np.zeros(0)
        ranks.append(_rank(sv, tol * (1.0 + abs(s0))))
    return max(ranks)


def linear_zeros(system, *, discrete: bool = False) -> LinearZeros:
    """The finite invariant zeros of a linear system of any shape, with their kinds.

    Parameters
    ----------
    system : control.StateSpace, control.TransferFunction, or tuple (A, B, C, D)
        The system; shapes (n, n), (n, m), (p, n), (p, m) with any m and p.
    discrete : bool, keyword-only
        The zeros are in the z-plane (only the wording of the message changes).

    Returns
    -------
    LinearZeros
        ``zeros`` (a set: compare by matching, never by order), ``kinds``,
        ``error_bounds``, ``normal_rank``.

    Raises
    ------
    InputError
        A system that is not a linear state-space system (see :func:`system_matrices`).
    ComputationError
        The reduction did not end with a square invertible D (rank decisions at the
        edge of the tolerance).

    References
    ----------
    Emami-Naeini and Van Dooren (1982), Sec. 3–4; see the module's docstring.
    """
    import scipy.linalg

    A, B, C, D = system_matrices(system)
    n, m, p = A.shape[0], B.shape[1], C.shape[0]
    P = np.block([[A, B], [C, D]])
    norm = float(np.linalg.norm(P, 2)) if P.size else 0.0
    tol = (n + p) * (n + m) * _EPS * max(norm, np.finfo(float).tiny)
    nrank = _normal_rank(A, B, C, D, tol)
    Ar, Br, Cr, Dr = _reduce(A, B, C, D, tol)
    At, Bt, Ct, Dt = _reduce(Ar.T, Cr.T, Br.T, Dr.T, tol)
    Ar, Br, Cr, Dr = At.T, Ct.T, Bt.T, Dt.T
    nr, mr, pr = Ar.shape[0], Br.shape[1], Cr.shape[0]
    if nr and mr != pr:
        raise ComputationError(f"the zero reduction left a {pr} x {mr} D (not square) of "
                               f"{nr} states; the rank decisions at tolerance {tol:.3g} "
                               "are ambiguous for this system")
    zeros = np.zeros(0, complex)
    bounds = np.zeros(0)
    if nr:
        if mr:
            Q, _ = np.linalg.qr(np.hstack([Cr, Dr]).T, mode="complete")
            W = np.hstack([Q[:, mr:], Q[:, :mr]])
            M = np.hstack([Ar, Br]) @ W[:, :nr]
            N = W[:nr, :nr]
        else:
            M, N = Ar, np.eye(nr)
        nM = max(np.linalg.norm(M, 2), np.finfo(float).tiny)
        nN = max(np.linalg.norm(N, 2), np.finfo(float).tiny)
        w, vl, vr = scipy.linalg.eig(M / nM, N / nN, left=True, right=True,
                                     homogeneous_eigvals=True)
        alpha, beta = w
        size = np.hypot(np.abs(alpha), np.abs(beta))
        finite = np.abs(beta) > 10 * nr * _EPS * size
        lam = alpha[finite] / beta[finite] * (nM / nN)
        vr, vl = vr[:, finite], vl[:, finite]
        vr = vr / np.linalg.norm(vr, axis=0)
        vl = vl / np.linalg.norm(vl, axis=0)
        denom = np.abs(np.einsum("ij,ik,kj->j", vl.conj(), N, vr))
        with np.errstate(divide="ignore"):
            kappa = (nM + np.abs(lam) * nN) / denom
        zeros, bounds = lam.astype(complex), _EPS * kappa
    kinds = []
    for z, b in zip(zeros, bounds):
        thresh = 100 * (n + max(m, p)) * _EPS * max(1.0, b / _EPS) * max(norm, 1.0)
        ctrl = np.linalg.svd(np.hstack([A - z * np.eye(n), B]), compute_uv=False)[-1]
        obs = np.linalg.svd(np.vstack([A - z * np.eye(n), C]), compute_uv=False)[-1]
        unc, uno = ctrl <= thresh, obs <= thresh
        kinds.append("input_output_decoupling" if unc and uno else "input_decoupling"
                     if unc else "output_decoupling" if uno else "transmission")
    plane = "z-plane" if discrete else "s-plane"
    counts = {k: kinds.count(k) for k in ZERO_KINDS if kinds.count(k)}
    what = ", ".join(f"{c} {k.replace('_', ' ')}" for k, c in counts.items()) or "none"
    full = min(n + p, n + m)
    message = (f"{len(zeros)} finite invariant zero{'s' * (len(zeros) != 1)} in the "
               f"{plane} ({what}) of a system with {n} states, {m} inputs, {p} outputs; "
               f"normal rank of the system matrix {nrank}"
               + ("" if nrank == full else f" < {full} (degenerate: the transfer matrix "
                  "has lower rank at every s)"))
    return LinearZeros(zeros=zeros, kinds=tuple(kinds), error_bounds=np.asarray(bounds),
                       normal_rank=nrank, shape=(n, m, p), tolerance=tol, message=message)
