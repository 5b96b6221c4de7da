"""python-control views of the arm plant, its controllers and their closed loop.

The plant and the controllers of :mod:`zerodyn.control` are plain callables; this
module wraps them as :class:`control.NonlinearIOSystem` objects so that
python-control's tools (``input_output_response``, ``linearize``, ``interconnect``,
``find_eqpt``) apply to them unchanged.

Signals
-------
Plant states are :data:`STATE_SIGNALS`, the coordinates of
:func:`zerodyn.model.state_names` and their rates::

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

import functools
import math
import re
from dataclasses import dataclass

import control
import numpy as np

from zerodyn.model import state_names
from zerodyn.plant import ArmPlant, measurement_layout

__all__ = ["STATE_SIGNALS", "MEASUREMENT_SIGNALS", "TIP_SIGNALS", "INPUT_SIGNALS",
           "PLANT_OUTPUTS", "Signals", "signals", "plant_iosys", "controller_iosys",
           "closed_loop_iosys", "closed_loop_initial_state"]


@dataclass(frozen=True)
class Signals:
    """Signal names of the python-control systems of an n-link arm.

    Attributes
    ----------
    states : tuple of str
        The coordinates and their rates, (6n,).
    inputs : tuple of str
        ``tau1 … taun``, N m.
    measurement : tuple of str
        The 6n + 8 measurement signals, in the order of :meth:`ArmPlant.measure`.
    fdot : int
        Index of ``Fdot_x`` in ``measurement`` (Ḟ is the last two).
    """

    states: tuple
    inputs: tuple
    measurement: tuple
    fdot: int


def _signal_name(label: str, names) -> str:
    """A valid python-control signal name for one measurement label."""
    match = re.fullmatch(r"(x|xd)\[(\d+)\]", label)
    if match:
        base = names[int(match.group(2))]
        return base if match.group(1) == "x" else f"{base}_dot"
    if not label.isidentifier():
        raise ValueError(f"measurement label {label!r} has no signal-name translation")
    return label


@functools.lru_cache(maxsize=None)
def signals(n_links: int) -> Signals:
    """The :class:`Signals` of an ``n_links``-link arm.

    Parameters
    ----------
    n_links : int
        Number of links, at least 2.

    Returns
    -------
    Signals
    """
    names = state_names(n_links)
    measurement = tuple(_signal_name(label, names)
                        for label in measurement_layout(n_links).names)
    return Signals(names + tuple(f"{v}_dot" for v in names),
                   tuple(f"tau{i + 1}" for i in range(n_links)), measurement,
                   measurement.index("Fdot_x"))


#: Plant state names of the paper's arm: the coordinates and their rates, (12,).
STATE_SIGNALS = signals(2).states

#: Plant input names of the paper's arm, N m.
INPUT_SIGNALS = signals(2).inputs

#: The 20 measurement signals of the paper's arm, in the order of :meth:`ArmPlant.measure`.
MEASUREMENT_SIGNALS = signals(2).measurement

#: The physically meaningful outputs: tip position (m) and contact force (N).
TIP_SIGNALS = ("r2_x", "r2_y", "F_x", "F_y")

#: Output choices of :func:`plant_iosys`.
PLANT_OUTPUTS = ("measurement", "tip")

_FILTER_STATES = {"filtered": ("xi_x", "xi_y"), "difference": ("F_prev_x", "F_prev_y")}


def plant_iosys(plant: ArmPlant, *, outputs: str = "measurement",
                name: str = "arm") -> control.NonlinearIOSystem:
    """The plant as a continuous-time :class:`control.NonlinearIOSystem`.

    Parameters
    ----------
    plant : ArmPlant
        The arm and its contact.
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

    sig = signals(plant.arm.n_links)
    if outputs == "measurement":
        def outfcn(t, x, u, params):
            return plant.measure(t, x, u)
        names = sig.measurement
    else:
        def outfcn(t, x, u, params):
            return plant.outputs(x)
        names = TIP_SIGNALS
    return control.nlsys(updfcn, outfcn, inputs=list(sig.inputs), outputs=list(names),
                         states=list(sig.states), dt=0, name=name)


def _check_controller(controller):
    missing = [a for a in ("torque", "step", "force_rate", "period", "nstates",
                           "initial_state") if not hasattr(controller, a)]
    if missing:
        raise TypeError(f"{type(controller).__name__} is not a zerodyn controller: it "
                        f"lacks {', '.join(missing)} (see FlexibleHybridController)")


