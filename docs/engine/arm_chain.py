"""The paper's arm through a user-given output chain (docs: output_chains.rst).

The controller's chain of eqs (11)–(17) with the force as an exogenous signal,
written with the arm's public functions only. Run it to compare the engine with the
arm-specific eq (34) (:class:`zerodyn.analysis.zero_dynamics.ZeroDynamicsModel`) at
t = 0, 1, 2, 3 s of the paper's task::

    PYTHONPATH=. python docs/engine/arm_chain.py
"""

import numpy as np

from zerodyn.control.flexible import hybrid_terms
from zerodyn.symbolic.chain import OutputChain


def arm_output_chain(controller, *, model="plant"):
    """The controller's output chain of eqs (11)–(17) as an engine OutputChain.

    State x = [q, q̇] (12), inputs τ, outputs r2 (base frame), exogenous
    w = (F, Ḟ, F̈) (6), η = [φ1 φ2 φ̇1 φ̇2] (states 4, 5, 10, 11). ``model`` picks
    the equation of motion that drives η: ``"plant"`` the real arm
    (``ArmModel.forward_dynamics``), ``"controller"`` the controller's own model
    (M0, J0, no h), as in ``ZeroDynamicsModel``.
    """
    arm = controller.arm
    C = controller.damping_matrix

    def split(x, w):
        return (np.ascontiguousarray(x[:6]), np.ascontiguousarray(x[6:]), w[:2], w[2:4],
                w[4:6])

    def coordinates(x, w):                   # (r2, ṙ2, r̈2, r⃛2) per output
        q, qd, F, Fd, _ = split(x, w)
        d = arm.dynamics(q, qd)
        t = hybrid_terms(arm, q, qd, F, Fd)
        levels = (d.tip, d.J @ qd, t.r2_ddot, t.r2_dddot)
        return np.array([lv[i] for i in range(2) for lv in levels])

    def top(x, w):                           # r2⁽⁴⁾ = a + b τ in the controller's model
        q, qd, F, Fd, Fdd = split(x, w)
        t = hybrid_terms(arm, q, qd, F, Fd)
        wv = t.w if C is None else t.w + t.M0_inv @ (C @ qd)
        return -t.J_tilde @ wv + t.J_F @ Fdd + t.v1, t.decoupling

    def plant(x, w):
        q, qd, F, _, _ = split(x, w)
        if model == "plant":
            acc = arm.forward_dynamics(q, qd, np.zeros(2), F)
            MinvD = np.linalg.solve(arm.dynamics(q, qd).M, arm.D)
        else:
            M0, _, _, J0, _, _ = arm.hybrid_terms(q)
            rhs = -arm.K @ q - J0.T @ F - (0.0 if C is None else C @ qd)
            acc, MinvD = np.linalg.solve(M0, rhs), np.linalg.solve(M0, arm.D)
        return np.concatenate([qd, acc]), np.vstack([np.zeros((6, 2)), MinvD])

    return OutputChain((4, 4), coordinates, top, plant, eta=[4, 5, 10, 11], nstates=12,
                       nexogenous=6, inputs=["tau1", "tau2"], outputs=["r2x", "r2y"],
                       exogenous=["Fx", "Fy", "Fx'", "Fy'", "Fx''", "Fy''"],
                       scales={"w": [10.0, 10.0, 100.0, 100.0, 1e3, 1e3]},
                       guess=np.concatenate([arm.x0, np.zeros(6)]), name="arm")


def per_output(ref):
    """The arm's jet (r2, ṙ2, r̈2, r⃛2, r2⁽⁴⁾) as per-output rows for the engine."""
    return [[*(ref.xi[2 * lv + i] for lv in range(4)), ref.r4[i]] for i in range(2)]



def main():
    from zerodyn.analysis.zero_dynamics import ZeroDynamicsModel
    from zerodyn.control.flexible import FlexibleHybridController
    from zerodyn.model import ArmModel
    from zerodyn.params import Params
    from zerodyn.trajectories import paper_force_trajectory, paper_position_trajectory

    ctl = FlexibleHybridController(ArmModel(Params()), paper_position_trajectory(),
                                   paper_force_trajectory())
    zm = ZeroDynamicsModel(ctl)
    zd = arm_output_chain(ctl).zero_dynamics()
    for t in (0.0, 1.0, 2.0, 3.0):
        ref = zm.reference(t)
        Z2 = zm.linearize(t, np.zeros(4), blocks=("Z2",))[1]
        pt = zd.at(np.zeros(4), reference=per_output(ref),
                   exogenous=np.concatenate([ref.F, ref.Fdot, ref.Fddot]))
        err = np.max(np.abs(pt.Z2 - Z2)) / np.max(np.abs(Z2))
        print(f"t = {t:.0f} s: poles {np.round(pt.poles, 4)}, margin σ_min(b) = "
              f"{pt.decoupling_margin:.4g}, |ΔZ2|/|Z2| vs eq (34) = {err:.1e}")


if __name__ == "__main__":
    main()
