"""The task outputs of an n-link arm: the tip, the normal force, and n − 2 extra outputs.

An arm of n links has n torques; hybrid position/force control fixes two outputs (the
tip's position along the surface and the normal force) and needs n − 2 more. zerodyn
offers the coordinates' natural angles, each linear in x (``e = cᵀx``):

``theta<i>``
    the joint angle θi;
``body<i>``
    the absolute angle of the tip body of link i, Σ_{j≤i}(θj + φj).

Relative degree on the controller's model
-----------------------------------------
The controller's model (approximations 5 and 6) is M0(θ) ẍ = Dτ − J0ᵀF − Kx, so
ẍ = M0⁻¹Dτ − w with w = M0⁻¹(J0ᵀF + Kx). For an output e = cᵀx:

* ë = cᵀM0⁻¹Dτ − cᵀw: relative degree 2 when the row cᵀM0⁻¹D does not vanish;
* otherwise ë = G(x, F) = −cᵀw has no τ, e⁽³⁾ = ∂G/∂x ẋ + ∂G/∂F Ḟ has none either
  (ẋ carries no τ), and e⁽⁴⁾ = ∂G/∂x ẍ + ∂G/∂F F̈ + v_e with the row
  −cᵀ(∂w/∂x)M0⁻¹D: relative degree 4, exactly as the tip of eqs (11)–(16).

The tip is of the second kind (J0M0⁻¹D = 0: the tip masses hang on springs), which
is why the paper's position servo is of 4th order. So is ``body<n>``, the last tip
body: no motor reacts on it. The decoupling matrix (eq 16 generalised) stacks the
τ-rows of the tip (J̃_P M0⁻¹ D) and of the extra outputs; :func:`output_structure`
computes everything at one state.

References
----------
Paper eqs (11)–(17); issue "arms as data".
"""

from __future__ import annotations

import re
from dataclasses import dataclass

import numpy as np

from zerodyn.model import ArmModel

__all__ = ["ExtraOutput", "extra_outputs", "OutputStructure", "output_structure",
           "task_output_names", "ZERO_ROW_RTOL"]

#: A τ-row whose norm is below this fraction of ‖c‖‖M0⁻¹D‖ counts as zero.
ZERO_ROW_RTOL = 1e-9


@dataclass(frozen=True)
class ExtraOutput:
    """One extra output e = cᵀx.

    Attributes
    ----------
    name : str
        ``theta<i>`` or ``body<i>``.
    c : ndarray, shape (N,)
        Its row on the coordinates x.
    """

    name: str
    c: np.ndarray

    def value(self, x) -> float:
        """e(x), rad."""
        return float(self.c @ np.asarray(x)[:self.c.size])


def extra_outputs(names, n_links: int) -> tuple[ExtraOutput, ...]:
    """The :class:`ExtraOutput` of each name for an ``n_links``-link arm."""
    out = []
    n, N = n_links, 3 * n_links
    for name in names:
        m = re.fullmatch(r"(theta|body)([1-9][0-9]*)", name)
        if m is None or not 1 <= int(m.group(2)) <= n:
            raise ValueError(f"extra output {name!r} is not theta<i> or body<i> with "
                             f"i in 1 … {n}")
        i = int(m.group(2))
        c = np.zeros(N)
        if m.group(1) == "theta":
            c[i - 1] = 1.0
        else:
            c[:i] = 1.0
            c[2 * n:2 * n + i] = 1.0
        out.append(ExtraOutput(name, c))
    return tuple(out)


def task_output_names(extra) -> tuple[str, ...]:
    """``("tip_tangent", "tip_normal", *extra)``."""
    return ("tip_tangent", "tip_normal") + tuple(extra)


@dataclass(frozen=True)
class OutputStructure:
    """Relative degrees and the decoupling matrix of the task at one state.

    Attributes
    ----------
    names : tuple of str
        :func:`task_output_names`.
    relative_degrees : tuple of int
        Per output, on the controller's model (the tip's two components count 4
        each: the normal-form orders of eq 26; the force servo acts on the normal
        component through the contact).
    decoupling : ndarray, shape (n, n)
        Rows: J̃_P M0⁻¹ D (the tip, base frame) and each extra output's τ-row.
    singular_values : ndarray, shape (n,)
        Of ``decoupling`` with each row scaled to unit norm (rows of different units
        are compared by direction), descending.
    """

    names: tuple
    relative_degrees: tuple
    decoupling: np.ndarray
    singular_values: np.ndarray

    @property
    def smallest_singular_value(self) -> float:
        return float(self.singular_values[-1])


def extra_rows(outputs, terms, n_links: int):
    """Relative degree, τ-row and drift of each extra output at one state.

    Returns a list of (degree, row (n,), drift) where the output's derivative of that
    order is ``row @ τ + drift`` (``drift`` without the F̈ term for degree 4, which
    is returned separately as the 4th item ``F̈ row`` (2,)).
    """
    n = n_links
    MiD = terms.M0_inv[:, :n]
    scale = np.linalg.norm(MiD)
    rows = []
    for e in outputs:
        r2 = e.c @ MiD
        if np.linalg.norm(r2) > ZERO_ROW_RTOL * np.linalg.norm(e.c) * scale:
            rows.append((2, r2, -e.c @ terms.w, np.zeros(2)))
            continue
        dG = -e.c @ terms.dw_dx
        row = dG @ MiD
        # e⁽⁴⁾ = dG (M0⁻¹Dτ − w) − cᵀM0⁻¹J0ᵀ F̈ − cᵀẅ
        rows.append((4, row, -dG @ terms.w - e.c @ terms.w_ddot,
                     -(e.c @ terms.M0_inv) @ terms.J0.T))
    return rows


def output_structure(arm: ArmModel, outputs, q, qd=None, F=None, Fdot=None
                     ) -> OutputStructure:
    """Relative degrees and decoupling matrix of the task outputs at one state.

    Parameters
    ----------
    arm : ArmModel
    outputs : sequence of ExtraOutput
        The n − 2 extra outputs.
    q, qd : array_like, shape (N,)
        State (default rest).
    F, Fdot : array_like, shape (2,), N, N/s
        Contact force and rate (default zero).
    """
    from zerodyn.control.flexible import hybrid_terms

    N = arm.nq
    qd = np.zeros(N) if qd is None else qd
    F = np.zeros(2) if F is None else F
    Fdot = np.zeros(2) if Fdot is None else Fdot
    terms = hybrid_terms(arm, q, qd, F, Fdot)
    rows = extra_rows(outputs, terms, arm.n_links)
    J0MiD = terms.J0 @ terms.M0_inv[:, :arm.n_links]
    tip_degree = 2 if np.linalg.norm(J0MiD) > ZERO_ROW_RTOL * np.linalg.norm(
        terms.J0) * np.linalg.norm(terms.M0_inv[:, :arm.n_links]) else 4
    A = np.vstack([terms.decoupling] + [r[1] for r in rows]) if rows else terms.decoupling
    norms = np.linalg.norm(A, axis=1, keepdims=True)
    sv = np.linalg.svd(A / np.where(norms > 0, norms, 1.0), compute_uv=False)
    return OutputStructure(task_output_names(e.name for e in outputs),
                           (tip_degree, tip_degree) + tuple(r[0] for r in rows), A, sv)
