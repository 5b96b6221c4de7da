"""The per-link law of the zero-dynamics poles for n links, against the normal form.

ω_i² = k_i / I_i*, I_i* = I_i − (N_{i+1} − 1) Im_{i+1}, I_n* = I_n (closed_form). For
the paper's arm it is the closed form of the Fig. 6 poles. For the three-link arm the
frozen zero-dynamics poles at t = 0 (rest, no contact force) computed by the normal
form of :class:`zerodyn.analysis.zero_dynamics.ZeroDynamicsModel`:

* with the decoupled stiffness model and θ1 held, contain the three per-link pairs
  exactly, plus one pair that depends on the pose (two poses are checked);
* with θ2 held (the shipped choice) contain none of them.
"""

from __future__ import annotations

import numpy as np
import pytest

from zerodyn.analysis.closed_form import (link_mode_omega_squared, zero_dynamics_frequencies,
                                          zero_dynamics_poles)
from zerodyn.analysis.poles import frozen_poles
from zerodyn.analysis.zero_dynamics import ZeroDynamicsModel
from zerodyn.control.flexible import FlexibleHybridController
from zerodyn.model import ArmModel
from zerodyn.params import Params, load_params
from zerodyn.trajectories import paper_force_trajectory, paper_position_trajectory


def poles_at_rest(params):
    arm = ArmModel(params)
    ctl = FlexibleHybridController(arm, paper_position_trajectory(), paper_force_trajectory())
    lin = ZeroDynamicsModel(ctl).along_task(np.array([0.0, 1e-3]), z_reference="zero",
                                            blocks=("Z2",))
    return frozen_poles(lin).poles[0]


def test_two_links_is_the_papers_closed_form():
    w = np.sqrt(link_mode_omega_squared(Params()))
    assert np.sort(w) == pytest.approx(zero_dynamics_frequencies(Params()), rel=1e-15)


@pytest.mark.parametrize("joint", [0.6, -0.3])
def test_shoulder_held_contains_the_per_link_pairs(joint):
    p = load_params("three-link").replace(extra_outputs=("theta1",), initial_joints=(joint,))
    w_law = np.sqrt(link_mode_omega_squared(p))
    poles = poles_at_rest(p)
    assert poles.size == 8 and np.abs(poles.real).max() < 1e-6 * np.abs(poles).max()
    w = np.sort(np.abs(poles.imag))[::2]
    for v in w_law:
        assert np.min(np.abs(w - v)) < 1e-7 * v
    rest = [x for x in w if np.min(np.abs(w_law - x)) > 1e-3 * x]
    assert len(rest) == 1 and rest[0] < w_law.min()


def test_elbow_held_does_not_follow_the_law():
    p = load_params("three-link")
    w_law = np.sqrt(link_mode_omega_squared(p))
    w = np.sort(np.abs(poles_at_rest(p).imag))[::2]
    assert all(np.min(np.abs(w - v)) > 1e-3 * v for v in w_law)
    with pytest.raises(ValueError, match="2-link"):
        zero_dynamics_poles(p)
