"""The assumed-mode beam arm (zerodyn.symbolic.beam) against an independent
Lagrangian: the kinetic energy integrated numerically over each beam.

The reference below writes the arm's kinematics directly (no sympy, no modal
integrals): the position of every Gauss–Legendre node of every beam, of the joints
and of the tip bodies, and the angles of the hubs and tip bodies, as functions of q.
Their Jacobians come from the complex step (exact to rounding, no step-size error),
and ``B = Σ ρ wq Jᵀ J + Σ m Jᵀ J + Σ J_rot J_αᵀ J_α`` is the mass matrix of the same
assumed-mode arm, obtained without the closed form.
"""

import json
from pathlib import Path

import numpy as np
import pytest
from scipy.integrate import solve_ivp

from zerodyn.errors import InputError, InputTypeError
from zerodyn.symbolic.beam import BeamArm, coordinate_names, parameter_names, tip_loads
from zerodyn.symbolic.beam_modes import BeamLink, clamped_modes

REFERENCE = json.loads((Path(__file__).parent / "reference" / "beam.json").read_text())
EPS = np.finfo(float).eps


def deluca_siciliano():
    return [BeamLink(0.5, 0.2, 1.0, 2, hub=0.1, m=1.0),
            BeamLink(0.5, 0.2, 1.0, 2, hub=0.1, m=0.1, I=5e-4)]


def three_links():
    return [BeamLink(0.4, 0.3, 2.0, 1, hub=0.05, m=0.5, I=1e-3, Im=1e-5, N=30),
            BeamLink(0.3, 0.2, 1.5, 2, hub=0.02, m=0.3, I=2e-4),
            BeamLink(0.25, 0.1, 0.8, 1, hub=0.01, m=0.05, I=1e-5)]


@pytest.fixture(scope="module")
def ds_arm():
    return BeamArm.from_links(deluca_siciliano())


@pytest.fixture(scope="module")
def arm3():
    return BeamArm.from_links(three_links())


def reference_bodies(arm, q):
    """Positions (2, p) with their masses, and angles with their inertias, of every
    body of the arm at q (complex allowed), from the kinematics alone."""
    n = arm.n_links
    pts, masses, angles, inertias = [], [], [], []
    r = np.zeros(2, dtype=q.dtype)
    a = 0.0 * q[0]
    start = n
    for i, (lk, sh) in enumerate(zip(arm.links, arm.link_modes)):
        d = q[start:start + lk.modes]
        start += lk.modes
        a = a + q[i]
        c, s = np.cos(a), np.sin(a)
        x, wq = sh.quadrature()
        w = sh.shape(x).T @ d
        pts.append(np.stack([r[0] + c * x - s * w, r[1] + s * x + c * w]))
        masses.append(lk.rho * wq)
        angles.append(a)
        inertias.append(lk.hub_inertia)
        e, psi = sh.tip_values @ d, sh.tip_slopes @ d
        r = r + np.array([c * lk.l - s * e, s * lk.l + c * e])
        pts.append(r[:, None])
        masses.append(np.array([lk.m]))
        angles.append(a + psi)
        inertias.append(lk.I)
        a = a + psi
    return np.hstack(pts), np.concatenate(masses), np.array(angles), np.array(inertias)


def reference_mass_matrix(arm, q):
    N = arm.n_coordinates
    h = 1e-30
    Jp, Ja = [], []
    for k in range(N):
        qc = q.astype(complex)
        qc[k] += 1j * h
        p, m, ang, inert = reference_bodies(arm, qc)
        Jp.append(p.imag / h)
        Ja.append(ang.imag / h)
    Jp = np.array(Jp)                    # (N, 2, p)
    Ja = np.array(Ja)                    # (N, bodies)
    return (np.einsum("ixp,jxp,p->ij", Jp, Jp, m) + np.einsum("ib,jb,b->ij", Ja, Ja, inert))


