"""zerodyn: dynamics, hybrid position/force control and zero-dynamics analysis of
flexible manipulators.

Importing :mod:`zerodyn` is cheap: sympy and matplotlib are imported only by the
rooms that need them (``zerodyn.symbolic`` and ``zerodyn.reporting``).
"""

__version__ = "0.1.0"

from zerodyn.params import Params, ParamsError, load_params  # noqa: E402

__all__ = ["Params", "ParamsError", "load_params", "__version__"]
