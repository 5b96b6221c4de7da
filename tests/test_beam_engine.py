"""The beam arm through the public zero-dynamics engine (MechanicalSystem).

The arm's symbolic model with its numbers substituted is handed to
:class:`zerodyn.symbolic.mechanical.MechanicalSystem` with the output
y = θ + α w(l)/l; the engine's zeros at rest (its zero-dynamics route: relative
degree, normal form, linearised zero dynamics) must be control.zeros of the
linearised arm, the set the analysis of zerodyn.analysis.beam uses.
"""

import control
import numpy as np
import pytest
import sympy as sp
from scipy.optimize import linear_sum_assignment

from zerodyn.analysis.beam import linear_system, output_matrix
from zerodyn.symbolic.beam import BeamArm, derive_beam_arm
from zerodyn.symbolic.beam_modes import BeamLink
from zerodyn.symbolic.mechanical import MechanicalSystem


@pytest.fixture(scope="module")
def arm():
    return BeamArm.from_links([BeamLink(0.5, 0.2, 1.0, 2, hub=0.1, m=0.02, I=1e-5)])


@pytest.mark.parametrize("alpha", [0.0, 0.5, 1.0, -1.0])
def test_engine_zeros_at_rest_are_the_linearised_arms(arm, alpha):
    sym = derive_beam_arm(arm.modes)
    values = dict(zip(sym.params, (sp.Float(v) for v in arm.parameter_values)))
    C = output_matrix(arm, alpha)
    y = [sum(sp.Float(C[0, j]) * sym.q[j] for j in range(arm.n_coordinates))]
    system = MechanicalSystem(sym.B.xreplace(values), (sym.c + sym.K * sym.q).xreplace(values),
                              sp.Matrix(arm.input_matrix), list(sym.q), y,
                              velocities=list(sym.qd))
    got = system.zeros(np.zeros(2 * arm.n_coordinates))
    assert got.route == "zero_dynamics"
    want = control.zeros(linear_system(arm, alpha))
    a, b = np.asarray(got.zeros, complex), np.asarray(want, complex)
    assert a.shape == b.shape
    cost = np.abs(a[:, None] - b[None, :])
    i, j = linear_sum_assignment(cost)
    # two computations of well-separated zeros (condition ≤ 1e4): 1e-9 of their size
    assert np.all(cost[i, j] <= 1e-9 * np.abs(b[j])), (a, b)
