"""The paper's dynamic hybrid position/force controller for the flexible arm (eqs 8–24).

Approximations 5 and 6 of the paper are made here, explicitly and only here: the
controller's model evaluates M and J at zero deflection (M0(θ), J0(θ)) and drops h.
With them the tip acceleration of eq (11) is

    g(x, F) = −J0 M0⁻¹ (J0ᵀ F + K x) = J_F F + J_P x,

and J̃_P = ∂g/∂x (ERRATA: the text's "J̈_P"). Its time derivatives are evaluated
exactly along (ẋ, Ḟ) by differentiating M0 w = J0ᵀF + Kx implicitly, so no
symbolic inverse of M0 is ever formed:

    r⃛2 = J̃_P ẋ + J_F Ḟ                                   (eq 12)
    r2⁽⁴⁾ = J̃_P ẍ + J_F F̈ + v1,  v1 = d²g/dt²|ẍ=0, F̈=0     (eqs 13–14)
    τ* = (J̃_P M0⁻¹ D)⁻¹ {r2d⁽⁴⁾ − J_F F̈_d + J̃_P M0⁻¹(J0ᵀF + Kx) − v1}   (eq 17)

with r2d⁽⁴⁾ and F̈_d from eqs (18)–(19) and the servo of eq (24) (ERRATA: its third
term multiplies the velocity error).

References
----------
Paper eqs (8)–(24); ERRATA.md.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass

import numpy as np

from zerodyn.control import outputs
from zerodyn.control.force_rate import ForceRateEstimator
from zerodyn.errors import ComputationError
from zerodyn.model import ArmModel
from zerodyn.plant import measurement_layout
from zerodyn.trajectories import (Constraint, EDerivatives, Trajectory, inv_T_derivatives,
                                  require_order)

__all__ = ["FlexibleHybridController", "HybridTerms", "SingularConfigurationError", "hybrid_terms",
           "hybrid_terms_batch"]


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
    """

    def __init__(self, t: float, condition: float, threshold: float):
        super().__init__(f"singular configuration at t = {t:.6g} s: condition number of "
                         f"J̃_P M0⁻¹ D is {condition:.3e} (limit {threshold:.1e})")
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


def _condition_2x2(A) -> float:
    """2-norm condition number of a 2×2 matrix in closed form (inf if singular).

    With f = ‖A‖_F² and r = √(f² − 4 det²), σ_max² = (f + r)/2 and σ_min² = 2det²/(f + r),
    so cond = (f + r)/(2|det|): no cancellation, accurate to about eps·cond.
    """
    fro2 = A[0, 0] ** 2 + A[0, 1] ** 2 + A[1, 0] ** 2 + A[1, 1] ** 2
    det = abs(A[0, 0] * A[1, 1] - A[0, 1] * A[1, 0])
    if det == 0.0 or not np.isfinite(fro2):
        return float("inf")
    root = np.sqrt(max(fro2 * fro2 - 4.0 * det * det, 0.0))
    return float((fro2 + root) / (2.0 * det))


def _solve2(A, b):
    """x = A⁻¹ b for a 2×2 A by Cramer's rule (A is checked nonsingular by the caller)."""
    det = A[0, 0] * A[1, 1] - A[0, 1] * A[1, 0]
    return np.array([(A[1, 1] * b[0] - A[0, 1] * b[1]) / det,
                     (A[0, 0] * b[1] - A[1, 0] * b[0]) / det])


