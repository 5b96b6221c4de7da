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


def chain_frequencies(links, elements, *, hinged):
    """Finite-element frequencies (rad/s, ascending) of a straight chain of beam links
    (:class:`~zerodyn.symbolic.beam_modes.BeamLink`), the linearisation at the
    straight pose written without the assumed modes.

    ``hinged=False``: every joint locked (link 1 clamped at the base, the slopes
    continuous at each joint). ``hinged=True``: zero torque, each joint a hinge that
    carries its hub's inertia on the outer link's slope (the base hinge turns
    freely); the n rigid-body modes (at 0) are dropped. Tip masses sit on the
    joint's displacement, tip inertias on the inner link's slope.
    """
    n_links = len(links)
    # displacement dofs: one per node, the joints shared; slope dofs: one per node,
    # the joints shared when locked and doubled when hinged
    index_w = [list(range(i * elements, (i + 1) * elements + 1)) for i in range(n_links)]
    s_count = n_links * elements + 1
    slopes = []
    for i in range(n_links):
        if i and not hinged:
            ids = [slopes[-1][-1]] + list(range(s_count, s_count + elements))
            s_count += elements
        else:
            ids = list(range(s_count, s_count + elements + 1))
            s_count += elements + 1
        slopes.append(ids)
    n = s_count
    M, K = np.zeros((n, n)), np.zeros((n, n))
    for i, lk in enumerate(links):
        h = lk.l / elements
        me = lk.rho * h / 420 * np.array([[156, 22 * h, 54, -13 * h],
                                          [22 * h, 4 * h * h, 13 * h, -3 * h * h],
                                          [54, 13 * h, 156, -22 * h],
                                          [-13 * h, -3 * h * h, -22 * h, 4 * h * h]])
        ke = lk.EI / h ** 3 * np.array([[12, 6 * h, -12, 6 * h],
                                        [6 * h, 4 * h * h, -6 * h, 2 * h * h],
                                        [-12, -6 * h, 12, -6 * h],
                                        [6 * h, 2 * h * h, -6 * h, 4 * h * h]])
        for e in range(elements):
            d = [index_w[i][e], slopes[i][e], index_w[i][e + 1], slopes[i][e + 1]]
            M[np.ix_(d, d)] += me
            K[np.ix_(d, d)] += ke
        M[index_w[i][-1], index_w[i][-1]] += lk.m
        M[slopes[i][-1], slopes[i][-1]] += lk.I
        M[slopes[i][0], slopes[i][0]] += lk.hub_inertia
    keep = [d for d in range(n) if d != 0 and (hinged or d != slopes[0][0])]
    M, K = M[np.ix_(keep, keep)], K[np.ix_(keep, keep)]
    lam = scipy.linalg.eigh(K, M, eigvals_only=True)
    if hinged:
        lam = lam[n_links:]
    return np.sqrt(np.clip(lam, 0, None))


def _pde_output_alpha(b, mu):
    """The α at which s = jω (b = βl, β⁴ = ρω²/EI) is a zero of y = θ + α w(l)/l, for
    the beam equation itself on its hub, with a free end carrying a point mass μρl.

    The total displacement u = A sin βx + B cos βx + C sinh βx + D cosh βx satisfies
    u(0) = 0, the free-end conditions and the output constraint
    (1 − α) u'(0) + α u(l)/l = 0. Only that last row depends on α, linearly, so the
    determinant is d0 + α d1 and the zero sits at α = −d0/d1. The hub inertia does
    not enter: the hub's equation only fixes the torque.
    """
    s, c, sh, ch = np.sin(b), np.cos(b), np.sinh(b), np.cosh(b)
    rows = [[0, 1, 0, 1],
            [-s, -c, sh, ch],
            [-c + b * mu * s, s + b * mu * c, ch + b * mu * sh, sh + b * mu * ch]]
    d0 = np.linalg.det(np.array(rows + [[1, 0, 1, 0]]))
    d1 = np.linalg.det(np.array(rows + [[s / b - 1, c / b, sh / b - 1, ch / b]]))
    return -d0 / d1


def beam_equation_alpha_star(l, rho, EI, payload=0.0):
    """α* of y = θ + α w(l)/l for the beam equation itself (no modal truncation).

    As α grows from 0 the two lowest imaginary zero pairs move toward each other
    (from the first two clamped frequencies) and meet at α*: the maximum of the
    zero locus α(ω) between them. Returns ``(alpha_star, omega)`` (rad/s), the
    maximum found by a bounded scalar search to 1e-12 in b (α is stationary there,
    so α* is accurate to rounding).
    """
    from scipy.optimize import minimize_scalar
    mu = payload / (rho * l)
    b1, b2 = (np.sqrt(w / np.sqrt(EI / (rho * l ** 4)))
              for w in _clamped_pair(l, rho, EI, payload))
    res = minimize_scalar(lambda b: -_pde_output_alpha(b, mu), bounds=(b1, b2),
                          method="bounded", options={"xatol": 1e-12})
    return float(-res.fun), float(res.x ** 2 * np.sqrt(EI / (rho * l ** 4)))


def _clamped_pair(l, rho, EI, payload):
    from zerodyn.symbolic.beam_modes import clamped_modes
    return clamped_modes(l, rho, EI, 2, tip_mass=payload).frequencies_rad_s


def beam_equation_tip_zeros(l, rho, EI, count):
    """The real zeros σ > 0 (rad/s) of the tip output y = θ + w(l)/l = u(l)/l of the
    beam equation itself on its hub, free end, no payload.

    With y ≡ 0 and s = σ real, EI u'''' = −ρσ² u: u is a combination of
    Re, Im e^{κ(±1 + j)x} with 4κ⁴ = ρσ²/EI, and u(0) = u(l) = u''(l) = u'''(l) = 0
    (the hub inertia does not enter). The determinant, scaled by e^{2κl} κ⁵, is
    bracketed on a grid and refined with brentq.
    """
    from scipy.optimize import brentq

    def det(k):
        lams = (k * (1 + 1j), k * (-1 + 1j))

        def row(x, n):
            out = []
            for lam in lams:
                v = lam ** n * np.exp(lam * x)
                out += [v.real, v.imag]
            return out

        A = np.array([row(0.0, 0), row(l, 0), row(l, 2), row(l, 3)])
        return np.linalg.det(A) / np.exp(2 * k * l) / k ** 5

    grid = np.linspace(0.1 / l, (count + 2) * np.pi / l, 400 * (count + 2))
    vals = [det(k) for k in grid]
    roots = [brentq(det, a, b, xtol=1e-14) for a, b, fa, fb
             in zip(grid[:-1], grid[1:], vals[:-1], vals[1:]) if fa * fb < 0]
    return np.array([2 * k * k * np.sqrt(EI / rho) for k in roots[:count]])
