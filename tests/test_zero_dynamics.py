"""Zero dynamics along the task: the linearisation, the reference motion z*, the
closed-loop and sampled-data poles, and the transition-matrix measure, each against
an independent computation."""

import numpy as np
import pytest
from scipy.integrate import solve_ivp

from zerodyn.analysis.ltv import transition_growth
from zerodyn.analysis.poles import frozen_poles
from zerodyn.analysis.sampled import linearize_closed_loop, servo_poles
from zerodyn.analysis.zero_dynamics import ZeroDynamicsModel
from zerodyn.control.flexible import FlexibleHybridController
from zerodyn.model import ArmModel
from zerodyn.params import Params
from zerodyn.trajectories import paper_force_trajectory, paper_position_trajectory


@pytest.fixture(scope="module")
def zdm():
    arm = ArmModel(Params())
    ctl = FlexibleHybridController(arm, paper_position_trajectory(), paper_force_trajectory())
    return ZeroDynamicsModel(ctl)


def test_affine_form_of_eq34_predicts_perturbed_dynamics(zdm):
    # eq (34) is a first-order expansion: for perturbations of size s of the output jet,
    # internal state and servo inputs, the prediction error of the affine form against
    # a direct evaluation of the nonlinear map must fall like s² (checked by halving s)
    t = 2.0
    z0 = np.array([5e-3, 1e-4, 1e-2, 1e-3])
    Z1, Z2, Z3, Z4, X, _, _ = zdm.linearize(t, z0)
    ref = zdm.reference(t)
    rng = np.random.default_rng(5)
    dxi = rng.normal(size=8) * np.repeat([1e-4, 1e-3, 1e-2, 1e-1], 2)
    dz = rng.normal(size=4) * np.array([1e-3, 1e-3, 1e-1, 1e-1])
    du = rng.normal(size=2) * 10.0
    errs = []
    for s in (1.0, 0.5):
        xi, z, u = ref.xi + s * dxi, z0 + s * dz, ref.u + s * du
        direct = zdm.zdot(t, xi, z, u, ref.F, ref.Fdot, guess=X[:6])[0]
        affine = Z1 @ xi + Z2 @ z + Z3 @ u + Z4
        errs.append(np.linalg.norm(direct - affine))
    base = np.linalg.norm(zdm.zdot(t, ref.xi + dxi, z0 + dz, ref.u + du, ref.F, ref.Fdot,
                                   guess=X[:6])[0] - zdm.zdot(t, ref.xi, z0, ref.u, ref.F,
                                                             ref.Fdot, guess=X[:6])[0])
    assert errs[0] < 1e-2 * base                     # the linear part dominates
    assert 3.0 < errs[0] / errs[1] < 5.0             # quadratic remainder


def test_two_pass_reference_motion_matches_the_nonlinear_zero_dynamics(zdm):
    # z*(t) from the affine scheme against solve_ivp of the nonlinear ż = g(t, z) over
    # the first second; the difference is second order in |z*| (~1e-2 rad), so the
    # relative error budget is a few 1e-2
    times = np.linspace(0.0, 1.0, 26)
    lin = zdm.along_task(times, blocks=("Z2",))
    sol = solve_ivp(lambda t, z: zdm.rhs_on_reference(t, z), (0, 1.0), np.zeros(4),
                    method="DOP853", rtol=1e-8, atol=1e-12, t_eval=times)
    scale = np.max(np.abs(sol.y[:2]), axis=1)
    err = np.max(np.abs(lin.z[:, :2] - sol.y[:2].T), axis=0) / scale
    assert lin.z_reference == "integrated"
    assert np.all(err < 3e-2), err


def test_closed_loop_at_rest_contains_the_zero_dynamics_and_servo_poles(zdm):
    lin = zdm.along_task(np.array([0.0, 0.1]), z_reference="zero", blocks=("Z2",))
    cl = linearize_closed_loop(zdm, 0.0, lin.states[0])
    poles = cl.continuous_poles
    expected = np.concatenate([np.linalg.eigvals(lin.Z2[0]),
                               servo_poles(zdm.arm.params)["position"]])
    for p in expected:                                # FD linearisation, ~1e-6 relative
        assert np.min(np.abs(poles - p)) < 1e-5 * abs(p), p
    near_zero = np.sort(np.abs(poles))[:4]            # the unfed normal chain
    assert np.all(near_zero < 0.05)
    # the zero-order-hold loop tends to the continuous one as T -> 0 (s = ln λ / T)
    fast = cl.sampled_poles(1e-6)
    for p in expected:
        assert np.min(np.abs(fast - p)) < 1e-3 * abs(p), p


