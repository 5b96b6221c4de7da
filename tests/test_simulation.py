"""The compiled closed loop against the Python loop and scipy's DOP853.

The compiled loop (:mod:`zerodyn.symbolic.loop`) runs the controllers' generated
samples (the same functions their Python ``step`` calls), the generated measurement
and its own DOP853 with solve_ivp's step-size control. Checked: the tableau against
scipy's, one integration sample against ``solve_ivp`` (same steps, same
right-hand-side count), the integrator's order by step halving, the controller at
measured states, whole runs sample by sample against the Python loop (the Python
measurement of :class:`~zerodyn.plant.ArmPlant` and ``solve_ivp``) and the 4 s task
errors against ``solve_ivp`` DOP853 at rtol 1e-10. Every registered controller on
both loops, and the Python step replaying the compiled runs bit for bit:
``tests/test_generated_controllers.py``.
"""

import math

import numpy as np
import pytest
from scipy.integrate import solve_ivp
from scipy.integrate._ivp import dop853_coefficients as scipy_dop853

from zerodyn.params import load_params
from zerodyn.simulation import (CHUNK, CompiledLoop, compiled_loop_unavailable,
                                simulate_sampled)
from zerodyn.symbolic import dop853
from zerodyn.control.flexible import FlexibleHybridController
from zerodyn.task import Task, _arm_guard, simulate_task
from zerodyn.constraints import inv_T_derivatives
from zerodyn.trajectories import CallableTrajectory

CONFIGS = [None, "three-link"]


@pytest.fixture(scope="module", params=CONFIGS, ids=["paper", "three-link"])
def task(request):
    return Task.from_params(load_params(request.param))


def _loop(task, **kw):
    plant, ctl = task.plant(), task.controller("flexible", **kw)
    return plant, ctl, CompiledLoop(plant, ctl, period=task.params.sampling_period)


def test_tableau_is_scipys_to_the_last_bit():
    assert np.array_equal(np.array(dop853.A), scipy_dop853.A[:12, :12])
    assert np.array_equal(np.array(dop853.B), scipy_dop853.B)
    assert np.array_equal(np.array(dop853.C), scipy_dop853.C[:12])
    assert np.array_equal(np.array(dop853.E3), scipy_dop853.E3)
    assert np.array_equal(np.array(dop853.E5), scipy_dop853.E5)


@pytest.fixture(scope="module")
def python_runs(task):
    """The 4 s task on the Python loop (solve_ivp DOP853) and the compiled loop."""
    return (simulate_task(task, method="DOP853"), simulate_task(task, method="compiled"))


def _mid_state(run, k):
    return run.states[k], run.torques[k]


def test_one_sample_takes_solve_ivps_steps(task, python_runs):
    """Adaptive DOP853 over one sample in contact: the same number of right-hand-side
    calls as solve_ivp (so the same accepted and rejected steps) and the same end
    state to rounding."""
    ref, _ = python_runs
    plant, _, loop = _loop(task)
    T = task.params.sampling_period
    for k in (1, 400, 1000, 1700):
        X, tau = _mid_state(ref, k)
        t0 = k * T
        calls = [0]

        def fun(t, x):
            calls[0] += 1
            return plant.rhs(t, x, tau)

        sol = solve_ivp(fun, (t0, t0 + T), X, method="DOP853", rtol=1e-8, atol=1e-10)
        got, n_rhs = loop.integrate(X, tau, t0, t0 + T)
        assert n_rhs == calls[0]
        assert np.allclose(got, sol.y[:, -1], rtol=1e-12, atol=1e-14)


#: Fixed steps per 40 ms in the asymptotic range of each arm (h = 4 … 2 ms for the
#: paper's arm, 2.5 … 1.25 ms for the stiffer three-link arm).
STEPS = {2: (10, 14, 20), 3: (16, 20, 25, 32)}


def test_fixed_step_dop853_converges_with_order_8(task, python_runs):
    """Fixed-step DOP853 over 40 ms in contact: the error against adaptive DOP853 at
    rtol 1e-14 falls as h^8 (log-log slope between 7.5 and 9)."""
    ref, _ = python_runs
    plant, ctl = task.plant(), task.controller("flexible")
    T = task.params.sampling_period
    fine = CompiledLoop(plant, ctl, period=T, rtol=1e-14, atol=1e-16)
    X, tau = _mid_state(ref, 1000)
    t0, t1 = 1000 * T, 1000 * T + 0.04
    exact, _ = fine.integrate(X, tau, t0, t1)
    steps = STEPS[task.arm.n_links]
    errors = [np.max(np.abs(fine.integrate(X, tau, t0, t1, fixed_steps=m)[0] - exact))
              for m in steps]
    slope = np.polyfit(np.log([(t1 - t0) / m for m in steps]), np.log(errors), 1)[0]
    assert 7.5 < slope < 9.0, (errors, slope)


