"""Sampled-data closed loop: a continuous-time plant and a controller sampled every T.

python-control refuses to interconnect a continuous plant with a discrete-time
controller; this loop does it: at each sampling instant tₖ = kT the plant is
measured, the controller computes uₖ, and uₖ is held (zero-order hold) while the plant
is integrated with error control over [tₖ, tₖ₊₁]. Restarting the integrator at every
sample puts the step discontinuities of u exactly on integration boundaries.

Any plant with ``nstates``, ``rhs(t, X, u)`` and ``measure(t, X, u)`` and any
controller with ``initial_state(y0)`` and ``step(t, xc, y) -> (u, xc_next)`` can be
used; :class:`zerodyn.plant.ArmPlant` and the controllers of :mod:`zerodyn.control`
are the first users.

Integrator
----------
The default is scipy's ``DOP853`` (explicit Runge–Kutta 8(5,3)) with rtol 1e-8 and
atol 1e-10: over one 2 ms sample the fastest closed-loop eigenvalues of the arm in
contact (environment damper ≈ −c/m, elastic modes of a few hundred rad/s) keep hλ
well inside the explicit stability region at the step sizes the accuracy demands, so
an implicit method (Radau, BDF) would only add Jacobian cost; the high order keeps
the step count low at tight tolerance. Any ``solve_ivp`` method can be chosen by name.
"""

from __future__ import annotations

import math
import time as _time
from dataclasses import dataclass

import numpy as np
from scipy.integrate import solve_ivp

from zerodyn.progress import notify

__all__ = ["simulate_sampled", "SampledRun", "INTEGRATORS"]

INTEGRATORS = ("DOP853", "RK45", "Radau", "BDF", "LSODA")
#: Largest number of samples of one run (a guard against a mistyped period).
MAX_SAMPLES = 10_000_000


@dataclass(frozen=True)
class SampledRun:
    """Raw record of a sampled-data run, one row per sampling instant.

    Attributes
    ----------
    time : ndarray, shape (N,), s
    states : ndarray, shape (N, nstates)
        Plant state at each sampling instant.
    inputs : ndarray, shape (N, ninputs)
        Input computed at that instant and held until the next (the last row repeats
        the previous input when the run stopped early or at the end).
    measurements : ndarray, shape (N, nmeasurements)
    completed : bool
        False if the run stopped before ``t_end``.
    message : str or None
        Why it stopped early (None if it completed).
    wall_time : float, s
    n_rhs : int
        Number of plant right-hand-side evaluations.
    """

    time: np.ndarray
    states: np.ndarray
    inputs: np.ndarray
    measurements: np.ndarray
    completed: bool
    message: str | None
    wall_time: float
    n_rhs: int = 0


def _check_divergence(X, limit):
    if not np.all(np.isfinite(X)):
        return "the plant state became non-finite"
    big = np.max(np.abs(X))
    if big > limit:
        return f"the plant state left the bound |X| < {limit:g} (max |X| = {big:.3g})"
    return None


def simulate_sampled(plant, controller, *, t_end: float, period: float, X0=None,
                     method: str = "DOP853", rtol: float = 1e-8, atol: float = 1e-10,
                     state_limit: float = 1e3, guard=None, progress=None) -> SampledRun:
    """Run the sampled-data loop from ``X0`` to ``t_end``.

    Parameters
    ----------
    plant
        Continuous-time plant (see module docstring).
    controller
        Sampled controller (see module docstring).
    t_end, period : float, s
        Duration and sampling period T; the run covers the whole samples up to
        ``t_end`` (it ends at ⌊t_end/T⌋·T).
    X0 : ndarray, optional
        Initial plant state (default ``plant.initial_state()``).
    method : str
        ``solve_ivp`` method, one of :data:`INTEGRATORS`.
    rtol, atol : float
        Integrator tolerances.
    state_limit : float
        The run is declared divergent when any |state| exceeds it.
    guard : callable, optional
        ``guard(t, X) -> str | None``: a plant-specific divergence test (message or
        None).
    progress : callable, optional
        ``progress(done, total, message=None)`` in samples (:mod:`zerodyn.progress`),
        about every 1 % of the run.

    Returns
    -------
    SampledRun
        Everything up to the last completed sample, also when the run diverged.
    """
    if method not in INTEGRATORS:
        raise ValueError(f"method = {method!r} is not one of {', '.join(INTEGRATORS)}")
    if not (period > 0 and math.isfinite(period)):
        raise ValueError(f"period = {period!r} must be positive")
    if not (t_end > 0 and math.isfinite(t_end)):
        raise ValueError(f"t_end = {t_end!r} must be positive")
    # whole samples only: the run ends at the last sample not after t_end
    n_steps = int(math.floor(t_end / period * (1 + 1e-12)))
    if n_steps > MAX_SAMPLES:
        raise ValueError(f"t_end / period = {n_steps} samples exceeds the limit of "
                         f"{MAX_SAMPLES}; use a longer period or a shorter run")
    X = np.array(plant.initial_state() if X0 is None else X0, dtype=float)
    u_held = np.zeros(plant.ninputs)
    times, states, inputs, meas = [], [], [], []
    message = None
    counter = [0]

    def fun(t, Xv, u=None):
        counter[0] += 1
        return plant.rhs(t, Xv, u)

    start = _time.perf_counter()
    xc = None
    report_every = max(1, n_steps // 100)
    for k in range(n_steps + 1):
        t = k * period
        y = plant.measure(t, X, u_held)
        if xc is None:
            xc = controller.initial_state(y)
        try:
            u, xc_next = controller.step(t, xc, y)
        except (RuntimeError, ValueError, np.linalg.LinAlgError) as exc:
            message = f"controller failed at t = {t:.6g} s: {exc}"
            times.append(t), states.append(X.copy()), inputs.append(u_held.copy())
            meas.append(y)
            break
        u = np.asarray(u, dtype=float)
        if not np.all(np.isfinite(u)):
            message = f"controller returned a non-finite input at t = {t:.6g} s"
            times.append(t), states.append(X.copy()), inputs.append(u_held.copy())
            meas.append(y)
            break
        times.append(t), states.append(X.copy()), inputs.append(u.copy()), meas.append(y)
        if k == n_steps:
            break
        xc, u_held = xc_next, u
        sol = solve_ivp(fun, (t, t + period), X, method=method, rtol=rtol, atol=atol,
                        args=(u_held,))
        if not sol.success:
            message = f"integrator failed in [{t:.6g}, {t + period:.6g}] s: {sol.message}"
            break
        X = sol.y[:, -1]
        why = _check_divergence(X, state_limit) or (guard(t + period, X) if guard else None)
        if why:
            message = (f"diverged in the sample [{t:.6g}, {t + period:.6g}] s (data kept up "
                       f"to {t:.6g} s): {why}")
            break
        if k % report_every == 0:
            notify(progress, k + 1, n_steps)
    notify(progress, n_steps, n_steps)
    return SampledRun(time=np.array(times), states=np.array(states),
                      inputs=np.array(inputs), measurements=np.array(meas),
                      completed=message is None, message=message,
                      wall_time=_time.perf_counter() - start, n_rhs=counter[0])
