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

:data:`CONTROLLERS` maps the names used by the task, the CLI and the reports to the
classes; :func:`controller_class` refuses an unknown name with the known ones.
"""

from __future__ import annotations

from typing import Protocol, runtime_checkable

import numpy as np

__all__ = ["Controller", "CONTROLLERS", "controller_class"]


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


#: The registry: name → (module, class), in the order the CLI and the reports list
#: them. The classes are imported when first asked for, so that importing this
#: module stays light; a new controller is one line here.
_REGISTRY = {
    "flexible": ("zerodyn.control.flexible", "FlexibleHybridController"),
    "rigid": ("zerodyn.control.rigid", "RigidHybridController"),
}

#: Names of the controllers, in the order the CLI and the reports list them.
CONTROLLERS = tuple(_REGISTRY)


def controller_class(name: str):
    """The controller class registered under ``name`` (one of :data:`CONTROLLERS`).

    Parameters
    ----------
    name : str
        One of :data:`CONTROLLERS`.

    Returns
    -------
    type
        The class (``FlexibleHybridController``, ``RigidHybridController``).

    Raises
    ------
    ValueError
        An unknown name; the message lists the known ones.
    """
    import importlib

    if name not in _REGISTRY:
        raise ValueError(f"controller = {name!r} is not one of {', '.join(CONTROLLERS)}")
    module, cls = _REGISTRY[name]
    return getattr(importlib.import_module(module), cls)
