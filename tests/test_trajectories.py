"""Tests for :mod:`zerodyn.trajectories`.

Finite-difference tolerances
----------------------------
A central difference ``(g(t+h) - g(t-h)) / 2h`` approximates ``g'(t)`` with truncation
error at most ``h**2 / 6 * max|g'''|`` and a rounding error of about
``eps * max|g| / h``.  Every comparison below uses

    tol = SAFETY * (h**2 / 6 * M3 + ROUND * eps * M0 / h)

with ``M3``, ``M0`` bounds on the magnitudes of the differenced quantity's third
derivative and of the quantity itself (computed exactly where the function is known,
estimated generously otherwise), so the tolerance follows the step size rather than a
bare number of decimals.  The second difference ``(g(t+h) - 2 g(t) + g(t-h)) / h**2``
is used likewise with ``h**2 / 12 * M4 + 4 eps M0 / h**2``.
"""

from __future__ import annotations

import ast
import dataclasses
import math
from pathlib import Path

import numpy as np
import pytest

from zerodyn import trajectories as tr
from zerodyn.trajectories import (REQUIRED_ORDERS, CallableTrajectory,
                                  PolynomialTrajectory, SympyTrajectory,
                                  paper_force_trajectory, paper_position_trajectory,
                                  require_order)

EPS = np.finfo(float).eps
SAFETY = 4.0
ROUND = 10.0


def central_tol(h: float, m3: float, m0: float) -> float:
    """Bound on the error of a first central difference (see module docstring)."""
    return SAFETY * (h**2 / 6.0 * m3 + ROUND * EPS * m0 / h)


def second_tol(h: float, m4: float, m0: float) -> float:
    """Bound on the error of a second central difference (see module docstring)."""
    return SAFETY * (h**2 / 12.0 * m4 + ROUND * 4.0 * EPS * m0 / h**2)


# ------------------------------------------------------------------ trajectories
def _unheld(traj: PolynomialTrajectory) -> PolynomialTrajectory:
    return dataclasses.replace(traj, hold=False)


def _max_abs(traj: PolynomialTrajectory, k: int) -> float:
    """max |f^(k)| over the window, exact enough from a dense grid + margin."""
    grid = np.linspace(traj.t_start, traj.t_end, 4001)
    return 1.1 * float(np.max(np.abs(_unheld(traj).evaluate(grid, k)[k]))) + 1e-12


PAPER = [paper_position_trajectory(), paper_force_trajectory()]


@pytest.mark.parametrize("traj", PAPER, ids=lambda t: t.name)
def test_paper_derivatives_match_finite_differences(traj):
    h = 1e-4
    times = np.array([0.3, 1.0, 1.7, 2.0, 2.9, 3.6])
    for k in range(traj.order):
        tol = central_tol(h, _max_abs(traj, k + 3), _max_abs(traj, k))
        for t in times:
            lo, hi = traj.derivatives(t - h, k)[k], traj.derivatives(t + h, k)[k]
            exact = traj.derivatives(t, k + 1)[k + 1]
            assert abs((hi - lo) / (2 * h) - exact) <= tol, (traj.name, k, t)


def test_paper_polynomials_match_the_printed_formulas():
    t = np.linspace(-1.0, 5.0, 61)
    s = np.clip(t, 0.0, 4.0) / 4.0
    y = 1.2 - 0.15 * (70 * s**9 - 315 * s**8 + 540 * s**7 - 420 * s**6 + 126 * s**5)
    f = 10 * (-64 * s**6 + 192 * s**5 - 192 * s**4 + 64 * s**3)
    y_got = paper_position_trajectory().evaluate(t, 0)[0]
    f_got = paper_force_trajectory().evaluate(t, 0)[0]
    np.testing.assert_allclose(y_got, y, rtol=0, atol=1e-12)
    np.testing.assert_allclose(f_got, f, rtol=0, atol=1e-11)


def test_position_boundary_values():
    traj = paper_position_trajectory()
    assert traj.order == 4
    d0, d4 = traj.derivatives(0.0, 4), traj.derivatives(4.0, 4)
    assert d0[0] == pytest.approx(1.2, abs=1e-14)
    assert d4[0] == pytest.approx(1.05, abs=1e-13)
    np.testing.assert_allclose(d0[1:], 0.0, atol=1e-12)
    np.testing.assert_allclose(d4[1:], 0.0, atol=1e-10)
    # held outside the window
    np.testing.assert_array_equal(traj.derivatives(-2.0, 4), [1.2, 0, 0, 0, 0])
    np.testing.assert_allclose(traj.derivatives(7.0, 4), [1.05, 0, 0, 0, 0], atol=1e-13)


