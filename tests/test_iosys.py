"""python-control views of plant, controller and closed loop (:mod:`zerodyn.iosys`).

Tolerances
----------
Integrated trajectories are compared as scipy's ``test_ivp.py`` does: the error
divided by ``atol + rtol |ref|`` must stay below 5. The reference is ``solve_ivp`` on
``plant.rhs`` with the same method and tolerances, so what is measured is the
wrapper (input interpolation, the forwarding of method and tolerances): with
python-control's default tolerances the ratio is ~1e6, with RK45 in place of
DOP853 ~1e2, and with the settings forwarded it is below 0.1. (Against a reference
solved 1000 times tighter the ratio reaches ~50 at states crossing zero: the global
error of DOP853 itself, the same for a direct ``solve_ivp`` call.)

Jacobians are compared with central differences of step h = 1e-6 (truncation
~h² f‴ ≈ 1e-12 relative); python-control's one-sided differences of step 1e-6 carry
an error of about h f″/f′ ≈ 1e-6, so 1e-5 relative (per row, scaled by the row's
largest entry) is a tenfold margin.
"""

import math

import control
import numpy as np
import pytest
from scipy.integrate import solve_ivp
from scipy.linalg import eig

from zerodyn import iosys
from zerodyn.control.flexible import FlexibleHybridController
from zerodyn.control.force_rate import ForceRateEstimator
from zerodyn.model import ArmModel, state_names
from zerodyn.plant import MEASUREMENT_NAMES, ArmPlant
from zerodyn.constraints import Constraint
from zerodyn.trajectories import paper_force_trajectory, paper_position_trajectory

RTOL, ATOL = 1e-8, 1e-10


@pytest.fixture(scope="module")
def arm():
    return ArmModel()


@pytest.fixture(scope="module")
def plant(arm):
    return ArmPlant(arm)


@pytest.fixture(scope="module")
def free_plant(arm):
    # the surface 0.1 m below the tip: small motions never touch it
    return ArmPlant(arm, Constraint.plane_y(arm.params.surface_y - 0.1))


@pytest.fixture(scope="module")
def controller(arm):
    return FlexibleHybridController(arm, paper_position_trajectory(),
                                    paper_force_trajectory())


def _controller(arm, method):
    return FlexibleHybridController(
        arm, paper_position_trajectory(), paper_force_trajectory(),
        force_rate=ForceRateEstimator(method, arm.params.sampling_period))


def _pressed_state(plant):
    """Links deflected, tip 1 mm inside the environment, at rest: f_n = k · 1 mm.

    The deflection matters: at zero deflection J M⁻¹ D vanishes, the tip acceleration
    does not depend on τ and neither does Ḟ.
    """
    arm = plant.arm
    X = plant.initial_state()
    X[2:6] = [1e-3, 2e-3, -1e-3, 3e-3]
    target = np.array([1.2, arm.params.surface_y - 1e-3])
    aim = target.copy()
    for _ in range(4):
        X[:2] = arm.inverse_kinematics(aim)
        aim += target - arm.tip_position(X[:6])
    return X


def _central_jacobian(f, z0, h=1e-6):
    cols = []
    for j in range(len(z0)):
        dz = np.zeros(len(z0))
        dz[j] = h
        cols.append((f(z0 + dz) - f(z0 - dz)) / (2 * h))
    return np.column_stack(cols)


def _assert_rows_close(A, ref, rel):
    scale = np.maximum(np.abs(ref).max(axis=1, keepdims=True), 1e-300)
    worst = np.max(np.abs(A - ref) / scale)
    assert worst < rel, worst


# ------------------------------------------------------------------ signals
def test_signal_names_follow_the_model_and_the_measurement_layout(plant):
    sys = iosys.plant_iosys(plant)
    names = state_names(2)
    assert sys.state_labels == [*names, *(f"{n}_dot" for n in names)]
    assert sys.input_labels == ["tau1", "tau2"]
    assert len(sys.output_labels) == len(MEASUREMENT_NAMES) == 20
    assert sys.output_labels[:2] == ["theta1", "theta2"]
    assert sys.output_labels[6] == "theta1_dot"
    assert sys.output_labels[12:] == list(MEASUREMENT_NAMES[12:])
    assert all(s.isidentifier() for s in sys.output_labels)
    assert sys.isctime(strict=True)
    tip = iosys.plant_iosys(plant, outputs="tip")
    assert tip.output_labels == ["r2_x", "r2_y", "F_x", "F_y"]


