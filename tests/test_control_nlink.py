"""The controllers and the task for a 3-link arm (the shipped ``three-link``
configuration).

* On its own model (M0, J0, no h) the flexible controller's τ* makes every output obey
  its servo equation: the extra output of relative degree 2 exactly (ë = u, with ẍ
  solved by numpy), the tip and an extra output of relative degree 4 through central
  differences in time of their third derivatives along (ẋ, ẍ, Ḟ, F̈).
* Relative degrees come from the model: the tip and ``body3`` (no motor reacts on the
  last tip body) are of degree 4, joint angles of degree 2.
* A singular choice of extra output is refused before anything runs, with the time
  and the smallest singular value; the CLI reports it in one line.
* The chosen task runs with both controllers' contracts; the flexible one tracks.
"""

from __future__ import annotations

import numpy as np
import pytest

from zerodyn.cli import main
from zerodyn.control.flexible import FlexibleHybridController, hybrid_terms
from zerodyn.control.outputs import (SingularTaskError, check_task, extra_outputs,
                                     extra_trajectories, output_structure)
from zerodyn.control.rigid import RigidHybridController
from zerodyn.model import ArmModel
from zerodyn.params import load_params, shipped_configs
from zerodyn.task import simulate_task
from zerodyn.constraints import Constraint
from zerodyn.trajectories import paper_force_trajectory, paper_position_trajectory


@pytest.fixture(scope="module")
def params():
    return load_params("three-link")


def _controller(params, extra):
    arm = ArmModel(params.replace(extra_outputs=(extra,)))
    return arm, FlexibleHybridController(arm, paper_position_trajectory(),
                                         paper_force_trajectory())


@pytest.mark.parametrize("extra, degree", [("theta2", 2), ("theta1", 2), ("body3", 4)])
def test_servo_equations_hold_on_the_controllers_model(params, extra, degree):
    arm, ctl = _controller(params, extra)
    assert ctl.extra_degrees == (degree,)
    rng = np.random.default_rng(11)
    x = arm.x0 + np.r_[np.zeros(3), rng.normal(0, 1e-3, 6)]
    xd = rng.normal(0, 0.05, 9)
    F, Fdot = np.array([0.3, -4.0]), np.array([2.0, -30.0])
    d = arm.dynamics(x, xd)
    y = np.r_[x, xd, d.tip, d.J @ xd, F, Fdot]
    t = 1.3
    tau = ctl.torque(t, y, Fdot)
    terms = hybrid_terms(arm, x, xd, F, Fdot)
    M0 = arm.hybrid_terms(x)[0]
    xdd = np.linalg.solve(M0, arm.D @ tau - terms.J0.T @ F - arm.K @ x)
    sig = ctl.servo_signals(t, y, Fdot, terms)
    ex = ctl.extra_signals(t, y, terms)[0]
    E = ctl.constraint.E(np.zeros(2))
    Fdd = E[1] * sig["u_F"]                    # the desired F̈ of eq (19) on a line
    h = 1e-5

    def along(f):
        return (f(x + h * xd, xd + h * xdd, F + h * Fdot, Fdot + h * Fdd)
                - f(x - h * xd, xd - h * xdd, F - h * Fdot, Fdot - h * Fdd)) / (2 * h)

    r4 = along(lambda *a: hybrid_terms(arm, *a).r2_dddot)
    np.testing.assert_allclose(E @ r4, [sig["u_P"], 0.0], rtol=0,
                               atol=1e-7 * abs(sig["u_P"]))
    c = ctl.extra[0].c
    if degree == 2:
        assert c @ xdd == pytest.approx(ex["u"], rel=1e-10, abs=1e-10)
    else:
        e4 = along(lambda *a: -c @ hybrid_terms(arm, *a).w_dot)
        assert e4 == pytest.approx(ex["u"], rel=1e-6)


