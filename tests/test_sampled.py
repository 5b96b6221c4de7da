"""The zero-order-hold discretisation of :mod:`zerodyn.analysis.sampled` against
closed forms."""

import numpy as np

from zerodyn.analysis.sampled import zoh


def test_zoh_of_a_diagonal_system_is_exp_and_its_integral():
    a = np.array([-3.0, 0.5, 2.0])
    B = np.array([[1.0, 0.0], [2.0, -1.0], [0.0, 4.0]])
    T = 0.1
    Ad, Bd = zoh(np.diag(a), B, T)
    np.testing.assert_allclose(Ad, np.diag(np.exp(a * T)), rtol=1e-13, atol=1e-15)
    np.testing.assert_allclose(Bd, ((np.exp(a * T) - 1) / a)[:, None] * B, rtol=1e-13)


def test_zoh_of_the_double_integrator():
    T = 2e-3
    Ad, Bd = zoh([[0.0, 1.0], [0.0, 0.0]], [[0.0], [1.0]], T)
    np.testing.assert_allclose(Ad, [[1.0, T], [0.0, 1.0]], rtol=1e-14, atol=1e-16)
    np.testing.assert_allclose(Bd, [[T * T / 2], [T]], rtol=1e-13)
