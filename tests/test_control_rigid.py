"""Tests for :mod:`zerodyn.control.rigid` (Yoshikawa's rigid hybrid controller).

The closed-loop identities are checked on a plant that *is* the controller's rigid
model (:class:`RigidArmPlant` below), where computed torque must make the
constraint-frame acceleration equal the command exactly. The task-space acceleration
is recomputed here from the plant's joint acceleration with the textbook rigid-arm
kinematics, not with the controller's code.

Tolerances
----------
The identities are exact in exact arithmetic; what is left is rounding in a chain of
2×2 solves whose condition number stays below ~1e2 at the sampled states, so relative
errors are compared against ``RTOL = 1e-9`` (about 1e7 machine epsilons), scaled by
the magnitude of the largest term in the balance.
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest

from zerodyn.control.flexible import SingularConfigurationError
from zerodyn.control.rigid import (GAIN_PLACEMENTS, RigidGains, RigidHybridController,
                                   default_rigid_gains)
from zerodyn.model import ArmModel
from zerodyn.params import Params
from zerodyn.plant import MEASUREMENT_NAMES, ArmPlant
from zerodyn.simulation import SampledRun, simulate_sampled
from zerodyn.constraints import Constraint
from zerodyn.trajectories import (CallableTrajectory, PolynomialTrajectory,
                                  paper_force_trajectory, paper_position_trajectory)

RTOL = 1e-9


@pytest.fixture(scope="module")
def arm():
    return ArmModel()


# ------------------------------------------------------------------ reference math
def textbook_kinematics(p: Params, th, thd):
    """Rigid-arm tip position (2,), Jacobian (2, 2) and J̇ θ̇ (2,)."""
    l1, l2 = p.l1, p.l2
    s1, c1 = np.sin(th[0]), np.cos(th[0])
    s12, c12 = np.sin(th[0] + th[1]), np.cos(th[0] + th[1])
    w1, w12 = thd[0], thd[0] + thd[1]
    r = np.array([l1 * c1 + l2 * c12, l1 * s1 + l2 * s12])
    J = np.array([[-l1 * s1 - l2 * s12, -l2 * s12], [l1 * c1 + l2 * c12, l2 * c12]])
    Jdot_thd = np.array([-l1 * c1 * w1**2 - l2 * c12 * w12**2,
                         -l1 * s1 * w1**2 - l2 * s12 * w12**2])
    return r, J, Jdot_thd


@dataclasses.dataclass(frozen=True)
class Parabola:
    """p = y0 + a (x − x0)² − y, s = x, with E, ÿ written out by hand."""

    a: float = 0.8
    x0: float = 1.1
    y0: float = -0.3

    def constraint(self) -> Constraint:
        return Constraint.from_expressions(
            f"{self.y0} + {self.a}*(x - {self.x0})**2 - y", "x",
            reference_point=(1.2, -0.3))

    def E(self, r):
        return np.array([[1.0, 0.0], [2 * self.a * (r[0] - self.x0), -1.0]])

    def accel(self, r, v, a):
        """[s̈, p̈] along a path with position r, velocity v, acceleration a."""
        return np.array([a[0], 2 * self.a * v[0] ** 2
                         + 2 * self.a * (r[0] - self.x0) * a[0] - a[1]])


# ------------------------------------------------------------------ test-only plant
class RigidArmPlant:
    """The controller's rigid model as a plant: Mr θ̈ + hr = τ − Jrᵀ F.

    State [θ1, θ2, θ̇1, θ̇2]; ``force(t, X)`` prescribes the force the end effector
    exerts on the environment. The measurement has the 20-entry layout of
    :data:`zerodyn.plant.MEASUREMENT_NAMES` with every elastic entry 0, r2 and ṙ2 from
    the rigid kinematics and Ḟ = 0.
    """

    nstates = 4
    ninputs = 2

    def __init__(self, arm: ArmModel, force, X0):
        self.arm, self.force, self.X0 = arm, force, np.asarray(X0, float)

    def initial_state(self):
        return self.X0.copy()

    def _terms(self, X):
        q, qd = np.zeros(6), np.zeros(6)
        q[:2], qd[:2] = X[:2], X[2:]
        return self.arm.rigid_terms(q, qd)

    def accel(self, t, X, tau):
        Mr, hr, Jr, _, _ = self._terms(X)
        return np.linalg.solve(Mr, tau - hr - Jr.T @ self.force(t, X))

    def rhs(self, t, X, tau):
        return np.concatenate([X[2:], self.accel(t, X, tau)])

    def measure(self, t, X, tau):
        _, _, Jr, _, r = self._terms(X)
        y = np.zeros(len(MEASUREMENT_NAMES))
        y[0:2], y[6:8] = X[:2], X[2:]
        y[12:14], y[14:16] = r, Jr @ X[2:]
        y[16:18] = self.force(t, X)
        return y


def random_states(arm, rng, n):
    """States near the paper's pose, off the trajectory, moving."""
    out = []
    for _ in range(n):
        th = arm.x0[:2] + rng.uniform(-0.25, 0.25, 2)
        thd = rng.uniform(-1.5, 1.5, 2)
        out.append((np.concatenate([th, thd]), rng.uniform(0.2, 3.8)))
    return out


