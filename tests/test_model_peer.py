"""A second, independent derivation of eq (7) checked against the compiled model.

:mod:`zerodyn.symbolic.model` builds eqs (1)–(3) as coordinate vectors, writes
eq (5) as a formula and forms ``M`` and ``h`` from its derivatives. Here the same arm
is built a different way, with :mod:`sympy.physics.mechanics`:

* the tip points are located by vector addition in rotating frames — link 1 in a
  frame turned by θ1, link 2 in a frame turned by θ1 + θ2 + φ1 (eqs 1–3) — and
  their velocities come from the frame-aware time derivative of their positions;
* the kinetic energy is the sum of the bodies' own kinetic energies: two tip rigid
  bodies (mass m_i, inertia I_i, turned by θ1 + φ1 and θ1 + θ2 + φ1 + φ2) and two
  massless rotors (Im1 turned by N1 θ1 in the base; Im2 turned by N2 θ2 relative to
  the tip of link 1, where motor 2 sits), which gives eq (5) without writing it;
* the link stiffness of eq (4) is the inverse of the clamped-free beam's tip
  compliance, computed numerically here rather than taken from
  :meth:`zerodyn.params.Params.link_stiffness`;
* :class:`~sympy.physics.mechanics.LagrangesMethod` forms the equations, with the
  joint torques applied between the bodies they act on and the contact force
  applied at the tip point, so that ``D`` and ``Jᵀ`` come out of the partial
  velocities instead of being written down.

The method returns ``mass_matrix · ẍ = forcing`` with, by eq (7),
``forcing = D τ − Jᵀ F − h(x, ẋ) − K x``. Since ``h`` is quadratic in ẋ and the other
terms do not depend on ẋ, the terms are separated by evaluating ``forcing`` at
(ẋ = 0, τ = 0, F = 0), at (ẋ, 0, 0), and with τ or F switched on.

References
----------
Paper eqs (1)–(7); ERRATA.md, "Stiffness of a link (eq 4)".
"""

from __future__ import annotations

import numpy as np
import pytest

sp = pytest.importorskip("sympy")
me = pytest.importorskip("sympy.physics.mechanics")

from zerodyn.model import ArmModel  # noqa: E402
from zerodyn.params import Params  # noqa: E402

N_STATES = 24
LINK_PARAMETERS = ("l1", "l2", "m1", "m2", "I1", "I2", "Im1", "Im2", "N1", "N2")


@pytest.fixture(scope="module")
def peer():
    """The peer model, derived once and lambdified.

    Returns a dict of numeric functions ``mass(q, p)`` → (6, 6),
    ``forcing(q, qd, p, tau, F)`` → (6,) and ``energy(q, qd, p)`` → (kinetic,
    potential), where ``p`` is the 10 link parameters of
    :data:`LINK_PARAMETERS` followed by (Kb1, Ke1, Kd1, Kb2, Ke2, Kd2).
    """
    q = me.dynamicsymbols("theta1 theta2 delta1 delta2 phi1 phi2")
    th1, th2, d1, d2, ph1, ph2 = q
    qd = [v.diff(me.dynamicsymbols._t) for v in q]
    l1, l2, m1, m2, I1, I2, Im1, Im2, N1, N2 = link = sp.symbols(
        " ".join(LINK_PARAMETERS), positive=True)
    stiff = Kb1, Ke1, Kd1, Kb2, Ke2, Kd2 = sp.symbols("Kb1 Ke1 Kd1 Kb2 Ke2 Kd2", real=True)
    tau1, tau2, Fx, Fy = sp.symbols("tau1 tau2 Fx Fy", real=True)

    base = me.ReferenceFrame("N")
    link1 = base.orientnew("A", "Axis", (th1, base.z))          # b1 = A.x, a1 = A.y
    tip1 = base.orientnew("C1", "Axis", (th1 + ph1, base.z))    # tip body of link 1
    link2 = tip1.orientnew("B", "Axis", (th2, tip1.z))          # b2 = B.x, a2 = B.y
    tip2 = link2.orientnew("C2", "Axis", (ph2, link2.z))        # tip body of link 2
    rotor1 = base.orientnew("R1", "Axis", (N1 * th1, base.z))
    rotor2 = tip1.orientnew("R2", "Axis", (N2 * th2, tip1.z))

    origin = me.Point("O")
    origin.set_vel(base, 0)
    p1 = origin.locatenew("P1", l1 * link1.x + d1 * link1.y)    # eq (1)
    p2 = p1.locatenew("P2", l2 * link2.x + d2 * link2.y)        # eq (2)
    for point in (p1, p2):
        point.set_vel(base, point.pos_from(origin).dt(base))

    def body(name, point, frame, mass, izz):
        return me.RigidBody(name, point, frame, mass, (me.inertia(frame, 0, 0, izz), point))

    bodies = (body("tip1", p1, tip1, m1, I1), body("tip2", p2, tip2, m2, I2),
              body("rotor1", origin, rotor1, 0, Im1), body("rotor2", p1, rotor2, 0, Im2))
    kinetic = sum(b.kinetic_energy(base) for b in bodies)
    potential = (Kb1 * d1**2 + 2 * Ke1 * d1 * ph1 + Kd1 * ph1**2
                 + Kb2 * d2**2 + 2 * Ke2 * d2 * ph2 + Kd2 * ph2**2) / 2   # eq (6)

    # Joint 1 drives link 1 against the base; motor 2 sits on the tip body of link 1
    # and drives link 2, so its reaction acts on the tip body, not on link 1's root.
    # F is the force the tip exerts on the environment; the arm feels -F.
    loads = [(link1, tau1 * base.z), (base, -tau1 * base.z),
             (link2, tau2 * base.z), (tip1, -tau2 * base.z),
             (p2, -Fx * base.x - Fy * base.y)]
    lagrange = me.LagrangesMethod(kinetic - potential, q, forcelist=loads, frame=base)
    lagrange.form_lagranges_equations()

    qs = sp.symbols("theta1 theta2 delta1 delta2 phi1 phi2", real=True)
    qds = sp.symbols("theta1_d theta2_d delta1_d delta2_d phi1_d phi2_d", real=True)
    to_plain_rates = dict(zip(qd, qds))
    to_plain = dict(zip(q, qs))

    def plain(expr):
        return expr.xreplace(to_plain_rates).xreplace(to_plain)

    mass = plain(lagrange.mass_matrix)
    energies = [plain(kinetic), plain(potential)]
    forcing = plain(lagrange.forcing)
    assert not (mass.free_symbols | forcing.free_symbols) & set(q + qd)
    pars = list(link) + list(stiff)
    return dict(
        mass=sp.lambdify([qs, pars], mass, "numpy", cse=True),
        forcing=sp.lambdify([qs, qds, pars, (tau1, tau2), (Fx, Fy)], forcing, "numpy",
                            cse=True),
        energy=sp.lambdify([qs, qds, pars], energies, "numpy", cse=True),
    )


