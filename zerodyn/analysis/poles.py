"""Frozen-time poles of the zero dynamics (Fig. 6), computed with python-control.

At each time of the grid the matrix Z2(t) of eq (34) is wrapped in a
``control.ss`` object (inputs: the servo inputs through Z3; outputs: z) and its
poles are taken with ``control.poles``. Frozen-time poles describe the zero dynamics
as if the configuration stood still; :mod:`zerodyn.analysis.ltv` measures the real
time-varying growth.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

__all__ = ["FrozenPoles", "frozen_poles", "distinct_frequencies", "sorted_by_imag"]


def sorted_by_imag(poles) -> np.ndarray:
    """Poles ordered by imaginary part (then real part).

    Parameters
    ----------
    poles : array_like, shape (k,), complex
        The poles.

    Returns
    -------
    ndarray, shape (k,), complex
        The same poles, by ascending imaginary part; ties by ascending real part.
    """
    poles = np.asarray(poles, complex)
    return poles[np.lexsort((poles.real, poles.imag))]


def distinct_frequencies(poles, *, rtol: float = 1e-6) -> np.ndarray:
    """Distinct |Im p| values, ascending, merging those within ``rtol``.

    Parameters
    ----------
    poles : array_like of complex
        The poles (any shape; flattened).
    rtol : float
        Two values closer than ``rtol · max(|v|, 1)`` count as one (so values below
        1 rad/s merge within an absolute ``rtol``).

    Returns
    -------
    ndarray, shape (j,), float
        The distinct frequencies |Im p| (rad/s for poles in 1/s); a conjugate pair
        gives one value, a real pole gives 0.
    """
    w = np.sort(np.abs(np.asarray(poles, complex).imag))
    out = []
    for v in w:
        if not out or abs(v - out[-1]) > rtol * max(abs(v), 1.0):
            out.append(v)
    return np.array(out)


@dataclass(frozen=True)
class FrozenPoles:
    """Frozen-time poles along the task.

    Attributes
    ----------
    times : ndarray, shape (N,), s
    poles : ndarray, shape (N, nz), complex, rad/s
        Each row sorted by imaginary part.
    label : str
        Which case (e.g. ``"no damping"``).
    """

    times: np.ndarray
    poles: np.ndarray
    label: str = ""

    @property
    def max_real_part(self) -> float:
        """Largest real part over the grid, 1/s."""
        return float(self.poles.real.max())

    @property
    def frequencies_at_t0(self) -> np.ndarray:
        """Absolute imaginary parts at the first time, one per pair by rank, ascending,
        rad/s.

        The first row of :meth:`frequency_range`'s ranking (absolute imaginary parts
        sorted, every second kept), so the two line up entry by entry: a pair repeated
        at t = 0 is listed twice, a real pair as 0.
        """
        return np.sort(np.abs(self.poles[0].imag))[::2]

    def frequency_range(self) -> np.ndarray:
        """(min, max) over time of each oscillation frequency.

        At each time the values |Im p| are sorted and every second one is kept
        (one per conjugate pair, for poles that all come in pairs); the j-th kept
        value is followed over time by its rank, not by its mode.

        Returns
        -------
        ndarray, shape (ceil(nz / 2), 2), rad/s
            Per rank, the smallest and the largest frequency over the times.
        """
        w = np.sort(np.abs(self.poles.imag), axis=1)[:, ::2]
        return np.stack([w.min(axis=0), w.max(axis=0)], axis=1)

    def to_pandas(self):
        """Long table: t, index, real, imag, case.

        Returns
        -------
        pandas.DataFrame
            One row per pole and time: ``t`` (s), ``index`` (of the pole in its
            sorted row), ``real`` (1/s), ``imag`` (rad/s), ``case`` (:attr:`label`).
        """
        import pandas as pd

        n, k = self.poles.shape
        return pd.DataFrame({
            "t": np.repeat(self.times, k), "index": np.tile(np.arange(k), n),
            "real": self.poles.real.ravel(), "imag": self.poles.imag.ravel(),
            "case": self.label})


def frozen_poles(lin, *, label: str = "") -> FrozenPoles:
    """Frozen-time poles of Z2(t) on the grid of ``lin``.

    Parameters
    ----------
    lin : zerodyn.analysis.zero_dynamics.LinearizedZeroDynamics
        The linearisation along the task (its ``times`` and ``Z2``).
    label : str
        Names the case (e.g. ``"no damping"``).

    Returns
    -------
    FrozenPoles
    """
    rows = [sorted_by_imag(np.linalg.eigvals(Z2).astype(complex)) for Z2 in lin.Z2]
    return FrozenPoles(np.asarray(lin.times), np.array(rows), label)