def random_pose(arm, rng, size=0.02):
    n = arm.n_links
    q = rng.normal(0.0, size, arm.n_coordinates)
    q[:n] = rng.uniform(-np.pi, np.pi, n)
    return q


def test_deluca_siciliano_link_modes_to_the_papers_rounding(ds_arm):
    ref = REFERENCE["deluca_siciliano_link_modes_hz"]["values"]
    for got, want in zip(ds_arm.link_mode_frequencies_rad_s, ref):
        assert np.all(np.abs(got / (2 * np.pi) - want) <= 0.005), got / (2 * np.pi)


def test_tip_loads_lump_everything_beyond_the_tip():
    (m1, j1), (m2, j2) = tip_loads(deluca_siciliano())
    # link 1 carries the elbow hub (1 kg, 0.1 kg m²), link 2 (0.1 kg, ρl³/3 about the
    # elbow) and the payload (0.1 kg at 0.5 m, 5e-4 kg m²)
    assert m1 == pytest.approx(1.2, rel=1e-15)
    assert j1 == pytest.approx(0.1 + 0.2 * 0.125 / 3 + 0.1 * 0.25 + 5e-4, rel=1e-15)
    assert (m2, j2) == (0.1, 5e-4)


@pytest.mark.parametrize("which", ["ds", "three", "one"])
def test_mass_matrix_against_a_kinetic_energy_quadrature(which, ds_arm, arm3):
    # both sides are exact for the same kinematics; the difference is rounding of
    # sums of ~10³ products: 1e-12 times the largest entry bounds it
    arm = {"ds": ds_arm, "three": arm3,
           "one": BeamArm.from_links([BeamLink(0.5, 0.2, 1.0, 3, hub=0.1, m=0.05, I=1e-4)])}[which]
    rng = np.random.default_rng(20)
    for _ in range(4):
        q = random_pose(arm, rng)
        B = arm.mass_matrix(q)
        ref = reference_mass_matrix(arm, q)
        assert np.abs(B - ref).max() <= 1e-12 * np.abs(ref).max()
        assert np.abs(B - B.T).max() == 0.0


def test_coriolis_against_the_reference_lagrangian(ds_arm):
    # c = Ḃq̇ − ∂T/∂q with the reference B differentiated by central differences
    # (step 1e-5: truncation ~h² |B'''| ≈ 1e-10, rounding eps |B|/h ≈ 1e-11 relative)
    arm = ds_arm
    rng = np.random.default_rng(7)
    h = 1e-5
    for _ in range(3):
        q = random_pose(arm, rng)
        qd = rng.normal(0.0, 1.0, arm.n_coordinates)
        dB = [(reference_mass_matrix(arm, q + h * e)
               - reference_mass_matrix(arm, q - h * e)) / (2 * h)
              for e in np.eye(arm.n_coordinates)]
        Bdot = sum(qd[k] * dB[k] for k in range(arm.n_coordinates))
        ref = Bdot @ qd - 0.5 * np.array([qd @ dBk @ qd for dBk in dB])
        got = arm.coriolis(q, qd)
        assert np.abs(got - ref).max() <= 1e-7 * np.abs(ref).max()


def test_kinematics_against_the_reference(arm3):
    rng = np.random.default_rng(3)
    q = random_pose(arm3, rng)
    kin = arm3.kinematics(q)
    p, _, ang, _ = reference_bodies(arm3, q)
    tips = [p[:, k] for k in np.cumsum([sh.quadrature()[0].size + 1 for sh in arm3.link_modes]) - 1]
    np.testing.assert_allclose(kin["joints"][:, 1:], np.array(tips).T, atol=1e-14)
    np.testing.assert_allclose(kin["angles"][-1], ang[-1], atol=1e-14)
    assert kin["joints"].shape == (2, 4) and np.all(kin["joints"][:, 0] == 0)