def beam_stiffness(EI, length, model):
    """(Kb, Ke, Kd) of one link, from the beam's tip compliance (ERRATA, eq 4).

    A clamped-free Euler–Bernoulli beam loaded at its tip by a force f along a_i and
    a moment n (both counter-clockwise positive, like δ_i and φ_i in eqs 1–3)
    deflects by δ = f l³/3EI + n l²/2EI and turns by φ = f l²/2EI + n l/EI.
    """
    c_ff, c_fn, c_nn = length**3 / (3 * EI), length**2 / (2 * EI), length / EI
    if model == "decoupled":
        return 1 / c_ff, 0.0, 1 / c_nn
    k = np.linalg.inv(np.array([[c_ff, c_fn], [c_fn, c_nn]]))
    return k[0, 0], k[0, 1], k[1, 1]


def peer_parameters(params: Params) -> np.ndarray:
    values = [getattr(params, name) for name in LINK_PARAMETERS]
    for EI, length in ((params.EI1, params.l1), (params.EI2, params.l2)):
        values.extend(beam_stiffness(EI, length, params.stiffness_model))
    return np.array(values, dtype=float)


def parameter_sets():
    """The paper's arm and two random arms, each with both stiffness models."""
    rng = np.random.default_rng(7101)
    sets = [Params()]
    for _ in range(2):
        sets.append(Params().replace(
            l1=rng.uniform(0.3, 1.2), l2=rng.uniform(0.3, 1.2),
            m1=rng.uniform(0.5, 6.0), m2=rng.uniform(0.2, 3.0),
            EI1=rng.uniform(20.0, 500.0), EI2=rng.uniform(10.0, 100.0),
            I1=rng.uniform(1e-3, 5e-2), I2=rng.uniform(1e-4, 1e-2),
            Im1=rng.uniform(1e-5, 1e-3), Im2=rng.uniform(1e-5, 1e-3),
            N1=rng.uniform(10.0, 150.0), N2=rng.uniform(10.0, 150.0)))
    return [(f"arm{i}-{model}", p.replace(stiffness_model=model))
            for i, p in enumerate(sets) for model in ("decoupled", "cantilever")]


PARAMETER_SETS = parameter_sets()


def random_states(seed, n=N_STATES):
    """Angles uniform in [-π, π], deflections ~1e-2 m or rad, rates O(1)."""
    rng = np.random.default_rng(seed)
    for _ in range(n):
        q = np.concatenate([rng.uniform(-np.pi, np.pi, 2), rng.normal(0.0, 1e-2, 4)])
        qd = rng.normal(0.0, 1.0, 6)
        yield q, qd


