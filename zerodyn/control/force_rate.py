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

import math
from dataclasses import dataclass

import numpy as np

__all__ = ["FORCE_RATE_METHODS", "DEFAULT_CUTOFF", "ForceRateEstimator"]

FORCE_RATE_METHODS = ("ideal", "difference", "filtered")

#: Cutoff ω_c of the ``filtered`` method when none is given, rad/s (2π·50 Hz).
DEFAULT_CUTOFF = 2 * math.pi * 50.0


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
        """One sample: returns (Ḟ estimate, next state).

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
        if self.method == "ideal":
            return np.asarray(Fdot_true, float), xe
        if self.method == "difference":
            return (F - xe) / self.period, np.array(F, float)
        alpha = 1.0 - math.exp(-self.cutoff * self.period)
        return self.cutoff * (F - xe), xe + alpha * (F - xe)
