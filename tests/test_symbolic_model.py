"""The symbolic state equation (25) agrees with the compiled forward dynamics."""

import numpy as np
import sympy as sp

from zerodyn.model import ArmModel
from zerodyn.params import Params
from zerodyn.symbolic.model import PARAMETER_NAMES, derive, state_equation


def test_state_equation_matches_compiled_dynamics():
    m = derive()
    se = state_equation(m)
    arm = ArmModel(Params(stiffness_model="cantilever"))
    args = list(se.X) + list(se.F) + list(m.params)
    fE = sp.lambdify(args, se.E, "numpy")
    ff = sp.lambdify(args, se.f, "numpy")
    fB = sp.lambdify(args, se.B, "numpy")
    rng = np.random.default_rng(3)
    for _ in range(10):
        X = np.r_[arm.x0 + np.r_[0, 0, rng.normal(0, 1e-2, 4)], rng.normal(0, 1, 6)]
        F, tau = rng.normal(0, 5, 2), rng.normal(0, 2, 2)
        a = list(X) + list(F) + list(arm.p)
        Xdot = np.linalg.solve(fE(*a), np.ravel(ff(*a)) + fB(*a) @ tau)
        ref = arm.forward_dynamics(X[:6], X[6:], tau, F, damping=False)
        assert np.allclose(Xdot[:6], X[6:], rtol=0, atol=0)
        assert np.allclose(Xdot[6:], ref, rtol=1e-10, atol=1e-10 * np.abs(ref).max())
    assert len(m.params) == len(PARAMETER_NAMES)


def test_paper_form_drops_coriolis():
    m = derive()
    se = state_equation(m, coriolis=False)
    assert se.f[6:, 0] == -(m.J.T * se.F + m.K * m.q)
