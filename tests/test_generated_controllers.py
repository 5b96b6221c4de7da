"""Every controller whose sample is generated runs the same on every backend.

A controller is one definition (:class:`zerodyn.control.library.GeneratedSample`) and
one registry entry. This file defines one of its own, :class:`JointPD` (a joint-space
PD with the paper's constraint-force feedforward Jrᵀ n f_d), registers it and runs it
through :func:`zerodyn.task.simulate_task` on the compiled loop; then every registered
controller, with every force-rate estimator, runs on the compiled loop and on the
Python loop (its ``step`` and the Python measurement under ``solve_ivp``).
"""

import functools
import math

import numpy as np
import pytest
from scipy.optimize import fsolve

from zerodyn.control import (CONTROLLERS, controller_names, register_controller,
                             unregister_controller)
from zerodyn.control.force_rate import FORCE_RATE_METHODS
from zerodyn.control.library import GeneratedSample
from zerodyn.params import load_params
from zerodyn.plant import measurement_layout
from zerodyn.simulation import simulate_sampled
from zerodyn.task import Task, _arm_guard, simulate_task
from zerodyn.trajectories import trajectory_data

#: The joint PD's gains: K_p, N m/rad, and K_d, N m s/rad.
KP, KD = 200.0, 20.0


# ----------------------------------------------------------------- the controller
@functools.lru_cache(maxsize=None)
def _data_block(n_links, n_params):
    from zerodyn.symbolic.layout import Layout
    from zerodyn.symbolic.loop import trajectory_layout

    return Layout("joint_pd", (("gains", (2,)), ("theta_d", (n_links,)),
                               ("p", (n_params,)), ("normal", (2,)),
                               ("force", trajectory_layout(0))))


@functools.lru_cache(maxsize=None)
def _output_layout(n_links):
    from zerodyn.symbolic.layout import Layout

    return Layout("out", (("tau", (n_links,)), ("xc_next", (0,)), ("status", ()),
                          ("cond", ())))


def _calls(n_links):
    return ("rigid", "traj0_force")


def _initial_program(n_links, n_params):
    from zerodyn.symbolic.layout import Layout
    from zerodyn.symbolic.sample_program import SampleProgram

    prog = SampleProgram("ctl_joint_pd_init", [("y", measurement_layout(n_links).vector),
                                               ("d", _data_block(n_links, n_params))],
                         Layout("xc", ()), {})
    prog.output({})
    return prog


def _sample_program(n_links, n_params, kernels):
    """τ = K_p (θ_d − θ) − K_d θ̇ + Jr(θ)ᵀ n f_d(t): Jr from the arm's ``rigid`` kernel,
    f_d from the generated polynomial of the force trajectory."""
    import sympy as sp

    from zerodyn.symbolic.layout import Layout
    from zerodyn.symbolic.sample_program import SampleProgram, block_entries, isfinite
    from zerodyn.trajectories import trajectory_kernel

    n, N = n_links, 3 * n_links
    prog = SampleProgram("ctl_joint_pd", [("t", Layout("t", (("t", ()),))),
                                          ("y", measurement_layout(n).vector),
                                          ("xc", Layout("xc", ())),
                                          ("d", _data_block(n, n_params))],
                         _output_layout(n), dict(kernels, traj0_force=trajectory_kernel(0)),
                         _calls(n))
    t, y, d = prog.inputs["t"]["t"][0], prog.inputs["y"], prog.inputs["d"]
    th, thd = list(y["x"][:n, 0]), list(y["xd"][:n, 0])
    Jr = prog.call("rigid", th + [0] * (N - n), thd + [0] * (N - n), d["p"])["Jr"]
    fd = prog.call("traj0_force", [t], block_entries(d, "force"))["d"][0]
    (kp, kd), normal, theta_d = d["gains"], d["normal"], d["theta_d"]
    tau = prog.let("tau", [kp * (theta_d[i] - th[i]) - kd * thd[i]
                           + (Jr[0, i] * normal[0] + Jr[1, i] * normal[1]) * fd
                           for i in range(n)])
    status = sp.Piecewise((1, sp.Not(sp.And(*[isfinite(v) for v in tau]))), (0, True))
    prog.output({"tau": tau, "xc_next": [], "status": status, "cond": 0})
    return prog


