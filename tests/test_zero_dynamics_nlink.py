"""Zero dynamics of the 3-link arm (the shipped ``three-link`` configuration).

* Its dimension follows from the relative degrees: 2·3n − Σ rᵢ = 18 − (4 + 4 + 2) = 8.
* The coordinates are chosen by the code: the three φ and one deflection.
* At t = 0 the arm is at rest with no contact force; there the frozen zero-dynamics
  poles are the invariant zeros (python-control's ``zeros``: the Rosenbrock system
  matrix) of the arm linearised at rest with the task's outputs (the tip position and
  the held joint angle) — computed with no part of the normal-form code. The same
  holds for the paper's arm (160.382 and 200.730 rad/s).
"""

from __future__ import annotations

import numpy as np
import pytest

control = pytest.importorskip("control")

from zerodyn.analysis.stability import zero_dynamics_study  # noqa: E402
from zerodyn.control.outputs import extra_outputs  # noqa: E402
from zerodyn.model import ArmModel  # noqa: E402
from zerodyn.params import Params, load_params  # noqa: E402

from sets import assert_same_set  # noqa: E402


def invariant_zeros(params):
    arm = ArmModel(params)
    n, N = arm.n_links, arm.nq
    M0, _, _, J0, _, _ = arm.hybrid_terms(arm.x0)
    Mi = np.linalg.inv(M0)
    A = np.block([[np.zeros((N, N)), np.eye(N)], [-Mi @ arm.K, np.zeros((N, N))]])
    B = np.vstack([np.zeros((N, n)), Mi @ arm.D])
    C = np.vstack([J0] + [e.c for e in extra_outputs(params.extra_outputs, n)])
    C = np.hstack([C, np.zeros_like(C)])
    return control.zeros(control.ss(A, B, C, np.zeros((n, n))))


@pytest.fixture(scope="module")
def study3():
    return zero_dynamics_study(load_params("three-link"), points=21, sampled_points=3)


def test_dimension_and_coordinates(study3):
    lin = study3.linearization
    assert lin.Z2.shape[1:] == (8, 8) and lin.Z3.shape[1:] == (8, 3)
    assert lin.Z1.shape[2] == 8 + 2
    assert lin.z_names[:4] == ("delta2", "phi1", "phi2", "phi3")
    assert lin.transform_min_singular_value.min() > 1e-3


@pytest.mark.parametrize("name", ["paper", "three-link"])
def test_invariant_zeros_at_rest_are_the_zero_dynamics_poles_at_t0(name, study3):
    params = load_params(name)
    poles0 = (study3.frozen.poles[0] if name == "three-link" else
              zero_dynamics_study(Params(), points=3, sampled_points=1).frozen.poles[0])
    zeros = invariant_zeros(params)
    assert zeros.size == poles0.size
    scale = np.abs(zeros).max()
    # observed 6e-15 (paper) and 8e-12 (three-link) of the largest zero; the three-link
    # arm's differences in the deflection δ2 of z get a step scaled to the direction
    assert_same_set(poles0, zeros, atol=1e-9 * scale)
    if name == "paper":
        assert np.sort(np.abs(zeros.imag))[::2] == pytest.approx([160.382, 200.730],
                                                                  abs=5e-4)


def test_linearised_zero_dynamics_predicts_the_three_link_run():
    # as for the paper's arm (tests/test_zero_dynamics.py): eq (34) driven by the jet,
    # servo inputs and force error of a nonlinear run over the first second, against
    # the run's internal coordinates; second-order terms are neglected. The agreement
    # is looser than the paper arm's 1 % (at the time of writing 2.5 % for δ2 and 1.3 %
    # for φ1; why is not established), so the bound is 5 % of max |z|; the force
    # correction must help
    from zerodyn.analysis.crosscheck import predict_internal_motion
    from zerodyn.analysis.zero_dynamics import ZeroDynamicsModel
    from zerodyn.task import Task, simulate_task

    task = Task.from_params(load_params("three-link").replace(t_end=1.0))
    run = simulate_task(task)
    ctl = task.controller()
    zdm = ZeroDynamicsModel(ctl)
    lin = zdm.along_task(np.linspace(0.0, 1.0, 51))
    with_f = predict_internal_motion(lin, run, ctl, zdm=zdm)
    without = predict_internal_motion(lin, run, ctl, force_correction=False)
    assert with_f.names[:2] == ("delta2", "phi1")
    assert np.all(with_f.relative_error < 5e-2), with_f.relative_error
    assert with_f.relative_error[0] < without.relative_error[0]


