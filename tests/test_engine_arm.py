"""The paper's arm through the general engine equals the arm-specific analysis.

At rest the arm enters through its public functions only: the controller's model at
zero deflection (approximations 5–6, ``ArmModel.hybrid_terms``), the stiffness K and
the input map D, linearised at rest with the tip as output, δr2 = J0 δx — the model of
:func:`zerodyn.analysis.structure.linear_zero_dynamics_poles`. The engine gets it as a
``control.ss`` with η = [φ1 φ2 φ̇1 φ̇2] (eq 33) and is compared with

* Z2(0) of eq (34) from :class:`~zerodyn.analysis.zero_dynamics.ZeroDynamicsModel`
  (its normal-form inverse and central differences; at rest the map is linear, so
  the differences are exact to rounding), for the real arm and the controller's
  model, both stiffness readings;
* the poles of :func:`~zerodyn.analysis.structure.linear_normal_form` (the symbolic
  normal-form tools) and the invariant zeros (``control.zeros``), also with modal
  damping in the model, where the relative degree drops to (3, 3) (six zeros).

Along the task (under load) the controller's output chain is approximate: r̈2 is the
model's g = J_F F + J_P x (eq 11), r⃛2 = J̃_P ẋ + J_F Ḟ (eq 12) and r2⁽⁴⁾ = a + b τ
with ẍ from the controller's model (eqs 13–17), the force held at its desired value
(eq 25). No Lie-derivative chain reproduces it; a user-given
:class:`~zerodyn.symbolic.chain.OutputChain` does:
``ZeroDynamicsModel.output_chain()`` (used by the docs page's script,
docs/engine/arm_chain.py) is built from the very functions eq (34) evaluates
(``output_jet``, ``top``, ``plant``), with exogenous signals w = (F, Ḟ, F̈). The
general engine (Newton on Φ(x, w), twice-extrapolated differences) and eq (34)
(exact derivative of the normal-form inverse, single differences of the equation of
motion) are two independent evaluations of it. Compared on the paper's task
(t = 0 … 3 s):

* the nonlinear zero dynamics ż and the reconstructed state agree to rounding (1e-12);
* Z2, Z3 and the frozen-time poles agree with ``ZeroDynamicsModel.linearize`` to 1e-9
  relative at every grid time (observed ~1e-11 for Z2 and the poles, ~2e-10 for Z3);
* Z1, Z3 and Z4 agree to 1e-9 with twice-extrapolated differences of
  ``ZeroDynamicsModel.zdot`` (the arm's own map), and so does
  ``ZeroDynamicsModel.linearize`` (exact derivative of the normal-form inverse, single
  differences of the equation of motion only: observed ≤ 6e-10 for Z1), so the engine
  and eq (34) agree to 1e-9 in every block;
* Zw over (F, Ḟ) equals eq (34)'s force sensitivity ``ZeroDynamicsModel.force_sensitivity``
  and the extrapolated differences to 1e-9.

Tolerance 1e-9 relative, as the issue asks.
"""

import numpy as np
from sets import set_distance
import pytest

from zerodyn.analysis.along import _assign, zero_dynamics_along
from zerodyn.analysis.structure import linear_normal_form, linear_zero_dynamics_poles
from zerodyn.analysis.zero_dynamics import ZeroDynamicsModel
from zerodyn.control.flexible import FlexibleHybridController
from zerodyn.model import ArmModel
from zerodyn.params import Params
from zerodyn.symbolic.chain import _richardson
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
    assert set_distance(zd.poles(), poles) <= RTOL * scale
    assert set_distance(zd.poles(), linear_zero_dynamics_poles(arm)) <= RTOL * scale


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
    assert set_distance(zd.poles(), poles) <= RTOL * scale
    # the right-half-plane pair of the damped model (structure.py: +3.6 ± 156.5i)
    assert np.max(zd.poles().real) > 3.0


# ------------------------------------------------------------------ along the task

def arm_output_chain(controller, *, model="plant"):
    """The controller's chain, defined once in the library."""
    return ZeroDynamicsModel(controller, model=model).output_chain()


def per_output(ref):
    return ref.per_output()


