"""The task object: built once from the parameters, checked, used by the run and the
zero-dynamics study."""

from __future__ import annotations

import numpy as np
import pytest

from zerodyn.analysis.stability import zero_dynamics_study
from zerodyn.control.outputs import SingularTaskError
from zerodyn.params import Params, load_params
from zerodyn.task import Task, simulate_task


def test_a_task_runs_like_its_parameters():
    params = Params(t_end=0.2)
    task = Task.from_params(params)
    a, b = simulate_task(task), simulate_task(params)
    np.testing.assert_array_equal(a.states, b.states)
    np.testing.assert_array_equal(a.torques, b.torques)
    with pytest.raises(ValueError, match="belong to the Task"):
        simulate_task(task, force=task.force)


def test_a_singular_task_is_refused_when_built():
    with pytest.raises(SingularTaskError):
        Task.from_params(load_params("three-link").replace(extra_outputs=("body3",)))


def test_the_controller_reads_damping_from_the_parameters():
    task = Task.from_params(Params(damping_ratio=0.02, damping_in="both"))
    assert task.controller().damping_matrix is not None
    assert task.controller(damping_in="plant").damping_matrix is None
    assert task.controller("rigid").period == task.params.sampling_period
    assert Task.from_params(Params(damping_in="both")).controller().damping_matrix is None


def test_the_study_uses_the_task():
    study = zero_dynamics_study(Params(), points=3, sampled_points=1)
    assert study.frozen.poles.shape == (3, 4)
