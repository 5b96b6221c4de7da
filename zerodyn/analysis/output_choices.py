"""Which extra outputs an arm of n ≥ 3 links can be given: ``zerodyn outputs``.

An arm of n links has n control inputs and the task fixes two outputs (the tip
position along the surface and the normal force); the other n − 2 are chosen from
the joint angles ``theta<i>`` and the absolute tip-body angles ``body<i>``
(``[task] extra_outputs``). A choice works when the decoupling matrix of all n
outputs is regular along the whole task; :func:`output_choices` checks every choice
as the task's own up-front check does (:func:`zerodyn.control.outputs.check_task`:
the undeflected poses along the task, the relative degrees and the smallest singular
value of the row-normalised decoupling matrix) and, for each regular choice, gives
the zero-dynamics verdict at rest: the eigenvalues of Z2 of eq (34) at t = 0, z = 0,
judged against the study's growth threshold ε = 1/(10 t_end)
(:func:`zerodyn.analysis.stability.growth_threshold`).
"""

from __future__ import annotations

import itertools
from dataclasses import dataclass

import numpy as np

from zerodyn.errors import ZerodynError
from zerodyn.params import EXTRA_OUTPUT_KINDS, ExtraOutputsError, Params

__all__ = ["OutputChoice", "output_choices", "choice_names"]


@dataclass(frozen=True)
class OutputChoice:
    """One choice of extra outputs and what it gives.

    Attributes
    ----------
    outputs : tuple of str
        The n − 2 extra outputs.
    regular : bool
        The decoupling matrix is regular along the task (the task would run).
    sigma_min : float or None
        Smallest singular value of the row-normalised decoupling matrix along the
        task; where the task is refused, the value at the refusal (None when the
        undeflected pose itself cannot be found).
    reason : str or None
        Why the choice is refused (None when regular).
    verdict_at_rest : str or None
        ``stable``, ``marginal`` or ``unstable`` by the largest real part of the
        zero-dynamics poles at rest; None when the choice is refused.
    max_real_part_at_rest : float or None, 1/s
    frequencies_at_rest : tuple of float, rad/s
        The oscillation frequencies of the poles at rest (one per pair).
    """

    outputs: tuple
    regular: bool
    sigma_min: float | None
    reason: str | None
    verdict_at_rest: str | None = None
    max_real_part_at_rest: float | None = None
    frequencies_at_rest: tuple = ()

    def to_dict(self) -> dict:
        """The attributes by name.

        Returns
        -------
        dict
            JSON data (``sigma_min`` and the rates may be None).
        """
        return {"outputs": list(self.outputs), "regular": self.regular,
                "sigma_min": self.sigma_min, "reason": self.reason,
                "verdict_at_rest": self.verdict_at_rest,
                "max_real_part_at_rest_per_s": self.max_real_part_at_rest,
                "frequencies_at_rest_rad_s": list(self.frequencies_at_rest)}


def choice_names(n_links: int) -> list[tuple[str, ...]]:
    """Every choice of n − 2 distinct extra outputs of an n-link arm, in order.

    Parameters
    ----------
    n_links : int
        Number of links n (3 or more).

    Returns
    -------
    list of tuple of str
    """
    names = [f"{k}{i}" for k in EXTRA_OUTPUT_KINDS for i in range(1, n_links + 1)]
    return list(itertools.combinations(names, n_links - 2))


def _at_rest(task) -> tuple[float, tuple]:
    from zerodyn.analysis.zero_dynamics import ZeroDynamicsModel

    zdm = ZeroDynamicsModel(task.controller("flexible"))
    lin = zdm.linearize(0.0, np.zeros(zdm.nz), blocks=("Z2",))
    poles = np.linalg.eigvals(lin.Z2)
    freqs = tuple(sorted(float(w) for w in np.abs(poles.imag) if w > 0)[::2])
    return float(poles.real.max()), freqs


def output_choices(params: Params, *, points: int = 81, progress=None
                   ) -> list[OutputChoice]:
    """Check every choice of extra outputs of ``params``' arm (see the module).

    Parameters
    ----------
    params : Params
        An arm of n ≥ 3 links; its own ``extra_outputs`` are replaced choice by
        choice (``extra_changes`` and ``initial_joints`` are kept).
    points : int, keyword-only
        Times of the check along the task.
    progress : callable, optional
        ``progress(done, total, message=None)`` in choices.

    Returns
    -------
    list of OutputChoice
        Regular choices first, by decreasing ``sigma_min``; then the refused ones.

    Raises
    ------
    ValueError
        For an arm of two links (it has no extra outputs).
    """
    from zerodyn.analysis.stability import growth_threshold, verdict
    from zerodyn.control.outputs import (SingularTaskError, check_task, extra_outputs,
                                         extra_trajectories)
    from zerodyn.model import ArmModel
    from zerodyn.progress import notify
    from zerodyn.task import Task

    n = params.n_links
    if n < 3:
        raise ValueError("a 2-link arm has no extra outputs to choose")
    from zerodyn.constraints import Constraint
    from zerodyn.trajectories import paper_force_trajectory, paper_position_trajectory

    arm = ArmModel(params)
    position, force = paper_position_trajectory(), paper_force_trajectory()
    constraint = Constraint.plane_y(params.surface_y)
    eps = growth_threshold(params.t_end)
    out = []
    choices = choice_names(n)
    for k, names in enumerate(choices):
        try:
            p = params.replace(extra_outputs=names)
        except ExtraOutputsError as exc:      # names that do not fix a pose
            out.append(OutputChoice(tuple(names), False, None, str(exc).split("] ", 1)[-1]))
            notify(progress, k + 1, len(choices))
            continue
        extra = extra_outputs(names, n)
        try:
            trajectories = extra_trajectories(extra, arm.x0, p.extra_changes,
                                              t_end=p.t_end)
            check = check_task(arm, extra, position, force, trajectories, constraint,
                               points=points, t_end=p.t_end)
        except SingularTaskError as exc:
            sigma = None if not np.isfinite(exc.sigma_min) else float(exc.sigma_min)
            out.append(OutputChoice(tuple(names), False, sigma,
                                    f"{exc.reason} at t = {exc.t:.4g} s"))
            notify(progress, k + 1, len(choices))
            continue
        except np.linalg.LinAlgError:
            # the Newton step of the undeflected poses met a singular matrix: the
            # names do not fix the pose there (the task itself would fail the same way)
            out.append(OutputChoice(tuple(names), False, None, "the undeflected pose "
                                    "along the task cannot be found (a singular Newton "
                                    "step)"))
            notify(progress, k + 1, len(choices))
            continue
        try:
            task = Task.from_params(p)
            rate, freqs = _at_rest(task)
            out.append(OutputChoice(tuple(names), True, check.smallest_singular_value,
                                    None, verdict(rate, eps), rate, freqs))
        except ZerodynError as exc:
            out.append(OutputChoice(tuple(names), False, check.smallest_singular_value,
                                    " ".join(str(exc).split())))
        notify(progress, k + 1, len(choices))
    return sorted(out, key=lambda c: (not c.regular, -(c.sigma_min or 0.0)))
