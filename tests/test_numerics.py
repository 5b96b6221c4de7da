"""The analysis' numerical routines against the scipy routines they stand in for."""

import numpy as np
import pytest
from scipy.integrate import solve_ivp
from scipy.linalg import solve_banded

from zerodyn.analysis.numerics import (NotAKnotSpline, expm_batch, integrate_affine,
                                       solve_tridiagonal)


@pytest.mark.parametrize("n", [2, 3, 4, 7, 60])
def test_not_a_knot_spline_equals_scipy_cubic_spline(n):
    # the study's own spline (it avoids importing scipy.interpolate) against
    # scipy.interpolate.CubicSpline with its default not-a-knot condition, on an uneven
    # grid and matrix-valued data: values and derivatives 0-3 inside, at the knots and
    # at the ends, to 1e-12 of the data's size (round-off of the two solves)
    from scipy.interpolate import CubicSpline

    from zerodyn.analysis.numerics import NotAKnotSpline

    rng = np.random.default_rng(n)
    x = np.cumsum(rng.uniform(0.5, 1.5, n))
    y = rng.normal(size=(n, 3, 2)) * 10.0
    t = np.concatenate([x, rng.uniform(x[0], x[-1], 50)])
    ours, theirs = NotAKnotSpline(x, y), CubicSpline(x, y, axis=0)
    for nu in range(4):
        want = theirs(t, nu)
        assert ours(t, nu).shape == want.shape
        assert np.max(np.abs(ours(t, nu) - want)) <= 1e-12 * np.max(np.abs(y)) * 10 ** nu, nu


def test_batched_matrix_exponential_equals_scipy():
    from scipy.linalg import expm

    from zerodyn.analysis.numerics import expm_batch

    rng = np.random.default_rng(3)
    A = rng.normal(size=(40, 5, 5)) * np.logspace(-3, 1.5, 40)[:, None, None]
    A[0] = 0.0
    E = expm_batch(A.reshape(4, 10, 5, 5)).reshape(40, 5, 5)
    for a, e in zip(A, E):
        # rounding of the squarings grows with the norm, for scipy's Padé form too
        ref, norm = expm(a), np.abs(a).sum(axis=0).max()
        assert np.max(np.abs(e - ref)) <= 1e-13 * max(1.0, norm) * np.max(np.abs(ref)), norm
    # an undamped oscillator over an eighth of its period
    w, h = 200.0, np.pi / 800.0
    E = expm_batch(np.array([[0.0, 1.0], [-w * w, 0.0]]) * h)
    exact = np.array([[np.cos(w * h), np.sin(w * h) / w], [-w * np.sin(w * h), np.cos(w * h)]])
    assert np.max(np.abs(E - exact) / np.abs(exact)) < 1e-13
    with pytest.raises(ValueError, match="square"):
        expm_batch(np.zeros((3, 2)))


@pytest.mark.parametrize("n", [2, 3, 9, 200])
def test_tridiagonal_solve_equals_scipy_banded(n):
    # diagonally dominant, as the spline's system is (no pivoting needed): the Thomas
    # algorithm against LAPACK's banded solve, to 1e-13 of the solution's size (the
    # condition number of such a matrix is below 3, so this is a few roundings)
    rng = np.random.default_rng(n)
    lower, upper = rng.uniform(-1, 1, n - 1), rng.uniform(-1, 1, n - 1)
    diag = 2.5 + rng.uniform(0, 1, n)
    rhs = rng.normal(size=(n, 3))
    band = np.zeros((3, n))
    band[0, 1:], band[1], band[2, :-1] = upper, diag, lower
    want = solve_banded((1, 1), band, rhs)
    assert np.max(np.abs(solve_tridiagonal(lower, diag, upper, rhs) - want)) \
        <= 1e-13 * np.max(np.abs(want))


def test_affine_integrator_against_dop853_on_a_varying_oscillator():
    # z' = A(t) z + b(t) with a stiffening oscillator and a cubic forcing, sampled on a
    # grid: the Magnus steps against DOP853 at rtol 1e-12 on the same not-a-knot
    # interpolants (so only the integrators differ); fourth order on doubling the
    # substeps (measured ratio 16.1), and the default takes ceil(2 rho h) substeps
    # (h rho <= 1/2: 3 here, 4e-6 of max |z|), so its error lies between those of one
    # substep fewer and one more
    times = np.linspace(0.0, 2.0, 41)
    w = 20.0 * (1.0 + 0.5 * np.sin(times))
    A = np.zeros((times.size, 2, 2))
    A[:, 0, 1], A[:, 1, 0], A[:, 1, 1] = 1.0, -w ** 2, -0.1
    b = np.stack([np.zeros_like(times), 50.0 * (1.0 + times ** 3)], axis=1)
    As, bs = NotAKnotSpline(times, A), NotAKnotSpline(times, b)
    ref = solve_ivp(lambda t, z: As(np.array([t]))[0] @ z + bs(np.array([t]))[0],
                    (0.0, 2.0), np.zeros(2), method="DOP853", rtol=1e-12, atol=1e-14,
                    t_eval=times).y.T
    scale = np.max(np.abs(ref))
    errs = [np.max(np.abs(integrate_affine(times, A, b, substeps=s) - ref)) / scale
            for s in (8, 16)]
    assert 10.0 < errs[0] / errs[1] < 25.0, errs
    rho = np.max(np.abs(np.linalg.eigvals(A)))
    k = int(np.ceil(2.0 * rho * np.max(np.diff(times))))
    err = [np.max(np.abs(integrate_affine(times, A, b, substeps=s) - ref)) / scale
           for s in (k - 1, None, k + 1)]
    assert err[0] > err[1] > err[2], err


def test_affine_integrator_stops_at_its_bound_and_batches_do_not_change_it(monkeypatch):
    # z' = z + 1, z(0) = 0: z = e^t - 1 first exceeds 0.5 after t = ln 1.5 = 0.405, so
    # on a grid of 0.05 s the bound stops it at t = 0.45 s; below the bound the result
    # is that of one batch whatever the batch size (the same steps, in the same order)
    from zerodyn import analysis
    from zerodyn.errors import ZeroDynamicsError

    times = np.linspace(0.0, 1.0, 21)
    A = np.ones((times.size, 1, 1))
    b = np.ones((times.size, 1))
    with pytest.raises(ZeroDynamicsError, match=r"exceeds 0.5 in magnitude at t = 0.45 s"):
        integrate_affine(times, A, b, bound=0.5)
    whole = integrate_affine(times, A, b)
    assert np.max(np.abs(whole[:, 0] - np.expm1(times))) < 1e-12 * np.expm1(1.0)
    monkeypatch.setattr(analysis.numerics, "_CHUNK_STEPS", 3)
    assert np.max(np.abs(integrate_affine(times, A, b) - whole)) <= 1e-13 * np.max(whole)