def test_free_motion_conserves_energy(ds_arm):
    # DOP853 with rtol = atol = 1e-11 over 1 s (~10³ steps): the drift is bounded by
    # the local error tolerance times the number of steps, ≈ 1e-8 of the energy
    arm = ds_arm
    q0 = np.zeros(6)
    q0[2:] = [0.02, -0.005, 0.01, 0.002]
    qd0 = np.array([0.5, -1.0, 0.0, 0.0, 0.0, 0.0])
    zero = np.zeros(2)

    def rhs(t, x):
        return np.concatenate([x[6:], arm.acceleration(x[:6], x[6:], zero)])

    sol = solve_ivp(rhs, (0.0, 1.0), np.concatenate([q0, qd0]), method="DOP853",
                    rtol=1e-11, atol=1e-11, dense_output=False, t_eval=np.linspace(0, 1, 21))
    assert sol.success
    E = np.array([arm.energy(x[:6], x[6:]) for x in sol.y.T])
    assert np.abs(E - E[0]).max() <= 1e-8 * E[0]
    assert np.ptp(sol.y[0]) > 0.1           # the arm did move


def test_names_and_layouts():
    assert coordinate_names((2, 1)) == ("theta1", "theta2", "delta1_1", "delta1_2", "delta2_1")
    names = parameter_names((2,))
    assert names[:7] == ("l1", "mass1", "d1", "J1", "hub1", "m1", "I1")
    assert names[-3:] == ("K1_11", "K1_12", "K1_22")


def test_bad_input_is_refused(ds_arm):
    with pytest.raises(InputError, match="shape"):
        ds_arm.mass_matrix(np.zeros(5))
    with pytest.raises(InputError, match="tau"):
        ds_arm.acceleration(np.zeros(6), np.zeros(6), np.zeros(3))
    with pytest.raises(InputTypeError, match="BeamLink"):
        BeamArm.from_links([0.5])
    with pytest.raises(InputError, match="at least one link"):
        BeamArm.from_links([])
    link = BeamLink(0.5, 0.2, 1.0, 2)
    with pytest.raises(InputError, match="2 modes"):
        BeamArm.from_modes([link], [clamped_modes(0.5, 0.2, 1.0, 3)])
    with pytest.raises(InputError, match="another beam"):
        BeamArm.from_modes([link], [clamped_modes(0.6, 0.2, 1.0, 2)])
    with pytest.raises(InputError, match="modes"):
        parameter_names((2, 0))
    from zerodyn.symbolic.beam import derive_beam_arm
    assert derive_beam_arm([1]) is derive_beam_arm((1,))
    with pytest.raises(InputTypeError, match="modes"):
        derive_beam_arm(2)


def test_small_motions_follow_the_linearisation(ds_arm):
    # the nonlinear and the linearised arm from the same small start (rest at a bent
    # pose, deflected): their difference is second order in the amplitude ε, so the
    # relative difference grows like ε (doubling ε doubles it, ±25 %), and at
    # ε = 1e-3 it is below 1e-2
    from zerodyn.analysis.beam import linearise
    arm = ds_arm
    theta = np.array([0.3, -0.8])
    A, Bm = linearise(arm, theta).state_matrices()
    shape = np.array([0.0, 0.0, 1.0, -0.3, 0.5, 0.1])
    t = np.linspace(0.0, 0.5, 26)

    def rel_error(eps):
        x0 = np.concatenate([eps * shape, np.zeros(6)])
        base = np.concatenate([theta, np.zeros(10)])

        def rhs(_, x):
            return np.concatenate([x[6:], arm.acceleration(x[:6], x[6:], np.zeros(2))])

        nl = solve_ivp(rhs, (0, 0.5), base + x0, method="DOP853", rtol=1e-11, atol=1e-13,
                       t_eval=t).y - base[:, None]
        lin = solve_ivp(lambda _, x: A @ x, (0, 0.5), x0, method="DOP853", rtol=1e-11,
                        atol=1e-13, t_eval=t).y
        return np.abs(nl - lin).max() / np.abs(lin).max()

    e1, e2 = rel_error(1e-3), rel_error(2e-3)
    assert e1 <= 1e-2
    assert 1.5 <= e2 / e1 <= 2.5, (e1, e2)


