"""Arms of 4 and 6 links against an independent derivation, and their zero dynamics.

The peer is built with :mod:`sympy.physics.mechanics` as in tests/test_model_peer_nlink.py
(frames turned by θ and φ, tip points located by vector addition, tip bodies and
rotors as rigid bodies), but without ``LagrangesMethod``, whose expansion is what made
the old derivation slow: only the kinetic energy T(x, ẋ) of the bodies, the potential
V(x) and the tip position are formed and lambdified. Since T is a quadratic form in ẋ,
M follows from T exactly by polarisation (M_ii = 2 T(e_i), M_ij = T(e_i + e_j) −
T(e_i) − T(e_j)); K likewise from V; J is the tip point's partial velocities. The
compiled kernels (a different derivation: blocks and forward-mode derivatives, see
:mod:`zerodyn.symbolic.kernels`) must agree to the rounding of the peer's own
evaluation (1e-12 relative: sums of at most a few hundred terms of size |M|).

The energy balance: free motion of the compiled eq (7) (no torque, no contact, no
damping) keeps T + V to the integrator's tolerance.

At rest with no contact force, the frozen zero-dynamics poles are the invariant zeros
(python-control's ``zeros``) of the arm linearised at x0 with the task's outputs, as
tests/test_zero_dynamics_nlink.py shows for 2 and 3 links; here for 4 links, from a
config written in this file. The 6-link arm is built from a config written in this
file and ``zerodyn model`` runs on it (``zerodyn poles`` refuses every 6-link task of
this family that was tried: the decoupling matrix of the held joints becomes singular
along the paper's path, so the poles are checked on the 4-link arm).
"""

from __future__ import annotations

import json

import numpy as np
import pytest
from scipy.integrate import solve_ivp

sp = pytest.importorskip("sympy")
me = pytest.importorskip("sympy.physics.mechanics")
control = pytest.importorskip("control")

from zerodyn.control.outputs import extra_outputs  # noqa: E402
from zerodyn.model import ArmModel  # noqa: E402
from zerodyn.params import Link, Params, load_params  # noqa: E402

from sets import assert_same_set  # noqa: E402


def _links(n):
    """Link i of an n-link arm: decreasing lengths, masses and stiffness."""
    return tuple(Link(l=0.6 * 0.8 ** i, m=3.0 * 0.7 ** i, EI=288.8 * 0.6 ** i,
                      I=1.2e-2 * 0.6 ** i, Im=1e-4 * (1 + 0.1 * i), N=75.0 - 5 * i)
                 for i in range(n))


def _peer(n):
    th = me.dynamicsymbols(f"theta1:{n + 1}")
    de = me.dynamicsymbols(f"delta1:{n + 1}")
    ph = me.dynamicsymbols(f"phi1:{n + 1}")
    q = list(th) + list(de) + list(ph)
    qd = [v.diff(me.dynamicsymbols._t) for v in q]
    link = {k: sp.symbols(f"{k}1:{n + 1}", positive=True) for k in ("l", "m", "I", "Im", "N")}
    stiff = [sp.symbols(f"Kb{i} Ke{i} Kd{i}", real=True) for i in range(1, n + 1)]
    base = me.ReferenceFrame("N")
    origin = me.Point("O")
    origin.set_vel(base, 0)
    prev_frame, prev_point, bodies = base, origin, []
    for i in range(n):
        frame = prev_frame.orientnew(f"L{i}", "Axis", (th[i], prev_frame.z))
        tip_body = frame.orientnew(f"C{i}", "Axis", (ph[i], frame.z))
        rotor = prev_frame.orientnew(f"R{i}", "Axis", (link["N"][i] * th[i], prev_frame.z))
        point = prev_point.locatenew(f"P{i}", link["l"][i] * frame.x + de[i] * frame.y)
        point.set_vel(base, point.pos_from(origin).dt(base))
        bodies.append(me.RigidBody(f"tip{i}", point, tip_body, link["m"][i],
                                   (me.inertia(tip_body, 0, 0, link["I"][i]), point)))
        bodies.append(me.RigidBody(f"rotor{i}", prev_point, rotor, 0,
                                   (me.inertia(rotor, 0, 0, link["Im"][i]), prev_point)))
        prev_frame, prev_point = tip_body, point
    kinetic = sum(b.kinetic_energy(base) for b in bodies)
    potential = sum((kb * d**2 + 2 * ke * d * p + kd * p**2) / 2
                    for (kb, ke, kd), d, p in zip(stiff, de, ph))
    tip = prev_point.pos_from(origin)
    tip_xy = [tip.dot(base.x), tip.dot(base.y)]
    partial = prev_point.partial_velocity(base, *qd)
    jac = [[v.dot(base.x) for v in partial], [v.dot(base.y) for v in partial]]
    qs = sp.symbols(f"q0:{3 * n}", real=True)
    qds = sp.symbols(f"qd0:{3 * n}", real=True)
    subs = {**dict(zip(qd, qds)), **dict(zip(q, qs))}

    def plain(expr):
        return sp.sympify(expr).xreplace(subs)

    pars = [v for k in ("l", "m", "I", "Im", "N") for v in link[k]] + [v for s in stiff
                                                                         for v in s]
    f = dict(kinetic=sp.lambdify([qs, qds, pars], plain(kinetic), "numpy", cse=True),
             potential=sp.lambdify([qs, pars], plain(potential), "numpy", cse=True),
             tip=sp.lambdify([qs, pars], [plain(e) for e in tip_xy], "numpy", cse=True),
             jac=sp.lambdify([qs, pars], [[plain(e) for e in row] for row in jac], "numpy",
                             cse=True))
    return f


