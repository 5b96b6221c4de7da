"""Controllers whose sample is generated: the loop contract, its library and its step.

A controller defines its sample once as a program (:mod:`zerodyn.symbolic.sample_program`)
and declares, on its class (:class:`GeneratedSample` lists the contract):
``loop_name``, ``loop_modules``, ``loop_states``, ``data_block(n, P)``,
``sample_program(n, P, kernels)``, ``initial_program(n, P)``, ``loop_calls(n)``,
``output_layout(n)`` and optionally ``loop_ext(n)``. From that it gets a loop library
of its own per number of links (:func:`loop_library`,
:func:`zerodyn.symbolic.loop.load_loop`): the generic sampled-data loop compiled with
its generated sample, and ``ctl_step``, the same sample for its Python ``step``
(:meth:`GeneratedSample.generated_sample`). The cache key holds the text of the
modules the class names in ``loop_modules`` (with the generator's and the arm's kernel
layouts), so editing the definition rebuilds the library.
"""

from __future__ import annotations

import ctypes
import functools
import importlib.util
import sys
from pathlib import Path

import numpy as np

__all__ = ["GeneratedSample", "HybridSample", "loop_library", "kernel_table", "run_sample",
           "POLY_ORDERS"]

_LIBRARIES: dict = {}


def _source(module: str) -> str:
    # an imported module by its file (a test module is not always findable by name)
    loaded = sys.modules.get(module)
    origin = getattr(loaded, "__file__", None) or importlib.util.find_spec(module).origin
    return Path(origin).read_text(encoding="utf-8")


def loop_library(controller_class, n_links: int, *, progress=None):
    """The compiled loop of ``controller_class`` for an ``n_links``-link arm.

    Parameters
    ----------
    controller_class : type
        A class fulfilling the loop contract (:class:`GeneratedSample`).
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
        from zerodyn.plant import MEASUREMENT_CALLS, measurement_layout, measurement_program
        from zerodyn.symbolic.loop import LoopParts, data_layout, load_loop
        from zerodyn.constraints import (FRAME4_KERNEL, FRAME_KERNEL, line_frame4_program,
                                         line_frame_program)
        from zerodyn.trajectories import polynomial_program, trajectory_kernel

        arm = load_kernels(n_links=n_links)
        lay = {name: (spec.args, spec.outputs) for name, spec in arm.specs.items()}
        n_params = dict(arm.specs["dynamics"].args)["p"]
        modules = tuple(cls.loop_modules) + tuple(m for m in _PARTS
                                                  if m not in cls.loop_modules)
        sources = "\n".join(_source(m) for m in modules)
        bind = tuple((k, _binding(k)) for k in cls.loop_calls(n_links))
        ext = getattr(cls, "loop_ext", None)
        parts = LoopParts(
            name=cls.loop_name,
            data=data_layout(n_links, n_params, cls.data_block(n_links, n_params)),
            n_states=cls.loop_states, n_ext=ext(n_links) if ext is not None else 0,
            program=functools.partial(cls.sample_program, n_links, n_params, lay),
            init=functools.partial(cls.initial_program, n_links, n_params),
            measure=functools.partial(measurement_program, n_links, n_params, lay),
            kernels=lambda: [line_frame_program(), line_frame4_program()]
            + [polynomial_program(k) for k in POLY_ORDERS], bind=bind,
            measure_calls=MEASUREMENT_CALLS, measurement=measurement_layout(n_links).vector)
        exported = [("line_frame",) + FRAME_KERNEL, ("line_frame4",) + FRAME4_KERNEL]
        exported += [(f"poly{k}",) + trajectory_kernel(k) for k in POLY_ORDERS]
        lib = load_loop(n_links, arm, parts, sources=sources, exported=exported,
                        progress=progress)
        _LIBRARIES[key] = lib
    return lib


#: The modules that define the loop's other generated parts (the measurement, a
#: line's frames, the polynomial desired motions), in every library's cache key.
_PARTS = ("zerodyn.plant", "zerodyn.trajectories", "zerodyn.constraints")
#: Derivative counts of the generated polynomial kernels ``poly<k>``.
POLY_ORDERS = (0, 2, 4)


def _binding(call: str) -> str:
    """The function the compiled loop binds for kernel ``call`` of a sample's table."""
    if call in ("frame", "frame4"):
        return f"line_{call}"
    if call.startswith("traj"):
        return f"poly{call[4:].split('_', 1)[0]}"
    return call


