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
The integrator is DOP853 (explicit Runge–Kutta 8(5,3)) with rtol 1e-8 and atol
1e-10: over one 2 ms sample the fastest closed-loop eigenvalues of the arm in contact
(environment damper ≈ −c/m, elastic modes of a few hundred rad/s) keep hλ well inside
the explicit stability region at the step sizes the accuracy demands, so an implicit
method (Radau, BDF) would only add Jacobian cost; the high order keeps the step count
low at tight tolerance.

``method`` chooses how the loop runs (:data:`INTEGRATORS`):

``"compiled"``
    The whole loop in C (:mod:`zerodyn.symbolic.loop`): the generated measurement and
    controller sample, zero-order hold and an embedded DOP853 restarted every sample
    exactly as ``solve_ivp`` restarts it (the same initial step, error norm and
    step-size control), in chunks of :data:`CHUNK` samples between which Python checks
    progress. It serves the :class:`~zerodyn.plant.ArmPlant` against a straight line
    with any controller whose sample is generated
    (:class:`~zerodyn.control.library.GeneratedSample`: the flexible hybrid and rigid
    controllers, or one registered by
    :func:`~zerodyn.control.register_controller`) on polynomial desired motions
    (:func:`compiled_loop_unavailable` says why another pair is not served).
``"DOP853"``, ``"RK45"``, ``"Radau"``, ``"BDF"``, ``"LSODA"``
    The Python loop: ``controller.step`` in Python and ``scipy.integrate.solve_ivp``
    with that method on ``plant.rhs`` — any plant and controller; the reference the
    compiled loop is tested against.
``"auto"`` (default)
    ``"compiled"`` where it serves the pair, else ``"DOP853"``.
"""

from __future__ import annotations

import math
import time as _time
from dataclasses import dataclass

import numpy as np

from zerodyn.progress import notify

__all__ = ["simulate_sampled", "SampledRun", "INTEGRATORS", "compiled_loop_unavailable",
           "compiled_loop_data", "CompiledLoop"]

#: The ways to run the loop (see the module docstring).
INTEGRATORS = ("auto", "compiled", "DOP853", "RK45", "Radau", "BDF", "LSODA")
#: Samples per call of the compiled loop (progress and checks run between calls).
CHUNK = 25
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
    method : str
        How the loop ran: ``"compiled"`` or the ``solve_ivp`` method.
    """

    time: np.ndarray
    states: np.ndarray
    inputs: np.ndarray
    measurements: np.ndarray
    completed: bool
    message: str | None
    wall_time: float
    n_rhs: int = 0
    method: str = "DOP853"


def _check_divergence(X, limit):
    if not np.all(np.isfinite(X)):
        return "the plant state became non-finite"
    big = np.max(np.abs(X))
    if big > limit:
        return f"the plant state left the bound |X| < {limit:g} (max |X| = {big:.3g})"
    return None