def test_controller_in_c_equals_the_python_controller(task, python_runs):
    ref, _ = python_runs
    plant, ctl, loop = _loop(task)
    for k in (0, 1, 300, 1000, 1999):
        y, t = ref.measurements[k], ref.time[k]
        xc = ctl.initial_state(y)
        want, _ = ctl.step(t, xc, y)
        got, _, _ = loop.controller_step(t, xc, y)
        assert np.allclose(got, want, rtol=1e-10, atol=1e-12 * np.max(np.abs(want)))


@pytest.mark.parametrize("force_rate", ["difference", "filtered"])
def test_force_rate_estimators_in_c(force_rate):
    task = Task.from_params(load_params(None))
    plant, ctl, loop = _loop(task, force_rate=force_rate)
    ref = simulate_task(task, force_rate=force_rate, method="DOP853", t_end=0.4)
    for k in (1, 50, 199):
        y, t, y_prev = ref.measurements[k], ref.time[k], ref.measurements[k - 1]
        xc = np.array(y_prev[plant.layout.force])       # the state after sample k - 1
        if force_rate == "filtered":
            xc = ctl.force_rate.initial_state(y_prev[plant.layout.force])
        want, want_next = ctl.step(t, xc, y)
        got, got_next, _ = loop.controller_step(t, xc, y)
        assert np.allclose(got, want, rtol=1e-10, atol=1e-12 * np.max(np.abs(want)))
        assert np.allclose(got_next, want_next, rtol=1e-14, atol=0)


@pytest.fixture(scope="module")
def reference(task):
    """The 4 s task on solve_ivp DOP853 at rtol 1e-10, atol 1e-12."""
    ref = simulate_sampled(task.plant(), task.controller("flexible"), t_end=task.params.t_end,
                           period=task.params.sampling_period, method="DOP853",
                           rtol=1e-10, atol=1e-12, guard=_arm_guard(task.arm))
    assert ref.completed
    return ref


def test_compiled_run_follows_the_python_run_sample_by_sample(task, python_runs, reference):
    """Both loops run at rtol 1e-8, atol 1e-10. Sample by sample, the compiled states
    and torques differ from the Python loop's by less than the Python loop differs
    from the rtol 1e-10 reference (each coordinate scaled by its largest value): the
    two implementations agree within what the tolerance itself delivers."""
    ref, run = python_runs
    assert run.completed and ref.completed
    assert np.array_equal(run.time, ref.time) and np.array_equal(run.time, reference.time)

    def gap(a, b):
        scale = np.abs(reference.states).max(axis=0)
        return np.max(np.abs(a - b) / np.where(scale > 0, scale, 1.0))

    assert gap(run.states, ref.states) <= gap(ref.states, reference.states)
    assert (np.max(np.abs(run.torques - ref.torques))
            <= np.max(np.abs(ref.torques - reference.inputs)))


def _significant(a, b, digits):
    return abs(a - b) <= 0.5 * 10.0 ** (1 - digits) * 10.0 ** math.floor(math.log10(abs(b)))


def test_task_errors_agree_with_dop853_at_rtol_1e_10(task, python_runs, reference):
    """The 4 s errors of the compiled loop (rtol 1e-8) agree with solve_ivp DOP853 at
    rtol 1e-10, atol 1e-12 to 4 significant digits."""
    _, run = python_runs
    L = task.plant().layout
    y = reference.measurements
    eP = task.position.evaluate(reference.time, 0)[0] - np.array(
        [task.constraint.s(r) for r in y[:, L.tip]])
    zero = np.zeros((2, 2))
    fF = np.array([(inv_T_derivatives(task.constraint.E(r), zero, zero).E_inv_T @ F)[1]
                   for r, F in zip(y[:, L.tip], y[:, L.force])])
    eF = task.force.evaluate(reference.time, 0)[0] - fF
    got = run.summary()
    assert _significant(got["max_position_error_m"], np.max(np.abs(eP)), 4)
    assert _significant(got["max_force_error_n"], np.max(np.abs(eF)), 4)


