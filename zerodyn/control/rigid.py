"""Dynamic hybrid position/force control for rigid manipulators (the paper's ref [2]).

The comparison controller of the paper's section 5 (Figs 9, 10): Yoshikawa's
computed-torque hybrid controller, built on the *rigid* arm model only. It uses the
joint angles θ and rates θ̇ and the rigid model of :meth:`zerodyn.model.ArmModel.rigid_terms`
(Mr, hr, Jr, J̇r θ̇, r2r with every deflection held at zero); it knows nothing of δ, φ.

In the constraint frame y = [s(r), p(r)] (rows of ``E`` = [∂s/∂r; ∂p/∂r], see
:class:`zerodyn.constraints.Constraint`), with ``r`` the tip position as the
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

import functools
import math
from dataclasses import dataclass

import numpy as np

from zerodyn.control import outputs
from zerodyn.control.library import HybridSample
from zerodyn.model import ArmModel
from zerodyn.plant import measurement_layout
from zerodyn.params import Params
from zerodyn.constraints import Constraint
from zerodyn.trajectories import REQUIRED_ORDERS, Trajectory, require_order, trajectory_data

__all__ = ["GAIN_PLACEMENTS", "RigidGains", "RigidHybridController", "RigidSignals",
           "default_rigid_gains"]

#: How :func:`default_rigid_gains` places the two poles of the position servo.
GAIN_PLACEMENTS = ("critical", "dominant")

_CONSUMER = "the rigid hybrid controller"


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


def loop_calls(n_links: int) -> tuple:
    """The kernels the rigid controller's sample calls, in the order of its table.

    Parameters
    ----------
    n_links : int
        Number of links n.

    Returns
    -------
    tuple of str
        The arm's ``rigid``, the constraint's ``frame`` and one desired-motion kernel
        per role (``traj2_position``, ``traj0_force``, ``traj2_extra<j>``).
    """
    return (("rigid", "frame", "traj2_position", "traj0_force")
            + tuple(f"traj2_extra{j}" for j in range(n_links - 2)))


def initial_program(n_links: int, n_params: int):
    """The rigid controller's initial state as a program: the force-error integral
    starts at 0 N s.

    Parameters
    ----------
    n_links : int
        Number of links n.
    n_params : int
        Length of the model's parameter vector.

    Returns
    -------
    SampleProgram
        ``ctl_rigid_init(y, d, xc)``.
    """
    from zerodyn.plant import measurement_layout
    from zerodyn.symbolic.layout import Layout
    from zerodyn.symbolic.sample_program import SampleProgram

    data = data_block(n_links, n_params)
    prog = SampleProgram("ctl_rigid_init", [("y", measurement_layout(n_links).vector),
                                            ("d", data)],
                         Layout("xc", (("xi", ()),)), {})
    prog.output({"xi": 0})
    return prog


@functools.lru_cache(maxsize=None)
def data_block(n_links: int, n_params: int):
    """The rigid controller's block of the compiled loop's data
    (:func:`zerodyn.symbolic.loop.data_layout`), what its sample reads as ``d``.

    Parameters
    ----------
    n_links : int
        Number of links n.
    n_params : int
        Length of the model's parameter vector.

    Returns
    -------
    Layout
        ``max_condition``, ``gains`` (K_v, K_p, K_nv, K_f, K_fi), ``use_tip``,
        ``period``, the model's ``p``, the line's ``E`` and ``s_off``, the desired
        ``position`` (2 derivatives) and ``force`` (0), and per extra output
        ``extra<j>``: its ``row`` of E Jr (n) and ``trajectory`` (2).
    """
    from zerodyn.symbolic.layout import Layout
    from zerodyn.symbolic.loop import trajectory_layout

    n = n_links
    extra = tuple((f"extra{j}", Layout("extra", (("row", (n,)),
                                                 ("trajectory", trajectory_layout(2)))))
                  for j in range(n - 2))
    return Layout("rigid", (("max_condition", ()), ("gains", (5,)), ("use_tip", ()),
                            ("period", ()), ("p", (n_params,)), ("E", (2, 2)),
                            ("s_off", ()), ("position", trajectory_layout(2)),
                            ("force", trajectory_layout(0))) + extra)


@functools.lru_cache(maxsize=None)
def output_layout(n_links: int):
    """What the rigid controller's sample writes.

    Parameters
    ----------
    n_links : int
        Number of links n.

    Returns
    -------
    Layout
        ``tau`` (n), ``xc_next`` (1), ``status`` (0; 1: E Jr singular; 2: a non-finite
        τ), ``cond`` (of E Jr) and ``signals``, the fields of :class:`RigidSignals`.
    """
    from zerodyn.symbolic.layout import Layout

    signals = Layout("signals", (("r", (2,)), ("r_dot", (2,)), ("y_P", (2,)),
                                 ("y_Pd", (3,)), ("y_n_dot", ()), ("accel_command", (2,)),
                                 ("f_F", ()), ("f_Fd", ()), ("f_cmd", ()), ("F_cmd", (2,)),
                                 ("E", (2, 2)), ("E_dot", (2, 2))))
    return Layout("out", (("tau", (n_links,)), ("xc_next", (1,)), ("status", ()),
                          ("cond", ()), ("signals", signals)))


def sample_program(n_links: int, n_params: int, kernels: dict):
    """The rigid controller's sample, written once
    (:class:`~zerodyn.symbolic.sample_program.SampleProgram`).

    Inputs ``t`` (1), ``y`` (the measurement), ``xc`` (the force-error integral ξ) and
    ``d`` (:func:`data_block`); it
    calls the arm's ``rigid`` kernel and the constraint's ``frame``
    (:data:`zerodyn.constraints.FRAME_KERNEL`) and writes :func:`output_layout`. The
    compiled loop and :meth:`RigidHybridController.step` both run it.

    Parameters
    ----------
    n_links : int
        Number of links n.
    n_params : int
        Length of the model's parameter vector.
    kernels : dict
        The kernels it may call (name -> (args, outputs)): the arm library's and
        ``frame``.

    Returns
    -------
    SampleProgram
    """
    import sympy as sp

    from zerodyn.plant import measurement_layout
    from zerodyn.symbolic.layout import Layout
    from zerodyn.symbolic.sample_program import (SampleProgram, block_entries, dot, isfinite,
                                                 not_le)
    from zerodyn.constraints import FRAME_KERNEL
    from zerodyn.trajectories import trajectory_kernel

    n, N = n_links, 3 * n_links
    data = data_block(n, n_params)
    kernels = dict(kernels, frame=FRAME_KERNEL, traj2_position=trajectory_kernel(2),
                   traj0_force=trajectory_kernel(0),
                   **{f"traj2_extra{e}": trajectory_kernel(2) for e in range(n - 2)})
    prog = SampleProgram("ctl_rigid", [("t", Layout("t", (("t", ()),))),
                                       ("y", measurement_layout(n).vector),
                                       ("xc", Layout("xc", (("xi", ()),))), ("d", data)],
                         output_layout(n), kernels, loop_calls(n))
    t = prog.inputs["t"]["t"][0]
    y, d = prog.inputs["y"], prog.inputs["d"]
    xi = prog.inputs["xc"]["xi"][0]
    th, thd = list(y["x"][:n, 0]), list(y["xd"][:n, 0])
    zeros = [0] * (N - n)
    R = prog.call("rigid", th + zeros, thd + zeros, d["p"])
    Mr, hr, Jr, Jdq, tip_r = R["Mr"], R["hr"], R["Jr"], R["Jr_dot_qd"], R["tip_r"]
    Kv, Kp, Knv, Kf, Kfi = d["gains"]
    F = y["force"]
    with sp.evaluate(False):
        # the tip: rigid kinematics of θ, or the measured one (a tip sensor)
        use_tip = d["use_tip"][0] > 0.5
        r = prog.let("r", [sp.Piecewise((y["tip"][k], use_tip), (tip_r[k], True))
                           for k in range(2)], exact=True)
        rd = prog.let("rd", [sp.Piecewise((y["tip_velocity"][k], use_tip),
                                          (dot(Jr[k, :], thd), True)) for k in range(2)],
                      exact=True)
    fr = prog.call("frame", r, rd, list(d["E"]) + [d["s_off"][0]])
    s, E, E_dot = fr["s"][0], fr["E"], fr["E_dot"]
    yd = prog.call("traj2_position", [t], block_entries(d, "position"))["d"]
    with sp.evaluate(False):
        yP = prog.let("yP", [s, dot(E[0, :], rd)], exact=True)
        yn_dot = prog.let("yn", [dot(E[1, :], rd)], exact=True)[0]
        acc = prog.let("acc", [yd[2] + Kv * (yd[1] - yP[1]) + Kp * (yd[0] - yP[0]),
                               (-Knv) * yn_dot], exact=True)
        # f_F = (E⁻ᵀ F)[1] by Cramer's rule on Eᵀ
        f1 = prog.let("fF", [(E[0, 0] * F[1] - E[0, 1] * F[0])
                             / (E[0, 0] * E[1, 1] - E[1, 0] * E[0, 1])], exact=True)[0]
    fd = prog.call("traj0_force", [t], block_entries(d, "force"))["d"][0]
    with sp.evaluate(False):
        f_cmd = prog.let("fcmd", [fd + Kf * (fd - f1) + Kfi * xi], exact=True)[0]
        Fc = prog.let("Fc", [E[1, 0] * f_cmd, E[1, 1] * f_cmd], exact=True)
    A = [[None] * n for _ in range(n)]
    b = [None] * n
    with sp.evaluate(False):
        for row in range(2):
            for j in range(n):
                A[row][j] = E[row, 0] * Jr[0, j] + E[row, 1] * Jr[1, j]
            b[row] = (acc[row] - (E[row, 0] * Jdq[0] + E[row, 1] * Jdq[1])
                      - (E_dot[row, 0] * rd[0] + E_dot[row, 1] * rd[1]))
    for e in range(n - 2):
        # extra output c·θ on the rigid model: ë = ë_d + K_v ė~ + K_p e~
        c = list(d[f"extra{e}.row"])
        ud = prog.call(f"traj2_extra{e}", [t],
                       block_entries(d, f"extra{e}.trajectory"))["d"]
        with sp.evaluate(False):
            A[2 + e] = c
            b[2 + e] = ud[2] + Kv * (ud[1] - dot(c, thd)) + Kp * (ud[0] - dot(c, th))
    thdd, cond = prog.solve("thdd", sp.Matrix(A), sp.Matrix(b), exact=True)
    with sp.evaluate(False):
        tau = prog.let("tau", [dot(Mr[i, :], thdd) + hr[i] + (Jr[0, i] * Fc[0]
                                                            + Jr[1, i] * Fc[1])
                               for i in range(n)], exact=True)
        xc_next = prog.let("xi", [xi + d["period"][0] * (fd - f1)], exact=True)
    status = sp.Piecewise((1, not_le(cond, d["max_condition"][0])),
                          (2, sp.Not(sp.And(*[isfinite(v) for v in tau]))), (0, True))
    prog.output({"tau": tau, "xc_next": xc_next, "status": status, "cond": cond,
                 "signals.r": r, "signals.r_dot": rd, "signals.y_P": yP,
                 "signals.y_Pd": yd, "signals.y_n_dot": yn_dot,
                 "signals.accel_command": acc, "signals.f_F": f1, "signals.f_Fd": fd,
                 "signals.f_cmd": f_cmd, "signals.F_cmd": Fc, "signals.E": E,
                 "signals.E_dot": E_dot})
    return prog


class RigidHybridController(HybridSample):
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
    #: The run options (:class:`~zerodyn.control.ControllerOptions`) its builder reads.
    reads_options = ("rigid_gains",)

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

    #: The compiled loop's name for this controller (its data layout and library).
    loop_name = "rigid"
    #: The modules whose text defines its sample (part of the library's cache key).
    loop_modules = ("zerodyn.control.rigid", "zerodyn.trajectories", "zerodyn.plant")
    #: Length of the state of its sample.
    loop_states = 1
    singular_matrix = "E Jr"
    data_block = staticmethod(data_block)
    sample_program = staticmethod(sample_program)
    initial_program = staticmethod(initial_program)
    loop_calls = staticmethod(loop_calls)
    output_layout = staticmethod(output_layout)

    def loop_data(self) -> dict:
        """The controller's data block of its sample, by name (:func:`data_block`).

        Returns
        -------
        dict
        """
        k = self.gains
        zero = np.zeros(2)
        out = dict(max_condition=self.max_condition,
                   gains=[k.K_v, k.K_p, k.K_nv, k.K_f, k.K_fi],
                   use_tip=float(self.use_measured_tip), period=self.period, p=self.arm.p,
                   E=self.constraint.E(zero), s_off=self.constraint.s(zero),
                   position=trajectory_data(self.position, 2),
                   force=trajectory_data(self.force, 0))
        for j, (row, tr) in enumerate(zip(self._extra_rows, self.extra_trajectories)):
            out[f"extra{j}"] = dict(row=row, trajectory=trajectory_data(tr, 2))
        return out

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
        """One sample: the generated sample of :func:`sample_program`, the one the
        compiled loop runs.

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
        tau : ndarray, shape (n,), N m
        xc_next : ndarray, shape (1,)

        Raises
        ------
        SingularConfigurationError
            If E Jr (with the extra rows) is (near) singular.
        """
        v = self._sample(t, xc, y)
        return v["tau"].copy(), v["xc_next"].copy()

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
        ndarray, shape (n,), N m
            The joint torques.

        Raises
        ------
        SingularConfigurationError
            If E Jr is (near) singular.
        """
        return self._sample(t, xc, y)["tau"].copy()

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
        v = self._sample(t, xc, y, check=False)
        g = {k[len("signals."):]: np.array(a) for k, a in v.items()
             if k.startswith("signals.")}
        for name in ("y_n_dot", "f_F", "f_Fd", "f_cmd"):
            g[name] = float(g[name])
        return RigidSignals(**g)

    # ---------------------------------------------------------------- internals
    def _sample(self, t, xc, y, *, check: bool = True) -> dict:
        return self.generated_sample(t, np.asarray(xc, dtype=float).reshape(1), y,
                                     check=check)
