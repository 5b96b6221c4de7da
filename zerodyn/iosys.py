"""python-control views of the arm plant, its controllers and their closed loop.

The plant and the controllers of :mod:`zerodyn.control` are plain callables; this
module wraps them as :class:`control.NonlinearIOSystem` objects so that
python-control's tools (``input_output_response``, ``linearize``, ``interconnect``,
``find_eqpt``) apply to them unchanged.

Signals
-------
Plant states are :data:`STATE_SIGNALS`, the coordinates of
:data:`zerodyn.model.STATE_NAMES` and their rates::

    theta1 theta2 delta1 delta2 phi1 phi2 theta1_dot ... phi2_dot

Plant inputs are ``tau1, tau2`` (N m). The measurement of
:meth:`zerodyn.plant.ArmPlant.measure` is published under :data:`MEASUREMENT_SIGNALS`,
the names of :data:`zerodyn.plant.MEASUREMENT_NAMES` made valid python-control signal
names (``x[i]`` becomes the i-th state name, ``xd[i]`` its ``_dot``)::

    theta1 ... phi2_dot  r2_x r2_y  r2dot_x r2dot_y  F_x F_y  Fdot_x Fdot_y

Controllers read these names, so ``control.interconnect`` connects plant and
controller by name.

Direct feedthrough and the algebraic loop
-----------------------------------------
Ḟ (``Fdot_x``, ``Fdot_y``) is the exact rate of the contact force. In contact it
depends on the tip acceleration, hence on the torque applied at the same instant:
the plant has direct feedthrough from τ to Ḟ, and only there. (The dependence
passes through J M⁻¹ D, which vanishes at zero deflection but not at a deflected
state.) A controller using the ``ideal`` force-rate sensor reads Ḟ and outputs τ, so
plant and controller form an algebraic loop. python-control does not solve
algebraic loops: an interconnected system propagates its internal signals by
fixed-point sweeps (as many as there are subsystems plus one) and accepts them only
when a sweep leaves every input exactly unchanged; otherwise it raises
``RuntimeError('algebraic loop detected')`` at the first evaluation in contact.

:func:`closed_loop_iosys` therefore breaks the loop inside the controller: its
continuous-time law is given the plant's contact model (:func:`controller_iosys`
with ``plant=``) and solves ``Ḟ = Ḟ_plant(X, τ)``, ``τ = τ*(y, Ḟ)`` itself, exactly,
because both maps are affine (Ḟ is affine in the acceleration, which is affine in
τ; τ* of eq (17) is affine in Ḟ). Its inputs then omit the Ḟ signals and no
τ-dependent signal crosses the interconnection. The plant keeps its full 20-signal
measurement as outputs; only its Ḟ outputs stay unconnected.

Sampled-data controllers
------------------------
``controller_iosys(controller, dt=T)`` gives the discrete-time system whose update
and output functions are ``controller.step``. python-control refuses to interconnect
it with the continuous-time plant (``ValueError('Systems have incompatible
timebases')``); the sampled-data loop is :func:`zerodyn.simulation.simulate_sampled`.

References
----------
Paper eqs (7) (plant) and (8)–(24) (controller).
"""

from __future__ import annotations

import math
import re

import control
import numpy as np

from zerodyn.model import STATE_NAMES
from zerodyn.plant import MEASUREMENT_NAMES, ArmPlant

__all__ = ["STATE_SIGNALS", "MEASUREMENT_SIGNALS", "TIP_SIGNALS", "INPUT_SIGNALS",
           "PLANT_OUTPUTS", "plant_iosys", "controller_iosys", "closed_loop_iosys",
           "closed_loop_initial_state"]

#: Plant state names: the coordinates and their rates, (12,).
STATE_SIGNALS = STATE_NAMES + tuple(f"{n}_dot" for n in STATE_NAMES)

#: Plant input names, N m.
INPUT_SIGNALS = ("tau1", "tau2")


def _signal_name(label: str) -> str:
    """A valid python-control signal name for one entry of MEASUREMENT_NAMES."""
    match = re.fullmatch(r"(x|xd)\[(\d)\]", label)
    if match:
        base = STATE_NAMES[int(match.group(2))]
        return base if match.group(1) == "x" else f"{base}_dot"
    if not label.isidentifier():
        raise ValueError(f"measurement label {label!r} has no signal-name translation")
    return label


#: The 20 measurement signals, in the order of :meth:`ArmPlant.measure`.
MEASUREMENT_SIGNALS = tuple(_signal_name(label) for label in MEASUREMENT_NAMES)

#: The physically meaningful outputs: tip position (m) and contact force (N).
TIP_SIGNALS = ("r2_x", "r2_y", "F_x", "F_y")