def test_relative_degrees_are_computed_on_the_model(params):
    arm = ArmModel(params)
    names = ["theta1", "theta2", "theta3", "body1", "body2", "body3"]
    F = np.array([0.0, -5.0])
    degrees = [output_structure(arm, extra_outputs([e], 3), arm.x0, F=F).relative_degrees
               for e in names]
    assert degrees == [(4, 4, 2)] * 5 + [(4, 4, 4)]
    # the tip's τ-row at second order vanishes exactly: J0 M0⁻¹ D = 0
    T = hybrid_terms(arm, arm.x0, np.zeros(9), F, np.zeros(2))
    assert np.abs(T.J0 @ T.M0_inv[:, :3]).max() < 1e-12 * np.abs(T.J0).max() * np.abs(
        T.M0_inv).max()


@pytest.mark.parametrize("extra", ["theta3", "body2", "body3"])
def test_singular_choice_is_refused_before_running(params, extra):
    # at zero contact force (the task starts there) the wrist rows are combinations of
    # the tip rows: the decoupling matrix is singular at t = 0
    arm = ArmModel(params.replace(extra_outputs=(extra,)))
    outs = extra_outputs([extra], 3)
    with pytest.raises(SingularTaskError) as info:
        check_task(arm, outs, paper_position_trajectory(), paper_force_trajectory(),
                   extra_trajectories(outs, arm.x0), Constraint.plane_y(-0.3))
    assert info.value.t == 0.0 and info.value.sigma_min < 1e-10
    with pytest.raises(SingularTaskError, match="singular at t = 0 s"):
        simulate_task(params.replace(extra_outputs=(extra,)))


def test_singular_choice_in_the_cli_is_one_line(tmp_path, capsys):
    text = (shipped_configs()["three-link"].read_text()
            .replace('extra_outputs = ["theta2"]', 'extra_outputs = ["theta3"]'))
    path = tmp_path / "wrist.toml"
    path.write_text(text)
    assert main(["simulate", "--config", str(path), "--json"]) == 2
    lines = [ln for ln in capsys.readouterr().err.splitlines() if ln.startswith("zerodyn:")]
    assert len(lines) == 1 and "singular at t = 0 s" in lines[0]
    assert "smallest singular value" in lines[0]


def test_the_chosen_task_is_well_conditioned_and_tracked(params):
    arm = ArmModel(params)
    outs = extra_outputs(params.extra_outputs, 3)
    chk = check_task(arm, outs, paper_position_trajectory(), paper_force_trajectory(),
                     extra_trajectories(outs, arm.x0), Constraint.plane_y(-0.3))
    assert chk.relative_degrees == (4, 4, 2) and chk.smallest_singular_value > 0.1
    res = simulate_task(params)
    assert res.completed, res.message
    assert np.abs(res.position_error).max() < 1e-3            # within 1 mm of the path
    assert np.abs(res.force_error).max() < 0.05 * 10.0        # 5 % of the 10 N peak
    theta2 = res.states[:, 1]
    assert np.abs(theta2 - arm.x0[1]).max() < 1e-3             # the elbow is held


def test_rigid_controller_has_n_rows(params):
    arm = ArmModel(params)
    ctl = RigidHybridController(arm, paper_position_trajectory(), paper_force_trajectory())
    d = arm.dynamics(arm.x0, np.zeros(9))
    y = np.r_[arm.x0, np.zeros(9), d.tip, np.zeros(2), np.zeros(2), np.zeros(2)]
    tau, xc = ctl.step(0.0, ctl.initial_state(y), y)
    assert tau.shape == (3,) and np.all(np.isfinite(tau))


def test_controller_registry_and_contract(params):
    from zerodyn.control import CONTROLLERS, Controller, controller_class

    arm = ArmModel(params)
    for name in CONTROLLERS:
        ctl = controller_class(name)(arm, paper_position_trajectory(), paper_force_trajectory())
        assert isinstance(ctl, Controller) and ctl.period == params.sampling_period
    with pytest.raises(ValueError, match="not one of flexible, rigid"):
        controller_class("pid")
