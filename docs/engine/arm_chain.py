"""The paper's arm through a user-given output chain (docs: output_chains.rst).

The controller's chain of eqs (11)–(17) with the force as an exogenous signal is
:meth:`zerodyn.analysis.zero_dynamics.ZeroDynamicsModel.output_chain`: the same
functions (``output_jet``, ``top``, ``plant``) that the arm's eq (34) evaluates. Run
this script to compare the general engine with eq (34) at t = 0, 1, 2, 3 s of the
paper's task::

    PYTHONPATH=. python docs/engine/arm_chain.py
"""

import numpy as np

from zerodyn.analysis.zero_dynamics import ZeroDynamicsModel


def arm_output_chain(controller, *, model="plant"):
    """The controller's output chain of eqs (11)–(17) as an engine OutputChain.

    State x = [q, q̇] (12), inputs τ, outputs r2 (base frame), exogenous
    w = (F, Ḟ, F̈) (6), η = [φ1 φ2 φ̇1 φ̇2] (states 4, 5, 10, 11). ``model`` picks
    the equation of motion that drives η: ``"plant"`` the real arm
    (``ArmModel.forward_dynamics``), ``"controller"`` the controller's own model
    (M0, J0, no h), as in ``ZeroDynamicsModel``.
    """
    return ZeroDynamicsModel(controller, model=model).output_chain()


def main():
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
        Z2 = zm.linearize(t, np.zeros(4), blocks=("Z2",)).Z2
        pt = zd.at(np.zeros(4), reference=ref.per_output(), exogenous=ref.exogenous)
        err = np.max(np.abs(pt.Z2 - Z2)) / np.max(np.abs(Z2))
        print(f"t = {t:.0f} s: poles {np.round(pt.poles, 4)}, margin σ_min(b) = "
              f"{pt.decoupling_margin:.4g}, |ΔZ2|/|Z2| vs eq (34) = {err:.1e}")


if __name__ == "__main__":
    main()