CONSTRAINTS = {
    "plane": lambda: (Constraint.plane_y(-0.3), None),
    "inclined": lambda: (Constraint.line((1.2, -0.3), np.deg2rad(10)), None),
    "parabola": lambda: (Parabola().constraint(), Parabola()),
}


def frame(c, hand, r):
    return hand.E(r) if hand is not None else c.E(r)


def frame_accel(c, hand, r, v, a):
    if hand is not None:
        return hand.accel(r, v, a)
    return c.E(r) @ a  # Ė = 0 on a line


# ------------------------------------------------------------------ closed loop
@pytest.mark.parametrize("name", CONSTRAINTS)
def test_rigid_closed_loop_tracks_acceleration_command(arm, name):
    c, hand = CONSTRAINTS[name]()
    pos, frc = paper_position_trajectory(), paper_force_trajectory()
    ctrl = RigidHybridController(arm, pos, frc, c)
    g = ctrl.gains
    p = arm.params

    def held_desired_force(t, X):
        # the force a rigid constraint would hold: exactly the commanded one
        r = textbook_kinematics(p, X[:2], X[2:])[0]
        return frame(c, hand, r).T @ np.array([0.0, frc.derivatives(t, 0)[0]])

    plant = RigidArmPlant(arm, held_desired_force, np.zeros(4))
    rng = np.random.default_rng(7)
    for X, t in random_states(arm, rng, 20):
        y = plant.measure(t, X, np.zeros(2))
        tau, _ = ctrl.step(t, ctrl.initial_state(y), y)
        thdd = plant.accel(t, X, tau)
        r, J, Jd = textbook_kinematics(p, X[:2], X[2:])
        v, a = J @ X[2:], J @ thdd + Jd
        ydd = frame_accel(c, hand, r, v, a)
        E = frame(c, hand, r)
        yd = pos.derivatives(t, 2)
        cmd = yd[2] + g.K_v * (yd[1] - E[0] @ v) + g.K_p * (yd[0] - c.s(r))
        scale = max(abs(yd[2]), g.K_v * abs(E[0] @ v), g.K_p * abs(yd[0] - c.s(r)),
                    float(np.abs(J @ thdd).max()), float(np.abs(Jd).max()), 1.0)
        assert abs(ydd[0] - cmd) <= RTOL * scale, (name, t, ydd[0], cmd)
        assert abs(ydd[1]) <= RTOL * scale, (name, t, ydd[1])
        sig = ctrl.servo_signals(t, ctrl.initial_state(y), y)
        assert abs(sig.accel_command[0] - cmd) <= RTOL * scale
        assert sig.accel_command[1] == 0.0


