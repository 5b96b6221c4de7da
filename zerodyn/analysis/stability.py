"""The zero-dynamics stability study of one configuration, and its verdict.

:func:`zero_dynamics_study` linearises eq (34) along the task and computes every
registered stability measure of :mod:`zerodyn.analysis.measures` from it, in the
registry's order: the frozen-time poles of Z2 (python-control), the transition-matrix
growth and its finite-time Lyapunov exponent, and the zero-dynamics poles of the
sampled-data closed loop for the chosen sampling periods.

Verdict rule
------------
With the task duration T_task and the growth threshold ε = 1/(10 T_task) (a mode
slower than ε needs more than ten task durations to grow by a factor e; 0.025 /s for
the paper's 4 s task), a growth rate σ is classed

* ``unstable`` if σ > ε, ``stable`` if σ < −ε, ``marginal`` otherwise.

``verdict`` classes the FTLE of the transition matrix of ż = Z2(t) z over the task —
the rigorous measure of the time-varying zero dynamics of eq (34)
(:data:`zerodyn.analysis.measures.PRIMARY`). Every other measure is classed on its
own: the frozen-time poles by their largest real part (``frozen_verdict``; they
describe each instant, not the passage through the task, and are reported beside the
verdict, not folded into it), the sampled-data poles by their largest real part at
the chosen sampling period (``sampled_verdict``).
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field

import numpy as np
from threadpoolctl import threadpool_limits

from zerodyn.analysis.ltv import TransitionGrowth
from zerodyn.analysis.measures import MEASURES, StudyInputs, by_name, primary, verdict_keys
from zerodyn.analysis.measures.base import growth_threshold, verdict
from zerodyn.analysis.poles import FrozenPoles
from zerodyn.analysis.sampled import SampledPoles, servo_poles
from zerodyn.analysis.zero_dynamics import EVALUATIONS, LinearizedZeroDynamics, ZeroDynamicsModel
from zerodyn.params import DAMPING_PLACES, Params
from zerodyn.progress import stage
from zerodyn.task import Task

__all__ = ["ZeroDynamicsStudy", "zero_dynamics_study", "verdict", "growth_threshold",
           "DAMPING_PLACES"]


@dataclass(frozen=True)
class ZeroDynamicsStudy:
    """Results of :func:`zero_dynamics_study` for one configuration.

    Attributes
    ----------
    params : Params
        The configuration.
    damping_in : {'plant', 'both'}
        Where the structural damping acts.
    linearization : LinearizedZeroDynamics
        Eq (34) along the task.
    results : dict of str to object
        The result of every registered stability measure, by its name
        (:data:`zerodyn.analysis.measures.MEASURES`).
    sampling_period : float, s
        The period of ``sampled_max_real_part`` and ``sampled_verdict``.
    wall_time : float, s
        Duration of the study.
    servo : dict of str -> ndarray
        :func:`zerodyn.analysis.sampled.servo_poles` of ``params``.
    """

    params: Params
    damping_in: str
    linearization: LinearizedZeroDynamics
    results: dict
    sampling_period: float
    wall_time: float
    servo: dict = field(default_factory=dict)

    @property
    def frozen(self) -> FrozenPoles:
        """The frozen-time poles of Z2 (measure ``frozen_poles``)."""
        return self.results["frozen_poles"]

    @property
    def growth(self) -> TransitionGrowth:
        """Growth of the transition matrix of the time-varying zero dynamics, the FTLE
        (measure ``transition_growth``)."""
        return self.results["transition_growth"]

    @property
    def sampled(self) -> SampledPoles:
        """The closed-loop zero-dynamics poles, continuous and sampled (measure
        ``sampled_poles``)."""
        return self.results["sampled_poles"]

    @property
    def threshold(self) -> float:
        """ε = 1/(10 t_end), 1/s (:func:`growth_threshold`)."""
        return growth_threshold(self.params.t_end)

    @property
    def verdicts(self) -> dict:
        """Every measure's verdict by its verdict key, the study's verdict first."""
        by_key = {m.verdict_key: m for m in MEASURES}
        return {key: by_key[key].classify(self) for key in verdict_keys()}

    @property
    def verdict(self) -> str:
        """Class of the FTLE (the time-varying zero dynamics over the task)."""
        return primary().classify(self)

    @property
    def frozen_verdict(self) -> str:
        """Class of the largest frozen-time real part."""
        return by_name("frozen_poles").classify(self)

    @property
    def sampled_max_real_part(self) -> float:
        """Largest real part of the sampled-data poles at ``sampling_period``, 1/s."""
        return by_name("sampled_poles").rate(self)

    @property
    def sampled_verdict(self) -> str:
        """Class of :attr:`sampled_max_real_part`."""
        return by_name("sampled_poles").classify(self)

    def to_dict(self) -> dict:
        """The JSON contract of ``zerodyn poles --json`` (see the CLI docs).

        Returns
        -------
        dict
            JSON-serialisable: each measure's entries
            (:meth:`~zerodyn.analysis.measures.base.Measure.to_dict`, in registry
            order), then the study's own (``transform_min_singular_value``,
            ``internal_coordinates``, ``growth_threshold_per_s``), every measure's
            verdict, and the configuration (keys carry their units, e.g.
            ``ftle_per_s``).
        """
        out = {}
        for m in MEASURES:
            out.update(m.to_dict(self))
        out.update({
            "transform_min_singular_value": float(
                self.linearization.transform_min_singular_value.min()),
            "internal_coordinates": list(self.linearization.z_names),
            "growth_threshold_per_s": self.threshold,
            **self.verdicts,
            "damping_ratio": self.params.damping_ratio,
            "damping_in": self.damping_in,
            "stiffness_model": self.params.stiffness_model,
            "servo_poles": {k: {"real": v.real.tolist(), "imag": v.imag.tolist()}
                            for k, v in self.servo.items()},
            "wall_time_s": self.wall_time,
        })
        return out


def zero_dynamics_study(params: Params | Task | None = None, *, damping_in: str = "plant",
                        points: int = 201, sampling_period: float | None = None,
                        periods=(5e-4, 1e-3, 2e-3), sampled_points: int = 21,
                        position=None, force=None, constraint=None,
                        blocks=("Z2",), evaluation: str = "eq34",
                        progress=None) -> ZeroDynamicsStudy:
    """Run the zero-dynamics study for one configuration.

    Parameters
    ----------
    params : Params or Task, optional
        Default: the paper's. ``params.damping_ratio`` sets the structural damping. A
        :class:`~zerodyn.task.Task` built already (its checks run once) is used as it
        is; then ``position``, ``force`` and ``constraint`` must stay None.
    damping_in : {'plant', 'both'}
        Damping in the plant only, or also in the controller's model.
    points : int
        Grid points over [0, t_end] for the frozen poles and the transition matrix.
    sampling_period : float, optional
        The period whose sampled-data poles give ``sampled_max_real_part``
        (default ``params.sampling_period``); it is added to ``periods``.
    periods : sequence of float
        Sampling periods for the sampled-data poles.
    sampled_points : int
        Frozen times (evenly spread over the grid) for the sampled-data poles.
    position, force, constraint : optional
        Task (default: eqs 31, 32 and the plane y = surface_y).
    blocks : tuple of str
        Which of Z1, Z2, Z3 of eq (34) to compute (Z2 always; Z1 and Z3 are needed
        only to drive the linearised zero dynamics with tracking errors).
    evaluation : {'eq34', 'engine'}
        How eq (34) is evaluated along the task
        (:meth:`~zerodyn.analysis.zero_dynamics.ZeroDynamicsModel.along_task`):
        ``'engine'`` runs the general engine on the arm's output chain, slowly, as an
        independent check of the frozen poles and the FTLE; the sampled-data poles are
        computed the same way in both.
    progress : callable, optional
        ``progress(done, total, message=None)`` (:mod:`zerodyn.progress`): the
        linearisation along the task counts 4 units per grid time, each measure its
        ``progress_weight`` (the sampled-data poles 1: the last 20 %).

    Returns
    -------
    ZeroDynamicsStudy
        The linearisation and the result of every registered measure (frozen poles,
        transition growth, sampled-data poles).

    Raises
    ------
    ValueError
        Naming an unknown ``damping_in`` or ``evaluation``, too few ``points`` or
        ``sampled_points``, or a non-positive sampling period.

    Notes
    -----
    The study runs with BLAS limited to one thread (``threadpoolctl``): its matrices are
    at most (6n + n) square, where threads cost more than they bring (a 14 × 14
    ``expm`` took 0.46 ms with the two threads of a loaded 2-core machine and 16 µs with
    one). The results are the same.
    """
    start = time.perf_counter()
    task = None
    if isinstance(params, Task):
        if position is not None or force is not None or constraint is not None:
            raise ValueError("position, force and constraint belong to the Task; give "
                             "them to Task.from_params")
        task, params = params, params.params
    params = params or Params()
    if damping_in not in DAMPING_PLACES:
        raise ValueError(f"damping_in = {damping_in!r} is not one of "
                         f"{', '.join(DAMPING_PLACES)}")
    if evaluation not in EVALUATIONS:
        raise ValueError(f"evaluation = {evaluation!r} is not one of {', '.join(EVALUATIONS)}")
    if int(points) < 2:
        raise ValueError(f"points = {points!r} must be at least 2")
    if int(sampled_points) < 1:
        raise ValueError(f"sampled_points = {sampled_points!r} must be at least 1")
    T = float(params.sampling_period if sampling_period is None else sampling_period)
    if not T > 0:
        raise ValueError(f"sampling_period = {sampling_period!r} must be positive")
    periods = sorted(set(float(p) for p in periods) | {T})
    # every matrix of the study is small (at most 6n + n square): BLAS threads only
    # add wake-up latency, which on a loaded machine makes each call up to 30× slower
    with threadpool_limits(limits=1, user_api="blas"):
        if task is None:
            task = Task.from_params(params, position=position, force=force,
                                    constraint=constraint)
        ctl = task.controller("flexible", damping_in=damping_in)
        zdm = ZeroDynamicsModel(ctl)
        times = np.linspace(0.0, params.t_end, int(points))
        total = (4 + sum(m.progress_weight for m in MEASURES)) * len(times)
        lin = zdm.along_task(times, blocks=tuple(sorted(set(blocks) | {"Z2"})),
                             evaluation=evaluation,
                             progress=stage(progress, 0, 4 * len(times), total,
                                            "zero dynamics along the task"))
        idx = np.unique(np.linspace(0, len(times) - 1,
                                    int(sampled_points)).round().astype(int))
        inputs = StudyInputs(params, zdm, lin, T, tuple(periods), idx,
                             _label(params, damping_in), {})
        done = 4 * len(times)
        for m in MEASURES:
            share = m.progress_weight * len(times)
            part = (stage(progress, done, done + share, total, m.progress_message)
                    if share else None)
            inputs.results[m.name] = m.compute(inputs, part)
            done += share
        return ZeroDynamicsStudy(params, damping_in, lin, dict(inputs.results), T,
                                 time.perf_counter() - start, servo_poles(params))


def _label(params, damping_in):
    if params.damping_ratio == 0:
        return "no damping"
    where = "plant" if damping_in == "plant" else "plant and controller"
    return f"ζ = {params.damping_ratio:g} in {where}"
