"""Poles of the whole sampled loop (arm, contact, controller, Ḟ estimator) along a run.

:func:`sampled_loop_poles` linearises the one-sample map of the sampled-data loop of
:func:`zerodyn.simulation.simulate_sampled` at frozen times of an actual run, with
the environment's spring and damper inside the loop (unlike
:func:`zerodyn.analysis.sampled.sampled_zero_dynamics_poles`, where the contact force
is exogenous).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

__all__ = ["LoopPoles", "sampled_loop_poles"]


@dataclass(frozen=True)
class LoopPoles:
    """Poles of the complete sampled loop, linearised at frozen times along a run.

    Attributes
    ----------
    times : ndarray, shape (N,), s
    poles : ndarray, shape (N, n), complex, rad/s
        s = ln(λ)/T of the eigenvalues λ of the one-sample map, each row sorted by
        decreasing real part; n = 6n_links + n_links + controller states.
    period : float, s
    labels : tuple of str
        Names of the state of the one-sample map.
    vectors : ndarray, shape (N, n, n), complex
        Eigenvectors (columns, matching ``poles``).
    maps : ndarray, shape (N, n, n)
        The Jacobians of the one-sample map w_k → w_{k+1}.
    """

    times: np.ndarray
    poles: np.ndarray
    period: float
    labels: tuple
    vectors: np.ndarray
    maps: np.ndarray

    def near(self, frequency: float, *, tolerance: float = 0.15) -> np.ndarray:
        """Per time, the pole with Im s within ``tolerance``·frequency of
        ``frequency`` and the largest real part.

        Parameters
        ----------
        frequency : float, rad/s
            The oscillation to follow (positive: the upper half-plane pole).
        tolerance : float
            Relative width of the band of Im s accepted around ``frequency``.

        Returns
        -------
        ndarray, shape (N,), complex, 1/s
            One pole per frozen time; NaN where no pole lies in the band.
        """
        out = np.full(len(self.times), np.nan + 0j)
        for i, row in enumerate(self.poles):
            m = np.abs(row.imag - frequency) <= tolerance * frequency
            if np.any(m):
                out[i] = row[m][np.argmax(row[m].real)]
        return out


def _task_controller(result, force_rate_cutoff=None, rigid_gains=None):
    """The run's plant and its controller, built through the controller registry
    (:meth:`zerodyn.task.Task.controller`) from the run's params and options."""
    from zerodyn.control.force_rate import FORCE_RATE_METHODS
    from zerodyn.task import Task

    task = Task.from_params(result.params)
    # a run of a controller without a force-rate estimator records 'none'
    rate = result.force_rate if result.force_rate in FORCE_RATE_METHODS else "ideal"
    ctl = task.controller(result.controller, force_rate=rate,
                          force_rate_cutoff=force_rate_cutoff, rigid_gains=rigid_gains)
    return task.plant(), ctl


def _controller_states(result, ctl, samples) -> dict:
    """The controller's state before each sample of ``samples``, replayed once from the
    run's measurements (``initial_state``, then ``step`` on each recorded measurement),
    so that any registered controller's state is the one it had in the run."""
    states, xc = {}, ctl.initial_state(result.measurements[0])
    wanted = set(samples)
    for i in range(max(wanted, default=-1) + 1):
        if i in wanted:
            states[i] = np.asarray(xc, float).reshape(-1)
        _, xc = ctl.step(float(result.time[i]), xc, result.measurements[i])
    return states