@pytest.mark.parametrize("name", ["plane", "inclined"])
def test_force_mismatch_enters_through_the_operational_inertia(arm, name):
    """With any measured F, ÿ − ÿ* = E Jr Mr⁻¹ Jrᵀ (F_cmd − F), F_cmd = Eᵀ[0, f_cmd]."""
    c, hand = CONSTRAINTS[name]()
    pos, frc = paper_position_trajectory(), paper_force_trajectory()
    gains = dataclasses.replace(default_rigid_gains(arm.params), K_f=2.5)
    ctrl = RigidHybridController(arm, pos, frc, c, gains=gains)
    rng = np.random.default_rng(11)
    forces = {}
    plant = RigidArmPlant(arm, lambda t, X: forces["F"], np.zeros(4))
    p = arm.params
    for X, t in random_states(arm, rng, 10):
        forces["F"] = rng.uniform(-20, 20, 2)
        y = plant.measure(t, X, np.zeros(2))
        tau, _ = ctrl.step(t, np.zeros(1), y)
        thdd = plant.accel(t, X, tau)
        r, J, Jd = textbook_kinematics(p, X[:2], X[2:])
        v = J @ X[2:]
        E = c.E(r)
        f_F = np.linalg.solve(E.T, forces["F"])[1]
        f_Fd = frc.derivatives(t, 0)[0]
        F_cmd = E.T @ np.array([0.0, f_Fd + gains.K_f * (f_Fd - f_F)])
        q = np.zeros(6)
        q[:2] = X[:2]
        Mr = arm.rigid_terms(q, np.zeros(6))[0]
        yd = pos.derivatives(t, 2)
        cmd = np.array([yd[2] + gains.K_v * (yd[1] - E[0] @ v)
                        + gains.K_p * (yd[0] - c.s(r)), 0.0])
        expected = cmd + E @ J @ np.linalg.solve(Mr, J.T @ (F_cmd - forces["F"]))
        got = E @ (J @ thdd + Jd)
        scale = max(float(np.abs(expected).max()), float(np.abs(J @ thdd).max()), 1.0)
        np.testing.assert_allclose(got, expected, rtol=0, atol=RTOL * scale)


@pytest.mark.parametrize("name", ["plane", "inclined"])
def test_torque_is_jacobian_transpose_of_force_command_at_rest(arm, name):
    """θ̇ = 0, zero position error, ÿ_Pd = 0: τ = Jrᵀ Eᵀ [0, f_cmd] (hr = 0)."""
    c, _ = CONSTRAINTS[name]()
    rng = np.random.default_rng(3)
    p = arm.params
    for _ in range(5):
        th = arm.x0[:2] + rng.uniform(-0.2, 0.2, 2)
        r, J, _ = textbook_kinematics(p, th, np.zeros(2))
        s_here = c.s(r)
        pos = CallableTrajectory(lambda t, n, s=s_here: [s] + [0.0] * n, math.inf,
                                 name="hold")
        f_Fd = rng.uniform(1.0, 15.0)
        frc = CallableTrajectory(lambda t, n, f=f_Fd: [f] + [0.0] * n, 0, name="const")
        gains = RigidGains(K_p=400.0, K_v=40.0, K_f=1.7)
        ctrl = RigidHybridController(arm, pos, frc, c, gains=gains)
        E = c.E(r)
        f_meas = rng.uniform(0.0, 15.0)
        y = np.zeros(20)
        y[0:2] = th
        y[16:18] = E.T @ np.array([0.0, f_meas])
        tau, xc_next = ctrl.step(0.5, np.zeros(1), y)
        f_cmd = f_Fd + gains.K_f * (f_Fd - f_meas)
        expected = J.T @ E.T @ np.array([0.0, f_cmd])
        np.testing.assert_allclose(tau, expected, rtol=RTOL, atol=RTOL * 10)
        # the controller state integrates the force error by forward Euler
        np.testing.assert_allclose(xc_next, [ctrl.period * (f_Fd - f_meas)], rtol=1e-12)