def kernel_table(lib, calls, *, constraint=None, trajectories=None):
    """The kernel table ``kt`` of a generated sample: one function pointer per kernel it
    calls, in its order.

    Parameters
    ----------
    lib : CompiledLibrary
        The controller's loop library (its ``line_frame`` and ``poly<k>``).
    calls : sequence of str
        The kernels, in the order of the program's table: the arm library's by name,
        ``frame``, and ``traj<k>_<role>`` for a desired motion.
    constraint : Constraint, optional, keyword-only
        The tip constraint of the ``frame`` and ``frame4`` kernels: a straight line
        (or None) is served by the library's ``line_frame`` / ``line_frame4``, a curve
        through :func:`zerodyn.constraints.frame_callback` / ``frame4_callback``.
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
    from zerodyn.constraints import frame4_callback, frame_callback
    from zerodyn.trajectories import PolynomialTrajectory, trajectory_callback

    n_links = lib.specs["loop_integrate"].args[1][1]
    arm = load_kernels(n_links=n_links)
    ptrs, keep = [], []
    for k in calls:
        if k in ("frame", "frame4"):
            if constraint is None or constraint.is_line:
                fn = lib.function(f"line_{k}")
            else:
                fn = (frame_callback if k == "frame" else frame4_callback)(constraint)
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


class GeneratedSample:
    """The Python side of a controller whose sample is generated, and its contract.

    A subclass defines, at class level:

    ``loop_name`` : str
        Tag of its loop libraries.
    ``loop_modules`` : tuple of str
        The modules whose text defines its sample (part of the libraries' cache key).
    ``loop_states`` : int
        Length of its sample's state ``xc`` (at most
        :data:`zerodyn.symbolic.loop.NCMAX`; ``nstates`` may use fewer of them).
    ``data_block(n, P) -> Layout``
        Its block of the loop's data (:func:`zerodyn.symbolic.loop.data_layout`).
    ``sample_program(n, P, kernels) -> SampleProgram``
        Its sample: inputs ``t``, ``y``, ``xc``, ``d`` and, with ``loop_ext``, ``ext``;
        it writes ``output_layout(n)``: ``tau``, ``xc_next``, ``status`` (0, or 1:
        singular / non-finite) and ``cond``, then anything else it reports.
    ``initial_program(n, P) -> SampleProgram``
        Its state before the first sample from ``y`` and ``d``.
    ``loop_calls(n) -> tuple of str``
        The kernels its sample calls, in the order of its table: the arm's by name,
        ``frame`` / ``frame4`` of the constraint, ``traj<k>_<role>`` for the desired
        motion of ``role`` with k derivatives.
    ``loop_ext(n) -> int`` (optional)
        Length of its further input ``ext`` (the loop passes zeros).

    and, per instance: ``arm``, ``constraint``, ``layout`` (the measurement's),
    ``nstates``, ``max_condition``, ``loop_data()`` (its block's values by name),
    ``loop_trajectories()`` (role -> Trajectory) and ``singular_error(t, condition)``.

    The packed data and kernel table are made on first use and kept until an
    attribute of the controller is assigned.
    """

    def __setattr__(self, name, value):
        self.__dict__.pop("_loop_cache", None)
        object.__setattr__(self, name, value)

    def generated_sample(self, t, xc, y, *, ext=None, check: bool = True) -> dict:
        """One sample by the generated program (the one the compiled loop runs).

        Parameters
        ----------
        t : float, s
            Time of the sample.
        xc : ndarray, shape (nstates,) or None
            The controller state (None: zeros).
        y : ndarray, shape (6n + 8,)
            Measurement, see :class:`zerodyn.plant.MeasurementLayout`.
        ext : ndarray, shape (loop_ext(n),), optional, keyword-only
            The sample's further input (default zeros).
        check : bool, keyword-only
            Raise for a singular sample.

        Returns
        -------
        dict
            ``output_layout(n)`` unpacked by name.

        Raises
        ------
        SingularConfigurationError
            With ``check``, when the sample's status is 1.
        """
        L = self.layout
        y = np.ascontiguousarray(y, dtype=float)
        if y.shape != (L.size,):
            raise ValueError(f"measurement y must have shape ({L.size},), got {y.shape}")
        cls, n = type(self), self.arm.n_links
        state = np.zeros(cls.loop_states)
        if xc is not None and self.nstates:
            state[:self.nstates] = np.asarray(xc, dtype=float).reshape(self.nstates)
        cache = self.__dict__.get("_loop_cache")
        if cache is None:
            lib = loop_library(cls, n)
            block = cls.data_block(n, self.arm.p.size)
            table, keep = kernel_table(lib, cls.loop_calls(n), constraint=self.constraint,
                                       trajectories=self.loop_trajectories())
            n_ext = cls.loop_ext(n) if getattr(cls, "loop_ext", None) else 0
            cache = (lib, block.pack(self.loop_data()), table, keep,
                     cls.output_layout(n), n_ext)
            self.__dict__["_loop_cache"] = cache
        lib, data, table, _, out_layout, n_ext = cache
        if n_ext:
            ext = np.zeros(n_ext) if ext is None else np.ascontiguousarray(ext, dtype=float)
        v = out_layout.unpack(run_sample(lib, table, float(t), y, state, data,
                                         out_layout.size, ext if n_ext else None))
        if check and v["status"] == 1:
            raise self.singular_error(float(t), float(v["cond"]))
        return v


class HybridSample(GeneratedSample):
    """A generated controller of the hybrid task (the flexible and the rigid one).

    Its sample calls the desired motions of the task under their roles: ``position``,
    ``force`` and ``extra<j>`` for each extra output (the instance's ``position``,
    ``force`` and ``extra_trajectories``); a singular sample names the matrix of the
    class's ``singular_matrix``.
    """

    #: The matrix whose conditioning a singular sample reports.
    singular_matrix = "J̃_P M0⁻¹ D"

    def loop_trajectories(self) -> dict:
        """Its desired motions by the role its sample calls them under.

        Returns
        -------
        dict of str -> Trajectory
        """
        out = dict(position=self.position, force=self.force)
        out.update({f"extra{j}": tr for j, tr in enumerate(self.extra_trajectories)})
        return out

    def singular_error(self, t: float, condition: float):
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
        from zerodyn.control.terms import SingularConfigurationError

        return SingularConfigurationError(t, condition, self.max_condition,
                                          matrix=self.singular_matrix)