#: Output choices of :func:`plant_iosys`.
PLANT_OUTPUTS = ("measurement", "tip")

_FDOT = MEASUREMENT_SIGNALS.index("Fdot_x")
_NO_FDOT_SIGNALS = MEASUREMENT_SIGNALS[:_FDOT]
_FILTER_STATES = {"filtered": ("xi_x", "xi_y"), "difference": ("F_prev_x", "F_prev_y")}


def plant_iosys(plant: ArmPlant, *, outputs: str = "measurement",
                name: str = "arm") -> control.NonlinearIOSystem:
    """The plant as a continuous-time :class:`control.NonlinearIOSystem`.

    Parameters
    ----------
    plant : ArmPlant
    outputs : {'measurement', 'tip'}
        ``'measurement'``: the 20 signals of :data:`MEASUREMENT_SIGNALS` (what the
        controllers read); ``'tip'``: :data:`TIP_SIGNALS`, [r2_x, r2_y, F_x, F_y].
    name : str
        System name (prefix of the states in an interconnection).

    Returns
    -------
    control.NonlinearIOSystem
        States :data:`STATE_SIGNALS` (rad, m and their rates), inputs ``tau1, tau2``
        (N m), ``dt = 0``. The right-hand side is :meth:`ArmPlant.rhs`; the outputs
        are :meth:`ArmPlant.measure` or :meth:`ArmPlant.outputs`.

    Notes
    -----
    With ``outputs='measurement'`` the outputs ``Fdot_x, Fdot_y`` depend on the input
    (direct feedthrough: in contact Ḟ depends on the acceleration the present τ
    produces), so a linearisation in contact at a deflected state has a nonzero D
    matrix in those two rows only. All other outputs, and every output of ``'tip'``,
    depend on the state alone. Connecting the Ḟ outputs back to a controller that
    reads them forms an algebraic loop that python-control refuses (module
    docstring; :func:`closed_loop_iosys` avoids it).

    Raises
    ------
    ValueError
        If ``outputs`` is not one of :data:`PLANT_OUTPUTS`.
    """
    if outputs not in PLANT_OUTPUTS:
        raise ValueError(f"outputs = {outputs!r} is not one of {', '.join(PLANT_OUTPUTS)}")

    def updfcn(t, x, u, params):
        return plant.rhs(t, x, u)

    if outputs == "measurement":
        def outfcn(t, x, u, params):
            return plant.measure(t, x, u)
        names = MEASUREMENT_SIGNALS
    else:
        def outfcn(t, x, u, params):
            return plant.outputs(x)
        names = TIP_SIGNALS
    return control.nlsys(updfcn, outfcn, inputs=list(INPUT_SIGNALS), outputs=list(names),
                         states=list(STATE_SIGNALS), dt=0, name=name)


def _check_controller(controller):
    missing = [a for a in ("torque", "step", "force_rate", "period", "nstates",
                           "initial_state") if not hasattr(controller, a)]
    if missing:
        raise TypeError(f"{type(controller).__name__} is not a zerodyn controller: it "
                        f"lacks {', '.join(missing)} (see FlexibleHybridController)")


def _measurement_vector(u, Fdot):
    y = np.empty(len(MEASUREMENT_SIGNALS))
    y[:_FDOT] = u[:_FDOT]
    y[_FDOT:] = Fdot
    return y


def _provisional(u) -> bool:
    """True for the all-zero input python-control's interconnection sweeps start from.

    Before the signals have propagated, ``InterconnectedSystem`` evaluates every
    subsystem once with its internally connected inputs at zero. An all-zero
    measurement is not one a plant can produce (x = 0 puts the tip at (l1 + l2, 0),
    not at r2 = 0), and at x = 0 the arm is stretched, where the controller is
    singular; that provisional evaluation is answered with τ = 0 instead of raising.
    """
    return not np.any(u)


def _loop_solver(controller, plant: ArmPlant):
    """τ(t, u) solving τ = τ*(y(Ḟ), Ḟ), Ḟ = Ḟ_plant(X, τ) for the ideal Ḟ sensor.

    Both maps are affine, Ḟ = Ḟ0 + G τ and τ = τ0 + B (Ḟ − Ḟ0), so three plant
    measurements and three evaluations of the law give G and B exactly (up to
    rounding) and τ = (I − B G)⁻¹ τ0 solves the loop without iteration.
    """
    eye = np.eye(2)

    def solve(t, u):
        X = u[:12]
        Fdot0 = plant.measure(t, X, np.zeros(2))[_FDOT:]
        G = np.column_stack([plant.measure(t, X, eye[j])[_FDOT:] - Fdot0
                             for j in range(2)])
        tau0 = controller.torque(t, _measurement_vector(u, Fdot0), Fdot0)
        if not np.any(G):
            # off the contact (or at zero force) Ḟ does not depend on τ
            return tau0
        B = np.empty((2, 2))
        for j in range(2):
            Fd = Fdot0 + eye[j]
            B[:, j] = controller.torque(t, _measurement_vector(u, Fd), Fd) - tau0
        return np.linalg.solve(eye - B @ G, tau0)

    return solve