def test_integral_gain_uses_the_state(arm):
    c = Constraint.plane_y(-0.3)
    pos = CallableTrajectory(lambda t, n: [1.2] + [0.0] * n, math.inf, name="hold")
    frc = CallableTrajectory(lambda t, n: [4.0] + [0.0] * n, 0, name="const")
    y = np.zeros(20)
    y[0:2] = arm.x0[:2]
    base = RigidHybridController(arm, pos, frc, c, gains=RigidGains(1.0, 1.0, K_f=0.0))
    integ = RigidHybridController(arm, pos, frc, c,
                                  gains=RigidGains(1.0, 1.0, K_f=0.0, K_fi=3.0))
    xi = np.array([0.5])
    assert base.servo_signals(0.0, xi, y).f_cmd == pytest.approx(4.0)
    assert integ.servo_signals(0.0, xi, y).f_cmd == pytest.approx(4.0 + 1.5)


# ------------------------------------------------------------------ measurements
def test_elastic_measurements_are_ignored_by_default(arm):
    ctrl = RigidHybridController(arm, paper_position_trajectory(), paper_force_trajectory())
    rng = np.random.default_rng(5)
    y = np.zeros(20)
    y[0:2] = arm.x0[:2] + 0.05
    y[6:8] = [0.3, -0.2]
    y[16:18] = [0.0, -4.0]
    tau = ctrl.torque(1.0, np.zeros(1), y)
    y2 = y.copy()
    y2[2:6], y2[8:12], y2[12:16], y2[18:20] = (rng.normal(size=4), rng.normal(size=4),
                                               rng.normal(size=4), rng.normal(size=2))
    np.testing.assert_array_equal(ctrl.torque(1.0, np.zeros(1), y2), tau)


def test_use_measured_tip_reads_r2_and_r2dot(arm):
    pos, frc = paper_position_trajectory(), paper_force_trajectory()
    rigid = RigidHybridController(arm, pos, frc)
    tip = RigidHybridController(arm, pos, frc, use_measured_tip=True)
    y = np.zeros(20)
    y[0:2] = arm.x0[:2]
    y[6:8] = [0.1, 0.2]
    y[12:14] = [1.17, -0.31]
    y[14:16] = [-0.05, 0.01]
    s_rigid = rigid.servo_signals(1.0, np.zeros(1), y)
    s_tip = tip.servo_signals(1.0, np.zeros(1), y)
    _, J, _ = textbook_kinematics(arm.params, y[0:2], y[6:8])
    np.testing.assert_allclose(s_rigid.y_P, [1.2, (J @ y[6:8])[0]], rtol=1e-12)
    np.testing.assert_allclose(s_tip.y_P, [1.17, -0.05], rtol=1e-12)


# ------------------------------------------------------------------ refusals
def test_insufficient_trajectories_are_refused(arm):
    one = CallableTrajectory(lambda t, n: [1.2, 0.0][: n + 1], 1, name="rough")
    with pytest.raises(ValueError, match=r"position trajectory 'rough' supplies 1 "
                                         r"derivatives but the rigid hybrid controller "
                                         r"needs 2"):
        RigidHybridController(arm, one, paper_force_trajectory())
    # the rigid controller asks no more than 2 / 0 (paper, text after eq (24))
    pos2 = CallableTrajectory(lambda t, n: [1.2, 0.0, 0.0][: n + 1], 2, name="c2")
    frc0 = CallableTrajectory(lambda t, n: [5.0], 0, name="step")
    ctrl = RigidHybridController(arm, pos2, frc0)
    assert ctrl.requires == (2, 0)


