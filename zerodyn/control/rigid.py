"""Dynamic hybrid position/force control for rigid manipulators (the paper's ref [2]).

The comparison controller of the paper's section 5 (Figs 9, 10): Yoshikawa's
computed-torque hybrid controller, built on the *rigid* arm model only. It uses the
joint angles θ and rates θ̇ and the rigid model of :meth:`zerodyn.model.ArmModel.rigid_terms`
(Mr, hr, Jr, J̇r θ̇, r2r with every deflection held at zero); it knows nothing of δ, φ.

In the constraint frame y = [s(r), p(r)] (rows of ``E`` = [∂s/∂r; ∂p/∂r], see
:class:`zerodyn.trajectories.Constraint`), with ``r`` the tip position as the
controller sees it:

    ÿ*  = [ÿ_Pd + K_v (ẏ_Pd − ẏ_P) + K_p (y_Pd − y_P),  −K_nv ẏ_n]
    θ̈*  = (E Jr)⁻¹ (ÿ* − E J̇r θ̇ − Ė ṙ)
    f_cmd = f_Fd + K_f (f_Fd − f_F) + K_fi ∫ (f_Fd − f_F) dt,   f_F = (E⁻ᵀ F)[1]
    F_cmd = Eᵀ [0, f_cmd]
    τ   = Mr θ̈* + hr + Jrᵀ F_cmd

With the rigid model this gives ÿ_P = ÿ*_P and ÿ_n = ÿ*_n exactly whenever the
force the arm exerts equals F_cmd, which a rigid constraint enforces: the torque
term +Jrᵀ F_cmd cancels the reaction −Jrᵀ F of eq (7).

The normal direction is not position-servoed: Yoshikawa's constraint is rigid, the
tip cannot move along the normal, and its commanded normal acceleration is zero. On a
compliant environment the normal motion is then set by the force balance
Jrᵀ(F_cmd − F) and the environment's own damper; the optional ``K_nv`` adds
normal-velocity damping ÿ*_n = −K_nv ẏ_n, default off (0), which keeps the law the
one of ref [2].

References
----------
Paper (``/work/shared/paper/hybrid-control-flexible-2dof.md``) eq (7) (sign of the
force term), text after eq (24) (a rigid hybrid controller needs 2 derivatives of the
position and 0 of the force), section 5 (comparison, Figs 9, 10), ref [2]:
T. Yoshikawa, "Dynamic hybrid position/force control of robot manipulators —
description of hand constraints and calculation of joint driving force", IEEE J.
Robotics and Automation, RA-3(5), 1987.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from zerodyn.control import outputs
from zerodyn.control.flexible import SingularConfigurationError
from zerodyn.model import ArmModel
from zerodyn.plant import measurement_layout
from zerodyn.params import Params
from zerodyn.trajectories import REQUIRED_ORDERS, Constraint, Trajectory, require_order

__all__ = ["GAIN_PLACEMENTS", "RigidGains", "RigidHybridController", "RigidSignals",
           "default_rigid_gains"]

#: How :func:`default_rigid_gains` places the two poles of the position servo.
GAIN_PLACEMENTS = ("critical", "dominant")

_CONSUMER = "the rigid hybrid controller"


def _singular(t: float, cond: float, threshold: float) -> SingularConfigurationError:
    """The shared singularity error, its message naming this controller's matrix."""
    err = SingularConfigurationError(t, cond, threshold)
    err.args = (f"singular configuration at t = {t:.6g} s: condition number of E Jr "
                f"is {cond:.3e} (limit {threshold:.1e})",)
    return err