def _polarised(quadratic, N):
    """The symmetric matrix of a quadratic form Q(v) = ½ vᵀAv from its values."""
    E = np.eye(N)
    diag = np.array([quadratic(E[i]) for i in range(N)])
    A = np.diag(2 * diag)
    for i in range(N):
        for j in range(i):
            A[i, j] = A[j, i] = quadratic(E[i] + E[j]) - diag[i] - diag[j]
    return A


@pytest.mark.slow      # lambdifying the peer's energies takes about 40 s (4) / 2 min (6)
@pytest.mark.parametrize("n", [4, 6])
def test_mass_stiffness_jacobian_and_energies_match_a_mechanics_peer(n):
    peer = _peer(n)
    arm = ArmModel(Params.with_links(_links(n), extra_outputs=tuple(
        f"theta{i}" for i in range(2, n)), initial_joints=(0.0,) * (n - 3) + (0.6,)))
    p, N = arm.p, arm.nq
    rng = np.random.default_rng(40 + n)
    states = [arm.x0] + [np.r_[rng.uniform(-np.pi, np.pi, n), rng.normal(0, 2e-2, 2 * n)]
                         for _ in range(4)]
    for q in states:
        qd = rng.normal(0, 1.0, N)
        M_peer = _polarised(lambda v: float(peer["kinetic"](q, v, p)), N)
        M = arm.mass_matrix(q)
        # polarisation: differences of energies of size ½|M|·|v|², so the peer's M has
        # rounding of a few ε·max|M| times the number of terms of T (< 1e3 here)
        assert np.max(np.abs(M - M_peer)) <= 1e-12 * np.abs(M_peer).max()
        K_peer = _polarised(lambda v: float(peer["potential"](v, p)), N)
        np.testing.assert_allclose(arm.K, K_peer, rtol=0, atol=1e-12 * np.abs(K_peer).max())
        J_peer = np.asarray(peer["jac"](q, p), float)
        np.testing.assert_allclose(arm.jacobian(q), J_peer, rtol=0,
                                   atol=1e-13 * np.abs(J_peer).max())
        np.testing.assert_allclose(arm.tip_position(q), peer["tip"](q, p), rtol=0, atol=1e-14)
        kin, pot = arm.energy(q, qd)
        assert kin == pytest.approx(float(peer["kinetic"](q, qd, p)), rel=1e-12)
        assert pot == pytest.approx(float(peer["potential"](q, p)), rel=1e-12, abs=1e-300)