def test_force_boundary_values():
    traj = paper_force_trajectory()
    assert traj.order == 2
    for t in (0.0, 4.0):
        np.testing.assert_allclose(traj.derivatives(t, 2), 0.0, atol=1e-10)
    peak = traj.derivatives(2.0, 2)
    assert peak[0] == pytest.approx(10.0, abs=1e-12)
    assert peak[1] == pytest.approx(0.0, abs=1e-12)
    assert peak[2] < 0.0
    np.testing.assert_array_equal(traj.derivatives(9.0, 2), [0.0, 0.0, 0.0])


def test_paper_trajectories_meet_both_controllers():
    pos, force = PAPER
    for controller, needs in REQUIRED_ORDERS.items():
        require_order(pos, needs["position"], "position", consumer=f"the {controller} controller")
        require_order(force, needs["force"], "force", consumer=f"the {controller} controller")


def test_require_order_names_trajectory_and_need():
    traj = CallableTrajectory(lambda t, n: [t, 1.0, 0.0][: n + 1], order=2, name="foo")
    with pytest.raises(ValueError) as err:
        require_order(traj, 4, "position", consumer="the flexible controller")
    assert str(err.value) == (
        "position trajectory 'foo' supplies 2 derivatives but the flexible controller needs 4"
    )
    require_order(traj, 2, "position")


def test_request_beyond_order_raises():
    with pytest.raises(ValueError, match=r"'eq \(31\) position' supplies 4 .* 5 were requested"):
        paper_position_trajectory().derivatives(1.0, 5)
    with pytest.raises(ValueError, match="eq \\(32\\) force"):
        paper_force_trajectory().evaluate([1.0, 2.0], 3)


def test_unheld_polynomial_has_all_derivatives():
    traj = _unheld(paper_position_trajectory())
    assert traj.order == math.inf
    d = traj.derivatives(0.0, 12)
    assert d[5] == pytest.approx(-0.15 * 126 * 120 / 4**5, rel=1e-12)
    np.testing.assert_array_equal(d[10:], 0.0)


def test_polynomial_in_absolute_time():
    traj = PolynomialTrajectory(
        (0.0, 0.0, 1.0), t_start=1.0, t_end=3.0, argument="time", hold=False
    )
    np.testing.assert_allclose(traj.derivatives(2.0, 3), [4.0, 4.0, 2.0, 0.0])
    held = dataclasses.replace(traj, hold=True)
    assert held.order == 0  # the slope does not vanish at the ends
    assert held.derivatives(5.0, 0)[0] == pytest.approx(9.0)


def test_polynomial_validation():
    with pytest.raises(ValueError, match="argument must be one of"):
        PolynomialTrajectory((1.0,), t_end=1.0, argument="seconds")
    with pytest.raises(ValueError, match="t_start < t_end"):
        PolynomialTrajectory((1.0,), t_end=0.0)
    with pytest.raises(ValueError, match="finite"):
        PolynomialTrajectory((1.0, math.nan), t_end=1.0)
    with pytest.raises(ValueError, match="scalar"):
        paper_force_trajectory().derivatives(np.array([1.0, 2.0]), 0)
    with pytest.raises(ValueError, match="finite"):
        paper_force_trajectory().derivatives(math.inf, 0)
    with pytest.raises(ValueError, match="non-negative int"):
        paper_force_trajectory().derivatives(1.0, -1)


def test_evaluate_matches_pointwise_and_keeps_shape():
    traj = paper_position_trajectory()
    times = np.linspace(-0.5, 4.5, 11)
    block = traj.evaluate(times, 4)
    assert block.shape == (5, 11)
    for j, t in enumerate(times):
        np.testing.assert_allclose(block[:, j], traj.derivatives(t, 4), rtol=0, atol=1e-14)
    assert traj.evaluate(np.array([1.0]), 0).shape == (1, 1)


def test_trajectories_are_frozen():
    with pytest.raises(dataclasses.FrozenInstanceError):
        paper_position_trajectory().t_end = 5.0


def test_sympy_trajectory_exact_and_finite_differences():
    traj = SympyTrajectory("sin(3*t)", order=5, name="wave")
    assert traj.name == "wave" and traj.order == 5
    t = 0.7
    exact = [3**k * math.sin(3 * t + k * math.pi / 2) for k in range(6)]
    np.testing.assert_allclose(traj.derivatives(t, 5), exact, rtol=0, atol=1e-12)
    h = 1e-4
    for k in range(5):
        fd = (traj.derivatives(t + h, k)[k] - traj.derivatives(t - h, k)[k]) / (2 * h)
        assert abs(fd - exact[k + 1]) <= central_tol(h, 3.0 ** (k + 3), 3.0**k)
    times = np.array([0.0, 0.5, 1.0])
    block = traj.evaluate(times, 5)
    assert block.shape == (6, 3)
    np.testing.assert_allclose(block[:, 1], traj.derivatives(0.5, 5), rtol=0, atol=1e-12)
    const = SympyTrajectory("2", order=2)
    np.testing.assert_array_equal(const.evaluate(times, 2), [[2, 2, 2], [0, 0, 0], [0, 0, 0]])