def test_frozen_poles_are_sorted_and_match_eigenvalues(zdm):
    lin = zdm.along_task(np.linspace(0, 4, 5), z_reference="zero", blocks=("Z2",))
    fp = frozen_poles(lin)
    for P, Z2 in zip(fp.poles, lin.Z2):
        assert np.all(np.diff(P.imag) >= 0)
        assert np.allclose(np.sort_complex(P), np.sort_complex(np.linalg.eigvals(Z2)))


def test_transition_growth_of_a_time_varying_system_against_solve_ivp():
    # Mathieu oscillator at parametric resonance (ν = 2w): ż = A(t) z, A given on a grid.
    # transition_growth interpolates A linearly between grid points; the reference is
    # solve_ivp of Φ̇ = A(t)Φ with the same interpolation, so what is compared is the
    # exponential-midpoint integration alone: second order in the substep, checked by
    # the error ratio on halving it, and small in absolute terms.
    t = np.linspace(0.0, 4.0, 401)
    w, e, nu, c = 20.0, 0.3, 40.0, 0.2
    A = np.array([[[0.0, 1.0], [-w * w * (1 + e * np.cos(nu * s)), -c]] for s in t])

    def rhs(s, y):
        i = min(int(s / 0.01), 399)
        a = A[i] + (s - t[i]) / 0.01 * (A[i + 1] - A[i])
        return (a @ y.reshape(2, 2)).ravel()

    ref = solve_ivp(rhs, (0, 4.0), np.eye(2).ravel(), method="DOP853", rtol=1e-12,
                    atol=1e-12, max_step=0.01).y[:, -1].reshape(2, 2)
    errs = [np.linalg.norm(transition_growth(t, A, substeps=n).final - ref)
            / np.linalg.norm(ref) for n in (8, 16)]
    assert 3.0 < errs[0] / errs[1] < 5.0, errs
    assert errs[1] < 1e-3, errs
    g = transition_growth(t, A, substeps=16)
    assert g.ftle > 1.0                      # parametric resonance grows: FTLE sees it


def test_undamped_oscillator_has_zero_ftle_in_modal_norm():
    # the modal norm removes the arbitrary φ/φ̇ scale: a frozen undamped oscillator
    # has ‖Φ‖ = 1 exactly, so FTLE = 0 (rounding only)
    t = np.linspace(0.0, 4.0, 101)
    A = np.repeat(np.array([[[0.0, 1.0], [-160.0 ** 2, 0.0]]]), t.size, axis=0)
    g = transition_growth(t, A)
    assert abs(g.ftle) < 1e-10
    assert abs(g.max_norm - 1.0) < 1e-9


def test_linearised_zero_dynamics_predicts_the_simulated_internal_motion(zdm):
    # eq (34) driven by the output jet, servo inputs and force error of a nonlinear run
    # (first second of the task) against that run's φ1: the neglected terms are second
    # order in the deviations from the reference (tracking errors ~1e-5 m, |z| ~ 5e-3
    # rad), so agreement to 1 % of max |φ1| is expected; without the force correction
    # the prediction must be worse (the force error is then ignored)
    from zerodyn.analysis.crosscheck import predict_internal_motion
    from zerodyn.task import simulate_task

    run = simulate_task(zdm.arm.params, t_end=1.0)
    lin = zdm.along_task(np.linspace(0.0, 1.0, 51))
    with_f = predict_internal_motion(lin, run, zdm.controller, zdm=zdm)
    without = predict_internal_motion(lin, run, zdm.controller, force_correction=False)
    assert with_f.relative_error[0] < 1e-2, with_f.relative_error
    assert with_f.relative_error[0] < without.relative_error[0]


def test_force_sensitivity_over_a_grid_equals_it_point_by_point(zdm):
    """The grid call evaluates all points and differences in one batch; each point
    must come out as when it is asked alone (no mixing between rows)."""
    lin = zdm.along_task(np.linspace(0.0, 2.0, 5))
    grid = zdm.force_sensitivity(lin.times, lin.z, guess=lin.states)
    assert grid.shape == (5, 4, 4)
    for k, t in enumerate(lin.times):
        alone = zdm.force_sensitivity(t, lin.z[k], guess=lin.states[k])
        assert alone.shape == (4, 4)
        np.testing.assert_allclose(grid[k], alone, rtol=0, atol=1e-12 * np.abs(alone).max())


def test_reference_forces_are_those_of_the_reference_jet(zdm):
    times = np.linspace(0.0, 4.0, 9)
    F, Fdot = zdm.reference_forces(times)
    for k, t in enumerate(times):
        ref = zdm.reference(t)
        np.testing.assert_allclose(F[k], ref.F, rtol=1e-14, atol=1e-14)
        np.testing.assert_allclose(Fdot[k], ref.Fdot, rtol=1e-14, atol=1e-14)