@pytest.mark.parametrize("n", [4, 6])
def test_free_motion_keeps_the_energy(n):
    arm = ArmModel(Params.with_links(_links(n), extra_outputs=tuple(
        f"theta{i}" for i in range(2, n)), initial_joints=(0.0,) * (n - 3) + (0.6,)))
    N = arm.nq
    rng = np.random.default_rng(7 * n)
    X0 = np.r_[arm.x0 + np.r_[np.zeros(n), rng.normal(0, 1e-3, 2 * n)],
               rng.normal(0, 0.3, N)]
    tau, F = np.zeros(n), np.zeros(2)

    def f(t, X):
        return np.r_[X[N:], arm.forward_dynamics(X[:N], X[N:], tau, F, damping=False)]

    sol = solve_ivp(f, (0.0, 0.05), X0, method="DOP853", rtol=1e-11, atol=1e-13,
                    dense_output=False, t_eval=np.linspace(0, 0.05, 11))
    assert sol.success
    E = np.array([sum(arm.energy(X[:N], X[N:])) for X in sol.y.T])
    # the integrator's local tolerance 1e-11 relative, over about 1e3 steps
    assert np.max(np.abs(E - E[0])) <= 1e-7 * E[0]
    # and the motion is not trivial: the energy moved between T and V
    kin = np.array([arm.energy(X[:N], X[N:])[0] for X in sol.y.T])
    assert np.ptp(kin) > 1e-3 * E[0]


FOUR_LINKS = """
[arm]
stiffness_model = "decoupled"
{links}
[task]
extra_outputs = ["theta2", "theta3"]
extra_changes = [0.0, 0.0]
initial_joints = [-0.15, 0.6]
"""


def _config(links, template, path):
    text = "".join("\n[[arm.links]]\n" + "".join(f"{k} = {v!r}\n" for k, v in L.items())
                   for L in links)
    path.write_text(template.format(links=text))
    return str(path)


def _tool_links(n):
    """The three-link arm's shoulder and forearm, its tool link split into n − 2."""
    k = n - 2
    return ([dict(l=0.6, m=3.0, EI=288.8, I=1.2e-2, Im=1e-4, N=75.0),
             dict(l=0.5, m=1.5, EI=120.0, I=1.0e-2, Im=1e-4, N=75.0)]
            + [dict(l=0.35 / k, m=0.8 / k, EI=41.4, I=2.22e-3 / k, Im=1e-4, N=50.0)
               for _ in range(k)])


def test_four_link_zero_dynamics_poles_at_rest_are_the_invariant_zeros(tmp_path):
    from zerodyn.analysis.stability import zero_dynamics_study

    params = load_params(_config(_tool_links(4), FOUR_LINKS, tmp_path / "four.toml"))
    arm = ArmModel(params)
    n, N = arm.n_links, arm.nq
    poles0 = zero_dynamics_study(params, points=3, sampled_points=1).frozen.poles[0]
    M0, _, _, J0, _, _ = arm.hybrid_terms(arm.x0)
    Mi = np.linalg.inv(M0)
    A = np.block([[np.zeros((N, N)), np.eye(N)], [-Mi @ arm.K, np.zeros((N, N))]])
    B = np.vstack([np.zeros((N, n)), Mi @ arm.D])
    C = np.vstack([J0] + [e.c for e in extra_outputs(params.extra_outputs, n)])
    C = np.hstack([C, np.zeros_like(C)])
    zeros = control.zeros(control.ss(A, B, C, np.zeros((n, n))))
    assert zeros.size == poles0.size == 2 * N - (4 + 4 + 2 * (n - 2))
    # the same tolerance and reason as the 2- and 3-link test
    assert_same_set(poles0, zeros, atol=1e-9 * np.abs(zeros).max())


SIX_LINKS = """
[arm]
stiffness_model = "decoupled"
{links}
[task]
extra_outputs = ["theta2", "theta3", "theta4", "theta5"]
extra_changes = [0.0, 0.0, 0.0, 0.0]
initial_joints = [0.15, 0.15, 0.15, 1.0]
"""


def test_six_link_arm_from_a_config_builds_and_reports_its_model(tmp_path, capsys):
    from zerodyn.cli import main

    path = _config(_tool_links(6), SIX_LINKS, tmp_path / "six.toml")
    assert main(["model", "--config", path, "--json"]) == 0
    out = json.loads(capsys.readouterr().out)
    M = np.array(out["mass_matrix"])
    assert M.shape == (18, 18)
    np.testing.assert_array_equal(M, M.T)            # the Gram step is symmetric exactly
    assert np.linalg.eigvalsh(M).min() > 0
    assert out["relative_degrees"] == [4, 4, 2, 2, 2, 2]
    assert out["tip_position_m"] == pytest.approx([1.2, -0.3], abs=1e-12)