def test_three_link_z2_equals_extrapolated_differences_along_the_task(study3):
    # Z2 of eq (34) against the nonlinear map ż(z) (Newton inverse included),
    # differenced at 1e-5 rad / 2e-3 rad/s and extrapolated twice, at the grid times
    # of the study about its z*(t); 1e-9 relative (observed ≤ 1e-10)
    from zerodyn.analysis.zero_dynamics import ZeroDynamicsModel
    from zerodyn.symbolic.chain import _richardson
    from zerodyn.task import Task

    params = load_params("three-link")
    zm = ZeroDynamicsModel(Task.from_params(params).controller("flexible"))
    lin = study3.linearization
    m = zm.nz // 2
    for i in (0, 7, 10, 15, 20):
        t, z, X = lin.times[i], lin.z[i], lin.states[i]
        ref = zm.reference(t)
        R = _richardson(lambda zz: zm.zdot(t, ref.xi, zz, ref.u, ref.F, ref.Fdot,
                                           guess=X)[0], z, np.repeat([1e-3, 0.2], m))
        assert np.max(np.abs(lin.Z2[i] - R)) <= 1e-9 * np.max(np.abs(R)), t


def _model(name, **options):
    from zerodyn.analysis.zero_dynamics import ZeroDynamicsModel
    from zerodyn.task import Task

    return ZeroDynamicsModel(Task.from_params(load_params(name)).controller(), **options)


@pytest.mark.parametrize("case", [("paper", {}), ("paper", {"model": "controller"}),
                                  ("three-link", {})])
def test_batched_evaluations_equal_the_point_by_point_ones(case):
    # the grid-batched pieces of eq (34) (one kernel call for all states) against the
    # point-by-point methods at perturbed states along the task: the same arithmetic
    # in another order, so equal to 1e-12 of each quantity's size
    name, options = case
    zdm = _model(name, **options)
    rng = np.random.default_rng(7)
    times = np.array([0.3, 1.7, 3.1])
    refs = [zdm.reference(t) for t in times]
    zs = 1e-3 * rng.normal(size=(3, zdm.nz))
    single = [zdm._inverse(t, r.xi, z, r.F, r.Fdot) for t, r, z in zip(times, refs, zs)]
    F, Fdot, u, xi = zdm._stacked(refs)
    X, Nmat = zdm._inverse_batch(times, xi, zs, F, Fdot,
                                 np.array([s[0] for s in single]) + 1e-6)
    for k, (Xs, Ns) in enumerate(single):
        np.testing.assert_allclose(X[k], Xs, rtol=0, atol=1e-12 * np.abs(Xs).max())
        np.testing.assert_allclose(Nmat[k], Ns, rtol=0, atol=1e-12 * np.abs(Ns).max())
    Xp = X + 1e-3 * rng.normal(size=X.shape)
    qdd, tau = zdm._accelerations_batch(times, Xp, F, Fdot, u, check=True)
    N = zdm.arm.nq
    for k, t in enumerate(times):
        qs, ts = zdm.accelerations(t, Xp[k], F[k], Fdot[k], u[k])
        np.testing.assert_allclose(qdd[k], qs, rtol=0, atol=1e-12 * np.abs(qs).max())
        np.testing.assert_allclose(tau[k], ts, rtol=0, atol=1e-12 * np.abs(ts).max())
        v = rng.normal(size=N)
        vs = zdm._velocities(Xp[k, :N], v, F[k], Fdot[k])[0]
        vb = zdm._velocities_batch(Xp[k:k + 1, :N], v[None], F[k:k + 1], Fdot[k:k + 1])[0]
        np.testing.assert_allclose(vb, vs, rtol=0, atol=1e-12 * np.abs(vs).max())


def test_batched_top_of_a_degree_four_extra_output_equals_the_point_by_point_one():
    from zerodyn.analysis.zero_dynamics import ZeroDynamicsModel

    # body3 has relative degree 4 but is singular at the task's start (no Task): the
    # controller is built directly and the two evaluations compared at loaded states
    from zerodyn.control.flexible import FlexibleHybridController
    from zerodyn.trajectories import paper_force_trajectory, paper_position_trajectory

    arm = ArmModel(load_params("three-link").replace(extra_outputs=("body3",)))
    ctl = FlexibleHybridController(arm, paper_position_trajectory(), paper_force_trajectory(),
                                   extra=extra_outputs(["body3"], 3))
    zdm = ZeroDynamicsModel.__new__(ZeroDynamicsModel)
    # only what top() and _top_batch() read
    zdm.controller, zdm.arm, zdm._n, zdm._N = ctl, ctl.arm, 3, 9
    zdm.extra, zdm.extra_degrees = ctl.extra, (4,)
    zdm._C = np.array([e.c for e in ctl.extra])
    rng = np.random.default_rng(5)
    X = np.concatenate([ctl.arm.x0, np.zeros(9)]) + 1e-3 * rng.normal(size=(4, 18))
    W = np.array([[0.0, -5.0, 0.3, -2.0, 10.0, -30.0]] * 4) + rng.normal(size=(4, 6))
    a, b = zdm._top_batch(X, W)
    for k in range(4):
        ak, bk = zdm.top(X[k], W[k])
        np.testing.assert_allclose(a[k], ak, rtol=0, atol=1e-12 * np.abs(ak).max())
        np.testing.assert_allclose(b[k], bk, rtol=0, atol=1e-12 * np.abs(bk).max())
