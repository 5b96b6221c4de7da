"""Up-front checks: reach bound of a chain of links, task feasibility, sizes, aliasing."""

import math

import numpy as np
import pytest

from zerodyn.errors import InfeasibleTaskError, SizeLimitError
from zerodyn.params import Params
from zerodyn.preflight import (SINGULAR_MARGIN, RunEstimate, check_task, contact_loss_time,
                               estimate_run, modes_above_nyquist, reach_bounds)
from zerodyn.constraints import Constraint
from zerodyn.trajectories import (PolynomialTrajectory, paper_force_trajectory,
                                  paper_position_trajectory)

SHAPE = np.array([0, 0, 0, 0, 0, 126, -420, 540, -315, 70], dtype=float)


def traj(a, b):
    c = (b - a) * SHAPE
    c[0] += a
    return PolynomialTrajectory(tuple(c), t_end=4.0, t_start=0.0, name=f"{a} -> {b}")


@pytest.fixture(scope="module")
def arm():
    from zerodyn.model import ArmModel

    return ArmModel(Params())


@pytest.mark.parametrize("lengths, bounds", [([0.724, 0.725], (0.001, 1.449)),
                                             ([1.0, 1.0, 1.0], (0.0, 3.0)),
                                             ([3.0, 1.0, 1.0], (1.0, 5.0)),
                                             ([2.0], (2.0, 2.0))])
def test_reach_bounds_closed_form(lengths, bounds):
    assert reach_bounds(lengths) == pytest.approx(bounds, abs=1e-12)


@pytest.mark.parametrize("lengths", [[0.5, 0.3, 0.4], [1.0, 0.2, 0.3, 0.1], [0.7, 0.7]])
def test_reach_bounds_against_random_chains(lengths):
    """Independent check: tips of random joint angles lie inside the bounds and come
    close to both (forward kinematics of the chain)."""
    rng = np.random.default_rng(1)
    angles = np.cumsum(rng.uniform(-np.pi, np.pi, (200_000, len(lengths))), axis=1)
    tip = np.stack([(np.cos(angles) * lengths).sum(1), (np.sin(angles) * lengths).sum(1)])
    r = np.hypot(*tip)
    inner, outer = reach_bounds(lengths)
    assert r.min() >= inner - 1e-12 and r.max() <= outer + 1e-12
    assert r.max() > outer - 0.02 * outer and r.min() < inner + 0.02 * outer


def test_the_paper_task_passes(arm):
    check_task(arm, position=paper_position_trajectory(), force=paper_force_trajectory(),
               constraint=Constraint.plane_y(-0.3), t_end=4.0)


def test_crossing_the_base_between_samples_is_caught_by_the_segment_bound(arm):
    towards = math.atan2(0.3, -1.2)
    line = Constraint.line((1.2, -0.3), towards)
    path = traj(0.0, 2.0)
    times = np.linspace(0.0, 4.0, 5)
    y = path.evaluate(times, 0)[0]
    pts = np.array([1.2, -0.3]) + y[:, None] * np.array([math.cos(towards),
                                                          math.sin(towards)])
    inner, outer = reach_bounds([0.724, 0.725])
    # the five samples alone stay clear of the inner circle ...
    assert np.hypot(*pts.T).min() > inner + SINGULAR_MARGIN * outer
    # ... the analytic bound of the segments between them does not
    with pytest.raises(InfeasibleTaskError, match="passes 0.0000 m from the base"):
        check_task(arm, position=path, force=paper_force_trajectory(), constraint=line,
                   t_end=4.0, samples=5)


def test_a_curve_constraint_is_followed_by_newton(arm):
    curve = Constraint.from_expressions("-0.3 - y", "x", reference_point=(1.2, -0.3))
    check_task(arm, position=paper_position_trajectory(), force=paper_force_trajectory(),
               constraint=curve, t_end=4.0, samples=201)
    with pytest.raises(InfeasibleTaskError, match="leaves the workspace"):
        check_task(arm, position=traj(1.2, 1.5), force=paper_force_trajectory(),
                   constraint=curve, t_end=4.0, samples=201)


def test_start_pose_mismatch_names_both_values(arm):
    with pytest.raises(InfeasibleTaskError, match=r"s = 0.7 m .* y_Pd\(0\) = 1.2 m"):
        check_task(arm, position=paper_position_trajectory(),
                   force=paper_force_trajectory(), constraint=Constraint.line((0.5, -0.3), 0),
                   t_end=4.0)