@dataclass(frozen=True)
class RigidGains:
    """Gains of the rigid hybrid controller.

    Attributes
    ----------
    K_p : float, 1/s²
        Position gain of the along-surface servo.
    K_v : float, 1/s
        Velocity gain of the along-surface servo.
    K_f : float, dimensionless
        Proportional force feedback on top of the feed-forward f_Fd.
    K_fi : float, 1/s
        Integral force feedback (0: off).
    K_nv : float, 1/s
        Normal-velocity damping ÿ*_n = −K_nv ẏ_n (0: off, the law of ref [2]).
    """

    K_p: float
    K_v: float
    K_f: float = 1.0
    K_fi: float = 0.0
    K_nv: float = 0.0

    def __post_init__(self):
        for name in ("K_p", "K_v", "K_f", "K_fi", "K_nv"):
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, (int, float, np.floating)):
                raise ValueError(f"{name} = {value!r} must be a number")
            value = float(value)
            if not math.isfinite(value) or value < 0.0:
                raise ValueError(f"{name} = {value!r} must be finite and >= 0")
            object.__setattr__(self, name, value)
        if self.K_p <= 0.0 or self.K_v <= 0.0:
            raise ValueError(f"K_p = {self.K_p!r} and K_v = {self.K_v!r} must be positive "
                             "(otherwise the position servo is not asymptotically stable)")

    def position_poles(self) -> np.ndarray:
        """Roots of s² + K_v s + K_p.

        Returns
        -------
        ndarray, shape (2,), complex, 1/s
            The poles of the rigid controller's position servo.
        """
        return np.roots([1.0, self.K_v, self.K_p])


def default_rigid_gains(params: Params, *, placement: str = "critical") -> RigidGains:
    """Default gains of the rigid controller, derived from the paper's servo gains.

    The paper does not give the rigid controller's gains. The defaults give its
    2nd-order position servo s² + K_v s + K_p the bandwidth of the slowest pole pair
    of the paper's 4th-order servo s⁴ + K_Pt s³ + K_Pa s² + K_Pv s + K_Pp (eq 24): the
    same natural frequency |λ|, but critically damped, so the rigid servo decays
    faster than that lightly damped pair (time constant 1/26.6 s instead of 1/0.64 s)
    and any oscillation in a run comes from the arm, not from the servo. With the
    default gains that pair is −0.64 ± 26.6i rad/s (|λ| = 26.64 rad/s, damping ratio
    0.024).

    Parameters
    ----------
    params : Params
        Supplies K_Pt, K_Pa, K_Pv, K_Pp.
    placement : {'critical', 'dominant'}
        ``'critical'`` (default): a double pole at −|λ| (K_p = |λ|², K_v = 2|λ|),
        critically damped, so any oscillation seen in a run comes from the arm and not
        from a lightly damped servo. ``'dominant'``: the poles equal the slowest pair
        itself (K_p = |λ|², K_v = −2 Re λ), 2.4 % damped like the flexible servo's
        slowest mode.

    Returns
    -------
    RigidGains
        With K_f = 1 (the force error fed back with the same weight as the
        feed-forward), K_fi = 0 and K_nv = 0. With the paper's gains and
        ``'critical'``: K_p = 709.6 1/s², K_v = 53.28 1/s.

    Notes
    -----
    The arm's first locked-joint elastic modes (about 13 and 21 rad/s with the
    defaults, :meth:`zerodyn.model.ArmModel.locked_modes`) lie below this bandwidth;
    the defaults are not detuned to spare them, since the rigid controller has no
    model of them.

    References
    ----------
    Paper eq (24) and section 5 (gains of the flexible controller).
    """
    if placement not in GAIN_PLACEMENTS:
        raise ValueError(f"placement = {placement!r} is not one of "
                         f"{', '.join(GAIN_PLACEMENTS)}")
    roots = np.roots([1.0, params.K_Pt, params.K_Pa, params.K_Pv, params.K_Pp])
    slow = roots[np.argmax(roots.real)]  # the pair closest to the imaginary axis
    omega = float(abs(slow))
    if placement == "critical":
        return RigidGains(K_p=omega**2, K_v=2.0 * omega)
    return RigidGains(K_p=omega**2, K_v=-2.0 * float(slow.real))


