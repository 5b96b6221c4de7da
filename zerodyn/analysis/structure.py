"""Input–output structure of the arm with the tip as output, as computed facts.

The relative degree of eqs (8)–(15) rests on three matrices:

* J M⁻¹ D, the coefficient of τ in r̈2 (eq 10): rank 1 for the spring-mass model at a
  deflected state, and zero at zero deflection — the paper's "first order small";
* J̃_P M0⁻¹ D, the coefficient of τ in r2⁽⁴⁾ under approximations 5–6 (eq 15): rank 2
  away from singular configurations, so the relative degree is (4, 4);
* with structural damping C_d in the controller's model, eq (11) becomes
  r̈2 ≈ −J0 M0⁻¹(J0ᵀF + Kx + C_d ẋ) and τ appears already in r2⁽³⁾ with coefficient
  −J0 M0⁻¹ C_d M0⁻¹ D, of rank 2: the relative degree drops to (3, 3) and the
  zero dynamics would have dimension 6, not 4. zerodyn therefore keeps C_d out of
  eq (11) (see :class:`zerodyn.control.flexible.FlexibleHybridController`).

Ranks are decided by singular values relative to the largest one (``rtol``).
:func:`linear_zero_dynamics_poles` gives an independent check of the frozen-time
zero-dynamics poles at rest: the invariant zeros (``control.zeros``) of the
linearised approximate model with the tip as output.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from zerodyn.control.terms import hybrid_terms
from zerodyn.model import ArmModel

__all__ = ["StructureFacts", "input_output_structure", "linear_zero_dynamics_poles",
           "linear_normal_form", "numeric_rank"]


def numeric_rank(A, rtol: float = 1e-9) -> int:
    """Number of singular values above ``rtol`` × the largest (0 for a zero matrix).

    Parameters
    ----------
    A : array_like, shape (m, n)
        The matrix (a vector is taken as one row).
    rtol : float
        Threshold relative to the largest singular value.

    Returns
    -------
    int
        The rank at that relative threshold.
    """
    s = np.linalg.svd(np.atleast_2d(A), compute_uv=False)
    if s.size == 0 or s[0] == 0.0:
        return 0
    return int(np.sum(s > rtol * s[0]))


@dataclass(frozen=True)
class StructureFacts:
    """Ranks and singular values at a set of states.

    Attributes
    ----------
    states : ndarray, shape (n, 12)
    rank_JMinvD : ndarray, shape (n,)
        rank(J M⁻¹ D) of the full model at each (deflected) state.
    norm_JMinvD : ndarray, shape (n,)
        Its largest singular value, m/(s² N m).
    norm_J0M0invD : ndarray, shape (n,)
        Largest singular value of J0 M0⁻¹ D (zero deflection): rounding level.
    decoupling_min_sv : ndarray, shape (n,)
        Smallest singular value of J̃_P M0⁻¹ D.
    rank_decoupling : ndarray, shape (n,)
    rank_damped_third_derivative : ndarray, shape (n,)
        rank(J0 M0⁻¹ C_d M0⁻¹ D) with modal damping ``damping_ratio``.
    relative_degree : tuple of int
        Per output row, the first derivative of r2 whose τ-coefficient is nonzero
        (relative to ``rtol`` × ‖J̃_P M0⁻¹ D‖) under approximations 5–6, the same at
        every state (empty if it differs between states).
    relative_degree_with_model_damping : tuple of int
    """

    states: np.ndarray
    rank_JMinvD: np.ndarray
    norm_JMinvD: np.ndarray
    norm_J0M0invD: np.ndarray
    decoupling_min_sv: np.ndarray
    rank_decoupling: np.ndarray
    rank_damped_third_derivative: np.ndarray
    relative_degree: tuple
    relative_degree_with_model_damping: tuple

    def to_dict(self) -> dict:
        """A summary over the states, as JSON types.

        Returns
        -------
        dict
            The distinct ranks found (``rank_JMinvD``, ``rank_decoupling``,
            ``rank_damped_third_derivative``: sorted lists), the largest norms
            ``max_norm_JMinvD`` and ``max_norm_J0M0invD``, the smallest
            ``min_decoupling_singular_value``, and both relative degrees as lists.
        """
        return {
            "rank_JMinvD": sorted(set(self.rank_JMinvD.tolist())),
            "max_norm_JMinvD": float(self.norm_JMinvD.max()),
            "max_norm_J0M0invD": float(self.norm_J0M0invD.max()),
            "min_decoupling_singular_value": float(self.decoupling_min_sv.min()),
            "rank_decoupling": sorted(set(self.rank_decoupling.tolist())),
            "rank_damped_third_derivative": sorted(
                set(self.rank_damped_third_derivative.tolist())),
            "relative_degree": list(self.relative_degree),
            "relative_degree_with_model_damping": list(
                self.relative_degree_with_model_damping),
        }


def random_states(arm: ArmModel, n: int, *, seed: int = 0, deflection: float = 1e-2):
    """States near the task: θ near x0, deflections ~``deflection``, rates O(1)."""
    rng = np.random.default_rng(seed)
    k, N = arm.n_links, arm.nq
    X = np.zeros((n, 2 * N))
    X[:, :k] = arm.x0[:k] + rng.uniform(-0.3, 0.3, (n, k))
    X[:, k:N] = rng.normal(0.0, deflection, (n, N - k))
    X[:, N:] = rng.normal(0.0, 1.0, (n, N))
    return X


def input_output_structure(arm: ArmModel, states=None, *, damping_ratio: float = 0.02,
                           rtol: float = 1e-9) -> StructureFacts:
    """Compute the structure facts at ``states`` (default: 50 random task-like states).

    Parameters
    ----------
    arm : ArmModel
        The arm.
    states : ndarray, shape (n, 2 nq), optional
        States [q, q̇] (rad, rad/s; 12 columns for the paper's arm); default 50
        random states near the task (:func:`random_states`).
    damping_ratio : float
        Modal damping used for the damped-model check.
    rtol : float
        Relative singular-value threshold of the rank decisions.

    Returns
    -------
    StructureFacts
        The ranks, norms and relative degrees at every state.
    """
    X = random_states(arm, 50) if states is None else np.atleast_2d(states)
    C = arm.modal_damping_matrix(damping_ratio)
    D = arm.D
    r_full, n_full, n_zero, dmin, r_dec, r_damp = [], [], [], [], [], []
    orders, orders_damped = [], []
    N = arm.nq
    for Xi in X:
        q, qd = Xi[:N], Xi[N:]
        d = arm.dynamics(q, qd)
        A = d.J @ np.linalg.solve(d.M, D)
        r_full.append(numeric_rank(A, rtol))
        n_full.append(np.linalg.norm(A, 2))
        M0, _, _, J0, _, _ = arm.hybrid_terms(q)
        M0iD = np.linalg.solve(M0, D)
        n_zero.append(np.linalg.norm(J0 @ M0iD, 2))
        terms = hybrid_terms(arm, q, qd, np.array([0.0, -5.0]), np.zeros(2))
        s = np.linalg.svd(terms.decoupling, compute_uv=False)
        dmin.append(s[-1])
        r_dec.append(numeric_rank(terms.decoupling, rtol))
        damped3 = J0 @ np.linalg.solve(M0, C @ M0iD)
        r_damp.append(numeric_rank(damped3, rtol))
        # coefficient of τ in r̈2, r⃛2, r2⁽⁴⁾ of the controller's model, row by row:
        # J0 M0⁻¹ D; zero (g of eq 11 has no ẋ); J̃_P M0⁻¹ D. With C_d kept in eq 11 the
        # r⃛2 coefficient is −J0 M0⁻¹ C_d M0⁻¹ D.
        scale = np.linalg.norm(terms.decoupling, 2)
        chain = [J0 @ M0iD, np.zeros_like(terms.decoupling), terms.decoupling]
        chain_d = [J0 @ M0iD, damped3, terms.decoupling]
        orders.append(_row_orders(chain, rtol * scale))
        orders_damped.append(_row_orders(chain_d, rtol * scale))
    r_dec = np.array(r_dec)
    r_damp = np.array(r_damp)
    rd = orders[0] if all(o == orders[0] for o in orders) else tuple()
    rd_damped = (orders_damped[0] if all(o == orders_damped[0] for o in orders_damped)
                 else tuple())
    return StructureFacts(X, np.array(r_full), np.array(n_full), np.array(n_zero),
                          np.array(dmin), r_dec, r_damp, rd, rd_damped)


def _row_orders(chain, atol):
    """Per output row, the derivative order (2, 3, 4) whose τ-coefficient is first
    nonzero (0 if none is)."""
    out = []
    for i in range(2):
        k = next((2 + j for j, C in enumerate(chain) if np.linalg.norm(C[i]) > atol), 0)
        out.append(k)
    return tuple(out)


def _linear_model(arm, q, damping):
    from zerodyn.control.outputs import extra_outputs

    N, n = arm.nq, arm.n_links
    q = arm.x0 if q is None else np.asarray(q, float)
    M0, _, _, J0, _, _ = arm.hybrid_terms(q)
    Minv = np.linalg.inv(M0)
    C = np.zeros((N, N)) if damping is None else np.asarray(damping, float)
    A = np.block([[np.zeros((N, N)), np.eye(N)], [-Minv @ arm.K, -Minv @ C]])
    B = np.vstack([np.zeros((N, n)), Minv @ arm.D])
    rows = np.vstack([J0] + [e.c for e in extra_outputs(arm.params.extra_outputs, n)])
    Cout = np.hstack([rows, np.zeros_like(rows)])
    return A, B, Cout


def linear_normal_form(arm: ArmModel, q=None, *, damping=None, zero_tol: float = 1e-9):
    """Relative degree and zero-dynamics poles of the linearised approximate model
    through the general tools of :mod:`zerodyn.symbolic.normal_form`.

    The model of :func:`linear_zero_dynamics_poles` is written as a control-affine
    sympy system (numeric coefficients) with output δr2 = J0 δx and the internal
    coordinates η = [φ1 φ2 φ̇1 φ̇2] (eq 33; with relative degree 3 also δ̇1, δ̇2).
    ``zero_tol`` is the absolute level below which a Lie derivative counts as zero:
    the coefficients are floating-point numbers, so structural zeros such as
    J0 M0⁻¹ D = 0 leave rounding residues of ~1e-16.

    Parameters
    ----------
    arm : ArmModel
        A 2-link arm.
    q : ndarray, shape (6,), optional
        The undeflected pose of the linearisation, rad (default ``arm.x0``).
    damping : ndarray, shape (6, 6), optional
        Damping matrix C of the model, N m s/rad (default none).
    zero_tol : float
        Absolute level below which a Lie derivative counts as zero.

    Returns
    -------
    orders : tuple of int
        Vector relative degree.
    poles : ndarray, complex
        Eigenvalues of the linearised zero dynamics (dimension 12 − Σ orders).
    """
    import sympy as sp

    from zerodyn.symbolic import normal_form as nf

    if arm.n_links != 2:
        raise ValueError("linear_normal_form names the paper's internal coordinates of "
                         f"the 2-link arm; for {arm.n_links} links use "
                         "linear_zero_dynamics_poles")
    A, B, Cout = _linear_model(arm, q, damping)
    X = sp.symbols("x0:12")
    Xm = sp.Matrix(X)
    f, G, h = sp.Matrix(A) * Xm, sp.Matrix(B), sp.Matrix(Cout) * Xm
    rd = nf.relative_degree(f, G, h, X, zero_tol=zero_tol)
    # internal coordinates: φ and φ̇, and for relative degree 3 also δ̇ (the two rates
    # that the shorter output chain leaves free)
    eta = [X[4], X[5], X[10], X[11]] + ([X[8], X[9]] if sum(rd.orders) == 6 else [])
    zd = nf.zero_dynamics(f, G, h, X, eta, rd)
    lin = nf.linearize_zero_dynamics(zd, np.zeros(12), coordinates="state")
    poles = np.asarray(lin.eigenvalues, complex)
    return tuple(rd.orders), poles[np.lexsort((poles.real, poles.imag))]


def linear_zero_dynamics_poles(arm: ArmModel, q=None, *, damping=None) -> np.ndarray:
    """Invariant zeros of the approximate model linearised at rest, output r2.

    The model ẍ = M0⁻¹(Dτ − Kx − C ẋ) (approximations 5–6, F = 0) linearised at the
    undeflected pose ``q`` (default x0) with output δr2 = J0 δx (and the extra outputs
    c·δx of an arm of n ≥ 3 links); its zeros
    are the zero-dynamics poles at that frozen pose. They are the finite generalised
    eigenvalues of the Rosenbrock pencil ([A B; C 0], [I 0; 0 0]) (QZ; Emami-Naeini
    and Van Dooren, Automatica 18, 1982) — what ``control.zeros`` computes without
    slycot, here without importing python-control (about 1 s on the warm path of
    ``zerodyn report``).

    Parameters
    ----------
    arm : ArmModel
        The arm.
    q : ndarray, shape (6,), optional
        The undeflected pose of the linearisation, rad (default ``arm.x0``).
    damping : ndarray, shape (6, 6), optional
        C of the model (default none).

    Returns
    -------
    ndarray, complex, sorted by imaginary part
        Four zeros without damping. With damping in the model the relative degree is
        3 and there are six finite zeros: with the default arm and ζ = 0.02 the
        160 rad/s pair lies in the right half-plane (+3.6 ± 156.5i), which is why an
        exact relative-degree-3 inversion of the damped model is not used.
    """
    from scipy.linalg import eigvals

    A, B, Cout = _linear_model(arm, q, damping)
    nx, n = B.shape
    L = np.block([[A, B], [Cout, np.zeros((n, n))]])
    M = np.zeros_like(L)
    M[:nx, :nx] = np.eye(nx)
    z = np.asarray(eigvals(L, M), complex)
    z = z[np.isfinite(z)]
    z = z[np.abs(z) < 1e8]          # drop the numerically infinite zeros of the pencil
    return z[np.lexsort((z.real, z.imag))]