def by_level(Z1):
    """Engine Z1 columns (per output) in the arm's order (per derivative level)."""
    return Z1[:, [4 * i + lv for lv in range(4) for i in range(2)]]


def rel(a, b, scale=None):
    return float(np.max(np.abs(a - b)) / (np.max(np.abs(b)) if scale is None else scale))


@pytest.mark.parametrize("model, stiffness", [("plant", "decoupled"),
                                              ("controller", "decoupled"),
                                              ("plant", "cantilever")])
def test_arm_along_the_task_through_a_user_given_chain_equals_eq34(model, stiffness):
    controller = FlexibleHybridController(ArmModel(Params(stiffness_model=stiffness)),
                                          paper_position_trajectory(),
                                          paper_force_trajectory())
    zm = ZeroDynamicsModel(controller, model=model)
    times = np.linspace(0.0, 3.0, 31)
    arm = zm.along_task(times)
    assert arm.z_reference == "integrated"

    def w(t):
        ref = zm.reference(t)
        return np.concatenate([ref.F, ref.Fdot, ref.Fddot])

    chain = arm_output_chain(controller, model=model)
    res = zero_dynamics_along(chain, lambda t: per_output(zm.reference(t)), times,
                              eta_reference=arm.z, exogenous=w)
    assert rel(res.states, arm.states) <= 1e-12
    assert rel(res.inputs, arm.torques) <= 1e-10
    worst = dict.fromkeys(("Z2", "poles", "Z1", "Z3", "Z4", "arm Z1", "arm Z3",
                           "Z1 vs eq34", "Z4 vs eq34", "Zw", "Zw vs eq34"), 0.0)

    def note(key, value):
        worst[key] = max(worst[key], value)
        return value

    for i in range(times.size):
        assert note("Z2", rel(res.Z2[i], arm.Z2[i])) <= RTOL, times[i]
        p_arm = np.linalg.eigvals(arm.Z2[i])
        err = np.max(np.abs(_assign(p_arm, res.poles[i]) - p_arm) / np.abs(p_arm))
        assert note("poles", err) <= RTOL, times[i]
    # Z1, Z3, Z4 at t = 0, 1, 2, 3 s against extrapolated differences of eq (34)'s map
    E, Ei = zm._E, zm._Einv
    for t in (0.0, 1.0, 2.0, 3.0):
        i = int(np.argmin(np.abs(times - t)))
        ref, z, X = zm.reference(t), arm.z[i], arm.states[i]

        def zdot(xi=ref.xi, zz=z, u=ref.u):
            return zm.zdot(t, xi, zz, u, ref.F, ref.Fdot, guess=X)[0]

        f0 = zdot()
        R1 = _richardson(lambda xi: zdot(xi=xi), ref.xi, np.ones(8))
        # ż is affine in u (τ* is, ẍ is affine in τ): a wide central difference is exact
        H = 1e3
        R3 = np.column_stack([(zdot(u=ref.u + H * e) - zdot(u=ref.u - H * e)) / (2 * H)
                              for e in np.eye(2)])
        Z1 = by_level(res.Z1[i])
        Z3 = np.column_stack([res.Z3[i] @ Ei[:, 0], res.Zw[i][:, 4:6] @ E[1]])
        Z4 = res.Z4[i] - res.Zw[i][:, 4:6] @ ref.Fddot
        R4 = f0 - R1 @ ref.xi - arm.Z2[i] @ z - R3 @ ref.u
        assert note("Z1", rel(Z1, R1)) <= RTOL, t
        assert note("Z3", rel(Z3, R3)) <= RTOL, t
        scale = max(np.abs(R1 @ ref.xi).max(), np.abs(R3 @ ref.u).max(), np.abs(f0).max())
        assert note("Z4", np.max(np.abs(Z4 - R4)) / max(scale, 1e-300)) <= RTOL or (
            scale == 0 and np.all(Z4 == R4)), t                       # all zero at rest
        # eq (34)'s own blocks against the same extrapolated reference
        assert note("arm Z1", rel(arm.Z1[i], R1)) <= RTOL
        assert note("arm Z3", rel(arm.Z3[i], R3)) <= RTOL
        # directly against eq (34)
        assert rel(Z3, arm.Z3[i]) <= RTOL, t
        assert note("Z1 vs eq34", rel(Z1, arm.Z1[i])) <= RTOL
        scale = max(scale, np.abs(arm.Z1[i] @ ref.xi).max())
        assert note("Z4 vs eq34", np.max(np.abs(Z4 - arm.Z4[i])) / max(scale, 1e-300)) <= RTOL
        # Zw over (F, Ḟ) is eq (34)'s force sensitivity ZF
        RF = _richardson(lambda b: zm.zdot(t, ref.xi, z, ref.u, b[:2], b[2:], guess=X)[0],
                         np.concatenate([ref.F, ref.Fdot]), np.array([10, 10, 100, 100.0]))
        assert note("Zw", rel(res.Zw[i][:, :4], RF)) <= RTOL, t
        ZF = zm.force_sensitivity(t, z, guess=X[:6])
        assert note("Zw vs eq34", rel(res.Zw[i][:, :4], ZF)) <= RTOL, t
    print(f"\n{model}, {stiffness}: max over t of |Δ|/max| | — Z2 {worst['Z2']:.1e}, poles "
          f"{worst['poles']:.1e}, states {rel(res.states, arm.states):.1e}; at t = 0, 1, 2, 3 s "
          f"vs extrapolated differences of ż: Z1 {worst['Z1']:.1e}, Z3 {worst['Z3']:.1e}, "
          f"Z4 {worst['Z4']:.1e}; eq (34)'s own Z1 {worst['arm Z1']:.1e}, "
          f"Z3 {worst['arm Z3']:.1e}; engine vs eq (34): Z1 {worst['Z1 vs eq34']:.1e}, "
          f"Z4 {worst['Z4 vs eq34']:.1e}; Zw(F, Ḟ) {worst['Zw']:.1e} vs extrapolated, "
          f"{worst['Zw vs eq34']:.1e} vs ZF")