def controller_iosys(controller, *, dt: float | None = None,
                     plant: ArmPlant | None = None,
                     name: str = "controller") -> control.NonlinearIOSystem:
    """A zerodyn controller as a :class:`control.NonlinearIOSystem`.

    Parameters
    ----------
    controller : FlexibleHybridController
        Any controller with ``torque(t, y, Fdot)``, ``step(t, xc, y)``,
        ``force_rate`` (a :class:`~zerodyn.control.force_rate.ForceRateEstimator`),
        ``period``, ``nstates`` and ``initial_state(y0)``.
    dt : float, optional, s
        None (default): the continuous-time control law, τ*(t, y, Ḟ) evaluated at
        every instant. A number: the sampled controller, a discrete-time system with
        sampling period ``dt``, which must equal ``controller.period``.
    plant : ArmPlant, optional
        Continuous time with the ``ideal`` force-rate sensor only: the plant whose
        contact law defines the true Ḟ. The law then solves the loop Ḟ ↔ τ itself
        (see the module docstring) and does not read the Ḟ signals.
    name : str

    Returns
    -------
    control.NonlinearIOSystem
        Outputs ``tau1, tau2`` (N m). Inputs, by case:

        * continuous, ``ideal``, no ``plant``: all 20 :data:`MEASUREMENT_SIGNALS`;
          Ḟ is read from ``Fdot_x, Fdot_y``. No states.
        * continuous, ``ideal``, with ``plant``: the 18 signals before ``Fdot_x``.
          No states.
        * continuous, ``filtered``: the 18 signals before ``Fdot_x``; states
          ``xi_x, xi_y`` (N) of the continuous dirty derivative
          ξ̇ = ω_c (F − ξ), Ḟ ≈ ω_c (F − ξ), whose zero-order-hold discretisation is
          the sampled estimator; start it at ξ(0) = F(0).
        * discrete (``dt`` given): all 20 signals; states those of the force-rate
          estimator (none for ``ideal``, ``F_prev_x, F_prev_y`` for ``difference``,
          ``xi_x, xi_y`` for ``filtered``), started at
          ``controller.initial_state(y0)``. Update and output are the two halves of
          ``controller.step``.

    Raises
    ------
    ValueError
        For the ``difference`` estimator in continuous time (a backward difference
        over one sample has no continuous-time counterpart), for ``plant`` with a
        discrete-time or non-``ideal`` controller, or for ``dt`` different from
        ``controller.period``.
    TypeError
        If ``controller`` lacks the controller interface.

    Notes
    -----
    The discrete-time system cannot be interconnected with :func:`plant_iosys`:
    python-control refuses mixed timebases (``ValueError('Systems have incompatible
    timebases')``). Simulate the sampled-data loop with
    :func:`zerodyn.simulation.simulate_sampled`.

    A :class:`~zerodyn.control.flexible.SingularConfigurationError` raised by the law
    propagates out of ``control.input_output_response``; only the provisional all-zero
    input of an interconnection's first sweep is answered with τ = 0.
    """
    _check_controller(controller)
    method = controller.force_rate.method
    if dt is not None:
        if plant is not None:
            raise ValueError("plant= applies to the continuous-time controller only "
                             "(the sampled controller reads the sampled Ḟ)")
        return _sampled_iosys(controller, dt, name)
    if method == "difference":
        raise ValueError("force_rate = 'difference' (a backward difference over one "
                         "sample) has no continuous-time counterpart; use 'ideal' or "
                         "'filtered', or the sampled controller (dt = controller.period) "
                         "with zerodyn.simulation.simulate_sampled")
    if plant is not None and method != "ideal":
        raise ValueError(f"plant= solves the loop of the 'ideal' force-rate sensor; "
                         f"force_rate = {method!r} does not read the plant's Ḟ")
    if method == "filtered":
        return _filtered_iosys(controller, name)
    cache = {}

    if plant is None:
        def law(t, u):
            return controller.torque(t, u, u[_FDOT:])
        inputs = MEASUREMENT_SIGNALS
    else:
        law = _loop_solver(controller, plant)
        inputs = _NO_FDOT_SIGNALS

    def outfcn(t, x, u, params):
        if _provisional(u):
            return np.zeros(2)
        # python-control evaluates the outputs repeatedly at one (t, u) per step
        key = (t, u.tobytes())
        if cache.get("key") != key:
            cache["key"], cache["tau"] = key, np.asarray(law(t, u), dtype=float)
        return cache["tau"].copy()

    return control.nlsys(None, outfcn, inputs=list(inputs), outputs=list(INPUT_SIGNALS),
                         dt=0, name=name)


