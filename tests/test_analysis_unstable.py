"""Unstable zero dynamics are reported as such, not as a failure.

With (N2 − 1)·Im2 > I1 the link-1 pair of the closed form becomes real (the motor-2
rotor's momentum outweighs the tip body's inertia): ω² = k1/(I1 − (N2 − 1)Im2) < 0.
"""

import numpy as np

from zerodyn.analysis.ltv import transition_growth
from zerodyn.analysis.stability import zero_dynamics_study
from zerodyn.params import Params


def test_real_pole_pair_gives_unstable_verdict():
    p = Params(Im2=3e-4)
    st = zero_dynamics_study(p, points=21, sampled_points=3)
    assert st.linearization.z_reference == "zero"
    k1 = p.EI1 / p.l1
    sigma = np.sqrt(k1 / ((p.N2 - 1) * p.Im2 - p.I1))     # closed form of the real pair
    assert abs(st.frozen.max_real_part / sigma - 1) < 0.1
    assert st.verdict == st.frozen_verdict == st.sampled_verdict == "unstable"
    assert np.isfinite(st.growth.ftle) and abs(st.growth.ftle / sigma - 1) < 0.1


def test_transition_growth_does_not_overflow():
    t = np.linspace(0, 4, 41)
    A = np.repeat(np.array([[[300.0, 0.0], [0.0, -1.0]]]), t.size, axis=0)
    g = transition_growth(t, A)
    assert abs(g.ftle - 300.0) < 1e-9
    assert np.all(np.isfinite(g.log_norms)) and g.log_norms[-1] > 700
