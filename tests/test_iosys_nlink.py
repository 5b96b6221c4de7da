"""python-control systems of the 3-link arm: signal names from the arm, dynamics and
outputs those of ArmPlant, the interconnection closes."""

from __future__ import annotations

import numpy as np
import pytest

control = pytest.importorskip("control")

from zerodyn import iosys  # noqa: E402
from zerodyn.control.flexible import FlexibleHybridController  # noqa: E402
from zerodyn.model import ArmModel  # noqa: E402
from zerodyn.params import load_params  # noqa: E402
from zerodyn.plant import ArmPlant  # noqa: E402
from zerodyn.trajectories import paper_force_trajectory, paper_position_trajectory  # noqa: E402


@pytest.fixture(scope="module")
def setup():
    arm = ArmModel(load_params("three-link"))
    plant = ArmPlant(arm)
    ctl = FlexibleHybridController(arm, paper_position_trajectory(), paper_force_trajectory())
    return arm, plant, ctl


def test_signals_follow_the_arm(setup):
    arm, plant, ctl = setup
    sys = iosys.plant_iosys(plant)
    assert sys.state_labels[:9] == list(arm.state_names)
    assert sys.input_labels == ["tau1", "tau2", "tau3"]
    assert len(sys.output_labels) == 26 and sys.output_labels[-2:] == ["Fdot_x", "Fdot_y"]
    rng = np.random.default_rng(2)
    X = np.r_[arm.x0, np.zeros(9)] + np.r_[np.zeros(3), rng.normal(0, 1e-3, 6),
                                           rng.normal(0, 0.1, 9)]
    tau = rng.normal(0, 2, 3)
    np.testing.assert_array_equal(sys.dynamics(0.0, X, tau), plant.rhs(0.0, X, tau))
    np.testing.assert_array_equal(sys.output(0.0, X, tau), plant.measure(0.0, X, tau))


def test_closed_loop_runs(setup):
    arm, plant, ctl = setup
    cl = iosys.closed_loop_iosys(plant, ctl)
    assert cl.nstates == 18 and cl.output_labels == list(iosys.TIP_SIGNALS)
    t = np.linspace(0.0, 0.05, 26)
    res = control.input_output_response(cl, t, 0, iosys.closed_loop_initial_state(plant, ctl),
                                        solve_ivp_method="LSODA")
    assert np.all(np.isfinite(res.outputs))
    assert np.abs(res.outputs[1] - (-0.3)).max() < 1e-4      # the tip stays on the surface
