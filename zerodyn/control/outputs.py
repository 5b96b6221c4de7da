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

from zerodyn.control.terms import hybrid_terms
from zerodyn.errors import InfeasibleTaskError
from zerodyn.model import ArmModel
from zerodyn.trajectories import PolynomialTrajectory, require_order

__all__ = ["ExtraOutput", "extra_outputs", "OutputStructure", "output_structure",
           "extra_rows", "task_output_names", "extra_trajectories", "task_poses",
           "check_task", "TaskCheck", "SingularTaskError", "ZERO_ROW_RTOL", "PROFILE",
           "controller_extras"]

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
        """e(x), rad.

        Parameters
        ----------
        x : array_like, shape (N,) or longer
            Generalised coordinates (rad, m); entries past N (rates) are ignored.

        Returns
        -------
        float, rad
            cᵀx.
        """
        return float(self.c @ np.asarray(x)[:self.c.size])


def extra_outputs(names, n_links: int) -> tuple[ExtraOutput, ...]:
    """The :class:`ExtraOutput` of each name for an ``n_links``-link arm.

    Parameters
    ----------
    names : iterable of str
        ``theta<i>`` (joint angle θi) or ``body<i>`` (absolute angle of the tip body
        of link i, Σ_{j≤i} (θj + φj)), 1 ≤ i ≤ n.
    n_links : int
        Number of links n.

    Returns
    -------
    tuple of ExtraOutput
        One per name, in order.

    Raises
    ------
    ValueError
        Naming an entry that is not ``theta<i>`` or ``body<i>`` with i in 1 … n.
    """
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
    """``("tip_tangent", "tip_normal", *extra)``.

    Parameters
    ----------
    extra : iterable of str
        Names of the extra outputs.

    Returns
    -------
    tuple of str
        The names of all task outputs, the tip's two first.
    """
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

    Parameters
    ----------
    outputs : sequence of ExtraOutput
        The extra outputs.
    terms : HybridTerms
        :func:`zerodyn.control.flexible.hybrid_terms` at the state.
    n_links : int
        Number of links n.

    Returns
    -------
    list of (int, ndarray, float, ndarray)
        Per output (degree, row (n,), drift, F̈ row (2,)): the output's derivative of
        that order (2, or 4 when its second derivative has no τ) is
        ``row @ τ + drift + F̈row @ F̈`` (the F̈ row is zero for degree 2).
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
        The controller's model.
    outputs : sequence of ExtraOutput
        The n − 2 extra outputs.
    q, qd : array_like, shape (N,)
        State (default rest).
    F, Fdot : array_like, shape (2,), N, N/s
        Contact force and rate (default zero).

    Returns
    -------
    OutputStructure
        Names, relative degrees, decoupling matrix and its row-normalised singular
        values.
    """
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


# ------------------------------------------------------------------ the task
#: Profile of eq (31), 0 → 1 with derivatives 1..4 zero at both ends (ascending powers of s).
PROFILE = (0.0, 0.0, 0.0, 0.0, 0.0, 126.0, -420.0, 540.0, -315.0, 70.0)


def extra_trajectories(outputs, x0, changes=(), *, t_end: float = 4.0):
    """Desired motion of each extra output: its value at ``x0`` plus ``change`` along the
    profile of eq (31) over [0, t_end] (held at its initial value when the change is 0).

    Parameters
    ----------
    outputs : sequence of ExtraOutput
        The extra outputs.
    x0 : array_like, shape (N,)
        Initial coordinates (rad, m).
    changes : sequence of float, rad
        Change of each output over the task (default all zero).
    t_end : float, s, keyword-only
        Duration of the profile.

    Returns
    -------
    tuple of PolynomialTrajectory
        Four derivatives, as the servos of relative degree 4 need.
    """
    changes = tuple(changes) or (0.0,) * len(outputs)
    if len(changes) != len(outputs):
        raise ValueError(f"{len(changes)} changes for {len(outputs)} extra outputs")
    out = []
    for e, change in zip(outputs, changes):
        e0 = e.value(x0)
        coeffs = (e0,) if change == 0.0 else tuple(
            [e0] + [change * c for c in PROFILE[1:]])
        out.append(PolynomialTrajectory(coeffs, t_end=t_end, name=f"{e.name} (desired)"))
    return tuple(out)


def controller_extras(arm, extra, trajectories, *, order: int, consumer: str):
    """The extra outputs of a controller and their desired motions, checked.

    Parameters
    ----------
    arm : ArmModel
        The controller's model (its ``params`` and ``x0`` give the defaults).
    extra : sequence of ExtraOutput or None
        Default: the outputs named by ``arm.params.extra_outputs``.
    trajectories : sequence of Trajectory or None
        Default: each output's value at ``arm.x0`` plus ``arm.params.extra_changes``
        (:func:`extra_trajectories`).
    order : int
        Derivatives of each desired motion the controller's servos need.
    consumer : str
        Named in the error when a trajectory has too few derivatives.

    Returns
    -------
    (tuple of ExtraOutput, tuple of Trajectory)

    Raises
    ------
    ValueError
        When the number of extra outputs is not n − 2.
    """
    extra = tuple(extra_outputs(arm.params.extra_outputs, arm.n_links)
                  if extra is None else extra)
    if len(extra) != arm.n_links - 2:
        raise ValueError(f"an arm of {arm.n_links} links needs {arm.n_links - 2} extra "
                         f"outputs, got {len(extra)}")
    trajectories = tuple(extra_trajectories(extra, arm.x0, arm.params.extra_changes)
                         if trajectories is None else trajectories)
    for e, tr in zip(extra, trajectories):
        require_order(tr, order, e.name, consumer=consumer)
    return extra, trajectories


class SingularTaskError(InfeasibleTaskError):
    """The task's decoupling matrix is singular (or its relative degrees change) along
    the task; raised before anything runs.

    Parameters
    ----------
    reason : str
        What is singular.
    t : float, s
        Where along the task.
    sigma_min : float
        Smallest singular value of the row-normalised ``matrix`` there.
    matrix : str, optional, keyword-only
        The matrix the message names: the decoupling matrix (default) or, when the
        undeflected pose cannot be found, the pose Jacobian.

    Attributes
    ----------
    reason : str
    t : float, s
    sigma_min : float
    """

    def __init__(self, reason: str, t: float, sigma_min: float, *,
                 matrix: str = "decoupling matrix"):
        super().__init__(f"{reason} at t = {t:.4g} s (smallest singular value of the "
                         f"row-normalised {matrix}: {sigma_min:.3e})")
        self.reason = reason
        self.t = t
        self.sigma_min = sigma_min


@dataclass(frozen=True)
class TaskCheck:
    """The task's structure along the desired motion (undeflected poses).

    Attributes
    ----------
    times : ndarray, shape (K,), s
    poses : ndarray, shape (K, n), rad
        Joint angles that put the undeflected tip on the desired point and the extra
        outputs on their desired values.
    relative_degrees : tuple of int
    singular_values : ndarray, shape (K, n)
        Of the row-normalised decoupling matrix, descending.
    """

    times: np.ndarray
    poses: np.ndarray
    relative_degrees: tuple
    singular_values: np.ndarray

    @property
    def smallest_singular_value(self) -> float:
        return float(self.singular_values[:, -1].min())

    def to_pandas(self):
        """One row per time: the pose and the smallest singular value.

        Returns
        -------
        pandas.DataFrame
            Columns ``t_s``, ``theta1_rad`` … ``thetan_rad`` and ``sigma_min``.
        """
        import pandas as pd

        data = {"t_s": self.times}
        for i in range(self.poses.shape[1]):
            data[f"theta{i + 1}_rad"] = self.poses[:, i]
        data["sigma_min"] = self.singular_values[:, -1]
        return pd.DataFrame(data)


def task_poses(arm: ArmModel, outputs, position, extra, constraint, times, *, theta0=None):
    """Undeflected joint angles along the task, by Newton from the previous time.

    Solves s(r(θ)) = y_Pd(t), p(r(θ)) = 0 and cᵢ·θ = eᵢd(t) on the rigid kinematics
    (δ = φ = 0, where ``body<i>`` = Σ_{j≤i} θj).

    Parameters
    ----------
    arm : ArmModel
        The arm (its rigid kinematics).
    outputs : sequence of ExtraOutput
        The extra outputs.
    position : Trajectory
        Desired tangential tip position y_Pd(t), m.
    extra : sequence of Trajectory
        Desired value of each extra output, rad.
    constraint : Constraint
        The contact surface (s and p of the tip, the frame E).
    times : sequence of float, s
        Times, visited in order (each solve starts from the previous pose).
    theta0 : array_like, shape (n,), rad, optional, keyword-only
        Start of the first Newton search (default the joint angles of ``arm.x0``).

    Returns
    -------
    ndarray, shape (len(times), n), rad
    """
    n, N = arm.n_links, arm.nq
    C = np.array([e.c[:n] for e in outputs]).reshape(len(outputs), n)
    theta = np.array(arm.x0[:n] if theta0 is None else theta0, float)
    out = np.empty((len(times), n))
    for k, t in enumerate(times):
        t = float(t)
        target = np.r_[position.derivatives(t, 0)[0], 0.0,
                       [tr.derivatives(t, 0)[0] for tr in extra]]
        for _ in range(50):
            q = np.zeros(N)
            q[:n] = theta
            _, _, Jr, _, tip = arm.rigid_terms(q, np.zeros(N))
            E = constraint.E(tip)
            res = np.r_[constraint.s(tip), constraint.p(tip), C @ theta] - target
            A = np.vstack([E @ Jr, C])
            try:
                step = np.linalg.solve(A, -res)
            except np.linalg.LinAlgError:      # exactly singular: no Newton step
                step = np.full(n, np.nan)
            if not np.all(np.isfinite(step)):
                raise SingularTaskError("the undeflected pose along the task cannot be "
                                        "found (its Jacobian is singular)", t,
                                        _row_normalised_sigma_min(A), matrix=_POSE_JACOBIAN)
            theta = theta + step
            if np.max(np.abs(step)) < 1e-13:
                break
        else:
            raise SingularTaskError("the undeflected pose along the task cannot be found "
                                    "(Newton did not converge)", t,
                                    _row_normalised_sigma_min(A), matrix=_POSE_JACOBIAN)
        out[k] = theta
    return out


#: The matrix named when the undeflected pose cannot be found: the Jacobian of
#: (s, p, c·θ) with respect to the joint angles.
_POSE_JACOBIAN = "pose Jacobian [E J_r; c]"


def _row_normalised_sigma_min(A) -> float:
    """Smallest singular value of ``A`` with its rows scaled to unit norm."""
    if not np.all(np.isfinite(A)):
        return float("nan")
    norms = np.linalg.norm(A, axis=1, keepdims=True)
    return float(np.linalg.svd(A / np.where(norms > 0, norms, 1.0), compute_uv=False)[-1])


def check_task(arm: ArmModel, outputs, position, force, extra, constraint, *,
               points: int = 201, t_end: float | None = None,
               min_singular_value: float = 1e-3) -> TaskCheck:
    """Relative degrees and conditioning of the decoupling matrix along the task.

    At ``points`` times over [0, t_end] the undeflected pose of :func:`task_poses`
    with the desired contact force is evaluated on the controller's model
    (:func:`output_structure`). The task is refused (:class:`SingularTaskError`) when
    a relative degree changes, when the smallest singular value of the row-normalised
    decoupling matrix falls below ``min_singular_value``, or when its determinant
    changes sign between two grid times (it is then singular in between; the time is
    found by bisection).

    Parameters
    ----------
    arm : ArmModel
        The controller's model.
    outputs : sequence of ExtraOutput
        The extra outputs.
    position : Trajectory
        Desired tangential tip position y_Pd(t), m.
    force : Trajectory
        Desired normal contact force f_Fd(t), N.
    extra : sequence of Trajectory
        Desired value of each extra output, rad.
    constraint : Constraint
        The contact surface.
    points : int, keyword-only
        Number of grid times.
    t_end : float, s, optional, keyword-only
        End of the grid (default ``position.t_end``).
    min_singular_value : float, keyword-only
        Smallest admissible singular value of the row-normalised decoupling matrix.

    Returns
    -------
    TaskCheck
        The poses, relative degrees and singular values on the grid.

    Raises
    ------
    SingularTaskError
        When the task is refused (see above), naming the time.
    """
    t_end = float(position.t_end if t_end is None else t_end)
    times = np.linspace(0.0, t_end, int(points))
    poses = task_poses(arm, outputs, position, extra, constraint, times)
    N, n = arm.nq, arm.n_links

    def structure(t, theta):
        q = np.zeros(N)
        q[:n] = theta
        _, _, _, _, tip = arm.rigid_terms(q, np.zeros(N))
        F = constraint.E(tip).T @ np.array([0.0, force.derivatives(float(t), 0)[0]])
        return output_structure(arm, outputs, q, F=F)

    svs, dets, degrees = [], [], None
    for t, theta in zip(times, poses):
        s = structure(t, theta)
        if degrees is None:
            degrees = s.relative_degrees
        elif s.relative_degrees != degrees:
            raise SingularTaskError(f"the relative degrees change from {degrees} to "
                                    f"{s.relative_degrees}", t, s.smallest_singular_value)
        svs.append(s.singular_values)
        dets.append(np.linalg.det(s.decoupling))
        if s.smallest_singular_value < min_singular_value:
            raise SingularTaskError(f"the extra outputs {list(e.name for e in outputs)} "
                                    "make the decoupling matrix singular", t,
                                    s.smallest_singular_value)
    dets = np.array(dets)
    flips = np.flatnonzero(np.sign(dets[1:]) != np.sign(dets[:-1]))
    if flips.size:
        k = int(flips[0])
        lo, hi = times[k], times[k + 1]
        d_lo = dets[k]
        for _ in range(40):
            mid = 0.5 * (lo + hi)
            theta = task_poses(arm, outputs, position, extra, constraint, [mid],
                               theta0=poses[k])[0]
            d = np.linalg.det(structure(mid, theta).decoupling)
            if np.sign(d) == np.sign(d_lo):
                lo, d_lo = mid, d
            else:
                hi = mid
        theta = task_poses(arm, outputs, position, extra, constraint, [lo], theta0=poses[k])[0]
        raise SingularTaskError(f"the extra outputs {list(e.name for e in outputs)} make the "
                                "decoupling matrix singular (its determinant changes sign)",
                                lo, structure(lo, theta).smallest_singular_value)
    return TaskCheck(times, poses, degrees, np.array(svs))