def test_a_spring_mass_link_is_a_special_case_of_the_parameters():
    # The paper's spring-mass link (zerodyn.symbolic.model, eqs 1-7) is the assumed-
    # mode link with no beam mass, two "modes" (δ, φ) whose tip values are (1, 0) and
    # tip slopes (0, 1), and the springs of eq (4) as K. With the rotors removed
    # (Im = 0: the paper's rotor turns with the previous body plus N θ̇, zerodyn's
    # beam hub with its own link) the two derivations must give the same M, h and K
    # at any state: exact expressions, compared at random points to rounding.
    import sympy as sp

    from zerodyn.symbolic.beam import derive_beam_arm
    from zerodyn.symbolic.model import derive
    from zerodyn.symbolic.model import parameter_names as paper_names

    rng = np.random.default_rng(11)
    paper = derive(2)
    beam = derive_beam_arm((2, 2))
    l, m, I = [0.6, 0.4], [3.0, 1.0], [1.2e-2, 5e-3]  # noqa: E741
    springs = [(300.0, -40.0, 90.0), (200.0, -25.0, 60.0)]     # (Kb, Ke, Kd) of eq (4)
    pv = dict(zip(paper_names(2), l + m + I + [0.0, 0.0] + [1.0, 1.0]
                  + list(springs[0]) + list(springs[1])))
    bv = {}
    for i in range(2):
        j = i + 1
        bv |= {f"l{j}": l[i], f"mass{j}": 0.0, f"d{j}": 0.0, f"J{j}": 0.0, f"hub{j}": 0.0,
               f"m{j}": m[i], f"I{j}": I[i], f"v{j}_1": 0.0, f"v{j}_2": 0.0, f"w{j}_1": 0.0,
               f"w{j}_2": 0.0, f"phi{j}_1": 1.0, f"phi{j}_2": 0.0, f"dphi{j}_1": 0.0,
               f"dphi{j}_2": 1.0, f"M{j}_11": 0.0, f"M{j}_12": 0.0, f"M{j}_22": 0.0,
               f"K{j}_11": springs[i][0], f"K{j}_12": springs[i][1], f"K{j}_22": springs[i][2]}
    pvec = [pv[s.name] for s in paper.params]
    bvec = [bv[s.name] for s in beam.params]
    # eq (6): the (δ, φ) block is [[Kb, Ke], [Ke, Kd]]; paper order
    # [θ1 θ2 δ1 δ2 φ1 φ2], beam order [θ1 θ2 δ1 φ1 δ2 φ2]
    perm = [0, 1, 2, 4, 3, 5]
    fp = sp.lambdify([list(paper.q), list(paper.qd), list(paper.params)],
                     [paper.M, paper.h, paper.K], cse=True)
    fb = sp.lambdify([list(beam.q), list(beam.qd), list(beam.params)],
                     [beam.B, beam.c, beam.K], cse=True)
    for _ in range(3):
        x, xd = rng.normal(0, 0.3, 6), rng.normal(0, 1.0, 6)
        Mp, hp, Kp = (np.asarray(a, float) for a in fp(x, xd, pvec))
        Mb, cb, Kb = (np.asarray(a, float) for a in fb(x[perm], xd[perm], bvec))
        P = np.eye(6)[perm]
        np.testing.assert_allclose(P @ Mp @ P.T, Mb, atol=1e-13 * np.abs(Mp).max())
        np.testing.assert_allclose((P @ hp).ravel(), cb.ravel(), atol=1e-12 * np.abs(hp).max())
        np.testing.assert_allclose(P @ Kp @ P.T, Kb, atol=0)
