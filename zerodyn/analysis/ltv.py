"""Growth of a linear time-varying system ż = A(t) z: transition matrix and FTLE.

Frozen-time eigenvalues of A(t) do not decide the stability of a time-varying
system (parametric excitation can make a system with frozen poles on the imaginary
axis grow, or one with poles in the left half-plane diverge). The state-transition
matrix Φ(t, t0) does. It is computed as an ordered product of exponentials of A at
the sub-interval midpoints (second-order Magnus / exponential midpoint rule, exact
for piecewise-constant A and second order in the step for smooth A), with A(t)
interpolated linearly on the given grid and each interval split into ``substeps``.

Norms are taken in the real modal coordinates of A(t0): there a frozen, undamped
oscillator has ‖e^{At}‖ = 1, so the finite-time Lyapunov exponent

    λ_FTLE = ln ‖Φ(T, t0)‖₂ / (T − t0)

reads zero for a marginal system, negative for a decaying and positive for a growing
one, free of the arbitrary scale between φ and φ̇.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from threadpoolctl import threadpool_limits

from zerodyn.analysis.numerics import expm_batch
from zerodyn.errors import ZerodynWarning

__all__ = ["TransitionGrowth", "transition_growth", "modal_basis"]


def modal_basis(A) -> np.ndarray:
    """Real basis V in which V⁻¹AV is block diagonal with normal 2×2 blocks.

    For each complex pair σ ± iω with eigenvector a + ib the columns (a, b) are used,
    so that the block is [[σ, ω], [−ω, σ]]; real eigenvalues keep their eigenvectors.
    Falls back to the identity, with a :class:`~zerodyn.errors.ZerodynWarning`, if A
    is defective (its eigenvectors are nearly dependent).

    Parameters
    ----------
    A : ndarray, shape (n, n)
        A real matrix.

    Returns
    -------
    ndarray, shape (n, n)
        V (columns: the (Re, Im) pairs by |ω| descending, then the real
        eigenvectors), or the identity when V would have condition number > 1e10.
    """
    w, v = np.linalg.eig(A)
    cols, used = [], np.zeros(len(w), bool)
    for i in np.argsort(-np.abs(w.imag)):
        if used[i]:
            continue
        used[i] = True
        if abs(w[i].imag) > 1e-12 * max(1.0, abs(w[i])):
            j = np.argmin(np.abs(w - np.conj(w[i])) + used * 1e300)
            used[j] = True
            # the block in the basis (Re c, Im c) is [[σ, ω], [−ω, σ]] whatever the
            # eigenvector's phase; the phase is chosen to make the two columns
            # orthogonal, which keeps V well conditioned
            c = v[:, i] * np.exp(-0.5j * np.angle(np.dot(v[:, i], v[:, i])))
            cols += [c.real, c.imag]
        else:
            cols.append(v[:, i].real)
    V = np.array(cols).T
    if np.linalg.cond(V) > 1e10:
        import warnings

        warnings.warn("the modal basis of A(t0) is ill-conditioned (A is nearly defective); "
                      "transition-matrix norms are taken in the original coordinates",
                      ZerodynWarning, stacklevel=2)
        return np.eye(A.shape[0])
    return V


@dataclass(frozen=True)
class TransitionGrowth:
    """Transition-matrix growth along the grid.

    Attributes
    ----------
    times : ndarray, shape (N,), s
    norms : ndarray, shape (N,)
        ‖Φ(t, t0)‖₂ in the modal coordinates of A(t0).
    ftle : float, 1/s
        ln ‖Φ(T, t0)‖ / (T − t0).
    max_norm : float
        max over t of the norm (transient growth).
    final : ndarray, shape (n, n)
        Φ(T, t0) in the original coordinates (inf where it overflows).
    log_norms : ndarray, shape (N,)
        ln of ``norms``, finite also where the norms overflow.
    """

    times: np.ndarray
    norms: np.ndarray
    ftle: float
    max_norm: float
    final: np.ndarray
    log_norms: np.ndarray | None = None

    def to_pandas(self):
        """One row per grid time.

        Returns
        -------
        pandas.DataFrame
            Columns ``t`` (s) and ``transition_norm`` (‖Φ(t, t0)‖₂, modal coordinates).
        """
        import pandas as pd

        return pd.DataFrame({"t": self.times, "transition_norm": self.norms})


def transition_growth(times, A, *, substeps: int = 4) -> TransitionGrowth:
    """Φ(t, t0) of ż = A(t) z for A given on a grid.

    Parameters
    ----------
    times : ndarray, shape (N,), s
        The grid.
    A : ndarray, shape (N, n, n)
        A(t) at the grid times (linearly interpolated in between).
    substeps : int
        Exponential-midpoint steps per grid interval.

    Returns
    -------
    TransitionGrowth
    """
    times = np.asarray(times, float)
    A = np.asarray(A, float)
    if A.ndim != 3 or A.shape[0] != times.size or A.shape[1] != A.shape[2]:
        raise ValueError(f"A must have shape (N, n, n) with N = {times.size}, got {A.shape}")
    if substeps < 1:
        raise ValueError(f"substeps = {substeps!r} must be at least 1")
    n = A.shape[1]
    V = modal_basis(A[0])
    Vinv = np.linalg.inv(V)
    # exponential midpoint steps: A at the midpoint of every substep, all
    # exponentials in one batched call
    frac = (np.arange(substeps) + 0.5) / substeps
    mids = (1 - frac)[None, :, None, None] * A[:-1, None] + frac[None, :, None, None] * A[1:, None]
    h = (np.diff(times) / substeps)[:, None, None, None]
    steps = expm_batch(mids * h)
    # Φ is kept as scale · P with ‖P‖ = 1 so that a fast-growing system does not
    # overflow; the log of the scale accumulates
    P = np.eye(n)
    log_scale = 0.0
    log_norms = [0.0]
    # n is small: one BLAS thread (see zerodyn.analysis.stability.zero_dynamics_study)
    with threadpool_limits(limits=1, user_api="blas"):
        for i in range(times.size - 1):
            for k in range(substeps):
                P = steps[i, k] @ P
            s = np.abs(P).max()
            if not np.isfinite(s) or s == 0.0:
                raise ValueError("the transition matrix is not finite at "
                                 f"t = {times[i]:.6g} s")
            P /= s
            log_scale += np.log(s)
            log_norms.append(log_scale + np.log(np.linalg.norm(Vinv @ P @ V, 2)))
    log_norms = np.array(log_norms)
    span = times[-1] - times[0]
    with np.errstate(over="ignore"):
        norms = np.exp(log_norms)
    if log_scale < 700:
        final = P * np.exp(log_scale)
    else:                                   # overflows: keep the signs, infinite size
        final = np.where(P == 0.0, 0.0, np.copysign(np.inf, P))
    return TransitionGrowth(times, norms, float(log_norms[-1] / span),
                            float(norms.max()), final, log_norms)
