"""How a controller obtains the contact-force rate Ḟ from sampled measurements.

The paper's controller needs Ḟ (eqs 12, 14, 19, 24) but does not say where it comes
from. Three estimators are offered, chosen by name:

``ideal``
    A force-rate sensor without noise or delay: the true Ḟ of the contact model at
    the sampling instant tₖ, computed by the plant from its state and its
    acceleration under the torque held over the previous sample (the left limit at
    tₖ, before the new torque is applied). This is what a simulation study without
    sensor models assumes. (The continuous-time controller of :mod:`zerodyn.iosys`
    has no sample and solves for Ḟ with the torque it applies.)
``difference``
    Backward difference of the sampled force, Ḟₖ ≈ (Fₖ − Fₖ₋₁)/T (Ḟ₀ = 0). It lags
    by about T/2.
``filtered``
    A first-order "dirty" derivative, Ḟ ≈ ω_c s/(s + ω_c) F, discretised exactly for
    a piecewise-constant force sample: ξₖ₊₁ = ξₖ + (1 − e^{−ω_c T})(Fₖ − ξₖ),
    Ḟₖ = ω_c (Fₖ − ξₖ). Default cutoff 2π·50 Hz.
"""

from __future__ import annotations

import functools
import math
from dataclasses import dataclass

import numpy as np

__all__ = ["FORCE_RATE_METHODS", "DEFAULT_CUTOFF", "ForceRateEstimator",
           "estimator_expressions"]

FORCE_RATE_METHODS = ("ideal", "difference", "filtered")

#: Cutoff ω_c of the ``filtered`` method when none is given, rad/s (2π·50 Hz).
DEFAULT_CUTOFF = 2 * math.pi * 50.0


def estimator_expressions(method, F, Fdot_true, xe, period, cutoff, alpha):
    """The three estimators as expressions: the one definition the generated controller
    evaluates (:func:`zerodyn.control.flexible_sample.sample_program`) and
    :meth:`ForceRateEstimator.step` lambdifies.

    Parameters
    ----------
    method : sympy.Expr or int
        Index of the method in :data:`FORCE_RATE_METHODS`.
    F, Fdot_true, xe : sequence of sympy.Expr, length 2
        Sampled force, the plant's true rate and the estimator state.
    period, cutoff, alpha : sympy.Expr or float
        T, ω_c and 1 − e^{−ω_c T}.

    Returns
    -------
    Fdot, xe_next : list of sympy.Expr, length 2
        Built unevaluated (``sympy.evaluate(False)``): each is computed as written.
    """
    import sympy as sp

    with sp.evaluate(False):
        Fdot = [sp.Piecewise((Fdot_true[i], method < 0.5), ((F[i] - xe[i]) / period,
                                                            method < 1.5),
                             (cutoff * (F[i] - xe[i]), True)) for i in range(2)]
        xe_next = [sp.Piecewise((xe[i], method < 0.5), (F[i], method < 1.5),
                                (xe[i] + alpha * (F[i] - xe[i]), True)) for i in range(2)]
    return Fdot, xe_next


@functools.lru_cache(maxsize=None)
def _lambdified(method: str, period: float, cutoff: float):
    import sympy as sp

    F, Fd, xe = (sp.symbols(f"{k}0:2", real=True) for k in ("F", "Fd", "xe"))
    Fdot, nxt = estimator_expressions(FORCE_RATE_METHODS.index(method), F, Fd, xe, period,
                                      cutoff, 1.0 - math.exp(-cutoff * period))
    return sp.lambdify((F, Fd, xe), (Fdot, nxt), modules="math")


@dataclass(frozen=True)
class ForceRateEstimator:
    """A force-rate estimator with its own state (kept outside, python-control style).

    Attributes
    ----------
    method : {'ideal', 'difference', 'filtered'}
    period : float, s
        Sampling period T.
    cutoff : float or None, rad/s
        Cutoff ω_c of the ``filtered`` method; None (the default) stands for
        :data:`DEFAULT_CUTOFF` and is replaced by it.
    """

    method: str
    period: float
    cutoff: float | None = None

    def __post_init__(self):
        if self.cutoff is None:
            object.__setattr__(self, "cutoff", DEFAULT_CUTOFF)
        if self.method not in FORCE_RATE_METHODS:
            raise ValueError(f"force_rate = {self.method!r} is not one of "
                             f"{', '.join(FORCE_RATE_METHODS)}")
        if not (self.period > 0 and math.isfinite(self.period)):
            raise ValueError(f"sampling period = {self.period!r} must be positive")
        if not (self.cutoff > 0 and math.isfinite(self.cutoff)):
            raise ValueError(f"force-rate cutoff = {self.cutoff!r} must be positive")

    @property
    def nstates(self) -> int:
        """Length of the estimator state (2 for the difference and filter, else 0)."""
        return 0 if self.method == "ideal" else 2

    def initial_state(self, F0) -> np.ndarray:
        """State before the first sample, given the first force sample F0.

        Parameters
        ----------
        F0 : array_like, shape (2,), N
            The first sampled contact force.

        Returns
        -------
        ndarray, shape (nstates,)
            F0 (the previous sample of the difference, the filter's state) for the
            ``difference`` and ``filtered`` methods; empty for ``ideal``.
        """
        return np.array(F0, dtype=float) if self.nstates else np.zeros(0)

    def step(self, xe, F, Fdot_true):
        """One sample: returns (Ḟ estimate, next state), by the expressions of
        :func:`estimator_expressions` (imports sympy on first use: the controller's
        compiled sample evaluates the same expressions).

        Parameters
        ----------
        xe : ndarray, shape (nstates,)
            The estimator state (the previous force sample, or the filter state), N.
        F, Fdot_true : ndarray, shape (2,)
            Sampled force and the plant's true force rate, N and N/s.

        Returns
        -------
        Fdot : ndarray, shape (2,), N/s
            The estimate: ``Fdot_true`` (``ideal``), (F − F_prev)/T (``difference``),
            or ω_c (F − x_e) (``filtered``: the rate of a first-order low-pass of F).
        xe_next : ndarray, shape (nstates,)
            The state for the next sample.
        """
        Fd = np.zeros(2) if Fdot_true is None else np.asarray(Fdot_true, float)
        state = np.zeros(2) if not self.nstates else np.asarray(xe, float)
        Fdot, nxt = _lambdified(self.method, float(self.period), float(self.cutoff))(
            tuple(np.asarray(F, float)), tuple(Fd), tuple(state))
        return np.array(Fdot, dtype=float), np.array(nxt, dtype=float)[:self.nstates]