class JointPD(GeneratedSample):
    """Joint-space PD about the initial pose with the constraint-force feedforward."""

    requires = (0, 0)
    nstates = 0
    max_condition = math.inf
    loop_name = "test-joint-pd"
    loop_modules = (__name__,)
    loop_states = 0
    data_block = staticmethod(_data_block)
    sample_program = staticmethod(_sample_program)
    initial_program = staticmethod(_initial_program)
    loop_calls = staticmethod(_calls)
    output_layout = staticmethod(_output_layout)

    def __init__(self, arm, force, constraint):
        self.arm, self.force, self.constraint = arm, force, constraint
        self.theta_d = arm.x0[:arm.n_links].copy()
        self.layout = measurement_layout(arm.n_links)
        self.period = arm.params.sampling_period

    @classmethod
    def from_task(cls, task, options):
        return cls(task.arm, task.force, task.constraint)

    def loop_data(self):
        return dict(gains=(KP, KD), theta_d=self.theta_d, p=self.arm.p,
                    normal=self.constraint.E(np.zeros(2))[1],
                    force=trajectory_data(self.force, 0))

    def loop_trajectories(self):
        return {"force": self.force}

    def singular_error(self, t, condition):
        return RuntimeError(f"the joint PD's torque is not finite at t = {t:g} s")

    def initial_state(self, y0):
        return np.zeros(0)

    def step(self, t, xc, y):
        return self.generated_sample(t, xc, y)["tau"].copy(), np.zeros(0)


@pytest.fixture(scope="module")
def joint_pd():
    register_controller("joint-pd", JointPD)
    yield "joint-pd"
    unregister_controller("joint-pd")


# ------------------------------------------------------------ the independent checks
def _rigid_jacobian(params, theta):
    """d r/d θ of the rigid arm r = Σ l_j (cos γ_j, sin γ_j), γ_j = θ1 + … + θj."""
    lengths = [link.l for link in params.links]
    gamma = np.cumsum(theta)
    J = np.zeros((2, len(theta)))
    for i in range(len(theta)):
        for j in range(i, len(theta)):
            J[:, i] += lengths[j] * np.array([-np.sin(gamma[j]), np.cos(gamma[j])])
    return J


@pytest.mark.parametrize("config", [None, "three-link"], ids=["paper", "three-link"])
def test_a_controller_registered_here_runs_on_the_compiled_loop(joint_pd, config):
    """The joint PD, registered from this file, runs through simulate_task on the
    compiled loop (its library generated from the definition above) over the 4 s task.

    * Each recorded torque is the control law evaluated in numpy at the recorded
      measurement with the rigid Jacobian written out here; the two evaluate the same
      few terms in another order, so they differ by rounding: at most 16 ε times the
      sum of the terms' magnitudes (≤ 50 N m).
    * At t = 2 s the desired force is at its peak (ḟ_d = 0): the arm is at the static
      equilibrium of plant and controller, q with [q̈ = 0 at q̇ = 0] solved by fsolve
      on the plant alone (its contact spring included). The damping torque K_d θ̇
      (θ̇ ≤ 2e-3 rad/s there) and the inertia of the slow motion keep the run off it by
      less than 1e-4 (rad, m) and 0.5 % of the contact force (measured 6e-5 and
      0.17 % for the paper's arm). The equilibrium force (7.54 N for the paper's arm)
      is not the desired 10 N, the joint PD's stiffness takes its share: the check
      is of this loop, not of a force servo.
    """
    task = Task.from_params(load_params(config))
    run = simulate_task(task, controller=joint_pd, method="compiled")   # or ValueError
    assert run.completed
    n, N = task.arm.n_links, task.arm.nq
    normal = task.constraint.E(np.zeros(2))[1]

    def law(theta, theta_dot, t):
        fd = task.force.evaluate(np.array([t]), 0)[0][0]
        return KP * (task.arm.x0[:n] - theta) - KD * theta_dot + (
            _rigid_jacobian(task.params, theta).T @ normal) * fd

    eps = np.finfo(float).eps
    for k in range(0, run.time.size, 25):
        want = law(run.states[k, :n], run.states[k, N:N + n], run.time[k])
        assert np.max(np.abs(run.torques[k] - want)) <= 16 * eps * 50.0, k

    t = 2.0
    k = int(round(t / task.params.sampling_period))
    assert run.time[k] == pytest.approx(t, abs=1e-12)
    plant = task.plant()

    def acceleration(q):
        X = np.concatenate([q, np.zeros(N)])
        return plant.evaluate(X, law(q[:n], np.zeros(n), t)).qdd

    q_static = fsolve(acceleration, run.states[k, :N], xtol=1e-13)
    assert np.max(np.abs(acceleration(q_static))) < 1e-9
    F_static = plant.evaluate(np.concatenate([q_static, np.zeros(N)]),
                              law(q_static[:n], np.zeros(n), t)).force
    assert np.max(np.abs(run.states[k, :N] - q_static)) < 1e-4
    assert np.linalg.norm(run.force[k] - F_static) <= 5e-3 * np.linalg.norm(F_static)
    assert not np.linalg.norm(F_static) == pytest.approx(10.0, rel=0.05)


