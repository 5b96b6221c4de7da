"""A second derivation of the 3-link arm with :mod:`sympy.physics.mechanics`.

Built the same way as the 2-link peer (tests/test_model_peer.py), but in a loop over
the links: frames turned by θ and φ, tip points located by vector addition, bodies'
own kinetic energies (tip bodies and massless rotors: rotor i turned by Ni θi relative
to the tip body of link i − 1, the base for i = 1), joint torques applied between the
bodies they act on, the contact force at the last tip, and
:class:`~sympy.physics.mechanics.LagrangesMethod`. The stiffness enters as the generic
(Kb, Ke, Kd) of each link. M, K x, h, D and Jᵀ are separated from the forcing as in
the 2-link peer and compared with the compiled model at random states. In the slow
lane: the derivation takes about 30 s.
"""

from __future__ import annotations

import numpy as np
import pytest

sp = pytest.importorskip("sympy")
me = pytest.importorskip("sympy.physics.mechanics")

from zerodyn.model import ArmModel  # noqa: E402
from zerodyn.params import Link, Params  # noqa: E402

N_LINKS = 3


@pytest.fixture(scope="module")
def peer():
    n = N_LINKS
    th = me.dynamicsymbols(f"theta1:{n + 1}")
    de = me.dynamicsymbols(f"delta1:{n + 1}")
    ph = me.dynamicsymbols(f"phi1:{n + 1}")
    q = list(th) + list(de) + list(ph)
    qd = [v.diff(me.dynamicsymbols._t) for v in q]
    link = {k: sp.symbols(f"{k}1:{n + 1}", positive=True) for k in ("l", "m", "I", "Im", "N")}
    stiff = [sp.symbols(f"Kb{i} Ke{i} Kd{i}", real=True) for i in range(1, n + 1)]
    tau = sp.symbols(f"tau1:{n + 1}", real=True)
    Fx, Fy = sp.symbols("Fx Fy", real=True)

    base = me.ReferenceFrame("N")
    origin = me.Point("O")
    origin.set_vel(base, 0)
    prev_frame, prev_point, bodies, loads, points = base, origin, [], [], []
    for i in range(n):
        frame = prev_frame.orientnew(f"L{i}", "Axis", (th[i], prev_frame.z))   # link i
        tip_body = frame.orientnew(f"C{i}", "Axis", (ph[i], frame.z))
        rotor = prev_frame.orientnew(f"R{i}", "Axis", (link["N"][i] * th[i], prev_frame.z))
        point = prev_point.locatenew(f"P{i}", link["l"][i] * frame.x + de[i] * frame.y)
        point.set_vel(base, point.pos_from(origin).dt(base))
        bodies.append(me.RigidBody(f"tip{i}", point, tip_body, link["m"][i],
                                   (me.inertia(tip_body, 0, 0, link["I"][i]), point)))
        bodies.append(me.RigidBody(f"rotor{i}", prev_point, rotor, 0,
                                   (me.inertia(rotor, 0, 0, link["Im"][i]), prev_point)))
        # motor i drives link i against the body it sits on (base or tip body i - 1)
        loads += [(frame, tau[i] * base.z), (prev_frame, -tau[i] * base.z)]
        prev_frame, prev_point = tip_body, point
        points.append(point)
    loads.append((points[-1], -Fx * base.x - Fy * base.y))
    kinetic = sum(b.kinetic_energy(base) for b in bodies)
    potential = sum((kb * d**2 + 2 * ke * d * p + kd * p**2) / 2
                    for (kb, ke, kd), d, p in zip(stiff, de, ph))
    lagrange = me.LagrangesMethod(kinetic - potential, q, forcelist=loads, frame=base)
    lagrange.form_lagranges_equations()

    qs = sp.symbols(" ".join(f"q{i}" for i in range(3 * n)), real=True)
    qds = sp.symbols(" ".join(f"qd{i}" for i in range(3 * n)), real=True)
    subs_rates = dict(zip(qd, qds))
    subs_coords = dict(zip(q, qs))

    def plain(expr):
        return expr.xreplace(subs_rates).xreplace(subs_coords)

    pars = [v for k in ("l", "m", "I", "Im", "N") for v in link[k]] + [v for s in stiff
                                                                         for v in s]
    return dict(
        mass=sp.lambdify([qs, pars], plain(lagrange.mass_matrix), "numpy", cse=True),
        forcing=sp.lambdify([qs, qds, pars, tau, (Fx, Fy)], plain(lagrange.forcing),
                            "numpy", cse=True),
        energy=sp.lambdify([qs, qds, pars], [plain(kinetic), plain(potential)], "numpy",
                           cse=True))


def rel_err(got, want):
    return np.linalg.norm(got - want) / np.linalg.norm(want)


@pytest.mark.slow      # the 9-coordinate Lagrange derivation takes about 30 s
@pytest.mark.parametrize("model", ["decoupled", "cantilever"])
def test_three_link_equation_of_motion_matches_peer(peer, model):
    links = (Link(l=0.6, m=3.0, EI=288.8, I=1.2e-2, Im=1e-4, N=75.0),
             Link(l=0.5, m=1.5, EI=120.0, I=1.0e-2, Im=2e-4, N=60.0),
             Link(l=0.35, m=0.8, EI=41.4, I=2.22e-3, Im=1e-4, N=50.0))
    params = Params.with_links(links, extra_outputs=("theta2",), stiffness_model=model,
                               initial_joints=(0.6,))
    arm = ArmModel(params)
    p = arm.p                      # l, m, I, Im, N of every link, then Kb, Ke, Kd per link
    n, N = 3, 9
    rng = np.random.default_rng(31)
    zero_n, zero2, zeroN = np.zeros(n), np.zeros(2), np.zeros(N)
    for _ in range(8):
        q = np.r_[rng.uniform(-np.pi, np.pi, n), rng.normal(0, 1e-2, 2 * n)]
        qd = rng.normal(0, 1.0, N)
        dyn = arm.dynamics(q, qd)
        # the same tolerances and reasons as the 2-link peer
        assert rel_err(dyn.M, np.asarray(peer["mass"](q, p), float)) < 1e-10
        f_static = np.asarray(peer["forcing"](q, zeroN, p, zero_n, zero2), float).ravel()
        f_moving = np.asarray(peer["forcing"](q, qd, p, zero_n, zero2), float).ravel()
        assert rel_err(arm.K @ q, -f_static) < 1e-10
        assert rel_err(dyn.h, -(f_moving - f_static)) < 1e-9
        kin, pot = arm.energy(q, qd)
        kin_peer, pot_peer = (float(v) for v in peer["energy"](q, qd, p))
        assert abs(kin - kin_peer) <= 1e-12 * abs(kin_peer)
        assert abs(pot - pot_peer) <= 1e-12 * abs(pot_peer)
        tau, F = np.array([2.0, -3.0, 1.5]), np.array([5.0, 7.0])
        d_tau = np.asarray(peer["forcing"](q, zeroN, p, tau, zero2), float).ravel() - f_static
        d_F = np.asarray(peer["forcing"](q, zeroN, p, zero_n, F), float).ravel() - f_static
        assert rel_err(arm.D @ tau, d_tau) < 1e-9
        assert rel_err(-dyn.J.T @ F, d_F) < 1e-9
