"""Central-difference Jacobians, the one helper of the analysis room.

``(f(x + hⱼeⱼ) − f(x − hⱼeⱼ)) / 2hⱼ`` column by column: truncation error O(hⱼ²) times
the third derivative, rounding error O(ε|f|/hⱼ); callers choose the step per
coordinate by its scale (their docstrings say how).
"""

from __future__ import annotations

import numpy as np

__all__ = ["central_difference"]


def central_difference(fun, x, steps) -> np.ndarray:
    """Jacobian ∂f/∂x of ``fun`` at ``x`` by central differences.

    Parameters
    ----------
    fun : callable
        ``fun(x) -> array_like, shape (m,)``.
    x : array_like, shape (k,)
        The point, each coordinate in its unit.
    steps : array_like, shape (k,)
        Step hⱼ of each coordinate, in its unit.

    Returns
    -------
    ndarray, shape (m, k)
    """
    x = np.asarray(x, dtype=float)
    steps = np.broadcast_to(np.asarray(steps, dtype=float), x.shape)
    columns = []
    for j in range(x.size):
        e = np.zeros_like(x)
        e[j] = steps[j]
        columns.append((np.asarray(fun(x + e)) - np.asarray(fun(x - e))) / (2 * steps[j]))
    return np.stack(columns, axis=-1)