def _filtered_iosys(controller, name):
    wc = controller.force_rate.cutoff
    F = slice(_FDOT - 2, _FDOT)

    def updfcn(t, x, u, params):
        return wc * (u[F] - x)

    def outfcn(t, x, u, params):
        if _provisional(u):
            return np.zeros(2)
        Fdot = wc * (u[F] - x)
        return controller.torque(t, _measurement_vector(u, Fdot), Fdot)

    return control.nlsys(updfcn, outfcn, inputs=list(_NO_FDOT_SIGNALS),
                         outputs=list(INPUT_SIGNALS), states=list(_FILTER_STATES["filtered"]),
                         dt=0, name=name)


def _sampled_iosys(controller, dt, name):
    period = controller.period
    if not (isinstance(dt, (int, float)) and not isinstance(dt, bool) and dt > 0
            and math.isclose(dt, period, rel_tol=1e-12)):
        raise ValueError(f"dt = {dt!r} must be the controller's sampling period "
                         f"{period!r} s (its force-rate estimator is discretised for it)")
    nstates = controller.nstates
    states = list(_FILTER_STATES[controller.force_rate.method]) if nstates else 0

    def updfcn(t, x, u, params):
        return controller.step(t, x, u)[1]

    def outfcn(t, x, u, params):
        if _provisional(u):
            return np.zeros(2)
        return controller.step(t, x, u)[0]

    return control.nlsys(updfcn, outfcn, inputs=list(MEASUREMENT_SIGNALS),
                         outputs=list(INPUT_SIGNALS), states=states, dt=period, name=name)


def closed_loop_iosys(plant: ArmPlant, controller, *,
                      name: str = "closed_loop") -> control.InterconnectedSystem:
    """Plant and continuous-time controller, interconnected by signal name.

    Parameters
    ----------
    plant : ArmPlant
    controller : FlexibleHybridController
        With the ``ideal`` or ``filtered`` force-rate estimator.
    name : str

    Returns
    -------
    control.InterconnectedSystem
        No inputs (the desired motion is inside the controller); outputs
        :data:`TIP_SIGNALS` (tip position, m; contact force, N); states the plant's
        (``arm_theta1``, ...) followed by the controller's (none for ``ideal``,
        ``controller_xi_x, controller_xi_y`` for ``filtered``). Start it from
        :func:`closed_loop_initial_state`.

    Notes
    -----
    With the ``ideal`` sensor the controller is built with ``plant=plant`` so that it
    solves the Ḟ ↔ τ loop itself (module docstring); the plant's ``Fdot_x, Fdot_y``
    outputs are left unconnected. This is the continuous-time law, not the paper's
    sampled controller: compare with :func:`zerodyn.simulation.simulate_sampled` for
    the effect of sampling.

    Raises
    ------
    ValueError
        For the ``difference`` estimator (see :func:`controller_iosys`).
    """
    _check_controller(controller)
    arm = plant_iosys(plant, outputs="measurement", name="arm")
    ideal = controller.force_rate.method == "ideal"
    ctrl = controller_iosys(controller, plant=plant if ideal else None, name="controller")
    return control.interconnect(
        [arm, ctrl], inplist=[], outlist=[f"arm.{s}" for s in TIP_SIGNALS],
        outputs=list(TIP_SIGNALS), ignore_outputs=["arm.Fdot_x", "arm.Fdot_y"],
        name=name)


def closed_loop_initial_state(plant: ArmPlant, controller, X0=None) -> np.ndarray:
    """Initial state of :func:`closed_loop_iosys`: plant state, then controller state.

    Parameters
    ----------
    plant : ArmPlant
    controller : FlexibleHybridController
    X0 : array_like, shape (12,), optional
        Plant state (default ``plant.initial_state()``).

    Returns
    -------
    ndarray, shape (12 + controller.nstates,)
        The controller part is ``controller.initial_state(y0)`` for the measurement
        y0 at X0 (for ``filtered``: ξ(0) = F(0)).
    """
    X0 = np.array(plant.initial_state() if X0 is None else X0, dtype=float)
    if X0.shape != (12,):
        raise ValueError(f"X0 must have shape (12,), got {X0.shape}")
    y0 = plant.measure(0.0, X0, np.zeros(2))
    return np.concatenate([X0, controller.initial_state(y0)])
