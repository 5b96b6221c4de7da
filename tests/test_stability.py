"""The zero-dynamics study of :mod:`zerodyn.analysis.stability`: how it runs."""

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