@dataclass(frozen=True)
class RigidSignals:
    """Constraint-frame signals of one sample of the rigid controller.

    Attributes
    ----------
    r, r_dot : ndarray, shape (2,), m, m/s
        Tip position and velocity the controller uses (rigid kinematics of θ, or the
        measured r2, ṙ2 with ``use_measured_tip``).
    y_P : ndarray, shape (2,)
        [y_P, ẏ_P] = [s(r), E[0] ṙ], m, m/s.
    y_Pd : ndarray, shape (3,)
        [y_Pd, ẏ_Pd, ÿ_Pd], m, m/s, m/s².
    y_n_dot : float, m/s
        Normal velocity E[1] ṙ.
    accel_command : ndarray, shape (2,), m/s²
        ÿ* = [ÿ*_P, ÿ*_n].
    f_F : float, N
        Generalised normal force (E⁻ᵀ F)[1] of the measured F.
    f_Fd : float, N
    f_cmd : float, N
        Commanded generalised normal force.
    F_cmd : ndarray, shape (2,), N
        Cartesian force command Eᵀ [0, f_cmd].
    E, E_dot : ndarray, shape (2, 2)
    """

    r: np.ndarray
    r_dot: np.ndarray
    y_P: np.ndarray
    y_Pd: np.ndarray
    y_n_dot: float
    accel_command: np.ndarray
    f_F: float
    f_Fd: float
    f_cmd: float
    F_cmd: np.ndarray
    E: np.ndarray
    E_dot: np.ndarray