def test_singular_configuration_is_reported(arm):
    ctrl = RigidHybridController(arm, paper_position_trajectory(), paper_force_trajectory())
    y = np.zeros(20)
    y[0:2] = [-0.2, 0.0]  # stretched arm: Jr singular
    with pytest.raises(SingularConfigurationError, match=r"t = 0\.7 s.*E Jr") as info:
        ctrl.step(0.7, np.zeros(1), y)
    assert info.value.t == 0.7 and info.value.condition > ctrl.max_condition


def test_bad_options_are_refused(arm):
    pos, frc = paper_position_trajectory(), paper_force_trajectory()
    with pytest.raises(ValueError, match="K_p"):
        RigidGains(K_p=0.0, K_v=1.0)
    with pytest.raises(ValueError, match="K_f"):
        RigidGains(K_p=1.0, K_v=1.0, K_f=float("nan"))
    with pytest.raises(TypeError, match="RigidGains"):
        RigidHybridController(arm, pos, frc, gains=(1.0, 2.0))
    with pytest.raises(ValueError, match="shape"):
        RigidHybridController(arm, pos, frc).step(0.0, np.zeros(1), np.zeros(18))
    with pytest.raises(ValueError, match="placement"):
        default_rigid_gains(arm.params, placement="fast")


# ------------------------------------------------------------------ gains
def test_default_gains_follow_the_slowest_pole_pair_of_the_paper_servo():
    p = Params()
    roots = np.roots([1, p.K_Pt, p.K_Pa, p.K_Pv, p.K_Pp])
    slow = roots[np.argmin(np.abs(roots.real))]
    # the documented values: slowest pair ≈ −0.64 ± 26.6i
    assert slow.real == pytest.approx(-0.642, abs=1e-3)
    assert abs(slow.imag) == pytest.approx(26.63, abs=1e-2)
    crit = default_rigid_gains(p)
    assert crit.K_p == pytest.approx(abs(slow) ** 2, rel=1e-12)
    assert crit.K_v == pytest.approx(2 * abs(slow), rel=1e-12)
    assert (crit.K_f, crit.K_fi, crit.K_nv) == (1.0, 0.0, 0.0)
    np.testing.assert_allclose(crit.position_poles(), [-abs(slow)] * 2, rtol=1e-6)
    dom = default_rigid_gains(p, placement="dominant")
    np.testing.assert_allclose(np.sort_complex(dom.position_poles()),
                               np.sort_complex([slow, np.conj(slow)]), rtol=1e-10)
    assert set(GAIN_PLACEMENTS) == {"critical", "dominant"}


# ------------------------------------------------------------------ real plant
def test_short_run_on_the_flexible_plant_is_well_formed(arm):
    plant = ArmPlant(arm)
    ctrl = RigidHybridController(arm, paper_position_trajectory(), paper_force_trajectory())
    period = arm.params.sampling_period
    run = simulate_sampled(plant, ctrl, t_end=0.3, period=period)
    assert isinstance(run, SampledRun)
    n = run.time.size
    assert n >= 1
    assert run.states.shape == (n, plant.nstates)
    assert run.inputs.shape == (n, 2)
    assert run.measurements.shape == (n, len(MEASUREMENT_NAMES))
    np.testing.assert_allclose(np.diff(run.time), period, rtol=1e-9)
    if run.completed:
        assert run.message is None
        assert run.time[-1] == pytest.approx(0.3)
        assert np.all(np.isfinite(run.states)) and np.all(np.isfinite(run.inputs))
    else:
        assert "t = " in run.message and " s" in run.message


def test_polynomial_trajectory_of_order_two_is_enough(arm):
    # a quintic rest-to-rest move has exactly 2 continuous derivatives when held
    quintic = PolynomialTrajectory((1.2, 0, 0, -1.5, 2.25, -0.9), t_end=4.0,
                                   name="quintic")
    assert quintic.order == 2
    RigidHybridController(arm, quintic, paper_force_trajectory())