class CompiledLoop:
    """The compiled closed loop of one plant and controller, ready to run.

    Parameters
    ----------
    plant : ArmPlant
        The plant (straight-line contact surface).
    controller : GeneratedSample
        The controller (straight-line constraint, polynomial desired motions).
    period : float, s
        Sampling period of the controller (zero-order hold).
    rtol, atol : float
        Integrator tolerances.
    bounds : ndarray, shape (nstates,)
        The run stops after a sample that ends with some ``abs(X[i]) > bounds[i]`` (or NaN).
    fixed_steps : int
        0: adaptive DOP853 (as ``solve_ivp``); m > 0: m equal steps per sample without
        error control (for convergence studies).

    Raises
    ------
    ValueError
        If the pair is not served (:func:`compiled_loop_unavailable`).
    """

    def __init__(self, plant, controller, *, period: float, rtol: float = 1e-8,
                 atol: float = 1e-10, bounds=None, fixed_steps: int = 0):
        why = compiled_loop_unavailable(plant, controller)
        if why:
            raise ValueError(f"method = 'compiled' is not available: {why}")
        from zerodyn.control.library import loop_library
        from zerodyn.symbolic.loop import entry_layouts, record_layout, state_layout

        self.plant, self.controller = plant, controller
        self.n_links = plant.arm.n_links
        self.nstates = plant.nstates
        self.library = loop_library(type(controller), self.n_links)
        bounds = np.full(self.nstates, np.inf) if bounds is None else np.asarray(
            bounds, float)
        if bounds.shape != (self.nstates,):
            raise ValueError(f"bounds must have shape ({self.nstates},), got {bounds.shape}")
        self.data = compiled_loop_data(plant, controller, period=period, rtol=rtol,
                                       atol=atol, bounds=bounds, fixed_steps=fixed_steps)
        self.period = float(period)
        #: What ``run`` advances and what it records per sample (named layouts).
        self.state_layout = state_layout(self.n_links)
        self.record_layout = record_layout(self.n_links, plant.layout.vector)
        self._io = io = entry_layouts(self.n_links)
        # offsets of the entry points' small vectors, looked up once (run is called
        # every chunk)
        self._at = {name: {k: io[name].offset(k) for k in io[name].leaves}
                    for name in ("run", "info", "interval", "step_in", "step_out")}
        self._run = self.library.function("run_samples")
        self._integrate = self.library.function("loop_integrate")
        self._controller = self.library.function("loop_controller")
        self._measure = self.library.function("loop_measure")

    def run(self, state, k0: int, count: int, last: int):
        """Advance samples ``k0 … k0 + count − 1`` (``last``: the run's final sample).

        Parameters
        ----------
        state : ndarray, shape (state_layout.size,)
            :func:`~zerodyn.symbolic.loop.state_layout` (the plant's state, the
            controller's, the held torque), updated in place.
        k0 : int
            First sample to run.
        count : int
            Number of samples to run (the rows of the record buffer).
        last : int
            Index of the run's final sample.

        Returns
        -------
        records : ndarray, shape (rows, record_layout.size)
            One row of :func:`~zerodyn.symbolic.loop.record_layout` per sample written.
        status : str
            ``chunk``, ``controller``, ``integrator``, ``bounds`` or ``last`` (see
            :mod:`zerodyn.symbolic.loop`).
        t, condition : float
            Time of the failing sample and the controller's condition number there.
        n_rhs : int
            Right-hand-side evaluations of the integrator.

        Raises
        ------
        ValueError
            If ``state`` is not a contiguous float64 array of that shape.
        """
        from zerodyn.symbolic.loop import STATUS

        if state.dtype != np.float64 or state.shape != (self.state_layout.size,) \
                or not state.flags.c_contiguous:
            blocks = ", ".join(f"{k} {shape}" for k, (_, shape)
                               in self.state_layout.leaves.items())
            raise ValueError(f"state must be a contiguous float64 array of shape "
                             f"({self.state_layout.size},): {blocks}")
        records = np.empty((count, self.record_layout.size))
        run, got = self._at["run"], self._at["info"]
        span = np.empty(self._io["run"].size)
        span[run["k0"]], span[run["count"]], span[run["last"]] = k0, count, last
        info = np.zeros(self._io["info"].size)
        self._run(self.data.ctypes.data, state.ctypes.data, span.ctypes.data,
                  records.ctypes.data, info.ctypes.data)
        return (records[:int(info[got["rows"]])], STATUS[int(info[got["status"]])],
                float(info[got["t"]]), float(info[got["condition"]]),
                int(info[got["n_rhs"]]))

    def integrate(self, X, tau, t0: float, t1: float, *, fixed_steps: int = 0):
        """The plant state at ``t1`` from ``X`` at ``t0`` under the held torque ``tau``.

        Parameters
        ----------
        X : ndarray, shape (nstates,)
            Plant state at ``t0``.
        tau : ndarray, shape (n,), N m
            Torque held over [t0, t1].
        t0, t1 : float, s
            Start and end of the interval.
        fixed_steps : int
            0: adaptive DOP853 at the loop's tolerances; m > 0: m equal steps.

        Returns
        -------
        (ndarray, shape (nstates,), int)
            The state and the number of right-hand-side calls.
        """
        out = np.array(X, dtype=float)
        u = np.ascontiguousarray(tau, dtype=float)
        if out.shape != (self.nstates,) or u.shape != (self.n_links,):
            raise ValueError(f"X must have shape ({self.nstates},) and tau ({self.n_links},)")
        span = self._io["interval"].pack(dict(t0=t0, t1=t1, fixed=fixed_steps, n_rhs=0))
        self._integrate(self.data.ctypes.data, u.ctypes.data, span.ctypes.data,
                        out.ctypes.data)
        n_rhs = span[self._at["interval"]["n_rhs"]]
        if n_rhs < 0:
            raise RuntimeError(f"the step size fell below the spacing of the numbers in "
                               f"[{t0:g}, {t1:g}] s")
        return out, int(n_rhs)

    def measure(self, X, tau) -> np.ndarray:
        """The compiled loop's measurement (:func:`zerodyn.plant.measurement_program`)
        of the plant state ``X`` under the held torque ``tau``.

        Parameters
        ----------
        X : ndarray, shape (nstates,)
            Plant state.
        tau : ndarray, shape (n,), N m
            Torque held at that instant (Ḟ depends on the acceleration under it).

        Returns
        -------
        ndarray, shape (6n + 8,)
            As :meth:`zerodyn.plant.ArmPlant.measure` (:class:`MeasurementLayout`).
        """
        X = np.ascontiguousarray(X, dtype=float)
        u = np.ascontiguousarray(tau, dtype=float)
        if X.shape != (self.nstates,) or u.shape != (self.n_links,):
            raise ValueError(f"X must have shape ({self.nstates},) and tau ({self.n_links},)")
        y = np.empty(self.plant.layout.size)
        self._measure(self.data.ctypes.data, X.ctypes.data, u.ctypes.data, y.ctypes.data)
        return y

    def controller_step(self, t: float, xc, y, *, repeat: int = 1):
        """One controller step in C: (τ, next controller state, condition number).

        Parameters
        ----------
        t : float, s
            Time of the sample.
        xc : ndarray, shape (nstates,)
            Controller state (at most :data:`~zerodyn.symbolic.loop.NCMAX` entries).
        y : ndarray, shape (6n + 8,)
            Measurement.
        repeat : int
            Evaluate it this many times (for timing).

        Returns
        -------
        tau : ndarray, shape (n,), N m
            The torque to hold over the next sample.
        xc : ndarray, shape like ``xc``
            The next controller state.
        condition : float
            Condition number of the controller's matrix at this step.

        Raises
        ------
        SingularConfigurationError
            As :meth:`FlexibleHybridController.step`.
        """
        y = np.ascontiguousarray(y, dtype=float)
        if y.shape != (self.plant.layout.size,):
            raise ValueError(f"y must have shape ({self.plant.layout.size},)")
        step_in, step_out = self._io["step_in"], self._io["step_out"]
        args = np.zeros(step_in.size)
        at = self._at["step_in"]
        args[at["xc"]:at["xc"] + len(xc)] = xc
        args[at["repeat"]], args[at["t"]] = repeat, t
        out = np.zeros(step_out.size)
        self._controller(self.data.ctypes.data, y.ctypes.data, args.ctypes.data,
                         out.ctypes.data)
        v = step_out.unpack(out)
        if v["status"] == 1:
            raise self.singular(t, float(v["condition"]))
        return v["tau"].copy(), v["xc_next"][:len(xc)].copy(), float(v["condition"])

    def singular(self, t: float, condition: float):
        """The controller's :class:`SingularConfigurationError` at ``t`` (its message
        names the controller's matrix, as the Python controller's does).

        Parameters
        ----------
        t : float, s
            Time of the failing sample.
        condition : float
            The condition number found there.

        Returns
        -------
        SingularConfigurationError
            The exception (not raised).
        """
        return self.controller.singular_error(t, condition)