def test_paper_numbers_on_the_compiled_loop():
    """The paper arm's errors (tests/test_reproduction guards them on the default
    path); here the compiled loop explicitly."""
    run = simulate_task(load_params(None), method="compiled")
    assert run.summary()["max_position_error_m"] == pytest.approx(2.99829e-4, rel=1e-5)
    assert run.summary()["max_force_error_n"] == pytest.approx(0.257435, rel=1e-5)


def test_auto_uses_the_compiled_loop_where_it_serves():
    params = load_params(None)
    task = Task.from_params(params)
    T = params.sampling_period
    run = simulate_sampled(task.plant(), task.controller("flexible"), t_end=0.02,
                           period=T, guard=_arm_guard(task.arm))
    assert run.method == "compiled"
    # a desired motion given by a function: the Python loop runs it
    ramp = CallableTrajectory(lambda t, n: [1.2 - 0.01 * t, -0.01, 0, 0, 0][:n + 1],
                              order=4, name="ramp")
    ctl = FlexibleHybridController(task.arm, ramp, task.force)
    assert "CallableTrajectory, not a polynomial" in compiled_loop_unavailable(
        task.plant(), ctl)
    other = simulate_sampled(task.plant(), ctl, t_end=0.02, period=T)
    assert other.method == "DOP853" and other.completed
    with pytest.raises(ValueError, match="'compiled' is not available.*not a polynomial"):
        simulate_sampled(task.plant(), ctl, t_end=0.02, period=T, method="compiled")


@pytest.mark.parametrize("config", CONFIGS, ids=["paper", "three-link"])
def test_rigid_controller_in_c_equals_the_python_controller(config):
    task = Task.from_params(load_params(config))
    plant, ctl = task.plant(), task.controller("rigid")
    loop = CompiledLoop(plant, ctl, period=task.params.sampling_period)
    ref = simulate_task(task, controller="rigid", method="DOP853", t_end=0.3)
    for k in range(0, len(ref.time), 7):
        y, t = ref.measurements[k], ref.time[k]
        xi = np.array([0.01 * k])                  # any force integral
        want, want_next = ctl.step(t, xi, y)
        got, got_next, _ = loop.controller_step(t, xi, y)
        scale = max(np.max(np.abs(want)), 1e-3)
        assert np.allclose(got, want, rtol=1e-10, atol=1e-12 * scale)
        assert np.allclose(got_next, want_next, rtol=1e-12, atol=1e-15)


@pytest.mark.parametrize("config", CONFIGS, ids=["paper", "three-link"])
def test_rigid_runs_stop_where_the_python_loop_stops(config):
    """The rigid comparison controller lets both arms diverge (the paper's Figs 9-10
    for the 2-link arm): both loops stop at the same sample with the same message."""
    task = Task.from_params(load_params(config))
    a = simulate_task(task, controller="rigid", method="compiled")
    b = simulate_task(task, controller="rigid", method="DOP853")
    assert a.message == b.message and a.time.shape == b.time.shape
    assert not a.completed
    # before the run leaves the task the two agree within the tolerance
    k = a.time.size // 2
    assert np.allclose(a.states[:k], b.states[:k], rtol=1e-5, atol=1e-7)


def test_a_guard_without_bounds_runs_the_python_loop():
    task = Task.from_params(load_params(None))
    run = simulate_sampled(task.plant(), task.controller("flexible"), t_end=0.02,
                           period=task.params.sampling_period, guard=lambda t, X: None)
    assert run.method == "DOP853"


def test_controller_failure_keeps_the_samples_before_it_with_the_same_message():
    task = Task.from_params(load_params(None))
    runs = []
    for method in ("compiled", "DOP853"):
        ctl = task.controller("flexible")
        ctl.max_condition = 1.0             # every decoupling matrix counts as singular
        runs.append(simulate_sampled(task.plant(), ctl, t_end=0.2,
                                     period=task.params.sampling_period, method=method))
    a, b = runs
    assert not a.completed and a.message == b.message
    assert a.message.startswith("controller failed at t = 0 s: singular configuration")
    assert a.time.shape == b.time.shape == (1,)
    assert np.array_equal(a.inputs, b.inputs)      # the held (zero) torque


def test_divergence_stops_both_loops_at_the_same_sample_with_the_same_message():
    task = Task.from_params(load_params(None))
    T = task.params.sampling_period
    free = simulate_task(task, t_end=0.4, method="DOP853")
    size = np.abs(free.states).max(axis=1)          # grows slowly over the first 0.4 s
    limit = 0.5 * (size[100] + size[200])
    first = int(np.argmax(size > limit))
    runs = [simulate_sampled(task.plant(), task.controller("flexible"), t_end=0.4,
                             period=T, method=method, state_limit=limit)
            for method in ("compiled", "DOP853")]
    a, b = runs
    assert not a.completed and not b.completed
    assert a.message == b.message and f"left the bound |X| < {limit:g}" in a.message
    assert a.time.shape == b.time.shape == (first,)
    assert np.allclose(a.states, b.states, rtol=1e-6, atol=1e-9)


