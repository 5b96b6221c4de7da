"""Controllers of the task: one contract and a registry.

Every controller is a pure callable object sampled every ``period`` (the sampled-data
loop of :mod:`zerodyn.simulation`, the python-control systems of :mod:`zerodyn.iosys`,
the task and the studies use nothing else):

``requires``
    (position order, force order): the derivatives of the desired trajectories it
    reads (:data:`zerodyn.trajectories.REQUIRED_ORDERS`).
``nstates``, ``initial_state(y0)``
    Its own state (force-rate filter, force-error integral) before the first sample.
``step(t, xc, y) -> (τ, xc_next)``
    One sample from the measurement ``y`` (:class:`zerodyn.plant.MeasurementLayout`).
``period``
    Its sampling period, s.

:data:`CONTROLLERS` names the controllers shipped with zerodyn (the task, the CLI and
the reports list them); :func:`controller_class` finds the class registered under a
name and refuses an unknown one with the known ones. Every registered class builds
itself for a task, ``cls.from_task(task, options)`` with the
:class:`ControllerOptions` of the run: :meth:`zerodyn.task.Task.controller` does
nothing else. :func:`register_controller` adds a controller defined elsewhere (a
module of its own, or a test).

A controller that writes its sample once as a program and fulfils the loop contract
of :class:`zerodyn.control.library.GeneratedSample` also runs on the compiled loop,
its Python ``step`` running the same generated sample; ``JointPD`` in
``tests/test_generated_controllers.py`` is a complete one (a joint-space PD with the
constraint-force feedforward) registered from a test.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Protocol, runtime_checkable

import numpy as np

__all__ = ["Controller", "CONTROLLERS", "ControllerOptions", "controller_class",
           "controller_names", "controller_reads", "register_controller",
           "unregister_controller"]

#: Where the controller's model takes the structural damping from.
DAMPING_IN = ("plant", "both")


@runtime_checkable
class Controller(Protocol):
    """The contract every controller of :data:`CONTROLLERS` fulfils.

    Attributes
    ----------
    requires : tuple of int
        (position order, force order): the derivatives of the desired trajectories
        the controller reads.
    period : float, s
        Its sampling period.
    nstates : int
        Length of its own state ``xc``.
    """

    requires: tuple
    period: float

    @property
    def nstates(self) -> int: ...

    def initial_state(self, y0) -> np.ndarray:
        """The controller state before the first sample.

        Parameters
        ----------
        y0 : ndarray
            The first measurement (:class:`zerodyn.plant.MeasurementLayout`).

        Returns
        -------
        ndarray, shape (nstates,)
        """

    def step(self, t, xc, y):
        """One sample of the controller.

        Parameters
        ----------
        t : float, s
            Time of the sample.
        xc : ndarray, shape (nstates,)
            The controller state.
        y : ndarray
            The measurement (:class:`zerodyn.plant.MeasurementLayout`).

        Returns
        -------
        tau : ndarray, shape (n,), N m
            The torques held until the next sample.
        xc_next : ndarray, shape (nstates,)
            The controller state for the next sample.
        """


@dataclass(frozen=True)
class ControllerOptions:
    """The options of a run that a controller's builder (``from_task``) may read.

    Attributes
    ----------
    force_rate : {'ideal', 'difference', 'filtered'}
        How a controller that needs Ḟ obtains it (:mod:`zerodyn.control.force_rate`).
    force_rate_cutoff : float or None, rad/s
        Cutoff of the ``filtered`` estimator (None: its default).
    rigid_gains : RigidGains or None
        Gains of the rigid comparison controller (None: its defaults).
    damping_in : {'plant', 'both'}
        ``'both'``: a controller with a model of the arm includes the structural
        damping in it.

    Raises
    ------
    ValueError
        An unknown ``force_rate`` or ``damping_in``, or a cutoff that is not positive.
    """

    force_rate: str = "ideal"
    force_rate_cutoff: float | None = None
    rigid_gains: object = None
    damping_in: str = "plant"

    def __post_init__(self):
        from zerodyn.control.force_rate import FORCE_RATE_METHODS

        if self.force_rate not in FORCE_RATE_METHODS:
            raise ValueError(f"force_rate = {self.force_rate!r} is not one of "
                             f"{', '.join(FORCE_RATE_METHODS)}")
        if self.damping_in not in DAMPING_IN:
            raise ValueError(f"damping_in = {self.damping_in!r} is not one of "
                             f"{', '.join(DAMPING_IN)}")
        cutoff = self.force_rate_cutoff
        if cutoff is not None and not (cutoff > 0 and math.isfinite(cutoff)):
            raise ValueError(f"force-rate cutoff = {cutoff!r} must be positive")


#: The registry: name → (module, class) or the class itself, in the order the CLI and
#: the reports list them. Shipped classes are imported when first asked for, so that
#: importing this module stays light; a new controller is one line here (or one call
#: of :func:`register_controller`).
_REGISTRY = {
    "flexible": ("zerodyn.control.flexible", "FlexibleHybridController"),
    "rigid": ("zerodyn.control.rigid", "RigidHybridController"),
}

#: Names of the controllers shipped with zerodyn, in the order the CLI and the reports
#: list them.
CONTROLLERS = tuple(_REGISTRY)


def controller_names() -> tuple:
    """The names registered now: :data:`CONTROLLERS` and any added by
    :func:`register_controller`.

    Returns
    -------
    tuple of str
    """
    return tuple(_REGISTRY)


def register_controller(name: str, cls) -> None:
    """Register the controller class ``cls`` under ``name``.

    Parameters
    ----------
    name : str
        A name not registered yet.
    cls : type
        A class fulfilling :class:`Controller` with a ``from_task(task, options)``
        classmethod (its builder).

    Raises
    ------
    ValueError
        If ``name`` is taken or ``cls`` has no builder.
    """
    if name in _REGISTRY:
        raise ValueError(f"a controller named {name!r} is already registered")
    if not callable(getattr(cls, "from_task", None)):
        raise ValueError(f"{cls.__name__} has no from_task(task, options) builder")
    _REGISTRY[name] = cls


def unregister_controller(name: str) -> None:
    """Remove a controller added by :func:`register_controller`.

    Parameters
    ----------
    name : str
        A registered name that is not one of :data:`CONTROLLERS`.

    Raises
    ------
    ValueError
        For a shipped or unknown name.
    """
    if name in CONTROLLERS or name not in _REGISTRY:
        raise ValueError(f"{name!r} is not a controller added by register_controller")
    del _REGISTRY[name]


def controller_reads(name: str) -> tuple:
    """The run options the controller registered under ``name`` reads.

    Parameters
    ----------
    name : str
        One of :func:`controller_names`.

    Returns
    -------
    tuple of str
        Fields of :class:`ControllerOptions` its builder uses (its class's
        ``reads_options``; none when the class does not declare any), so that an
        option given for a controller that would ignore it can be refused.
    """
    return tuple(getattr(controller_class(name), "reads_options", ()))


def controller_class(name: str):
    """The controller class registered under ``name``.

    Parameters
    ----------
    name : str
        One of :func:`controller_names`.

    Returns
    -------
    type
        The class (``FlexibleHybridController``, ``RigidHybridController``, or one
        registered by :func:`register_controller`).

    Raises
    ------
    ValueError
        An unknown name; the message lists the known ones.
    """
    import importlib

    if name not in _REGISTRY:
        raise ValueError(f"controller = {name!r} is not one of "
                         f"{', '.join(controller_names())}")
    entry = _REGISTRY[name]
    if isinstance(entry, tuple):
        module, cls = entry
        return getattr(importlib.import_module(module), cls)
    return entry
