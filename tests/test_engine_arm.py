"""The paper's arm through the general engine equals the arm-specific analysis at rest.

The arm enters through its public functions only: the controller's model at zero
deflection (approximations 5–6, ``ArmModel.hybrid_terms``), the stiffness K and the
input map D, linearised at rest with the tip as output, δr2 = J0 δx — the model of
:func:`zerodyn.analysis.structure.linear_zero_dynamics_poles`. The engine gets it as a
``control.ss`` with η = [φ1 φ2 φ̇1 φ̇2] (eq 33) and is compared with

* Z2(0) of eq (34) from :class:`~zerodyn.analysis.zero_dynamics.ZeroDynamicsModel`
  (its normal-form inverse and central differences; at rest the map is linear, so
  the differences are exact to rounding), for the real arm and the controller's
  model, both stiffness readings;
* the poles of :func:`~zerodyn.analysis.structure.linear_normal_form` (the symbolic
  normal-form tools) and the invariant zeros (``control.zeros``), also with modal
  damping in the model, where the relative degree drops to (3, 3) (six zeros).

Tolerance 1e-9 relative, as the issue asks; the observed differences are ~1e-14.
Under load (t > 0, F ≠ 0) eq (34) uses the controller's approximate output chain
r̈2 = J_F F + J_P x (eq 11), which is not the Lie-derivative chain of one vector
field, so no control-affine system reproduces it; the comparison is made at rest.
"""

import numpy as np
import pytest

from zerodyn.analysis.structure import linear_normal_form, linear_zero_dynamics_poles
from zerodyn.analysis.zero_dynamics import ZeroDynamicsModel
from zerodyn.control.flexible import FlexibleHybridController
from zerodyn.model import ArmModel
from zerodyn.params import Params
from zerodyn.symbolic.systems import ControlAffineSystem
from zerodyn.trajectories import paper_force_trajectory, paper_position_trajectory

control = pytest.importorskip("control")
RTOL = 1e-9


def arm_at_rest(arm, damping=None):
    """δẍ = M0⁻¹(D δτ − K δx − C δẋ), y = J0 δx at x0, as a control.ss."""
    M0, _, _, J0, _, _ = arm.hybrid_terms(arm.x0)
    Minv = np.linalg.inv(M0)
    C = np.zeros((6, 6)) if damping is None else damping
    A = np.block([[np.zeros((6, 6)), np.eye(6)], [-Minv @ arm.K, -Minv @ C]])
    B = np.vstack([np.zeros((6, 2)), Minv @ arm.D])
    return control.ss(A, B, np.hstack([J0, np.zeros((2, 6))]), np.zeros((2, 2)))


def sort(p):
    p = np.asarray(p, complex)
    return p[np.lexsort((p.real, p.imag))]


@pytest.mark.parametrize("stiffness", ["decoupled", "cantilever"])
def test_arm_zero_dynamics_at_rest_equals_eq34_and_the_normal_form_tools(stiffness):
    arm = ArmModel(Params(stiffness_model=stiffness))
    sys = ControlAffineSystem.from_statespace(arm_at_rest(arm), name=f"arm_{stiffness}")
    x = sys.states
    rd = sys.relative_degree(np.zeros(12))
    assert rd.is_defined and rd.orders == (4, 4)
    zd = sys.zero_dynamics(eta=[x[4], x[5], x[10], x[11]], symbolic=False)
    Z2 = zd.at().Z2
    ctl = FlexibleHybridController(arm, paper_position_trajectory(), paper_force_trajectory())
    for model in ("plant", "controller"):
        ref = ZeroDynamicsModel(ctl, model=model).linearize(0.0, np.zeros(4),
                                                            blocks=("Z2",))[1]
        assert np.max(np.abs(Z2 - ref)) <= RTOL * np.max(np.abs(ref)), model
    orders, poles = linear_normal_form(arm)
    assert orders == rd.orders
    scale = np.max(np.abs(poles))
    assert np.max(np.abs(sort(zd.poles()) - sort(poles))) <= RTOL * scale
    assert np.max(np.abs(sort(zd.poles()) - linear_zero_dynamics_poles(arm))) <= RTOL * scale


def test_arm_with_model_damping_has_relative_degree_three():
    arm = ArmModel(Params())
    C = arm.modal_damping_matrix(0.02)
    sys = ControlAffineSystem.from_statespace(arm_at_rest(arm, C), name="arm_damped")
    x = sys.states
    assert sys.relative_degree(np.zeros(12)).orders == (3, 3)
    zd = sys.zero_dynamics(eta=[x[4], x[5], x[10], x[11], x[8], x[9]], symbolic=False)
    orders, poles = linear_normal_form(arm, damping=C)
    assert orders == (3, 3) and zd.dimension == 6
    scale = np.max(np.abs(poles))
    assert np.max(np.abs(sort(zd.poles()) - sort(poles))) <= RTOL * scale
    # the right-half-plane pair of the damped model (structure.py: +3.6 ± 156.5i)
    assert np.max(zd.poles().real) > 3.0