def test_progress_counts_the_samples_chunk_by_chunk():
    task = Task.from_params(load_params(None))
    seen = []
    simulate_task(task, t_end=0.4, progress=lambda d, t, m=None: seen.append((d, t)))
    done = [d for d, _ in seen]
    assert {t for _, t in seen} == {200} and done[-1] == 200
    assert done == sorted(done) and set(done) == set(range(CHUNK, 201, CHUNK))


def test_wrong_shapes_are_refused():
    task = Task.from_params(load_params(None))
    _, _, loop = _loop(task)
    with pytest.raises(ValueError, match="X must have shape"):
        loop.integrate(np.zeros(3), np.zeros(2), 0.0, 0.002)
    with pytest.raises(ValueError, match="y must have shape"):
        loop.controller_step(0.0, np.zeros(0), np.zeros(5))
    with pytest.raises(ValueError, match="bounds must have shape"):
        CompiledLoop(task.plant(), task.controller("flexible"), period=0.002,
                     bounds=np.ones(3))


def test_damped_controller_model_in_c():
    """With structural damping in the plant and in the controller's model
    (``damping_in='both'``), the C controller equals the Python one and both loops
    give the same errors."""
    params = load_params(None).replace(damping_ratio=0.02)
    task = Task.from_params(params)
    plant, ctl = task.plant(), task.controller("flexible", damping_in="both")
    assert ctl.damping_matrix is not None and np.any(ctl.damping_matrix)
    loop = CompiledLoop(plant, ctl, period=params.sampling_period)
    ref = simulate_task(task, damping_in="both", method="DOP853", t_end=1.0)
    run = simulate_task(task, damping_in="both", method="compiled", t_end=1.0)
    for k in (1, 250, 499):
        y, t = ref.measurements[k], ref.time[k]
        want, _ = ctl.step(t, ctl.initial_state(y), y)
        got, _, _ = loop.controller_step(t, ctl.initial_state(y), y)
        assert np.allclose(got, want, rtol=1e-10, atol=1e-12 * np.max(np.abs(want)))
    a, b = run.summary(), ref.summary()
    assert a["max_position_error_m"] == pytest.approx(b["max_position_error_m"], rel=1e-5)
    assert a["max_force_error_n"] == pytest.approx(b["max_force_error_n"], rel=1e-5)


@pytest.mark.parametrize("config", CONFIGS, ids=["paper", "three-link"])
def test_the_generated_measurement_equals_the_plants(config):
    """The compiled loop's measurement (generated from plant.measurement_program, for a
    line) against :meth:`ArmPlant.measure` (numpy, for any constraint: Ḟ with the
    normal's rate, zero on a line) every 40 ms of the first second of a run: at t = 0
    without contact force, then in contact. The state,
    tip, tip velocity and force come from the same plant_line call; Ḟ = (k ṗ + c p̈) n
    is summed in another order, so it agrees within 8 N ε times the magnitudes summed
    (k |ṗ| + c (|J| |q̈| + |J̇ q̇|))."""
    task = Task.from_params(load_params(config))
    plant, ctl = task.plant(), task.controller("flexible")
    loop = CompiledLoop(plant, ctl, period=task.params.sampling_period)
    run = simulate_task(task, method="compiled", t_end=1.0)
    N, eps = task.arm.nq, np.finfo(float).eps
    L = plant.layout
    in_contact = 0
    for k in range(0, run.time.size, 20):
        X, tau = run.states[k], run.torques[k]
        got, want = loop.measure(X, tau), plant.measure(run.time[k], X, tau)
        assert np.array_equal(got[:L.force_rate.start], want[:L.force_rate.start])
        e = plant.evaluate(X, tau)
        J = task.arm.jacobian(X[:N])
        size = plant.k * abs(e.penetration_rate) + plant.c * np.max(
            np.abs(J) @ np.abs(e.qdd) + np.abs(e.Jdot_qd))
        assert np.max(np.abs(got[L.force_rate] - want[L.force_rate])) <= 8 * N * eps * size
        in_contact += e.normal_force > 0
    assert in_contact == 25