@pytest.mark.parametrize("model", ["plant", "controller"])
def test_eq34_blocks_equal_the_engine_point_by_point(model):
    # ZeroDynamicsModel.linearize and the engine's ChainZeroDynamics.at evaluate the
    # same output chain (output_chain()) by independent means; from_engine maps the
    # engine's (v, w) inputs and per-output ξ to eq (34)'s u and per-level ξ
    controller = FlexibleHybridController(ArmModel(Params()), paper_position_trajectory(),
                                          paper_force_trajectory())
    zm = ZeroDynamicsModel(controller, model=model)
    zd = zm.output_chain().zero_dynamics()
    assert zd.orders == (4, 4) and zd.dimension == 4 and zd.nexogenous == 6
    for t, z in ((0.7, [3e-3, -1e-3, 0.05, 0.02]), (2.4, [-2e-3, 1e-3, -0.1, 0.03])):
        ref = zm.reference(t)
        lin = zm.linearize(t, np.array(z))
        pt = zd.at(z, reference=ref.per_output(), exogenous=ref.exogenous, guess=lin.state)
        Z1, Z3, Z4 = zm.from_engine(pt, ref)
        assert rel(pt.state, lin.state) <= 1e-12
        assert rel(pt.input, lin.torque) <= 1e-10
        assert rel(pt.Z2, lin.Z2) <= RTOL and rel(Z1, lin.Z1) <= RTOL
        assert rel(Z3, lin.Z3) <= RTOL
        # Z4 is the small remainder of large terms: scaled by them
        scale = max(np.abs(lin.Z1 @ ref.xi).max(), np.abs(lin.Z2 @ z).max())
        assert rel(Z4, lin.Z4, scale) <= RTOL