def test_unknown_output_choice_is_refused(plant):
    with pytest.raises(ValueError, match="outputs = 'full' is not one of measurement, tip"):
        iosys.plant_iosys(plant, outputs="full")


# ------------------------------------------------------------ plant response
@pytest.mark.parametrize("case", ["free", "pressed"])
def test_response_matches_solve_ivp_of_the_plant(arm, plant, free_plant, case):
    if case == "free":
        # τ = 0 from a small elastic deflection, out of contact
        pl, tau = free_plant, np.zeros(2)
        X0 = pl.initial_state()
        X0[2:6] = [2e-3, -1e-3, 1e-3, 5e-4]
        t_end = 0.2
    else:
        # a constant torque pressing the tip into the surface from rest on it
        pl = plant
        X0 = pl.initial_state()
        tau = arm.jacobian(X0[:6])[:, :2].T @ np.array([0.0, -10.0])
        t_end = 0.05
    T = np.linspace(0.0, t_end, 41)
    resp = control.input_output_response(
        iosys.plant_iosys(pl), T, np.tile(tau[:, None], (1, T.size)), X0,
        solve_ivp_method="DOP853", solve_ivp_kwargs=dict(rtol=RTOL, atol=ATOL))
    ref = solve_ivp(pl.rhs, (0.0, t_end), X0, method="DOP853", t_eval=T,
                    rtol=RTOL, atol=ATOL, args=(tau,))
    assert ref.success
    err = np.abs(resp.states - ref.y) / (ATOL + RTOL * np.abs(ref.y))
    assert err.max() < 5, err.max()
    # the motion is not trivial
    assert np.ptp(ref.y[2]) > 1e-4 if case == "free" else np.abs(resp.outputs[17]).max() > 1.0
    # the outputs are the plant's measurement of the returned states
    for k in (0, 20, 40):
        assert np.allclose(resp.outputs[:, k], pl.measure(T[k], resp.states[:, k], tau),
                           rtol=1e-13, atol=1e-13)


# ------------------------------------------------------------- linearisation
def test_linearisation_at_rest_has_the_free_elastic_modes(arm, free_plant):
    X0 = free_plant.initial_state()
    lin = control.linearize(iosys.plant_iosys(free_plant), X0, np.zeros(2))
    A, B = lin.A, lin.B
    assert np.array_equal(A[:6], np.hstack([np.zeros((6, 6)), np.eye(6)]))

    # independent cross-check: central differences of plant.rhs
    A_fd = _central_jacobian(lambda X: free_plant.rhs(0.0, X, np.zeros(2)), X0)
    B_fd = _central_jacobian(lambda u: free_plant.rhs(0.0, X0, u), np.zeros(2))
    _assert_rows_close(A[6:], A_fd[6:], 1e-5)
    _assert_rows_close(B[6:], B_fd[6:], 1e-5)

    # joints free (τ = 0), no damping: K v = ω² M v gives two rigid-body modes and
    # four elastic ones, which must appear as ±iω among the eigenvalues of A
    w2 = np.sort(eig(arm.K, arm.mass_matrix(X0[:6]), right=False).real)
    assert np.all(np.abs(w2[:2]) < 1e-6 * w2[-1])
    omega = np.sqrt(w2[2:])
    assert np.all(omega > 1.0)
    lam = np.linalg.eigvals(A)
    for w in omega:
        for sign in (1, -1):
            dist = np.min(np.abs(lam - sign * 1j * w))
            assert dist < 1e-5 * w, (w, dist)
    # the elastic eigenvalues are (numerically) undamped
    elastic = lam[np.abs(lam) > 0.5 * omega.min()]
    assert elastic.size == 8
    assert np.max(np.abs(elastic.real)) < 1e-6 * omega.max()


def test_feedthrough_is_confined_to_the_force_rate(plant):
    X = _pressed_state(plant)
    assert plant.contact_force(X)[1] < -10.0
    lin = control.linearize(iosys.plant_iosys(plant), X, np.zeros(2), copy_names=True)
    fdot = [lin.output_labels.index("Fdot_x"), lin.output_labels.index("Fdot_y")]
    others = [i for i in range(20) if i not in fdot]
    assert np.all(lin.D[others] == 0.0)
    assert np.abs(lin.D[fdot]).max() > 1.0
    tip = control.linearize(iosys.plant_iosys(plant, outputs="tip"), X, np.zeros(2))
    assert np.all(tip.D == 0.0)