def _measurement_vector(u, Fdot, sig: Signals):
    y = np.empty(len(sig.measurement))
    y[:sig.fdot] = u[:sig.fdot]
    y[sig.fdot:] = Fdot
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
    sig = signals(plant.arm.n_links)
    n, nx = len(sig.inputs), len(sig.states)
    eye_n, eye2 = np.eye(n), np.eye(2)

    def solve(t, u):
        X = u[:nx]
        Fdot0 = plant.measure(t, X, np.zeros(n))[sig.fdot:]
        G = np.column_stack([plant.measure(t, X, eye_n[j])[sig.fdot:] - Fdot0
                             for j in range(n)])
        tau0 = controller.torque(t, _measurement_vector(u, Fdot0, sig), Fdot0)
        if not np.any(G):
            # off the contact (or at zero force) Ḟ does not depend on τ
            return tau0
        B = np.empty((n, 2))
        for j in range(2):
            Fd = Fdot0 + eye2[j]
            B[:, j] = controller.torque(t, _measurement_vector(u, Fd, sig), Fd) - tau0
        return np.linalg.solve(eye_n - B @ G, tau0)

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
        System name (prefix of its states in an interconnection).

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
    sig = signals(controller.arm.n_links)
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
            return controller.torque(t, u, u[sig.fdot:])
        inputs = sig.measurement
    else:
        law = _loop_solver(controller, plant)
        inputs = sig.measurement[:sig.fdot]
    n = len(sig.inputs)

    def outfcn(t, x, u, params):
        if _provisional(u):
            return np.zeros(n)
        # python-control evaluates the outputs repeatedly at one (t, u) per step
        key = (t, u.tobytes())
        if cache.get("key") != key:
            cache["key"], cache["tau"] = key, np.asarray(law(t, u), dtype=float)
        return cache["tau"].copy()

    return control.nlsys(None, outfcn, inputs=list(inputs), outputs=list(sig.inputs),
                         dt=0, name=name)


def _filtered_iosys(controller, name):
    wc = controller.force_rate.cutoff
    sig = signals(controller.arm.n_links)
    F = slice(sig.fdot - 2, sig.fdot)
    n = len(sig.inputs)

    def updfcn(t, x, u, params):
        return wc * (u[F] - x)

    def outfcn(t, x, u, params):
        if _provisional(u):
            return np.zeros(n)
        Fdot = wc * (u[F] - x)
        return controller.torque(t, _measurement_vector(u, Fdot, sig), Fdot)

    return control.nlsys(updfcn, outfcn, inputs=list(sig.measurement[:sig.fdot]),
                         outputs=list(sig.inputs), states=list(_FILTER_STATES["filtered"]),
                         dt=0, name=name)


def _sampled_iosys(controller, dt, name):
    period = controller.period
    if not (isinstance(dt, (int, float)) and not isinstance(dt, bool) and dt > 0
            and math.isclose(dt, period, rel_tol=1e-12)):
        raise ValueError(f"dt = {dt!r} must be the controller's sampling period "
                         f"{period!r} s (its force-rate estimator is discretised for it)")
    nstates = controller.nstates
    states = list(_FILTER_STATES[controller.force_rate.method]) if nstates else 0
    sig = signals(controller.arm.n_links)
    n = len(sig.inputs)

    def updfcn(t, x, u, params):
        return controller.step(t, x, u)[1]

    def outfcn(t, x, u, params):
        if _provisional(u):
            return np.zeros(n)
        return controller.step(t, x, u)[0]

    return control.nlsys(updfcn, outfcn, inputs=list(sig.measurement),
                         outputs=list(sig.inputs), states=states, dt=period, name=name)


def closed_loop_iosys(plant: ArmPlant, controller, *,
                      name: str = "closed_loop") -> control.InterconnectedSystem:
    """Plant and continuous-time controller, interconnected by signal name.

    Parameters
    ----------
    plant : ArmPlant
        The arm and its contact.
    controller : FlexibleHybridController
        With the ``ideal`` or ``filtered`` force-rate estimator.
    name : str
        Name of the interconnected system.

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
        The arm and its contact (its measurement gives the controller's first sample).
    controller : FlexibleHybridController
        The controller of :func:`closed_loop_iosys`.
    X0 : array_like, shape (6n,), optional
        Plant state (default ``plant.initial_state()``).

    Returns
    -------
    ndarray, shape (6n + controller.nstates,)
        The controller part is ``controller.initial_state(y0)`` for the measurement
        y0 at X0 (for ``filtered``: ξ(0) = F(0)).
    """
    X0 = np.array(plant.initial_state() if X0 is None else X0, dtype=float)
    nx = plant.nstates
    if X0.shape != (nx,):
        raise ValueError(f"X0 must have shape ({nx},), got {X0.shape}")
    y0 = plant.measure(0.0, X0, np.zeros(plant.ninputs))
    return np.concatenate([X0, controller.initial_state(y0)])