def test_sympy_trajectory_validation():
    with pytest.raises(ValueError, match="free symbols"):
        SympyTrajectory("sin(w*t)", order=2)
    with pytest.raises(ValueError, match="non-finite"):
        SympyTrajectory("1/t", order=1).derivatives(0.0, 1)
    with pytest.raises(ValueError, match="finite"):
        SympyTrajectory("t", order=math.inf)


def _cos2(t, n):
    return [2.0**k * math.cos(2 * t + k * math.pi / 2) for k in range(n + 1)]


def test_callable_trajectory_finite_differences():
    traj = CallableTrajectory(_cos2, order=6, name="cos2")
    h, t = 1e-4, 1.3
    for k in range(6):
        fd = (traj.derivatives(t + h, k)[k] - traj.derivatives(t - h, k)[k]) / (2 * h)
        exact = traj.derivatives(t, k + 1)[k + 1]
        assert abs(fd - exact) <= central_tol(h, 2.0 ** (k + 3), 2.0**k)


def test_callable_trajectory_output_is_checked():
    wrong = CallableTrajectory(lambda t, n: [0.0] * (n + 2), order=3, name="long")
    with pytest.raises(ValueError, match=r"'long' returned shape \(4,\) for n=2; expected \(3,\)"):
        wrong.derivatives(0.0, 2)
    bad = CallableTrajectory(lambda t, n: [math.nan] * (n + 1), order=1, name="nan")
    with pytest.raises(ValueError, match="'nan' returned non-finite"):
        bad.derivatives(0.0, 1)
    with pytest.raises(ValueError, match="order must be"):
        CallableTrajectory(_cos2, order=-1)
    with pytest.raises(ValueError, match="not callable"):
        CallableTrajectory(3.0, order=1)


def test_module_imports_sympy_only_lazily():
    tree = ast.parse(Path(tr.__file__).read_text())
    top = [n for n in tree.body if isinstance(n, (ast.Import, ast.ImportFrom))]
    names = {a.name.split(".")[0] for n in top for a in n.names}
    names |= {n.module.split(".")[0] for n in top if isinstance(n, ast.ImportFrom) and n.module}
    assert not names & {"sympy", "matplotlib", "scipy"}


@pytest.mark.parametrize("nder", [0, 2, 4])
def test_the_generated_polynomial_kernel_equals_derivatives(nder):
    """The compiled loop's desired motions (the generated ``poly<k>`` of
    :func:`zerodyn.trajectories.polynomial_program`) and the Python
    :meth:`PolynomialTrajectory.derivatives` agree inside the window, at its ends and
    outside it (held: the end value, zero derivatives), for the paper's position and
    force and a trajectory in seconds. Both are Horner on the same coefficients, whose
    rounding is bounded by 2 m ε Σ|c_i||u|^i / scale^k for m coefficients (Higham,
    Accuracy and Stability, eq 5.3); a compiler may fuse the multiply-adds, so the two
    need not agree bit for bit."""
    import ctypes

    from zerodyn.control.flexible import FlexibleHybridController
    from zerodyn.control.library import loop_library
    from zerodyn.symbolic.loop import trajectory_layout

    fn = loop_library(FlexibleHybridController, 2).function(f"poly{nder}")
    eps = np.finfo(float).eps
    seconds = PolynomialTrajectory((0.3, -1.0, 0.25, 0.02), t_start=0.5, t_end=3.0,
                                   argument="time", name="cubic in s")
    for traj in (paper_position_trajectory(), paper_force_trajectory(), seconds):
        if nder > traj.order:
            continue
        block = trajectory_layout(nder).pack(traj.loop_data(nder))
        offset, scale = traj._affine()
        for t in (-0.5, 0.0, 0.7, 1.3, 2.0, 3.0, 3.999, 4.0, 4.5):
            out = np.empty(nder + 1)
            fn(ctypes.c_void_p(np.array([t]).ctypes.data), ctypes.c_void_p(block.ctypes.data),
               ctypes.c_void_p(out.ctypes.data))
            want = traj.derivatives(t, nder)
            tc = min(max(t, traj.t_start), traj.t_end) if traj.hold else t
            u = abs((tc - offset) / scale)
            for k, c in enumerate(traj._derivative_coeffs(nder)):
                bound = 2 * len(c) * eps * sum(abs(ci) * u ** i for i, ci in enumerate(c))
                assert abs(out[k] - want[k]) <= bound / scale ** k, (traj.name, t, k)