def test_zero_force_is_allowed_negative_is_not(arm):
    zero = PolynomialTrajectory((0.0,), t_end=4.0, name="zero")
    check_task(arm, position=paper_position_trajectory(), force=zero,
               constraint=Constraint.plane_y(-0.3), t_end=4.0)
    with pytest.raises(InfeasibleTaskError, match="f_Fd = -0.5 N at t = 0 s"):
        check_task(arm, position=paper_position_trajectory(),
                   force=PolynomialTrajectory((-0.5,), t_end=4.0, name="pull"),
                   constraint=Constraint.plane_y(-0.3), t_end=4.0)


def test_contact_loss_time():
    t = np.arange(6) * 0.1
    assert contact_loss_time(t, [0, 1, 2, 0.0, 1, 1], [0, 2, 2, 2, 2, 2]) == pytest.approx(0.3)
    assert contact_loss_time(t, [0, 1, 2, 2, 1, 1], [0, 2, 2, 2, 2, 2]) is None
    assert contact_loss_time(t, [0, 0, 0, 0, 0, 0], [0, 2, 2, 2, 2, 2]) is None


def test_modes_above_nyquist_are_distinct_and_above_pi_over_T():
    T = 2e-3
    assert modes_above_nyquist([100.0, 1600.0, 1600.0 * (1 + 1e-9), 2000.0, np.inf], T) \
        == pytest.approx([1600.0, 2000.0])
    assert modes_above_nyquist([math.pi / T], T) == []


def test_size_limits():
    estimate_run("small", points=201).check(allowed=False)
    with pytest.raises(SizeLimitError, match="pass --allow-large"):
        estimate_run("big", points=3_000_000).check(allowed=False)
    estimate_run("big", points=3_000_000).check(allowed=True)
    with pytest.raises(SizeLimitError, match="more than this machine's memory"):
        RunEstimate("huge", 1.0, 1e15).check(allowed=True)
    e = estimate_run("sweep", points=81, samples=2001, cases=100, workers=2)
    assert e.seconds == pytest.approx(50 * (0.15 + 6e-4 * 81 + 1e-5 * 2001))
    three = estimate_run("sweep", points=81, samples=2001, cases=100, workers=2, n_links=3)
    assert three.seconds == pytest.approx(50 * (2.25 * (0.15 + 6e-4 * 81)
                                                + 5.0625 * 1e-5 * 2001))


# ------------------------------------------------------------ small deflections
def test_static_deflection_is_the_beam_formula_of_each_link(arm):
    """Joints locked at the start pose, decoupled stiffness: a tip force F deflects
    link i by δᵢ = (F·aᵢ) lᵢ³/(3 EIᵢ) (aᵢ the normal of link i) and turns its tip body
    by φᵢ = Mᵢ lᵢ/EIᵢ, Mᵢ the moment of F about the tip of link i (zero for the last
    link): the cantilever formulas, computed here from the geometry alone."""
    from zerodyn.preflight import static_deflection

    F = np.array([0.7, -10.0])
    delta, phi = static_deflection(arm, F)
    p = arm.params
    th = np.cumsum(arm.x0[:2])                       # absolute link angles, undeflected
    elbow = p.l1 * np.array([np.cos(th[0]), np.sin(th[0])])
    tip = elbow + p.l2 * np.array([np.cos(th[1]), np.sin(th[1])])
    normals = np.array([[-np.sin(a), np.cos(a)] for a in th])
    lever = tip - elbow
    moment = lever[0] * F[1] - lever[1] * F[0]
    scale = np.abs(F).max() * p.l1**3 / p.EI2        # the size of the largest term
    assert delta == pytest.approx([normals[0] @ F * p.l1**3 / (3 * p.EI1),
                                   normals[1] @ F * p.l2**3 / (3 * p.EI2)],
                                  abs=1e-12 * scale)
    assert phi == pytest.approx([moment * p.l1 / p.EI1, 0.0], abs=1e-12 * scale)


def test_a_link_too_soft_for_the_force_is_refused_by_name():
    from zerodyn.model import ArmModel
    from zerodyn.preflight import SMALL_DEFLECTION, static_deflection

    soft = ArmModel(Params(EI1=1e-3))
    with pytest.raises(InfeasibleTaskError, match=r"too soft .* link 1 \(EI1 = 0.001") as e:
        check_task(soft, position=paper_position_trajectory(),
                   force=paper_force_trajectory(), constraint=Constraint.plane_y(-0.3),
                   t_end=4.0)
    assert "link 2" not in str(e.value)
    delta, _ = static_deflection(ArmModel(Params()), [0.0, 10.0])
    assert np.max(np.abs(delta) / [0.724, 0.725]) < SMALL_DEFLECTION / 8   # the paper's
