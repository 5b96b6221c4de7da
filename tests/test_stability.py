"""The zero-dynamics study of :mod:`zerodyn.analysis.stability`: how it runs."""

import pytest
from threadpoolctl import threadpool_info

from zerodyn.analysis.stability import zero_dynamics_study


def _blas_threads():
    return [i["num_threads"] for i in threadpool_info() if i["user_api"] == "blas"]


def test_the_study_runs_its_small_linear_algebra_on_one_blas_thread_and_restores_it():
    import numpy as np  # noqa: F401  (loads BLAS before the count is read)

    before = _blas_threads()
    seen = []
    zero_dynamics_study(points=5, periods=(2e-3,), sampled_points=1,
                        progress=lambda done, total, message=None: seen.append(_blas_threads()))
    assert seen and all(threads and set(threads) == {1} for threads in seen)
    assert _blas_threads() == before


def test_the_study_through_the_engine_gives_the_same_poles_and_ftle():
    # evaluation='engine': eq (34) along the paper's task from the general engine's
    # evaluation of the same output chain (Newton on Φ, twice-extrapolated
    # differences) instead of the normal-form inverse with single differences. Frozen
    # poles to 1e-9 of the spectral radius, the FTLE to 1e-9 of it too (an error of
    # 1e-9·‖Z2‖ in Z2 moves the growth rate by at most about that), the sampled-data
    # poles (computed alike from z*) to 1e-9. z*(t), integrated over 4 s from Z2 and
    # ż (which agree to 3e-10 and 5e-14), to 1e-8 of its size (observed 1.4e-9).
    import numpy as np

    fast = zero_dynamics_study(points=21, sampled_points=3)
    slow = zero_dynamics_study(points=21, sampled_points=3, evaluation="engine")
    scale = np.max(np.abs(fast.frozen.poles))
    assert np.max(np.abs(slow.frozen.poles - fast.frozen.poles)) <= 1e-9 * scale
    assert abs(slow.growth.ftle - fast.growth.ftle) <= 1e-9 * scale
    assert np.max(np.abs(slow.linearization.z - fast.linearization.z)) <= 1e-8 * np.max(
        np.abs(fast.linearization.z))
    assert abs(slow.sampled_max_real_part - fast.sampled_max_real_part) <= 1e-9 * scale
    with pytest.raises(ValueError, match="evaluation = 'fast' is not one of eq34, engine"):
        zero_dynamics_study(points=3, evaluation="fast")


def test_a_task_built_once_gives_the_same_study_as_its_parameters():
    # a sweep case builds the Task once for its study and its simulation: the study
    # of the Task must be the study of the parameters, bit for bit
    import numpy as np

    from zerodyn.params import Params
    from zerodyn.task import Task

    params = Params()
    task = Task.from_params(params)
    a = zero_dynamics_study(params, points=21, sampled_points=3)
    b = zero_dynamics_study(task, points=21, sampled_points=3)
    assert np.array_equal(a.frozen.poles, b.frozen.poles)
    assert a.growth.ftle == b.growth.ftle
    assert a.sampled_max_real_part == b.sampled_max_real_part
    with pytest.raises(ValueError, match="belong to the Task"):
        zero_dynamics_study(task, position=task.position)