# ----------------------------------------------------------------- controller
def test_loop_solving_controller_returns_a_consistent_torque(plant, controller):
    X = _pressed_state(plant)
    X[8] = 1e-3                          # moving: nonzero Ḟ
    ctrl = iosys.controller_iosys(controller, plant=plant)
    assert ctrl.input_labels == list(iosys.MEASUREMENT_SIGNALS[:18])
    t = 0.3
    y0 = plant.measure(t, X, np.zeros(2))
    tau = ctrl.output(t, [], y0[:18])
    y = plant.measure(t, X, tau)           # the true Ḟ under that very torque
    assert np.abs(y[18:] - y0[18:]).max() > 1.0
    again = controller.torque(t, y, y[18:])
    assert np.allclose(again, tau, rtol=1e-10, atol=1e-10 * np.abs(tau).max())
    # Ḟ taken at τ = 0 instead would give a visibly different torque
    assert np.abs(controller.torque(t, y0, y0[18:]) - tau).max() > 1.0


def test_python_control_does_not_solve_the_force_rate_loop(plant, controller):
    # the plain continuous law reads Ḟ from the plant: an algebraic loop in contact
    naive = control.interconnect(
        [iosys.plant_iosys(plant), iosys.controller_iosys(controller)], inplist=[],
        outlist=["arm.r2_x"])
    X = _pressed_state(plant)
    with pytest.raises(RuntimeError, match="algebraic loop detected"):
        naive.dynamics(0.0, X, [])


def test_sampled_controller_is_the_step_function(plant, controller, arm):
    T = arm.params.sampling_period
    for method in ("ideal", "difference"):
        ctrl = _controller(arm, method)
        sys = iosys.controller_iosys(ctrl, dt=T)
        assert sys.dt == T and sys.nstates == ctrl.nstates
        y = plant.measure(0.1, _pressed_state(plant), np.zeros(2))
        xc = ctrl.initial_state(y) + 0.5
        tau, xc_next = ctrl.step(0.1, xc, y)
        assert np.array_equal(sys.output(0.1, xc, y), tau)
        assert np.array_equal(np.atleast_1d(sys.dynamics(0.1, xc, y)), xc_next)
    with pytest.raises(ValueError, match="incompatible timebases"):
        control.interconnect([iosys.plant_iosys(plant),
                              iosys.controller_iosys(controller, dt=T)],
                             inplist=[], outlist=["arm.r2_x"])


@pytest.mark.parametrize("kwargs, match", [
    (dict(dt=1e-3), "must be the controller's sampling period"),
    (dict(dt=2e-3, plant="plant"), "continuous-time controller only"),
])
def test_bad_controller_options_are_refused(plant, controller, kwargs, match):
    if kwargs.get("plant") == "plant":
        kwargs = dict(kwargs, plant=plant)
    with pytest.raises(ValueError, match=match):
        iosys.controller_iosys(controller, **kwargs)


def test_difference_estimator_has_no_continuous_form(arm, plant):
    with pytest.raises(ValueError, match="no continuous-time counterpart"):
        iosys.closed_loop_iosys(plant, _controller(arm, "difference"))
    with pytest.raises(ValueError, match="does not read the plant"):
        iosys.controller_iosys(_controller(arm, "filtered"), plant=plant)


# ---------------------------------------------------------------- closed loop
@pytest.mark.parametrize("method", ["ideal", "filtered"])
def test_closed_loop_tracks_the_paper_trajectory(arm, plant, method):
    ctrl = _controller(arm, method)
    cl = iosys.closed_loop_iosys(plant, ctrl)
    assert cl.ninputs == 0
    assert cl.output_labels == ["r2_x", "r2_y", "F_x", "F_y"]
    assert cl.nstates == 12 + ctrl.nstates
    X0 = iosys.closed_loop_initial_state(plant, ctrl)
    T = np.linspace(0.0, 0.05, 26)
    resp = control.input_output_response(cl, T, 0.0, X0, solve_ivp_method="RK45",
                                         solve_ivp_kwargs=dict(rtol=RTOL, atol=ATOL))
    assert resp.success
    y_Pd = ctrl.position.evaluate(T, 0)[0]
    f_Fd = ctrl.force.evaluate(T, 0)[0]
    r_x, r_y, F_y = resp.outputs[0], resp.outputs[1], resp.outputs[3]
    # desired tip: s = x = y_Pd(t) on the surface (the penetration f/k is < 1e-7 m)
    assert np.max(np.abs(r_x - y_Pd)) < 1e-4
    assert np.max(np.abs(r_y - arm.params.surface_y)) < 1e-4
    # the force follows f_Fd (F on the environment points down, into it)
    assert f_Fd[-1] > 1e-3
    assert math.isclose(-F_y[-1], f_Fd[-1], rel_tol=0.1)
