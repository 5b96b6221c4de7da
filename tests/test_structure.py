"""Relative-degree structure of the tip output (computed facts) and an independent
check of the zero-dynamics poles via the invariant zeros of the linearised model."""

import numpy as np
import pytest

from zerodyn.analysis.structure import (input_output_structure, linear_zero_dynamics_poles,
                                        numeric_rank)
from zerodyn.analysis.zero_dynamics import ZeroDynamicsModel
from zerodyn.control.flexible import FlexibleHybridController
from zerodyn.model import ArmModel
from zerodyn.params import Params
from zerodyn.trajectories import paper_force_trajectory, paper_position_trajectory

from sets import assert_same_set


@pytest.fixture(scope="module", params=["decoupled", "cantilever"])
def arm(request):
    return ArmModel(Params(stiffness_model=request.param))


def test_rank_of_JMinvD_is_one_when_deflected_and_zero_undeflected(arm):
    facts = input_output_structure(arm)
    assert set(facts.rank_JMinvD) == {1}
    # "first order small": at zero deflection it vanishes to rounding level
    assert facts.norm_J0M0invD.max() < 1e-10 * facts.norm_JMinvD.max()
    assert facts.norm_JMinvD.max() > 1e-3


def test_relative_degree_four_and_three_with_model_damping(arm):
    facts = input_output_structure(arm)
    assert facts.relative_degree == (4, 4)
    assert np.all(facts.rank_decoupling == 2) and facts.decoupling_min_sv.min() > 1.0
    assert facts.relative_degree_with_model_damping == (3, 3)


def test_numeric_rank():
    assert numeric_rank(np.outer([1, 2], [3, 4, 5])) == 1
    assert numeric_rank(np.zeros((2, 2))) == 0
    assert numeric_rank(np.eye(3)) == 3


def test_invariant_zeros_equal_frozen_zero_dynamics_poles_at_rest(arm):
    # independent route: python-control's invariant zeros of the linearised
    # approximate model versus the eigenvalues of Z2(0) from the normal-form inverse;
    # both exact up to the finite-difference error of Z2 (~1e-8 relative)
    ctl = FlexibleHybridController(arm, paper_position_trajectory(), paper_force_trajectory())
    Z2 = ZeroDynamicsModel(ctl).linearize(0.0, np.zeros(4), blocks=("Z2",))[1]
    ev = np.linalg.eigvals(Z2)
    zeros = linear_zero_dynamics_poles(arm)
    assert len(zeros) == 4
    assert np.allclose(np.sort(np.abs(ev.imag)), np.sort(np.abs(zeros.imag)), rtol=1e-7)
    assert np.max(np.abs(zeros.real)) < 1e-9 * np.max(np.abs(zeros))


def test_damped_model_has_six_zeros():
    arm = ArmModel(Params())
    z = linear_zero_dynamics_poles(arm, damping=arm.modal_damping_matrix(0.02))
    assert len(z) == 6


def test_general_normal_form_tools_on_the_arm():
    # the general module of zerodyn.symbolic.normal_form applied to the arm: relative
    # degree (4, 4) and the same zero-dynamics poles as python-control's zeros
    from zerodyn.analysis.structure import linear_normal_form
    arm = ArmModel(Params())
    orders, poles = linear_normal_form(arm)
    assert orders == (4, 4)
    zeros = linear_zero_dynamics_poles(arm)
    assert np.allclose(np.sort(np.abs(poles.imag)), np.sort(np.abs(zeros.imag)), rtol=1e-9)
    orders_d, poles_d = linear_normal_form(arm, damping=arm.modal_damping_matrix(0.02))
    assert orders_d == (3, 3) and len(poles_d) == 6
    zd = linear_zero_dynamics_poles(arm, damping=arm.modal_damping_matrix(0.02))
    assert_same_set(poles_d, zd, rtol=1e-6)


@pytest.mark.parametrize("zeta", [0.0, 0.02])
def test_pencil_zeros_equal_python_control_zeros(arm, zeta):
    # the Rosenbrock-pencil QZ of linear_zero_dynamics_poles against control.zeros of
    # the same linear model (python-control's own route; equal to rounding)
    control = pytest.importorskip("control")
    from zerodyn.analysis.structure import _linear_model

    damping = arm.modal_damping_matrix(zeta) if zeta else None
    A, B, C = _linear_model(arm, None, damping)
    want = np.asarray(control.zeros(control.ss(A, B, C, np.zeros((2, 2)))), complex)
    want = want[np.abs(want) < 1e8]
    got = linear_zero_dynamics_poles(arm, damping=damping)
    assert got.shape == want.shape == ((6,) if zeta else (4,))
    assert_same_set(got, want, atol=1e-12 * np.max(np.abs(want)))