def rel_err(got, want):
    """Error relative to the norm of the reference (entries of M, h span several
    orders of magnitude, so an entrywise relative error would be meaningless for the
    small ones)."""
    return np.linalg.norm(got - want) / np.linalg.norm(want)


def _block_diag(k):
    kb1, ke1, kd1, kb2, ke2, kd2 = k
    return np.array([[kb1, ke1, 0, 0], [ke1, kd1, 0, 0], [0, 0, kb2, ke2], [0, 0, ke2, kd2]])


@pytest.mark.parametrize("name, params", PARAMETER_SETS, ids=[n for n, _ in PARAMETER_SETS])
def test_stiffness_matches_beam_compliance(name, params):
    # K is built from a handful of products; rounding only.
    np.testing.assert_allclose(
        ArmModel(params).K[np.ix_([2, 4, 3, 5], [2, 4, 3, 5])],
        _block_diag(peer_parameters(params)[10:]), rtol=1e-13, atol=0)


@pytest.mark.parametrize("name, params", PARAMETER_SETS, ids=[n for n, _ in PARAMETER_SETS])
def test_equation_of_motion_matches_peer(peer, name, params):
    model = ArmModel(params)
    p = peer_parameters(params)
    zero2, zero6 = np.zeros(2), np.zeros(6)
    seed = 1000 + [n for n, _ in PARAMETER_SETS].index(name)
    for q, qd in random_states(seed):
        dyn = model.dynamics(q, qd)
        # M: both sides are sums of O(max|M|) products of the same inputs, evaluated
        # in double precision along different expression trees; their difference is a
        # few ulps of the largest entry, so 1e-10 leaves a wide margin while still
        # catching any wrong term (the smallest physical entry, I2 ~ 1e-3 |M|, would
        # show up at 1e-3).
        M_peer = np.asarray(peer["mass"](q, p), dtype=float)
        assert rel_err(dyn.M, M_peer) < 1e-10, (name, q)
        np.testing.assert_allclose(dyn.M, dyn.M.T, rtol=0, atol=1e-14 * np.abs(dyn.M).max())

        f_static = np.asarray(peer["forcing"](q, zero6, p, zero2, zero2), float).ravel()
        f_moving = np.asarray(peer["forcing"](q, qd, p, zero2, zero2), float).ravel()
        # K x: forcing at rest is -K x. Its entries are products of stiffnesses up to
        # ~1e4 and deflections ~1e-2; the same rounding argument as for M.
        assert rel_err(model.K @ q, -f_static) < 1e-10, (name, q)
        # h: the difference of two forcings subtracts K x to leave h, and |h|/|K x|
        # goes down to ~1e-4 at these states; that cancellation costs up to ~4 of
        # the ~15 digits, hence 1e-9 rather than 1e-10.
        h_peer = -(f_moving - f_static)
        assert rel_err(dyn.h, h_peer) < 1e-9, (name, q, qd)
        # Eqs (5) and (6) themselves, as the sums of the bodies' energies and of
        # the springs' energies: rounding only.
        kin, pot = model.energy(q, qd)
        kin_peer, pot_peer = (float(v) for v in peer["energy"](q, qd, p))
        assert abs(kin - kin_peer) <= 1e-12 * abs(kin_peer), (name, q, qd)
        assert abs(pot - pot_peer) <= 1e-12 * abs(pot_peer), (name, q)
        # h is quadratic in the rates: none at rest.
        assert np.abs(model.dynamics(q, zero6).h).max() == 0.0

        # The loads enter linearly: D τ and -Jᵀ F, with D and J from the partial
        # velocities of the peer model.
        tau = np.array([2.0, -3.0])
        F = np.array([5.0, 7.0])
        d_tau = np.asarray(peer["forcing"](q, zero6, p, tau, zero2), float).ravel() - f_static
        d_F = np.asarray(peer["forcing"](q, zero6, p, zero2, F), float).ravel() - f_static
        # same subtraction of K x as for h
        assert rel_err(model.D @ tau, d_tau) < 1e-9, (name, q)
        assert rel_err(-dyn.J.T @ F, d_F) < 1e-9, (name, q)


def test_mass_matrix_ignores_stiffness_model(peer):
    """M does not involve K: both stiffness models give the same M, and so does the
    peer model with its own stiffness values swapped for zeros."""
    base = Params()
    a, b = ArmModel(base.replace(stiffness_model="decoupled")), ArmModel(
        base.replace(stiffness_model="cantilever"))
    p = peer_parameters(base)
    p_nostiff = p.copy()
    p_nostiff[10:] = 0.0
    for q, _ in random_states(77, n=5):
        np.testing.assert_array_equal(a.dynamics(q, np.zeros(6)).M, b.dynamics(q, np.zeros(6)).M)
        np.testing.assert_array_equal(peer["mass"](q, p), peer["mass"](q, p_nostiff))