def test_three_link_arm_along_the_task_through_its_chain_equals_eq34():
    # the shipped three-link task (tip and the held wrist angle, relative degrees
    # (4, 4, 2), nz = 8): the engine along the task, then point by point, against
    # eq (34). The engine's steps follow the chain's scales (1 mm at the tip, 1e-4 in
    # the deflection of z, see ZeroDynamicsModel.output_chain), not the size of the
    # values: steps of 1e-2·|r2| (1.2 cm) take the arm off the manifold its Newton
    # search finds. Same tolerance, 1e-9 relative (observed ~1e-10 for Z2).
    from zerodyn.params import load_params
    from zerodyn.task import Task

    zm = ZeroDynamicsModel(Task.from_params(load_params("three-link")).controller())
    times = np.linspace(0.0, 3.0, 7)
    arm = zm.along_task(times)
    assert arm.z_reference == "integrated" and zm.nz == 8
    chain = zm.output_chain()
    res = zero_dynamics_along(chain, lambda t: zm.reference(t).per_output(), times,
                              eta_reference=arm.z, exogenous=lambda t: zm.reference(t).exogenous)
    assert rel(res.states, arm.states) <= 1e-12
    assert rel(res.inputs, arm.torques) <= 1e-10
    for i in range(times.size):
        assert rel(res.Z2[i], arm.Z2[i]) <= RTOL, times[i]
        # poles to 1e-9 of the spectral radius: an error of 1e-9·max|Z2| in Z2 moves
        # every eigenvalue by about that much, and the slow pair (23 rad/s) is 13×
        # below the fastest (315 rad/s); observed 3e-8 rad/s on it, 1e-10 of 315
        p_arm = np.linalg.eigvals(arm.Z2[i])
        assert np.max(np.abs(_assign(p_arm, res.poles[i]) - p_arm)) <= RTOL * np.max(
            np.abs(p_arm)), times[i]
    zd = chain.zero_dynamics()
    assert zd.orders == (4, 4, 2) and zd.dimension == 8
    rng = np.random.default_rng(2)
    for i in (2, 5):                          # t = 1.0, 2.5 s, near z*(t)
        t = float(times[i])
        z = arm.z[i] + np.concatenate([1e-6 * rng.normal(size=4), 1e-4 * rng.normal(size=4)])
        ref = zm.reference(t)
        lin = zm.linearize(t, z)
        pt = zd.at(z, reference=ref.per_output(), exogenous=ref.exogenous, guess=lin.state)
        Z1, Z3, Z4 = zm.from_engine(pt, ref)
        assert rel(pt.state, lin.state) <= 1e-12
        assert rel(pt.Z2, lin.Z2) <= RTOL and rel(Z3, lin.Z3) <= RTOL, t
        # Z1 and Z4 against twice-extrapolated differences of the arm's own map ż
        # (steps 1e-4 m / rad at the value level, converged: smaller steps change them
        # by < 3e-9): the engine to 1e-9 (observed ≤ 1e-10). eq (34)'s central
        # differences of the equation of motion have a truncation error that this
        # three-link task exposes (observed 1.3e-10 at t = 1 s but 6e-7 of Z1 at
        # t = 2.5 s), so eq (34) is held to 1e-6 here; its Z2 and Z3 agree to 1e-9.
        order = [4 * i + lv for lv in range(4) for i in range(2)] + [8, 9]

        def zdot(xi):
            return zm.zdot(t, xi, z, ref.u, ref.F, ref.Fdot, guess=lin.state)[0]

        R1 = _richardson(zdot, ref.xi, zm._chain_xi_scales()[order])
        R4 = zdot(ref.xi) - R1 @ ref.xi - lin.Z2 @ z - lin.Z3 @ ref.u
        scale = max(np.abs(R1 @ ref.xi).max(), np.abs(lin.Z2 @ z).max())
        assert rel(Z1, R1) <= RTOL and rel(Z4, R4, scale) <= RTOL, t
        assert rel(lin.Z1, R1) <= 1e-6 and rel(lin.Z4, R4, scale) <= 1e-6, t
        print(f"\nthree links, t = {t}: Z1 engine vs extrapolated {rel(Z1, R1):.1e}, "
              f"eq (34) vs extrapolated {rel(lin.Z1, R1):.1e}, Z2 {rel(pt.Z2, lin.Z2):.1e}, "
              f"Z3 {rel(Z3, lin.Z3):.1e}, Z4 engine vs extrapolated "
              f"{rel(Z4, R4, scale):.1e}")
