"""zerodyn: dynamics, hybrid position/force control and zero-dynamics analysis of
flexible manipulators, and a zero-dynamics engine for any control-affine system.

Importing :mod:`zerodyn` is cheap: sympy and matplotlib are imported only by the
rooms that need them (``zerodyn.symbolic`` and ``zerodyn.reporting``). The engine's
entry points are re-exported lazily: ``zerodyn.ControlAffineSystem``,
``zerodyn.MechanicalSystem``, ``zerodyn.OutputChain``, ``zerodyn.zero_dynamics_along``
and ``zerodyn.RelativeDegreeError`` import their modules on first use.
"""

__version__ = "0.1.0"

from zerodyn.params import Params, ParamsError, load_params  # noqa: E402

#: Lazily imported names -> defining module.
_LAZY = {
    "ControlAffineSystem": "zerodyn.symbolic.systems",
    "MechanicalSystem": "zerodyn.symbolic.mechanical",
    "OutputChain": "zerodyn.symbolic.chain",
    "RelativeDegreeError": "zerodyn.symbolic.systems",
    "zero_dynamics_along": "zerodyn.analysis.along",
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
