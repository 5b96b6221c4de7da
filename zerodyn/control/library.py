"""The compiled loop library of a controller class: built from its one definition.

A controller that defines its sample as a program (``sample_program`` and
``initial_program``, :mod:`zerodyn.symbolic.sample_program`) gets a library of its own per
number of links (:func:`zerodyn.symbolic.loop.load_loop`): the generic sampled-data
loop compiled with its generated sample, and ``ctl_step``, the same sample for its
Python ``step``. The cache key holds the text of the modules the class names in
``loop_modules`` (with the generator's and the arm's kernel layouts), so editing the
definition rebuilds the library.
"""

from __future__ import annotations

import ctypes
import functools
import importlib.util
from pathlib import Path

import numpy as np

__all__ = ["loop_library", "kernel_table", "run_sample"]

_LIBRARIES: dict = {}


def _source(module: str) -> str:
    spec = importlib.util.find_spec(module)
    return Path(spec.origin).read_text(encoding="utf-8")


def loop_library(controller_class, n_links: int, *, progress=None):
    """The compiled loop of ``controller_class`` for an ``n_links``-link arm.

    Parameters
    ----------
    controller_class : type
        A controller class with ``loop_name``, ``loop_modules`` and, when its sample is
        a program, ``sample_program(n, P, kernels)``, ``initial_program(n, P)`` and
        ``loop_states``.
    n_links : int
        Number of links n.
    progress : callable, optional, keyword-only
        ``progress(done, total, message=None)`` of a cold build.

    Returns
    -------
    CompiledLibrary
        Kept for the process.
    """
    cls = controller_class
    key = (cls, n_links)
    lib = _LIBRARIES.get(key)
    if lib is None:
        from zerodyn.model import load_kernels
        from zerodyn.plant import measurement_program
        from zerodyn.symbolic.loop import LoopParts, data_layout, load_loop
        from zerodyn.trajectories import (FRAME4_KERNEL, FRAME_KERNEL, line_frame4_program,
                                          line_frame_program, polynomial_program,
                                          trajectory_kernel)

        arm = load_kernels(n_links=n_links)
        lay = {name: (spec.args, spec.outputs) for name, spec in arm.specs.items()}
        n_params = dict(arm.specs["dynamics"].args)["p"]
        modules = tuple(cls.loop_modules) + tuple(m for m in _PARTS
                                                  if m not in cls.loop_modules)
        sources = "\n".join(_source(m) for m in modules)
        calls = cls.loop_calls(n_links)
        bind = tuple((k, _binding(k)) for k in calls)
        ext = getattr(cls, "loop_ext", None)
        parts = LoopParts(
            name=cls.loop_name, data=data_layout(n_links, n_params, cls.loop_name),
            n_states=cls.loop_states, n_ext=ext(n_links) if ext is not None else 0,
            program=functools.partial(cls.sample_program, n_links, n_params, lay),
            init=functools.partial(cls.initial_program, n_links, n_params),
            measure=functools.partial(measurement_program, n_links, n_params, lay),
            kernels=lambda: [line_frame_program(), line_frame4_program()]
            + [polynomial_program(k) for k in POLY_ORDERS], bind=bind)
        exported = [("line_frame",) + FRAME_KERNEL, ("line_frame4",) + FRAME4_KERNEL]
        exported += [(f"poly{k}",) + trajectory_kernel(k) for k in POLY_ORDERS]
        lib = load_loop(n_links, arm, parts, sources=sources, exported=exported,
                        progress=progress)
        _LIBRARIES[key] = lib
    return lib


#: The modules that define the loop's other generated parts (the measurement, a
#: line's frames, the polynomial desired motions), in every library's cache key.
_PARTS = ("zerodyn.plant", "zerodyn.trajectories")
#: Derivative counts of the generated polynomial kernels ``poly<k>``.
POLY_ORDERS = (0, 2, 4)


def _binding(call: str) -> str:
    """The function the compiled loop binds for kernel ``call`` of a sample's table."""
    if call in ("frame", "frame4"):
        return f"line_{call}"
    if call.startswith("traj"):
        return f"poly{call[4:].split('_', 1)[0]}"
    return call


def kernel_table(lib, calls, *, frame=None, trajectories=None):
    """The kernel table ``kt`` of a generated sample: one function pointer per kernel it
    calls, in its order.

    Parameters
    ----------
    lib : CompiledLibrary
        The controller's loop library (its ``line_frame`` and ``poly<k>``).
    calls : sequence of str
        The kernels, in the order of the program's table: the arm library's by name,
        ``frame``, and ``traj<k>_<role>`` for a desired motion.
    frame : ctypes function, optional, keyword-only
        The ``frame`` or ``frame4`` kernel (default the library's ``line_frame`` /
        ``line_frame4``; a curved constraint's
        :func:`zerodyn.trajectories.frame_callback` / ``frame4_callback``).
    trajectories : dict of str -> Trajectory, optional, keyword-only
        The desired motion of each role: a polynomial is evaluated by the library's
        generated ``poly<k>``, any other through
        :func:`zerodyn.trajectories.trajectory_callback`.

    Returns
    -------
    table : ctypes array of c_void_p
    keep : list
        The callbacks the table points to (keep them while it is used).
    """
    from zerodyn.model import load_kernels
    from zerodyn.trajectories import PolynomialTrajectory, trajectory_callback

    n_links = lib.specs["loop_integrate"].args[1][1]
    arm = load_kernels(n_links=n_links)
    ptrs, keep = [], []
    for k in calls:
        if k in ("frame", "frame4"):
            fn = frame if frame is not None else lib.function(f"line_{k}")
        elif k.startswith("traj"):
            nder, role = k[4:].split("_", 1)
            tr = (trajectories or {}).get(role)
            if tr is None or type(tr) is PolynomialTrajectory:
                fn = lib.function(f"poly{nder}")
            else:
                fn = trajectory_callback(tr, int(nder))
        else:
            fn = arm.function(k)
        keep.append(fn)
        ptrs.append(ctypes.cast(fn, ctypes.c_void_p).value)
    return (ctypes.c_void_p * len(ptrs))(*ptrs), keep


def run_sample(lib, table, t: float, y, xc, data, size: int, ext=None) -> np.ndarray:
    """One generated sample through ctypes: the output vector of its program.

    Parameters
    ----------
    lib : CompiledLibrary
        The controller's loop library.
    table : ctypes array
        Its kernel table (:func:`kernel_table`).
    t : float, s
        Time of the sample.
    y, xc, data : ndarray
        Measurement, controller state and the controller's data block (contiguous
        float64).
    size : int
        Length of the program's output.
    ext : ndarray, optional
        The program's further input (the flexible controller's imposed force rate
        and servo inputs), for a sample that takes one.

    Returns
    -------
    ndarray, shape (size,)
    """
    out = np.empty(size)
    tv = np.array([t], dtype=float)
    args = [ctypes.addressof(table), tv.ctypes.data, y.ctypes.data, xc.ctypes.data,
            data.ctypes.data]
    if ext is not None:
        args.append(ext.ctypes.data)
    lib.function("ctl_step")(*args, out.ctypes.data)
    return out
