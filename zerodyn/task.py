"""The paper's task, end to end: the arm, its environment, a controller, the run.

:func:`simulate_task` builds the plant (the full nonlinear arm of eq 7 against the
spring–damper environment), the chosen controller and the desired trajectories
(eqs 31, 32 by default), runs the sampled-data loop of :mod:`zerodyn.simulation` and
returns a :class:`TaskResult` with the tracking errors of Fig. 7–10:

* position error along the surface e_P = y_Pd − s(r2),
* force error along the normal e_F = f_Fd − f_F, f_F = (E⁻ᵀ F)₂ (the generalised
  normal force of eq 19; for the default plane f_F = −F_y, the push into the
  environment).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from zerodyn.control import CONTROLLERS, ControllerOptions, controller_class
from zerodyn.control.outputs import check_task, extra_outputs, extra_trajectories
from zerodyn.model import ArmModel
from zerodyn.params import Params
from zerodyn.plant import ArmPlant
from zerodyn import preflight
from zerodyn.preflight import contact_loss_time
from zerodyn.simulation import simulate_sampled
from zerodyn.constraints import Constraint, inv_T_derivatives
from zerodyn.trajectories import paper_force_trajectory, paper_position_trajectory

__all__ = ["Task", "TaskResult", "simulate_task", "CONTROLLERS"]


@dataclass(frozen=True)
class Task:
    """The task of one configuration, built once from its parameters.

    The arm, the contact surface, the desired motion and force, the extra outputs of
    an arm of n ≥ 3 links with their desired motion; checked on construction
    (:func:`~zerodyn.control.outputs.check_task`: a singular choice of extra outputs is
    refused before anything runs). :func:`simulate_task`,
    :func:`zerodyn.analysis.stability.zero_dynamics_study` and the report take it or
    build it.

    Attributes
    ----------
    params : Params
    arm : ArmModel
    constraint : Constraint
    position, force : Trajectory
        y_Pd(t) (default eq 31) and f_Fd(t) (default eq 32).
    extra : tuple of ExtraOutput
    extra_trajectories : tuple of Trajectory
    """

    params: Params
    arm: ArmModel
    constraint: Constraint
    position: object
    force: object
    extra: tuple
    extra_trajectories: tuple

    @classmethod
    def from_params(cls, params: Params | None = None, *, position=None, force=None,
                    constraint: Constraint | None = None) -> "Task":
        """Build and check the task of ``params`` (default the paper's).

        Parameters
        ----------
        params : Params, optional
            The configuration (default ``Params()``).
        position : Trajectory, optional, keyword-only
            Desired y_Pd(t), m (default eq 31).
        force : Trajectory, optional, keyword-only
            Desired f_Fd(t), N (default eq 32).
        constraint : Constraint, optional, keyword-only
            The contact surface (default the plane y = ``params.surface_y``).

        Returns
        -------
        Task
            With the extra outputs and their desired motions of ``params``.

        Raises
        ------
        SingularTaskError
            If the extra outputs make the task singular
            (:func:`~zerodyn.control.outputs.check_task`).
        """
        params = params or Params()
        position = position or paper_position_trajectory()
        force = force or paper_force_trajectory()
        arm = ArmModel(params)
        constraint = constraint or Constraint.plane_y(params.surface_y)
        preflight.check_task(arm, position=position, force=force, constraint=constraint,
                             t_end=params.t_end)
        extra = extra_outputs(params.extra_outputs, arm.n_links)
        trajectories = extra_trajectories(extra, arm.x0, params.extra_changes)
        if extra:
            check_task(arm, extra, position, force, trajectories, constraint)
        return cls(params, arm, constraint, position, force, extra, trajectories)

    def plant(self) -> ArmPlant:
        """The real arm against the environment (:class:`~zerodyn.plant.ArmPlant`).

        Returns
        -------
        ArmPlant
            A new plant of this task's arm and constraint.
        """
        return ArmPlant(self.arm, self.constraint)

    def controller(self, name: str = "flexible", *, force_rate: str = "ideal",
                   force_rate_cutoff: float | None = None, rigid_gains=None,
                   damping_in: str | None = None):
        """A controller of :data:`~zerodyn.control.CONTROLLERS` for this task.

        Parameters
        ----------
        name : str
            A registered controller (:func:`~zerodyn.control.controller_names`): the
            paper's ``'flexible'``, the rigid comparison ``'rigid'``, or one added by
            :func:`~zerodyn.control.register_controller`; it is built by its class's
            ``from_task`` with the options below (each reads those it uses).
        force_rate : {'ideal', 'difference', 'filtered'}, keyword-only
            How the flexible controller obtains Ḟ (:mod:`zerodyn.control.force_rate`).
        force_rate_cutoff : float, rad/s, optional, keyword-only
            Cutoff of the ``filtered`` estimator (default its ``DEFAULT_CUTOFF``).
        rigid_gains : RigidGains, optional, keyword-only
            Gains of the rigid controller (default
            :func:`~zerodyn.control.rigid.default_rigid_gains` of the arm's params).
        damping_in : {'plant', 'both'}, optional, keyword-only
            Default ``params.damping_in``: with ``'both'`` and a nonzero damping ratio
            the flexible controller's model includes the structural damping.

        Returns
        -------
        Controller
            Built on this task's arm, desired motions, constraint and extra outputs.

        Raises
        ------
        ValueError
            Naming an unknown controller, ``force_rate`` or ``damping_in``.
        """
        cls = controller_class(name)
        options = ControllerOptions(
            force_rate=force_rate, force_rate_cutoff=force_rate_cutoff,
            rigid_gains=rigid_gains,
            damping_in=self.params.damping_in if damping_in is None else damping_in)
        return cls.from_task(self, options)


@dataclass(frozen=True)
class TaskResult:
    """Time series of one run of the task, sampled every T (one row per sample).

    Attributes
    ----------
    controller : str
    params : Params
    time : ndarray, shape (N,), s
    states : ndarray, shape (N, 6n)
        [x, ẋ] of the arm.
    torques : ndarray, shape (N, n), N m
        τ computed at each sample and held to the next.
    tip : ndarray, shape (N, 2), m
    tip_velocity : ndarray, shape (N, 2), m/s
    force : ndarray, shape (N, 2), N
        Force of the end effector on the environment.
    position, position_desired, position_error : ndarray, shape (N,), m
        s(r2), y_Pd and e_P.
    normal_force, force_desired, force_error : ndarray, shape (N,), N
        f_F, f_Fd and e_F.
    completed : bool
    message : str or None
        Why the run stopped early (it names the contact loss first when the contact
        was lost before).
    wall_time : float, s
    force_rate : str
        How the controller obtained Ḟ.
    measurements : ndarray, shape (N, 6n + 8)
        The sampled measurement vectors (see :class:`zerodyn.plant.MeasurementLayout`).
    contact_lost : float or None, s
        First time the contact, once made, was lost (see
        :func:`zerodyn.preflight.contact_loss_time`); None if it never was.
    """

    controller: str
    params: Params
    time: np.ndarray
    states: np.ndarray
    torques: np.ndarray
    tip: np.ndarray
    tip_velocity: np.ndarray
    force: np.ndarray
    position: np.ndarray
    position_desired: np.ndarray
    position_error: np.ndarray
    normal_force: np.ndarray
    force_desired: np.ndarray
    force_error: np.ndarray
    completed: bool
    message: str | None
    wall_time: float
    force_rate: str = "ideal"
    measurements: np.ndarray | None = None
    contact_lost: float | None = None

    @property
    def t_end(self) -> float:
        """Time of the last sample, s."""
        return float(self.time[-1])

    def summary(self) -> dict:
        """The numbers of ``zerodyn simulate --json``.

        Returns
        -------
        dict
            JSON-serialisable: the configuration, the maximum and RMS errors, the
            largest deflection and torque, and how the run ended (keys carry their
            units; a non-finite number is None).
        """
        eP, eF = self.position_error, self.force_error

        def fin(v):
            return float(v) if math.isfinite(v) else None

        return {
            "controller": self.controller,
            "force_rate": self.force_rate,
            "sampling_period_s": self.params.sampling_period,
            "stiffness_model": self.params.stiffness_model,
            "elbow": self.params.elbow,
            "damping_ratio": self.params.damping_ratio,
            "max_position_error_m": fin(np.max(np.abs(eP))),
            "max_force_error_n": fin(np.max(np.abs(eF))),
            "rms_position_error_m": fin(np.sqrt(np.mean(eP ** 2))),
            "rms_force_error_n": fin(np.sqrt(np.mean(eF ** 2))),
            "max_deflection_m": fin(np.max(np.abs(
                self.states[:, self.params.n_links:2 * self.params.n_links]))),
            "max_torque_nm": fin(np.max(np.abs(self.torques))),
            "completed": self.completed,
            "t_end_s": self.t_end,
            "diverged_reason": self.message,
            "contact_lost_s": self.contact_lost,
            "wall_time_s": self.wall_time,
        }

    def to_pandas(self):
        """One row per sample, SI units, column names with units.

        Returns
        -------
        pandas.DataFrame
            ``t_s``, the coordinates and their rates (``theta1``, …, ``theta1_dot``,
            …), the torques, tip, force, and the position and force signals.
        """
        import pandas as pd

        from zerodyn.model import state_names

        names = state_names(self.params.n_links)
        data = {"t_s": self.time}
        for i, n in enumerate(names):
            data[n] = self.states[:, i]
        for i, n in enumerate(names):
            data[n + "_dot"] = self.states[:, len(names) + i]
        for i in range(self.torques.shape[1]):
            data[f"tau{i + 1}_nm"] = self.torques[:, i]
        data.update({
            "tip_x_m": self.tip[:, 0], "tip_y_m": self.tip[:, 1],
            "F_x_n": self.force[:, 0], "F_y_n": self.force[:, 1],
            "position_m": self.position, "position_desired_m": self.position_desired,
            "position_error_m": self.position_error,
            "normal_force_n": self.normal_force, "force_desired_n": self.force_desired,
            "force_error_n": self.force_error})
        return pd.DataFrame(data)

    def plot(self, axes=None):
        """Position and force errors against time (Fig. 7–10); returns the axes.

        Parameters
        ----------
        axes : sequence of two matplotlib Axes, optional
            Position error above, force error below (default a new figure).

        Returns
        -------
        sequence of two Axes
            The axes drawn on.
        """
        from zerodyn.reporting.figures import plot_tracking_errors

        return plot_tracking_errors(self, axes=axes)


class _ArmGuard:
    """Divergence test of the arm: an elastic deflection beyond half the shortest link
    or an elastic rotation beyond 1 rad; ``bounds`` states it elementwise for the
    compiled loop (:func:`zerodyn.simulation.simulate_sampled`)."""

    def __init__(self, arm: ArmModel):
        self.limit = 0.5 * min(link.l for link in arm.params.links)
        self.delta, self.phi = arm.coordinates["delta"], arm.coordinates["phi"]
        self.bounds = np.full(2 * arm.nq, np.inf)
        self.bounds[self.delta] = self.limit
        self.bounds[self.phi] = 1.0

    def __call__(self, t, X):
        big = np.max(np.abs(X[self.delta]))
        if big > self.limit:
            return f"an elastic deflection reached {big:.3g} m (> half a link length)"
        if np.max(np.abs(X[self.phi])) > 1.0:
            return "an elastic rotation exceeded 1 rad"
        return None


def _arm_guard(arm: ArmModel) -> _ArmGuard:
    return _ArmGuard(arm)


def simulate_task(params: "Params | Task | None" = None, *, controller: str = "flexible",
                  force_rate: str = "ideal", force_rate_cutoff: float | None = None,
                  t_end: float | None = None, position=None, force=None,
                  constraint: Constraint | None = None, rigid_gains=None,
                  damping_in: str = "plant", method: str = "auto",
                  progress=None) -> TaskResult:
    """Run the task with the full nonlinear plant and a sampled controller.

    Parameters
    ----------
    params : Params or Task, optional
        The configuration, or its :class:`Task` already built (then ``position``,
        ``force`` and ``constraint`` come from it).
    controller : str
        A registered controller (:meth:`Task.controller`): the paper's ``'flexible'``
        (eqs 8–24), the rigid comparison ``'rigid'`` (ref [2]), or one added by
        :func:`~zerodyn.control.register_controller`.
    force_rate : {'ideal', 'difference', 'filtered'}
        How the flexible controller obtains Ḟ (see :mod:`zerodyn.control.force_rate`).
    force_rate_cutoff : float, optional
        Cutoff of the ``filtered`` estimator, rad/s.
    t_end : float, optional
        Duration (default ``params.t_end``).
    position, force : Trajectory, optional
        Desired y_Pd(t) and f_Fd(t) (default eqs 31, 32).
    constraint : Constraint, optional
        Default: the plane y = ``params.surface_y``.
    rigid_gains : RigidGains, optional
        Gains of the rigid controller (see :meth:`Task.controller`).
    damping_in : {'plant', 'both'}
        Whether the flexible controller's model includes the structural damping.
    method : str
        How the loop runs, one of :data:`zerodyn.simulation.INTEGRATORS`: by default
        the compiled loop where it serves the task (a controller with a generated
        sample against a line, polynomial desired motions), else ``solve_ivp`` DOP853
        (see :mod:`zerodyn.simulation`).
    progress : callable, optional
        ``progress(done, total, message=None)`` in samples (:mod:`zerodyn.progress`).

    Returns
    -------
    TaskResult
        Also when the run diverged: the data up to that point, ``completed=False``
        and the reason.

    Raises
    ------
    zerodyn.control.outputs.SingularTaskError
        Before anything runs, for an arm of n ≥ 3 links whose extra outputs make the
        decoupling matrix singular along the task (:func:`~zerodyn.control.outputs.check_task`).
    """
    if isinstance(params, Task):
        if position is not None or force is not None or constraint is not None:
            raise ValueError("position, force and constraint belong to the Task; give "
                             "them to Task.from_params")
        task = params
    else:
        task = None
    controller_class(controller)                 # refuses an unknown name
    ControllerOptions(force_rate=force_rate, force_rate_cutoff=force_rate_cutoff,
                      damping_in=damping_in)     # refuses an unknown option up front
    if task is None:
        task = Task.from_params(params, position=position, force=force,
                                constraint=constraint)
    params, arm, constraint = task.params, task.arm, task.constraint
    position, force = task.position, task.force
    t_end = params.t_end if t_end is None else float(t_end)
    if not (t_end > 0 and math.isfinite(t_end)):
        raise ValueError(f"t_end = {t_end!r} must be positive")
    if t_end > params.t_end:                     # Task.from_params checked up to t_end
        preflight.check_task(arm, position=position, force=force, constraint=constraint,
                             t_end=t_end)
    plant = task.plant()
    T = params.sampling_period
    ctl = task.controller(controller, force_rate=force_rate,
                          force_rate_cutoff=force_rate_cutoff, rigid_gains=rigid_gains,
                          damping_in=damping_in)
    run = simulate_sampled(plant, ctl, t_end=t_end, period=T, method=method,
                           guard=_arm_guard(arm), progress=progress)
    y = run.measurements
    L = plant.layout
    tip, tipv, F = y[:, L.tip], y[:, L.tip_velocity], y[:, L.force]
    s = constraint.surface_coordinates(tip)[:, 0]
    zero = np.zeros((2, 2))
    if constraint.is_line:                       # E is the same everywhere
        fF = F @ inv_T_derivatives(constraint.E(tip[0]), zero, zero).E_inv_T[1]
    else:
        fF = np.array([(inv_T_derivatives(constraint.E(r), zero, zero).E_inv_T @ f)[1]
                       for r, f in zip(tip, F)])
    yd = position.evaluate(run.time, 0)[0]
    fd = force.evaluate(run.time, 0)[0]
    lost = contact_loss_time(run.time, fF, fd)
    message = run.message
    if message is not None and lost is not None:
        message = f"contact lost at t = {lost:.4g} s, then {message}"
    return TaskResult(controller=controller, params=params, time=run.time,
                      states=run.states, torques=run.inputs, tip=tip, tip_velocity=tipv,
                      force=F, position=s, position_desired=yd, position_error=yd - s,
                      normal_force=fF, force_desired=fd, force_error=fd - fF,
                      completed=run.completed, message=message,
                      wall_time=run.wall_time,
                      force_rate=getattr(getattr(ctl, "force_rate", None), "method",
                                         "none"),
                      measurements=y, contact_lost=lost)