def test_the_sampled_loop_poles_use_the_registered_controller(joint_pd):
    """sampled_loop_poles builds the run's controller through the registry: the
    one-sample map's torque rows have d tau / d theta_dot = -K_d I, the joint PD's own
    damping gain (the flexible or rigid controller's would differ), to the
    central-difference error of an exactly linear dependence (rounding / step,
    1e-9 of K_d); and at t = 2 s, where the run sits at its static equilibrium
    (the test above), every pole of the loop has a negative real part."""
    from zerodyn.analysis.loop_poles import sampled_loop_poles

    task = Task.from_params(load_params(None))
    run = simulate_task(task, controller=joint_pd, method="compiled")
    lp = sampled_loop_poles(run, [2.0])
    n, N = task.arm.n_links, task.arm.nq
    assert lp.poles.shape[1] == 2 * N + n + JointPD.nstates
    rows, cols = slice(2 * N, 2 * N + n), slice(N, N + n)
    assert np.max(np.abs(lp.maps[0][rows, cols] + KD * np.eye(n))) <= 1e-9 * KD
    assert np.max(lp.poles[0].real) < 0.0


#: Every registered controller (the shipped ones and the one of this file) with every
#: force-rate estimator it can be given, on the paper's arm; each controller's default
#: on the three-link arm and the flexible controller with damping in its model.
CASES = ([(name, "ideal", None) for name in CONTROLLERS if name != "flexible"]
         + [("flexible", method, None) for method in FORCE_RATE_METHODS]
         + [("joint-pd", "ideal", None)]
         + [(name, "ideal", "three-link") for name in CONTROLLERS + ("joint-pd",)]
         + [("flexible", "ideal", "damped")])


def test_the_cases_cover_every_registered_controller(joint_pd):
    assert {name for name, _, _ in CASES} == set(controller_names())


@pytest.mark.parametrize("name, force_rate, config", CASES,
                         ids=[f"{c}-{m}-{a or 'paper'}" for c, m, a in CASES])
