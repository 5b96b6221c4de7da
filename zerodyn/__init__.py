"""zerodyn: dynamics, hybrid position/force control and zero-dynamics analysis of
flexible manipulators, and a zero-dynamics engine for any control-affine system.

Importing :mod:`zerodyn` is cheap: sympy and matplotlib are imported only by the
rooms that need them (``zerodyn.symbolic`` and ``zerodyn.reporting``). The main entry
points are re-exported lazily and import their modules on first use:

* an arm and its task: ``load_params``, ``shipped_configs``, ``Params``, ``ArmModel``,
  ``Task``, ``simulate_task``;
* its zero dynamics and studies: ``zero_dynamics_study``, ``run_sweep``,
  ``build_report``;
* the engine for any system: ``ControlAffineSystem``, ``MechanicalSystem``,
  ``OutputChain``, ``zero_dynamics_along``, ``sampled_zeros`` (the zeros of a plant
  under a zero-order hold);
* errors and warnings: ``ZerodynError``, ``InputError``, ``ParamsError``,
  ``RelativeDegreeError``, ``ZerodynWarning``.

Examples
--------
>>> import zerodyn
>>> params = zerodyn.load_params("paper")
>>> params.n_links
2
"""

__version__ = "0.1.0"

from zerodyn.params import Params, ParamsError, load_params  # noqa: E402

#: Lazily imported names -> defining module.
_LAZY = {
    "shipped_configs": "zerodyn.params",
    "ArmModel": "zerodyn.model",
    "Task": "zerodyn.task",
    "simulate_task": "zerodyn.task",
    "zero_dynamics_study": "zerodyn.analysis.stability",
    "run_sweep": "zerodyn.studies.sweep",
    "sweep": "zerodyn.studies.sweep",
    "reproduction_study": "zerodyn.studies.reproduction",
    "build_report": "zerodyn.reporting.report",
    "ControlAffineSystem": "zerodyn.symbolic.systems",
    "MechanicalSystem": "zerodyn.symbolic.mechanical",
    "OutputChain": "zerodyn.symbolic.chain",
    "RelativeDegreeError": "zerodyn.symbolic.systems",
    "zero_dynamics_along": "zerodyn.analysis.along",
    "sampled_zeros": "zerodyn.symbolic.sampled_zeros",
    "ZerodynError": "zerodyn.errors",
    "InputError": "zerodyn.errors",
    "ZerodynWarning": "zerodyn.errors",
}

__all__ = ["Params", "ParamsError", "load_params", "__version__", *_LAZY]


def __getattr__(name):
    if name in _LAZY:
        import importlib

        value = getattr(importlib.import_module(_LAZY[name]), name)
        globals()[name] = value
        return value
    raise AttributeError(f"module 'zerodyn' has no attribute {name!r}")


def __dir__():
    return sorted(set(globals()) | set(_LAZY))