def compiled_loop_unavailable(plant, controller) -> str | None:
    """Why the compiled loop cannot run this plant and controller (None if it can).

    Parameters
    ----------
    plant : object
        The plant; served: an :class:`~zerodyn.plant.ArmPlant` on a straight line.
    controller : object
        The controller; served: a
        :class:`~zerodyn.control.library.GeneratedSample` on a straight line, on an
        arm of the plant's number of links, with polynomial desired motions.

    Returns
    -------
    str or None
        The first reason found, or None.
    """
    from zerodyn.control.library import GeneratedSample
    from zerodyn.plant import ArmPlant
    from zerodyn.symbolic.loop import NCOEF
    from zerodyn.trajectories import PolynomialTrajectory

    if type(plant) is not ArmPlant:
        return f"the plant is a {type(plant).__name__}, not an ArmPlant"
    if plant._env is None:
        return "the contact surface is not a straight line"
    if not isinstance(controller, GeneratedSample):
        return (f"the controller {type(controller).__name__} has no generated sample "
                "(zerodyn.control.library.GeneratedSample)")
    if not controller.constraint.is_line:
        return "the controller's constraint is not a straight line"
    if controller.arm.n_links != plant.arm.n_links:
        return "the controller's arm and the plant's arm differ in the number of links"
    names = {f"extra{j}": e.name for j, e in enumerate(getattr(controller, "extra", ()))}
    for role, tr in controller.loop_trajectories().items():
        name = names.get(role, role)
        if type(tr) is not PolynomialTrajectory:
            return f"the {name} trajectory is a {type(tr).__name__}, not a polynomial"
        if len(tr.coeffs) > NCOEF:
            return (f"the {name} trajectory has {len(tr.coeffs)} coefficients, more than "
                    f"the compiled loop's {NCOEF}")
    return None


