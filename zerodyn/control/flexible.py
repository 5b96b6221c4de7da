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

import math

import numpy as np

from zerodyn.control import outputs
from zerodyn.control.flexible_sample import (data_block, initial_program, input_layout,
                                             loop_calls, output_layout, sample_program)
from zerodyn.control.force_rate import ForceRateEstimator
from zerodyn.control.library import HybridSample
from zerodyn.control.terms import (HybridTerms, SingularConfigurationError, hybrid_terms,
                                   hybrid_terms_batch)
from zerodyn.model import ArmModel
from zerodyn.plant import measurement_layout
from zerodyn.constraints import Constraint, EDerivatives, InverseTransposeDerivatives
from zerodyn.trajectories import Trajectory, require_order, trajectory_data

__all__ = ["FlexibleHybridController", "HybridTerms", "SingularConfigurationError", "hybrid_terms",
           "hybrid_terms_batch"]


class FlexibleHybridController(HybridSample):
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
    #: The run options (:class:`~zerodyn.control.ControllerOptions`) its builder reads.
    reads_options = ("force_rate", "force_rate_cutoff", "damping_in")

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
    #: The modules whose text defines its sample (part of the library's cache key).
    loop_modules = ("zerodyn.control.flexible_sample", "zerodyn.control.flexible",
                    "zerodyn.control.force_rate", "zerodyn.trajectories", "zerodyn.plant")
    #: Length of the state of its sample (the estimator's, also for ``ideal``).
    loop_states = 2
    data_block = staticmethod(data_block)
    sample_program = staticmethod(sample_program)
    initial_program = staticmethod(initial_program)
    loop_calls = staticmethod(loop_calls)
    output_layout = staticmethod(output_layout)

    @staticmethod
    def loop_ext(n_links: int) -> int:
        """Length of the sample's ``ext`` input (:func:`~zerodyn.control.flexible_sample.input_layout`).

        Parameters
        ----------
        n_links : int
            Number of links n.

        Returns
        -------
        int
        """
        return input_layout(n_links).size

    def loop_data(self) -> dict:
        """The controller's block of the compiled loop's data, by name
        (:func:`~zerodyn.control.flexible_sample.data_block`).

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
                   position=trajectory_data(self.position, 4),
                   force=trajectory_data(self.force, 2))
        for j, (e, tr, degree) in enumerate(zip(self.extra, self.extra_trajectories,
                                                self.extra_degrees)):
            out[f"extra{j}"] = dict(degree=degree, c=np.asarray(e.c, float),
                                    trajectory=trajectory_data(tr, 4))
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
        """One sample: (τ, next controller state), by the generated sample of
        :func:`~zerodyn.control.flexible_sample.sample_program` (the one the compiled loop runs).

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
            If J̃_P M0⁻¹ D (with the extra rows) is (near) singular.
        """
        v = self._sample(t, xc, y)
        return v["tau"].copy(), v["xc_next"][:self.nstates].copy()

    def servo_signals(self, t, y, Fdot, terms: HybridTerms | None = None):
        """Measured and desired constraint-frame signals and the servo inputs (eq 24).

        Parameters
        ----------
        t : float, s
            Time of the sample.
        y : ndarray, shape (6n + 8,)
            Measurement, see :class:`zerodyn.plant.MeasurementLayout`.
        Fdot : ndarray, shape (2,), N/s
            Force-rate estimate.
        terms : HybridTerms, optional
            Not needed: the sample evaluates the controller's model at ``y`` and
            ``Fdot`` itself (accepted from callers that hold them).

        Returns
        -------
        dict
            ``y_P`` (4,) = [y_P, ẏ_P, ÿ_P, y_P⁽³⁾], ``y_Pd`` (5,), ``f_F`` (2,) =
            [f_F, ḟ_F], ``f_Fd`` (3,), ``u_P``, ``u_F``, the E derivatives and the
            tip derivatives r2, ṙ2, r̈2, r⃛2.
        """
        g = self._signals(self._sample(t, None, y, Fdot=Fdot, check=False))
        return dict(r=g["r"], rd=g["rd"], rdd=g["rdd"], rddd=g["rddd"],
                    E=EDerivatives(g["E"], g["E1"], g["E2"], g["E3"]),
                    E_inv_T=InverseTransposeDerivatives(g["Eit"], g["Eit1"], g["Eit2"]),
                    y_P=g["y_P"], y_Pd=g["y_Pd"], f_F=g["f_F"], f_Fd=g["f_Fd"],
                    u_P=float(g["u_P"]), u_F=float(g["u_F"]))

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
        if servo_inputs is not None and len(servo_inputs) != self.arm.n_links:
            raise ValueError(f"servo_inputs must give {self.arm.n_links} values "
                             "(u_P, u_F and one per extra output)")
        return self._sample(t, None, y, Fdot=Fdot, servo=servo_inputs)["tau"].copy()

    def extra_signals(self, t, y, terms: HybridTerms | None = None, *, Fdot=None):
        """Measured and desired derivatives of each extra output and its servo input.

        Parameters
        ----------
        t : float, s
            Time of the sample.
        y : ndarray, shape (6n + 8,)
            Measurement, see :class:`zerodyn.plant.MeasurementLayout`.
        terms : HybridTerms, optional
            Not needed (as for :meth:`servo_signals`).
        Fdot : ndarray, shape (2,), N/s, optional, keyword-only
            Force rate of the controller's model (default the measured one of ``y``).

        Returns
        -------
        list of dict
            Per extra output: ``degree``, ``e`` (its measured value and derivatives up
            to degree − 1, the higher ones from the controller's model), ``e_d``
            (degree + 1 values) and ``u``.
        """
        Fdot = y[self.layout.force_rate] if Fdot is None else Fdot
        g = self._signals(self._sample(t, None, y, Fdot=Fdot, check=False))
        out = []
        for k in range(len(self.extra)):
            degree = int(g["degree"][k])
            out.append(dict(degree=degree, e=g["e"][k][:degree].copy(),
                            e_d=g["e_d"][k][:degree + 1].copy(), u=float(g["u"][k])))
        return out

    # ---------------------------------------------------------------- internals
    @staticmethod
    def _signals(v: dict) -> dict:
        return {k[len("signals."):]: np.array(a) for k, a in v.items()
                if k.startswith("signals.")}

    def _sample(self, t, xc, y, *, Fdot=None, servo=None, check: bool = True) -> dict:
        ext = np.zeros(input_layout(self.arm.n_links).size)
        if Fdot is not None:
            ext[0], ext[1:3] = 1.0, np.asarray(Fdot, dtype=float)
        if servo is not None:
            ext[3], ext[4:] = 1.0, np.asarray(servo, dtype=float)
        return self.generated_sample(t, xc, y, ext=ext, check=check)
