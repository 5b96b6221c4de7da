"""The terms of the controller's model of the flexible arm (eqs 11–17), shared by the
controllers and the analyses.

The model makes the paper's approximations 5 and 6: M and J at zero deflection
(M0(θ), J0(θ)) and no h. Then the tip acceleration of eq (11) is

    g(x, F) = −J0 M0⁻¹ (J0ᵀ F + K x) = J_F F + J_P x,

J̃_P = ∂g/∂x (ERRATA: the text's "J̈_P"), and the time derivatives of g along (ẋ, Ḟ),
the decoupling matrix J̃_P M0⁻¹ D of eq (15) and v1 of eqs (13)–(14) are evaluated by
the arm's compiled kernel ``hybrid_full`` (:func:`hybrid_terms`, :func:`hybrid_terms_batch`).
:class:`SingularConfigurationError` is raised where the decoupling matrix loses rank.

References
----------
Paper eqs (11)–(17); ERRATA.md.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass

import numpy as np

from zerodyn.errors import ComputationError
from zerodyn.model import ArmModel

__all__ = ["HybridTerms", "SingularConfigurationError", "hybrid_terms", "hybrid_terms_batch"]


class SingularConfigurationError(ComputationError):
    """The decoupling matrix of eq (15) lost rank; names the time and condition number.

    Parameters
    ----------
    t : float, s
        Time of the sample.
    condition : float
        Condition number of the decoupling matrix found (inf when it is singular).
    threshold : float
        The largest condition number accepted (``max_condition``).
    matrix : str, optional, keyword-only
        The matrix named (default the flexible controller's J̃_P M0⁻¹ D; the rigid
        one's is E Jr).
    """

    def __init__(self, t: float, condition: float, threshold: float, *,
                 matrix: str = "J̃_P M0⁻¹ D"):
        super().__init__(f"singular configuration at t = {t:.6g} s: condition number of "
                         f"{matrix} is {condition:.3e} (limit {threshold:.1e})")
        self.t = t
        self.condition = condition


@dataclass(frozen=True)
class HybridTerms:
    """The controller's model quantities at one state (eqs 11–15).

    Attributes
    ----------
    J_F : ndarray, shape (2, 2)
    J_P : ndarray, shape (2, N)
    J_tilde : ndarray, shape (2, N)
        J̃_P = ∂(J_P x + J_F F)/∂x at fixed F.
    v1 : ndarray, shape (2,)
    decoupling : ndarray, shape (2, n)
        J̃_P M0⁻¹ D, the coefficient of τ in eq (15).
    w : ndarray, shape (N,)
        M0⁻¹ (J0ᵀ F + K x).
    r2_ddot, r2_dddot : ndarray, shape (2,)
        The model's r̈2 = g (eq 11) and r⃛2 (eq 12).
    M0_inv : ndarray, shape (N, N)
    J0 : ndarray, shape (2, N)
    w_dot, w_ddot : ndarray, shape (N,)
        ẇ and ẅ at ẍ = 0, F̈ = 0 (the parts of the derivatives of w without the input).
    dw_dx : ndarray, shape (N, N)
        ∂w/∂x at fixed F.
    """

    J_F: np.ndarray
    J_P: np.ndarray
    J_tilde: np.ndarray
    v1: np.ndarray
    decoupling: np.ndarray
    w: np.ndarray
    r2_ddot: np.ndarray
    r2_dddot: np.ndarray
    M0_inv: np.ndarray
    J0: np.ndarray
    w_dot: np.ndarray
    w_ddot: np.ndarray
    dw_dx: np.ndarray

    def row(self, k: int) -> "HybridTerms":
        """The terms of state ``k`` of a batch (:func:`hybrid_terms_batch`).

        Parameters
        ----------
        k : int
            Index along the batch's leading axis.

        Returns
        -------
        HybridTerms
            Each field without the leading axis, as :func:`hybrid_terms` gives it.
        """
        return HybridTerms(*(getattr(self, f.name)[k] for f in dataclasses.fields(self)))


def hybrid_terms(arm: ArmModel, q, qd, F, Fdot) -> HybridTerms:
    """Evaluate the quantities of eqs (11)–(15) under approximations 5 and 6.

    With M0 = M(θ, 0), J0 = J(θ, 0), the directional derivatives M0' = Σ ∂M0/∂θk θ̇k,
    M0'' = Σ ∂²M0/∂θk∂θl θ̇k θ̇l (likewise J0', J0'') and w = M0⁻¹(J0ᵀF + Kx):

    * g = −J0 w, J_F = −J0 M0⁻¹ J0ᵀ, J_P = −J0 M0⁻¹ K;
    * J̃_P = J_P, with its θ columns j adding −∂J0/∂θj w − J0 M0⁻¹(∂J0ᵀ/∂θj F − ∂M0/∂θj w);
    * ẇ = M0⁻¹(J0'ᵀF + J0ᵀḞ + Kẋ − M0' w), r⃛2 = −J0' w − J0 ẇ;
    * ẅ = M0⁻¹(J0''ᵀF + 2J0'ᵀḞ − 2M0' ẇ − M0'' w), v1 = −J0'' w − 2J0' ẇ − J0 ẅ.

    The arithmetic runs in the generated kernel ``hybrid_full``
    (:mod:`zerodyn.symbolic.kernels`).

    Parameters
    ----------
    arm : ArmModel
        The arm whose compiled kernels evaluate the terms.
    q, qd : ndarray, shape (N,)
        Generalised coordinates [θ, φ] (rad) and their rates (rad/s).
    F, Fdot : ndarray, shape (2,)
        Measured force of the end effector on the environment and its rate, N and
        N/s.

    Returns
    -------
    HybridTerms
    """
    out = arm._hybrid_full(np.ascontiguousarray(q, dtype=float),
                           np.ascontiguousarray(qd, dtype=float),
                           np.ascontiguousarray(F, dtype=float),
                           np.ascontiguousarray(Fdot, dtype=float), arm.p, arm.K_flat)
    v = arm.kernels["hybrid_full"].unpack(out)
    return HybridTerms(v["J_F"], v["J_P"], v["J_tilde"], v["v1"], v["decoupling"], v["w"],
                       v["g"], v["r3"], v["M0_inv"], v["J0"], v["w_dot"], v["w_ddot"],
                       v["dw_dx"])


def hybrid_terms_batch(arm: ArmModel, q, qd, F, Fdot) -> HybridTerms:
    """:func:`hybrid_terms` at many states in one call of the kernel ``hybrid_full``.

    Parameters
    ----------
    arm : ArmModel
        The arm whose compiled kernels evaluate the terms.
    q, qd : ndarray, shape (count, N)
        Generalised coordinates (rad, m) and their rates, one state a row.
    F, Fdot : ndarray, shape (count, 2) or (2,)
        Measured force (N) and its rate (N/s), stacked or one value shared by all
        states.

    Returns
    -------
    HybridTerms
        Each field stacked along a leading axis of length count.
    """
    from zerodyn.model import unpack_batch

    def arr(v):
        return np.ascontiguousarray(v, dtype=float)

    out = arm._hybrid_full_batch(arr(q), arr(qd), arr(F), arr(Fdot), arm.p, arm.K_flat)
    v = unpack_batch(arm.kernels["hybrid_full"], out)
    return HybridTerms(v["J_F"], v["J_P"], v["J_tilde"], v["v1"], v["decoupling"], v["w"],
                       v["g"], v["r3"], v["M0_inv"], v["J0"], v["w_dot"], v["w_ddot"],
                       v["dw_dx"])