def compiled_loop_data(plant, controller, *, period: float, rtol: float, atol: float,
                       bounds, fixed_steps: int = 0) -> np.ndarray:
    """The data vector of the compiled loop, packed by the names of its layout
    (:func:`zerodyn.symbolic.loop.data_layout`).

    Parameters
    ----------
    plant : ArmPlant
        The plant (parameters and contact surface).
    controller : GeneratedSample
        The controller (its :meth:`loop_data`).
    period : float, s, keyword-only
        Sampling period.
    rtol, atol : float, keyword-only
        Integrator tolerances.
    bounds : array_like, shape (nstates,), keyword-only
        Per-state bound |X[i]| after which the run stops.
    fixed_steps : int, keyword-only
        0: adaptive DOP853; m > 0: m equal steps per sample.

    Returns
    -------
    ndarray, float64, C-contiguous
        The flat data vector.
    """
    from zerodyn.symbolic.loop import data_layout

    n, P = plant.arm.n_links, len(plant._p)
    layout = data_layout(n, P, type(controller).data_block(n, P))
    loop = dict(T=period, rtol=rtol, atol=atol, fixed=fixed_steps, bounds=bounds,
                p=plant._p, env=plant._env)
    return layout.pack(dict(loop=loop, controller=controller.loop_data()))