def test_the_compiled_loop_equals_the_python_loop_sample_by_sample(joint_pd, name,
                                                                   force_rate, config):
    """0.3 s of the task on the compiled loop and on the Python loop (the controller's
    ``step``, :meth:`ArmPlant.measure` and ``solve_ivp`` DOP853), both at rtol 1e-8,
    atol 1e-10: the same samples, the same end (the rigid controller lets the
    three-link arm leave its bounds within 0.05 s: both stop at the same sample with
    the same message).

    Both take the same integration steps and evaluate the same expressions, the C and
    numpy in other orders: their difference is rounding, amplified by the closed loop
    (over 0.3 s by up to 1e7 here; the integrator's tolerance does not enter, a tighter
    one takes the same steps). The bound is the loop's own amplification of a larger
    perturbation: the Python loop from joint angles moved by 1e-11 relative, given at
    t = 0 where it grows longest and about 25 times the rounding the 150 samples of 13
    stages can accumulate (150 · 13 · ε ≈ 4e-13). States are compared per coordinate
    scaled by its largest value, torques in N m. And the Python step, fed the compiled
    run's measurements, returns its torques bit for bit (the same generated sample).
    """
    params = (load_params(None).replace(damping_ratio=0.02) if config == "damped"
              else load_params(config))
    task = Task.from_params(params)
    build = dict(force_rate=force_rate, damping_in="both" if config == "damped" else "plant")
    X0 = task.plant().initial_state()
    moved = X0.copy()
    moved[:task.arm.n_links] *= 1.0 + 1e-11

    def loop(method, start=X0):
        return simulate_sampled(task.plant(), task.controller(name, **build), t_end=0.3,
                                period=params.sampling_period, method=method, X0=start,
                                guard=_arm_guard(task.arm))

    run, ref, bound = loop("compiled"), loop("DOP853"), loop("DOP853", moved)
    assert run.method == "compiled"
    assert run.message == ref.message and np.array_equal(run.time, ref.time)
    m = min(ref.time.size, bound.time.size)
    scale = np.abs(ref.states).max(axis=0)
    scale = np.where(scale > 0, scale, 1.0)

    def gap(a, b):
        return np.max(np.abs(a.states[:m] - b.states[:m]) / scale)

    assert gap(run, ref) <= gap(ref, bound)
    assert (np.max(np.abs(run.inputs[:m] - ref.inputs[:m]))
            <= np.max(np.abs(ref.inputs[:m] - bound.inputs[:m])))
    ctl = task.controller(name, **build)
    xc = ctl.initial_state(run.measurements[0])
    for k in range(run.time.size):
        tau, xc = ctl.step(run.time[k], xc, run.measurements[k])
        assert np.array_equal(tau, run.inputs[k]), k


def test_a_controller_without_a_generated_sample_runs_on_the_python_loop(joint_pd):
    """Only the contract makes a controller compiled: a Python-only one (the joint PD's
    step without its class) runs on the Python loop under ``auto``, and ``compiled``
    says why not."""

    class PythonOnly:
        def __init__(self, inner):
            self.inner, self.nstates, self.period = inner, 0, inner.period

        def initial_state(self, y0):
            return np.zeros(0)

        def step(self, t, xc, y):
            return self.inner.step(t, xc, y)

    task = Task.from_params(load_params(None))
    plain = PythonOnly(task.controller(joint_pd))
    T = task.params.sampling_period
    run = simulate_sampled(task.plant(), plain, t_end=0.02, period=T)
    assert run.method == "DOP853" and run.completed
    with pytest.raises(ValueError, match="PythonOnly has no generated sample"):
        simulate_sampled(task.plant(), plain, t_end=0.02, period=T, method="compiled")


def test_assigning_an_attribute_renews_the_generated_step():
    """The Python step packs its data once; assigning an attribute of the controller
    (here the flexible controller's largest accepted condition number) repacks it."""
    from zerodyn.control.flexible import SingularConfigurationError

    task = Task.from_params(load_params(None))
    ctl = task.controller("flexible")
    y = task.plant().measure(0.0, task.plant().initial_state(), np.zeros(2))
    ctl.step(0.0, ctl.initial_state(y), y)
    ctl.max_condition = 1.0
    with pytest.raises(SingularConfigurationError):
        ctl.step(0.0, ctl.initial_state(y), y)


def test_an_option_the_registered_controller_does_not_read_is_refused(joint_pd, capsys):
    """The joint PD declares no run options: --force-rate given to it is refused
    (exit 2, one line naming it), as for the rigid controller, instead of ignored."""
    from zerodyn.cli import main

    assert main(["simulate", "--controller", joint_pd, "--force-rate", "difference"]) == 2
    err = [ln for ln in capsys.readouterr().err.splitlines() if ln.startswith("zerodyn:")]
    assert err == ["zerodyn: --force-rate would do nothing for the joint-pd controller "
                   "(it reads no run options)"]