class FlexibleHybridController:
    """Dynamic hybrid position/force controller of the paper, sampled every T.

    Parameters
    ----------
    arm : ArmModel
        Supplies the controller's model and the gains (``arm.params``).
    position : Trajectory
        Desired along-surface coordinate y_Pd(t) (eq 31); needs 4 derivatives.
    force : Trajectory
        Desired normal force f_Fd(t) (eq 32); needs 2 derivatives.
    constraint : Constraint, optional
        Default: plane y = ``surface_y``.
    force_rate : ForceRateEstimator
        How Ḟ is obtained (see :mod:`zerodyn.control.force_rate`).
    max_condition : float
        Largest condition number of J̃_P M0⁻¹ D accepted before
        :class:`SingularConfigurationError` is raised.
    damping_matrix : ndarray, shape (N, N), optional
        Structural damping C_d in the controller's model (the paper has none). It
        enters the substitution of eq (7) into eq (13), so eq (16) uses
        M0⁻¹(J0ᵀF + Kx + C_d ẋ). It is left out of eq (11) on the same footing as
        approximations 5–6: kept there, r̈2 would depend on ẋ and the input would
        appear already in r2⁽³⁾ (relative degree 3; see
        :mod:`zerodyn.analysis.structure`), which the paper's 4th-order servo cannot
        use.
    extra : sequence of ExtraOutput, optional
        The n − 2 extra outputs of an arm of n ≥ 3 links (default: those named by
        ``arm.params.extra_outputs``; see :mod:`zerodyn.control.outputs`).
    extra_trajectories : sequence of Trajectory, optional
        Their desired motions (default :func:`~zerodyn.control.outputs.extra_trajectories`
        from ``arm.x0`` and ``arm.params.extra_changes``); 4 derivatives.

    Notes
    -----
    Each extra output gets a servo of its relative degree on the controller's model
    (computed at ``arm.x0``): ë = ë_d + K_Ev(ė_d − ė) + K_Ep(e_d − e) for degree 2
    (``arm.params.extra_servo_gains``), the position servo's form and gains for
    degree 4. τ* solves the n×n system of eq (17) with the extra rows.

    The measurement is ``y = [x, ẋ, r2, ṙ2, F, Ḟ_true]`` (see
    :data:`zerodyn.plant.MEASUREMENT_NAMES`): joint and elastic coordinates with their
    rates, the tip position and velocity, the contact force and its true rate (used
    only by the ``ideal`` force-rate estimator).
    """

    requires = (4, 2)

    def __init__(self, arm: ArmModel, position: Trajectory, force: Trajectory,
                 constraint: Constraint | None = None, *,
                 force_rate: ForceRateEstimator | None = None,
                 max_condition: float = 1e8, damping_matrix=None, extra=None,
                 extra_trajectories=None):
        require_order(position, 4, "position", consumer="the flexible hybrid controller")
        require_order(force, 2, "force", consumer="the flexible hybrid controller")
        self.extra, self.extra_trajectories = outputs.controller_extras(
            arm, extra, extra_trajectories, order=4, consumer="the flexible hybrid controller")
        self.arm = arm
        self.layout = measurement_layout(arm.n_links)
        self.position = position
        self.force = force
        self.constraint = constraint or Constraint.plane_y(arm.params.surface_y)
        self.period = arm.params.sampling_period
        self.force_rate = force_rate or ForceRateEstimator("ideal", self.period)
        self.max_condition = max_condition
        self.damping_matrix = None if damping_matrix is None else np.asarray(
            damping_matrix, float)
        self._frame = None
        if self.constraint.is_line:
            E = self.constraint.E(arm.x0[:2] * 0.0)
            Z = np.zeros((2, 2))
            self._frame = (EDerivatives(E, Z, Z, Z), inv_T_derivatives(E, Z, Z))
            self._s_offset = self.constraint.s(np.zeros(2))
        p = arm.params
        self.gains = (p.K_Pt, p.K_Pa, p.K_Pv, p.K_Pp, p.K_Fv, p.K_Fp)
        self.extra_gains = p.extra_servo_gains
        self.extra_degrees = outputs.output_structure(
            arm, self.extra, arm.x0).relative_degrees[2:]
        if self.damping_matrix is not None and 4 in self.extra_degrees:
            raise ValueError("damping in the controller's model is not available with an "
                             "extra output of relative degree 4")

    @classmethod
    def from_task(cls, task, options) -> "FlexibleHybridController":
        """The paper's controller of ``task`` (its builder in the registry).

        Parameters
        ----------
        task : Task
            Arm, desired motions, constraint and extra outputs.
        options : ControllerOptions
            Reads ``force_rate``, ``force_rate_cutoff`` and ``damping_in`` (``'both'``
            with a nonzero damping ratio puts the structural damping in the model).

        Returns
        -------
        FlexibleHybridController
        """
        estimator = ForceRateEstimator(options.force_rate, task.params.sampling_period,
                                       options.force_rate_cutoff)
        damped = options.damping_in == "both" and task.params.damping_ratio > 0
        return cls(task.arm, task.position, task.force, task.constraint,
                   force_rate=estimator,
                   damping_matrix=task.arm.damping_matrix if damped else None,
                   extra=task.extra, extra_trajectories=task.extra_trajectories)

    @property
    def nstates(self) -> int:
        return self.force_rate.nstates

    #: The compiled loop's name for this controller (its data layout and library).
    loop_name = "flexible"
    #: The modules whose text defines its compiled sample (part of the cache key).
    loop_modules = ("zerodyn.control.flexible", "zerodyn.control.outputs",
                    "zerodyn.control.force_rate")

    def singular_error(self, t: float, condition: float) -> "SingularConfigurationError":
        """The error of a singular sample at ``t`` (not raised), naming the matrix.

        Parameters
        ----------
        t : float, s
            Time of the sample.
        condition : float
            Its condition number.

        Returns
        -------
        SingularConfigurationError
        """
        return SingularConfigurationError(t, condition, self.max_condition)

    def loop_data(self) -> dict:
        """The controller's block of the compiled loop's data, by name
        (:func:`zerodyn.symbolic.loop.data_layout`).

        Returns
        -------
        dict
        """
        N = self.arm.nq
        E = self.constraint.E(np.zeros(2))
        f = self.force_rate
        damped = self.damping_matrix is not None
        from zerodyn.control.force_rate import FORCE_RATE_METHODS

        out = dict(max_condition=self.max_condition, zero_rtol=outputs.ZERO_ROW_RTOL,
                   fr_method=FORCE_RATE_METHODS.index(f.method), cutoff=f.cutoff,
                   alpha=1.0 - math.exp(-f.cutoff * f.period), fr_period=f.period,
                   damped=float(damped), p=self.arm.p, K=self.arm.K,
                   Cd=self.damping_matrix if damped else np.zeros((N, N)), E=E,
                   Eit=np.linalg.inv(E).T, s_off=self.constraint.s(np.zeros(2)),
                   gains=self.gains, egains=self.extra_gains,
                   position=self.position.loop_data(4), force=self.force.loop_data(2))
        for j, (e, tr, degree) in enumerate(zip(self.extra, self.extra_trajectories,
                                                self.extra_degrees)):
            out[f"extra{j}"] = dict(degree=degree, c=np.asarray(e.c, float),
                                    trajectory=tr.loop_data(4))
        return out

    def initial_state(self, y0) -> np.ndarray:
        """Controller state before the first sample (the force-rate estimator's).

        Parameters
        ----------
        y0 : ndarray, shape (6n + 8,)
            The first measurement (its force is the estimator's first sample).

        Returns
        -------
        ndarray, shape (nstates,)
        """
        return self.force_rate.initial_state(y0[self.layout.force])

    def step(self, t, xc, y):
        """One sample: (τ, next controller state).

        Parameters
        ----------
        t : float, s
            Time of the sample.
        xc : ndarray, shape (nstates,)
            The controller state (the force-rate estimator's).
        y : ndarray, shape (6n + 8,)
            Measurement, see :class:`zerodyn.plant.MeasurementLayout`.

        Returns
        -------
        tau : ndarray, shape (n,), N m
            τ* of eq (17), held until the next sample.
        xc_next : ndarray, shape (nstates,)
            The controller state for the next sample.

        Raises
        ------
        SingularConfigurationError
            If J̃_P M0⁻¹ D is (near) singular.
        """
        L = self.layout
        Fdot, xc_next = self.force_rate.step(xc, y[L.force], y[L.force_rate])
        return self.torque(t, y, Fdot), xc_next

    def servo_signals(self, t, y, Fdot, terms: HybridTerms):
        """Measured and desired constraint-frame signals and the servo inputs (eq 24).

        Parameters
        ----------
        t : float, s
            Time of the sample.
        y : ndarray, shape (6n + 8,)
            Measurement, see :class:`zerodyn.plant.MeasurementLayout`.
        Fdot : ndarray, shape (2,), N/s
            Force-rate estimate.
        terms : HybridTerms
            The controller's model at the measured state (:func:`hybrid_terms`).

        Returns
        -------
        dict
            ``y_P`` (4,) = [y_P, ẏ_P, ÿ_P, y_P⁽³⁾], ``y_Pd`` (5,), ``f_F`` (2,) =
            [f_F, ḟ_F], ``f_Fd`` (3,), ``u_P``, ``u_F``, the E derivatives and the
            tip derivatives r2, ṙ2, r̈2, r⃛2.
        """
        L = self.layout
        r, rd, F = y[L.tip], y[L.tip_velocity], y[L.force]
        rdd, rddd = terms.r2_ddot, terms.r2_dddot
        if self._frame is None:
            Ed = self.constraint.E_derivatives(r, rd, rdd, rddd)
            Ei = inv_T_derivatives(Ed.E, Ed.E_dot, Ed.E_ddot)
        else:
            Ed, Ei = self._frame
        E, E1, E2, E3 = Ed
        if self._frame is None:
            yv = np.array([self.constraint.s(r), E[0] @ rd, E[0] @ rdd + E1[0] @ rd,
                           E[0] @ rddd + 2 * E1[0] @ rdd + E2[0] @ rd])
        else:                           # a line: E is constant, its derivatives vanish
            e = E[0]
            yv = np.array([e @ r + self._s_offset, e @ rd, e @ rdd, e @ rddd])
        yd = self.position.derivatives(t, 4)
        K_Pt, K_Pa, K_Pv, K_Pp, K_Fv, K_Fp = self.gains
        u_P = (yd[4] + K_Pt * (yd[3] - yv[3]) + K_Pa * (yd[2] - yv[2])
               + K_Pv * (yd[1] - yv[1]) + K_Pp * (yd[0] - yv[0]))
        f = Ei.E_inv_T @ F
        fdot = Ei.E_inv_T_dot @ F + Ei.E_inv_T @ Fdot
        fd = self.force.derivatives(t, 2)
        u_F = fd[2] + K_Fv * (fd[1] - fdot[1]) + K_Fp * (fd[0] - f[1])
        return dict(r=r, rd=rd, rdd=rdd, rddd=rddd, E=Ed, E_inv_T=Ei, y_P=yv, y_Pd=yd,
                    f_F=np.array([f[1], fdot[1]]), f_Fd=fd, u_P=u_P, u_F=u_F)

    def torque(self, t, y, Fdot, *, servo_inputs=None) -> np.ndarray:
        """τ* of eq (17) at time t for the measurement ``y`` and force rate ``Fdot``.

        Parameters
        ----------
        t : float, s
            Time of the sample.
        y : ndarray, shape (6n + 8,)
            Measurement (see class notes).
        Fdot : ndarray, shape (2,), N/s
            Force-rate estimate.
        servo_inputs : sequence of float, length n, optional
            (u_P, u_F, one per extra output) to use instead of the servos of eq (24):
            the input transformation of eq (17) alone, as the zero-dynamics analysis
            needs it.

        Returns
        -------
        ndarray, shape (n,), N m
            The joint torques τ*.

        Raises
        ------
        SingularConfigurationError
            If J̃_P M0⁻¹ D is (near) singular.
        """
        L = self.layout
        F = y[L.force]
        terms = hybrid_terms(self.arm, y[L.x], y[L.xd], F, Fdot)
        if not self.extra:
            cond = _condition_2x2(terms.decoupling)
            if not cond <= self.max_condition:
                raise SingularConfigurationError(t, cond, self.max_condition)
        sig = self.servo_signals(t, y, Fdot, terms)
        E, E1, E2, E3 = sig["E"]
        Ei = sig["E_inv_T"]
        if servo_inputs is not None and len(servo_inputs) != self.arm.n_links:
            raise ValueError(f"servo_inputs must give {self.arm.n_links} values "
                             "(u_P, u_F and one per extra output)")
        u_P, u_F = ((sig["u_P"], sig["u_F"]) if servo_inputs is None
                    else (servo_inputs[0], servo_inputs[1]))
        if self._frame is None:
            r4d = _solve2(E, np.array([u_P, 0.0]) - 3 * E1 @ sig["rddd"]
                          - 3 * E2 @ sig["rdd"] - E3 @ sig["rd"])
            Fdd_d = E.T @ (np.array([0.0, u_F]) - Ei.E_inv_T_ddot @ F
                           - 2 * Ei.E_inv_T_dot @ Fdot)
        else:                           # a line: eqs (18)-(19) without E derivatives
            r4d = _solve2(E, np.array([u_P, 0.0]))
            Fdd_d = E[1] * u_F
        w = terms.w if self.damping_matrix is None else (
            terms.w + terms.M0_inv @ (self.damping_matrix @ y[L.xd]))
        rhs = r4d - terms.J_F @ Fdd_d + terms.J_tilde @ w - terms.v1
        if not self.extra:
            tau = _solve2(terms.decoupling, rhs)
        else:
            A, b = self._extra_rows(t, y, terms, w, Fdd_d, servo_inputs)
            A, rhs = np.vstack([terms.decoupling, A]), np.concatenate([rhs, b])
            cond = float(np.linalg.cond(A / np.linalg.norm(A, axis=1, keepdims=True)))
            if not cond <= self.max_condition:
                raise SingularConfigurationError(t, cond, self.max_condition)
            tau = np.linalg.solve(A, rhs)
        if not np.all(np.isfinite(tau)):
            raise SingularConfigurationError(t, float(cond), self.max_condition)
        return tau

    def extra_signals(self, t, y, terms: HybridTerms):
        """Measured and desired derivatives of each extra output and its servo input.

        Parameters
        ----------
        t : float, s
            Time of the sample.
        y : ndarray, shape (6n + 8,)
            Measurement, see :class:`zerodyn.plant.MeasurementLayout`.
        terms : HybridTerms
            The controller's model at the measured state (:func:`hybrid_terms`).

        Returns
        -------
        list of dict
            Per extra output: ``degree``, ``e`` (its measured value and derivatives up
            to degree − 1, the higher ones from the controller's model), ``e_d``
            (degree + 1 values) and ``u``.
        """
        L = self.layout
        x, xd = y[L.x], y[L.xd]
        out = []
        K_Pt, K_Pa, K_Pv, K_Pp = self.gains[:4]
        K_Ev, K_Ep = self.extra_gains
        for e, tr, degree in zip(self.extra, self.extra_trajectories, self.extra_degrees):
            ed = tr.derivatives(float(t), degree)
            if degree == 2:
                ev = np.array([e.c @ x, e.c @ xd])
                u = ed[2] + K_Ev * (ed[1] - ev[1]) + K_Ep * (ed[0] - ev[0])
            else:
                ev = np.array([e.c @ x, e.c @ xd, -e.c @ terms.w, -e.c @ terms.w_dot])
                u = (ed[4] + K_Pt * (ed[3] - ev[3]) + K_Pa * (ed[2] - ev[2])
                     + K_Pv * (ed[1] - ev[1]) + K_Pp * (ed[0] - ev[0]))
            out.append(dict(degree=degree, e=ev, e_d=ed, u=u))
        return out

    def _extra_rows(self, t, y, terms, w, Fdd_d, servo_inputs):
        rows = outputs.extra_rows(self.extra, terms, self.arm.n_links)
        if servo_inputs is None:
            u = [s["u"] for s in self.extra_signals(t, y, terms)]
        else:
            u = list(servo_inputs[2:])
        A, b = [], []
        for (degree, row, drift, Frow), ui, expected in zip(rows, u, self.extra_degrees):
            if degree != expected:
                raise SingularConfigurationError(t, float("inf"), self.max_condition)
            if degree == 2:
                drift = -self.extra[len(A)].c @ w
            A.append(row)
            b.append(ui - drift - Frow @ Fdd_d)
        return np.array(A), np.array(b)