def simulate_sampled(plant, controller, *, t_end: float, period: float, X0=None,
                     method: str = "auto", rtol: float = 1e-8, atol: float = 1e-10,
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
        One of :data:`INTEGRATORS` (see the module docstring).
    rtol, atol : float
        Integrator tolerances.
    state_limit : float
        The run is declared divergent when any |state| exceeds it.
    guard : callable, optional
        ``guard(t, X) -> str | None``: a plant-specific divergence test (message or
        None). The compiled loop needs its test as elementwise bounds too: a guard
        with an attribute ``bounds`` (ndarray (nstates,)) that fails exactly when some
        ``abs(X[i]) > bounds[i]``; ``"auto"`` runs the Python loop for a guard without one.
    progress : callable, optional
        ``progress(done, total, message=None)`` in samples (:mod:`zerodyn.progress`),
        after every chunk of :data:`CHUNK` samples of the compiled loop, about every
        1 % of the run on the Python loop.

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
    if method in ("auto", "compiled"):
        why = compiled_loop_unavailable(plant, controller)
        if why is None and guard is not None and getattr(guard, "bounds", None) is None:
            why = "the guard gives no elementwise bounds"
        if why is None:
            return _simulate_compiled(plant, controller, X, n_steps=n_steps, period=period,
                                      rtol=rtol, atol=atol, state_limit=state_limit,
                                      guard=guard, progress=progress)
        if method == "compiled":
            raise ValueError(f"method = 'compiled' is not available: {why}")
        method = "DOP853"
    return _simulate_python(plant, controller, X, n_steps=n_steps, period=period,
                            method=method, rtol=rtol, atol=atol, state_limit=state_limit,
                            guard=guard, progress=progress)


def _simulate_compiled(plant, controller, X, *, n_steps, period, rtol, atol, state_limit,
                       guard, progress) -> SampledRun:
    bounds = np.full(plant.nstates, float(state_limit))
    if guard is not None:
        bounds = np.minimum(bounds, guard.bounds)
    start = _time.perf_counter()
    loop = CompiledLoop(plant, controller, period=period, rtol=rtol, atol=atol,
                        bounds=bounds)
    sl, rl = loop.state_layout, loop.record_layout
    state = np.zeros(sl.size)
    state[sl.slice("X")] = X
    chunks, message, n_rhs, k = [], None, 0, 0
    while k <= n_steps:
        count = min(CHUNK, n_steps + 1 - k)
        rec, status, t, cond, calls = loop.run(state, k, count, n_steps)
        chunks.append(rec)
        n_rhs += calls
        k += len(rec)
        if status == "controller":
            message = f"controller failed at t = {t:.6g} s: {loop.singular(t, cond)}"
            break
        if status == "nonfinite":
            message = f"controller returned a non-finite input at t = {t:.6g} s"
            break
        if status == "integrator":
            message = (f"integrator failed in [{t:.6g}, {t + period:.6g}] s: Required step "
                       "size is less than spacing between numbers.")
            break
        if status == "bounds":
            Xn = state[sl.slice("X")]
            why = _check_divergence(Xn, state_limit) or (guard(t + period, Xn)
                                                         if guard else None)
            if why is None:
                raise RuntimeError("the compiled loop's state bounds disagree with the "
                                   f"divergence checks at t = {t + period:g} s")
            message = (f"diverged in the sample [{t:.6g}, {t + period:.6g}] s (data kept up "
                       f"to {t:.6g} s): {why}")
            break
        if status == "last":
            break
        notify(progress, k, n_steps)
    notify(progress, n_steps, n_steps)
    rec = np.concatenate(chunks)
    return SampledRun(time=rec[:, rl.offset("t")].copy(), states=rec[:, rl.slice("X")].copy(),
                      inputs=rec[:, rl.slice("tau")].copy(),
                      measurements=rec[:, rl.slice("y")].copy(), completed=message is None,
                      message=message, wall_time=_time.perf_counter() - start,
                      n_rhs=n_rhs, method="compiled")


def _simulate_python(plant, controller, X, *, n_steps, period, method, rtol, atol,
                     state_limit, guard, progress) -> SampledRun:
    from scipy.integrate import solve_ivp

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
                      wall_time=_time.perf_counter() - start, n_rhs=counter[0],
                      method=method)
