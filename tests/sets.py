"""Comparing eigenvalues, poles and zeros as sets.

Eigenvalue solvers return their values in an order that depends on the BLAS kernel the
machine picks; poles on the imaginary axis carry real parts at rounding level whose
signs decide any sort. A test therefore pairs two sets by the assignment of least total
distance (scipy's Hungarian solver, independent of zerodyn's own matching) and then
compares the pairs.
"""

from __future__ import annotations

import numpy as np
from scipy.optimize import linear_sum_assignment


def matched(actual, desired) -> tuple[np.ndarray, np.ndarray]:
    """``actual`` reordered to pair with ``desired`` at least total distance.

    Parameters
    ----------
    actual, desired : array_like, shape (k,)
        Complex or real values; both of the same size.

    Returns
    -------
    actual, desired : ndarray, shape (k,)
        ``desired`` as given and ``actual`` in the matching order.
    """
    a = np.asarray(actual, complex).ravel()
    d = np.asarray(desired, complex).ravel()
    assert a.size == d.size, f"{a.size} values against {d.size}: {a} vs {d}"
    _, cols = linear_sum_assignment(np.abs(d[:, None] - a[None, :]))
    return a[cols], d


def set_distance(actual, desired) -> float:
    """The largest distance between paired values of two equal-sized sets."""
    a, d = matched(actual, desired)
    return float(np.max(np.abs(a - d))) if d.size else 0.0


def assert_same_set(actual, desired, *, atol=0.0, rtol=0.0):
    """Each value of ``actual`` within ``atol + rtol·|desired|`` of its partner.

    ``rtol`` is relative to the largest ``|desired|`` (a pole set's rounding scales
    with its largest member).
    """
    a, d = matched(actual, desired)
    scale = float(np.max(np.abs(d))) if d.size else 0.0
    err = np.abs(a - d)
    bound = atol + rtol * scale
    assert np.all(err <= bound), (
        f"largest pairing error {err.max():.3e} > {bound:.3e}\nactual  {a}\ndesired {d}")