def _richardson_columns(fun, x, steps):
    """Central differences at h, h/2, h/4 extrapolated twice (error O(h⁶))."""
    cols = []
    for j, h in enumerate(steps):
        D = []
        for hh in (h, h / 2, h / 4):
            e = np.zeros(x.size)
            e[j] = hh
            D.append((fun(x + e) - fun(x - e)) / (2 * hh))
        R1, R2 = (4 * D[1] - D[0]) / 3, (4 * D[2] - D[1]) / 3
        cols.append((16 * R2 - R1) / 15)
    return np.array(cols).T


@pytest.mark.parametrize("t", [0.0, 1.3, 2.7])
def test_z_blocks_equal_extrapolated_differences_of_the_nonlinear_map(zdm, t):
    # the blocks of eq (34) come from the exact derivative of the normal-form inverse
    # and single differences of the equation of motion; the independent check is the
    # nonlinear map ż(ξ, z, u) (Newton inverse included) differenced at wide steps
    # and extrapolated twice (1e-2 of each jet entry's size, as the engine's chains
    # do; ten times eq (34)'s steps for z; ż is affine in u). Tolerance 1e-9 of the
    # block plus the rounding of the differences themselves: the extrapolation's
    # weights add up to 6.6/h, and one evaluation of ż (Newton inverse and two
    # solves) is taken as accurate to 150 ε of max |ż| (about 10 ε observed), so
    # 1e3 ε max|ż|/h. That term decides for Z3 (∂ż/∂u is 1e-5 of |ż|/h; its
    # differences are pure rounding, measured 4e-12 = 1e-9 of Z3).
    ref = zdm.reference(t)
    z = np.full(4, 2e-3) * (t > 0)
    lin = zdm.linearize(t, z)
    X = lin.state

    def zdot(xi=ref.xi, zz=z, u=ref.u):
        return zdm.zdot(t, xi, zz, u, ref.F, ref.Fdot, guess=X[:6])[0]

    steps = (1e-2 * np.maximum(1.0, np.abs(ref.xi)), 10 * zdm._z_steps, np.full(2, 1.0))
    R1 = _richardson_columns(lambda xi: zdot(xi=xi), ref.xi, steps[0])
    R2 = _richardson_columns(lambda zz: zdot(zz=zz), z, steps[1])
    R3 = _richardson_columns(lambda u: zdot(u=u), ref.u, steps[2])
    f0 = zdot()
    rounding = 1e3 * np.finfo(float).eps * np.abs(f0).max()
    for Z, R, h in ((lin.Z1, R1, steps[0]), (lin.Z2, R2, steps[1]), (lin.Z3, R3, steps[2])):
        assert np.max(np.abs(Z - R)) <= 1e-9 * np.max(np.abs(R)) + rounding / h.min()
    assert np.max(np.abs(lin.Z4 - (f0 - R1 @ ref.xi - R2 @ z - R3 @ ref.u))) <= 1e-9 * max(
        np.abs(R1 @ ref.xi).max(), np.abs(f0).max(), 1e-300) or t == 0.0


def test_affine_reference_motion_integrator_against_dop853(zdm):
    # z*(t) of ż = Z2(t) z + ż|z=0 on the study's grid: the batched exponential steps
    # against DOP853 at rtol 1e-12 on the same cubic interpolants (measured 1e-6 of
    # max |z*| with the default steps, h·ρ(Z2) ≤ 1/2; fourth order on halving them)
    from scipy.interpolate import CubicSpline

    from zerodyn.analysis.numerics import integrate_affine

    times = np.linspace(0.0, 4.0, 101)
    A, b = [], []
    guess = None
    for t in times:
        lin, f0 = zdm._linearize(t, np.zeros(4), guess=guess, blocks=("Z2",),
                                 reference=None)
        guess = lin.state
        A.append(lin.Z2)
        b.append(f0)
    A, b = np.array(A), np.array(b)
    As, bs = CubicSpline(times, A, axis=0), CubicSpline(times, b, axis=0)
    ref = solve_ivp(lambda t, z: As(t) @ z + bs(t), (0.0, 4.0), np.zeros(4),
                    method="DOP853", rtol=1e-12, atol=1e-16, t_eval=times).y.T
    scale = np.max(np.abs(ref))
    errs = [np.max(np.abs(integrate_affine(times, A, b, substeps=s) - ref)) / scale
            for s in (8, 16)]
    assert 10.0 < errs[0] / errs[1] < 25.0, errs           # fourth order
    default = np.max(np.abs(integrate_affine(times, A, b) - ref)) / scale
    assert default < 5e-6, default