def sampled_loop_poles(result, times, *, force_rate_cutoff: float | None = None,
                       rigid_gains=None, rtol: float = 1e-11,
                       atol: float = 1e-13) -> LoopPoles:
    """Frozen-time poles of the whole sampled loop (plant, contact, controller).

    The one-sample map of :func:`zerodyn.simulation.simulate_sampled` acts on
    w = [X, τ_held, x_c] (arm state, the torque held since the last sample — the
    ``ideal`` Ḟ sensor reads the acceleration under it — and the controller state):

        y = measure(t_k, X, τ_held);  τ, x_c' = step(t_k, x_c, y);
        X' = flow over [t_k, t_k + T] of eq (7) with the contact and τ held.

    Unlike :func:`zerodyn.analysis.sampled.sampled_zero_dynamics_poles` (contact
    force exogenous, state on the precisely tracked trajectory), this linearises
    the actual loop on the actual run: the environment's spring and damper, the
    force servo and the force-rate estimator are inside. The Jacobian of the map is
    taken by central differences of the nonlinear map (steps 1e-7 rad or m, 1e-5
    for rates, 1e-6 N m, 1e-6 for controller states), each flow integrated with
    DOP853 at ``rtol``, ``atol``. At a time when the contact is open the map is not
    smooth and the poles mean little.

    Parameters
    ----------
    result : TaskResult
        The run (its params, controller and force-rate method are reused).
    times : sequence of float, s
        Frozen times; each is rounded to the nearest recorded sample.
    force_rate_cutoff : float, optional
        Cutoff of the ``filtered`` estimator if the run used a non-default one.
    rigid_gains : RigidGains, optional
        Gains of the rigid controller if the run used non-default ones.
    rtol, atol : float
        Tolerances of the DOP853 flow over each sample.

    Returns
    -------
    LoopPoles
        Per frozen time, the continuous-equivalent poles s = ln(λ)/T of the
        eigenvalues λ of the one-sample map's Jacobian.
    """
    from scipy.integrate import solve_ivp

    p = result.params
    T = p.sampling_period
    plant, ctl = _task_controller(result, force_rate_cutoff, rigid_gains)
    nc = int(ctl.nstates)
    nq, nu = plant.arm.nq, plant.arm.n_links
    labels = (tuple(f"x{i}" for i in range(2 * nq))
              + tuple(f"tau{i + 1}_held" for i in range(nu))
              + tuple(f"xc{i}" for i in range(nc)))
    n = 2 * nq + nu + nc
    steps = np.r_[np.full(nq, 1e-7), np.full(nq, 1e-5), np.full(nu, 1e-6), np.full(nc, 1e-6)]

    def step_map(t, w):
        X, held, xc = w[:2 * nq], w[2 * nq:2 * nq + nu], w[2 * nq + nu:]
        y = plant.measure(t, X, held)
        tau, xc_next = ctl.step(t, xc, y)
        sol = solve_ivp(plant.rhs, (t, t + T), X, method="DOP853", rtol=rtol, atol=atol,
                        args=(np.asarray(tau, float),))
        return np.concatenate([sol.y[:, -1], tau, np.asarray(xc_next, float).reshape(-1)])

    out_t, out_p, out_v, out_m = [], [], [], []
    samples = [int(np.clip(round(float(tq) / T), 1, len(result.time) - 1)) for tq in times]
    replayed = _controller_states(result, ctl, samples) if nc else {}
    for k in samples:
        t = float(result.time[k])
        X = result.states[k]
        held = result.torques[k - 1]
        xc = replayed[k] if nc else np.zeros(0)
        w0 = np.concatenate([X, held, xc])
        Jm = np.empty((n, n))
        for j in range(n):
            e = np.zeros(n)
            e[j] = steps[j]
            Jm[:, j] = (step_map(t, w0 + e) - step_map(t, w0 - e)) / (2 * steps[j])
        lam, vec = np.linalg.eig(Jm)
        with np.errstate(divide="ignore", invalid="ignore"):
            s = np.log(lam.astype(complex)) / T
        order = np.argsort(-s.real)
        out_t.append(t)
        out_p.append(s[order])
        out_v.append(vec[:, order])
        out_m.append(Jm)
    return LoopPoles(np.array(out_t), np.array(out_p), T, labels, np.array(out_v),
                     np.array(out_m))
