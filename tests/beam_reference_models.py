"""Independent discretisations of a clamped beam with a tip mass and inertia, for the
checks of the computed clamped-with-tip-load modes (tests only).

Neither uses the frequency equation: a Rayleigh–Ritz model with polynomial shapes
``ξ² P_j(2ξ − 1)`` (shifted Legendre times ξ², so clamped at ξ = x/l = 0), and a
finite-element model of Hermite cubic beam elements with consistent mass. Both give
upper bounds of the exact frequencies (Rayleigh's principle); the polynomial model
converges exponentially in the number of shapes, the element model as h⁴.
"""

import numpy as np
import scipy.linalg
from numpy.polynomial import Legendre


def ritz_frequencies(l, rho, EI, m_t, j_t, shapes):
    """Rayleigh–Ritz frequencies (rad/s, ascending) with ``shapes`` polynomials."""
    x2 = Legendre.identity(domain=[0, l]) ** 2
    basis = [Legendre.basis(j, domain=[0, l]) * x2 for j in range(shapes)]
    t, w = np.polynomial.legendre.leggauss(shapes + 8)
    x, w = l * (t + 1) / 2, w * l / 2
    phi = np.array([p(x) for p in basis])
    curv = np.array([p.deriv(2)(x) for p in basis])
    tip = np.array([p(l) for p in basis])
    slope = np.array([p.deriv(1)(l) for p in basis])
    M = rho * (phi * w) @ phi.T + m_t * np.outer(tip, tip) + j_t * np.outer(slope, slope)
    K = EI * (curv * w) @ curv.T
    return np.sqrt(scipy.linalg.eigh(K, M, eigvals_only=True))


def element_frequencies(l, rho, EI, m_t, j_t, elements):
    """Finite-element frequencies (rad/s, ascending), Hermite cubic elements."""
    h = l / elements
    me = rho * h / 420 * np.array([[156, 22 * h, 54, -13 * h],
                                   [22 * h, 4 * h * h, 13 * h, -3 * h * h],
                                   [54, 13 * h, 156, -22 * h],
                                   [-13 * h, -3 * h * h, -22 * h, 4 * h * h]])
    ke = EI / h ** 3 * np.array([[12, 6 * h, -12, 6 * h],
                                 [6 * h, 4 * h * h, -6 * h, 2 * h * h],
                                 [-12, -6 * h, 12, -6 * h],
                                 [6 * h, 2 * h * h, -6 * h, 4 * h * h]])
    n = 2 * (elements + 1)
    M, K = np.zeros((n, n)), np.zeros((n, n))
    for e in range(elements):
        s = slice(2 * e, 2 * e + 4)
        M[s, s] += me
        K[s, s] += ke
    M[-2, -2] += m_t
    M[-1, -1] += j_t
    M, K = M[2:, 2:], K[2:, 2:]
    return np.sqrt(scipy.linalg.eigh(K, M, eigvals_only=True))