class RigidHybridController:
    """Yoshikawa's dynamic hybrid position/force controller on the rigid arm model.

    Parameters
    ----------
    arm : ArmModel
        Supplies the rigid model (:meth:`ArmModel.rigid_terms`) and ``arm.params``.
    position : Trajectory
        Desired along-surface coordinate y_Pd(t), m; needs 2 derivatives.
    force : Trajectory
        Desired generalised normal force f_Fd(t), N (force of the end effector on the
        environment); needs 0 derivatives.
    constraint : Constraint, optional
        Default: plane y = ``arm.params.surface_y``.
    gains : RigidGains, optional
        Default :func:`default_rigid_gains` of ``arm.params``; change one gain with
        ``dataclasses.replace(default_rigid_gains(p), K_f=2.0)``.
    use_measured_tip : bool
        False (default): the tip position and velocity are the rigid kinematics of the
        measured joint angles, r = r2r(θ), ṙ = Jr(θ) θ̇ — all a rigid controller can
        know without a model of deflection. True: use the measured r2, ṙ2 of the
        measurement vector instead (a tip sensor), still with the rigid model for the
        inverse dynamics.
    period : float, optional, s
        Sampling period used to integrate the force error; default
        ``arm.params.sampling_period``.
    max_condition : float
        Largest condition number of E Jr accepted before
        :class:`~zerodyn.control.flexible.SingularConfigurationError` is raised.
    extra, extra_trajectories : optional
        The n − 2 extra outputs of an arm of n ≥ 3 links and their desired motions
        (defaults as for :class:`~zerodyn.control.flexible.FlexibleHybridController`).
        On the rigid model an extra output is c·θ (``body<i>`` = Σ_{j≤i} θj); it gets
        the position servo's K_v and K_p, and E Jr gains its rows c.

    Attributes
    ----------
    requires : tuple of int
        (2, 0): derivatives of the position and force trajectories it uses.
    nstates : int
        1: the integral of the force error ∫ (f_Fd − f_F) dt, N s (kept also when
        K_fi = 0, so a run records it).

    Notes
    -----
    Measurement ``y`` (6n + 8,) as :class:`zerodyn.plant.MeasurementLayout`: only θ and
    θ̇ (the motor-side joint angles and rates), F and, with ``use_measured_tip``, the
    tip position and velocity are read; the elastic entries are ignored.

    Ė = (∂E/∂r) ṙ is evaluated with the controller's ṙ (the one y_P is built from),
    i.e. the rigid-kinematics velocity by default; it needs no r̈ (only Ë, which a
    2nd-order servo does not use, would). For a line Ė = 0.

    The force law is feed-forward plus feedback, f_cmd = f_Fd + K_f (f_Fd − f_F) +
    K_fi ∫(f_Fd − f_F) dt; the integral is advanced by forward Euler,
    ξₖ₊₁ = ξₖ + T (f_Fd − f_F)ₖ, so the torque of sample k uses ξₖ.

    References
    ----------
    Paper eq (7), text after eq (24), section 5; Yoshikawa 1987 (paper ref [2]).
    """

    requires = (REQUIRED_ORDERS["rigid"]["position"], REQUIRED_ORDERS["rigid"]["force"])
    nstates = 1

    def __init__(self, arm: ArmModel, position: Trajectory, force: Trajectory,
                 constraint: Constraint | None = None, *, gains: RigidGains | None = None,
                 use_measured_tip: bool = False, period: float | None = None,
                 max_condition: float = 1e8, extra=None, extra_trajectories=None):
        require_order(position, self.requires[0], "position", consumer=_CONSUMER)
        require_order(force, self.requires[1], "force", consumer=_CONSUMER)
        if gains is not None and not isinstance(gains, RigidGains):
            raise TypeError(f"gains must be a RigidGains, not {type(gains).__name__}")
        if not isinstance(use_measured_tip, bool):
            raise TypeError(f"use_measured_tip = {use_measured_tip!r} must be a bool")
        self.extra, self.extra_trajectories = outputs.controller_extras(
            arm, extra, extra_trajectories, order=2, consumer=_CONSUMER)
        # on the rigid model δ = φ = 0: body<i> is the sum of the joint angles
        self._extra_rows = np.array([e.c[:arm.n_links] for e in self.extra]).reshape(
            len(self.extra), arm.n_links)
        self.arm = arm
        self.layout = measurement_layout(arm.n_links)
        self.position = position
        self.force = force
        self.constraint = constraint or Constraint.plane_y(arm.params.surface_y)
        self.gains = gains if gains is not None else default_rigid_gains(arm.params)
        self.use_measured_tip = use_measured_tip
        self.period = float(arm.params.sampling_period if period is None else period)
        if not (self.period > 0 and math.isfinite(self.period)):
            raise ValueError(f"period = {period!r} must be positive")
        self.max_condition = float(max_condition)

    @classmethod
    def from_task(cls, task, options) -> "RigidHybridController":
        """The rigid comparison controller of ``task`` (its builder in the registry).

        Parameters
        ----------
        task : Task
            Arm, desired motions, constraint and extra outputs.
        options : ControllerOptions
            Reads ``rigid_gains`` (None: :func:`default_rigid_gains`).

        Returns
        -------
        RigidHybridController
        """
        return cls(task.arm, task.position, task.force, task.constraint,
                   gains=options.rigid_gains, extra=task.extra,
                   extra_trajectories=task.extra_trajectories)

    def initial_state(self, y0) -> np.ndarray:
        """Controller state before the first sample: the force-error integral, 0 N s.

        Parameters
        ----------
        y0 : ndarray, shape (6n + 8,)
            The first measurement (not used: the integral starts at zero).

        Returns
        -------
        ndarray, shape (1,)
        """
        return np.zeros(1)

    def step(self, t, xc, y):
        """One sample.

        Parameters
        ----------
        t : float, s
            Time of the sample.
        xc : ndarray, shape (1,)
            Force-error integral, N s.
        y : ndarray, shape (6n + 8,)
            Measurement, see :class:`zerodyn.plant.MeasurementLayout`.

        Returns
        -------
        tau : ndarray, shape (2,), N m
        xc_next : ndarray, shape (1,)
        """
        tau, sig = self._solve(t, xc, y)
        xi = np.asarray(xc, dtype=float).reshape(1)
        return tau, xi + self.period * (sig.f_Fd - sig.f_F)

    def torque(self, t, xc, y) -> np.ndarray:
        """τ = Mr θ̈* + hr + Jrᵀ F_cmd of one sample.

        Parameters
        ----------
        t : float, s
            Time of the sample.
        xc : ndarray, shape (1,)
            Force-error integral, N s.
        y : ndarray, shape (6n + 8,)
            Measurement, see :class:`zerodyn.plant.MeasurementLayout`.

        Returns
        -------
        ndarray, shape (2,), N m
            The joint torques.

        Raises
        ------
        SingularConfigurationError
            If E Jr is (near) singular.
        """
        return self._solve(t, xc, y)[0]

    def servo_signals(self, t, xc, y) -> RigidSignals:
        """The constraint-frame signals and commands of one sample.

        Parameters
        ----------
        t : float, s
            Time of the sample.
        xc : ndarray, shape (1,)
            Force-error integral, N s.
        y : ndarray, shape (6n + 8,)
            Measurement, see :class:`zerodyn.plant.MeasurementLayout`.

        Returns
        -------
        RigidSignals
        """
        return self._signals(t, xc, *self._rigid(y))

    # ---------------------------------------------------------------- internals
    def _rigid(self, y):
        L = self.layout
        y = np.asarray(y, dtype=float)
        if y.shape != (L.size,):
            raise ValueError(f"measurement y must have shape ({L.size},), got {y.shape}")
        q = np.zeros(self.arm.nq)
        qd = np.zeros(self.arm.nq)
        q[L.theta] = y[L.theta]
        qd[L.theta] = y[L.theta_dot]
        Mr, hr, Jr, Jr_dot_qd, r2r = self.arm.rigid_terms(q, qd)
        if self.use_measured_tip:
            r, r_dot = y[L.tip].copy(), y[L.tip_velocity].copy()
        else:
            r, r_dot = r2r, Jr @ qd[L.theta]
        return y, Mr, hr, Jr, Jr_dot_qd, r, r_dot

    def _signals(self, t, xc, y, Mr, hr, Jr, Jr_dot_qd, r, r_dot) -> RigidSignals:
        c = self.constraint
        E = c.E(r)
        if c.is_line:
            E_dot = np.zeros((2, 2))
        else:
            zero = np.zeros(2)
            E_dot = c.E_derivatives(r, r_dot, zero, zero).E_dot
        k = self.gains
        y_P = np.array([c.s(r), E[0] @ r_dot])
        yd = self.position.derivatives(t, 2)
        y_n_dot = float(E[1] @ r_dot)
        accel = np.array([yd[2] + k.K_v * (yd[1] - y_P[1]) + k.K_p * (yd[0] - y_P[0]),
                          -k.K_nv * y_n_dot])
        f_F = float(np.linalg.solve(E.T, y[self.layout.force])[1])
        f_Fd = float(self.force.derivatives(t, 0)[0])
        xi = float(np.asarray(xc, dtype=float).reshape(-1)[0])
        f_cmd = f_Fd + k.K_f * (f_Fd - f_F) + k.K_fi * xi
        F_cmd = E.T @ np.array([0.0, f_cmd])
        return RigidSignals(r=r, r_dot=r_dot, y_P=y_P, y_Pd=yd, y_n_dot=y_n_dot,
                            accel_command=accel, f_F=f_F, f_Fd=f_Fd, f_cmd=f_cmd,
                            F_cmd=F_cmd, E=E, E_dot=E_dot)

    def _solve(self, t, xc, y):
        y, Mr, hr, Jr, Jr_dot_qd, r, r_dot = self._rigid(y)
        sig = self._signals(t, xc, y, Mr, hr, Jr, Jr_dot_qd, r, r_dot)
        A = sig.E @ Jr
        rhs = sig.accel_command - sig.E @ Jr_dot_qd - sig.E_dot @ r_dot
        if self.extra:
            # extra outputs e = c·θ on the rigid model: ë = c·θ̈ = ë_d + K_v ė~ + K_p e~
            L = self.layout
            th, thd = y[L.theta], y[L.theta_dot]
            k = self.gains
            u = [tr.derivatives(float(t), 2) for tr in self.extra_trajectories]
            u = np.array([ud[2] + k.K_v * (ud[1] - c @ thd) + k.K_p * (ud[0] - c @ th)
                          for c, ud in zip(self._extra_rows, u)])
            A, rhs = np.vstack([A, self._extra_rows]), np.concatenate([rhs, u])
        cond = float(np.linalg.cond(A))
        if not cond <= self.max_condition:
            raise _singular(t, cond, self.max_condition)
        theta_ddot = np.linalg.solve(A, rhs)
        tau = Mr @ theta_ddot + hr + Jr.T @ sig.F_cmd
        return tau, sig
