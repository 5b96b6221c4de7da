"""Every public callable documents its parameters and what it returns (numpydoc).

As python-control's ``control/tests/docstrings_test.py`` does for its package, this
walks every public callable of zerodyn — the names ``import zerodyn`` exports (its
lazy ``_LAZY`` map included) and the ``__all__`` of every public module, with the
public methods each class defines — and checks its docstring with numpydoc's own
validator (the checks :data:`CHECKS`; the docs build runs the same ones, see
``docs/conf.py``). A dataclass may document its fields, which are its constructor's
parameters, under Attributes. A docstring section numpydoc does not know is an error
too (``US01``): numpydoc drops such a section from the rendered page; fold its text
into Notes. There is no list of exceptions: every callable passes every check.
"""

from __future__ import annotations

import importlib
import inspect
import pkgutil
import re
import warnings
import pytest

numpydoc_validate = pytest.importorskip("numpydoc.validate")
from numpydoc.docscrape import NumpyDocString  # noqa: E402

import zerodyn  # noqa: E402

#: numpydoc checks: PR01 a parameter is not documented, PR02 a documented parameter
#: does not exist, PR07 a parameter is named but not described, RT01 no Returns
#: section (for a callable that returns a value), GL08 no docstring; US01 (zerodyn's)
#: a section numpydoc does not know.
CHECKS = ("GL08", "PR01", "PR02", "PR07", "RT01", "US01")


def public_callables():
    """``(qualified name, object)`` of every public function, class and class
    method of zerodyn, once each, in a stable order."""
    objects = {}
    for name in ("Params", "ParamsError", "load_params", *zerodyn._LAZY):
        objects[getattr(zerodyn, name)] = None
    for info in pkgutil.walk_packages(zerodyn.__path__, "zerodyn."):
        if any(part.startswith("_") for part in info.name.split(".")):
            continue
        module = importlib.import_module(info.name)
        for name in getattr(module, "__all__", ()):
            obj = getattr(module, name)
            # a cached function (functools.cache) is a function too
            if inspect.isfunction(inspect.unwrap(obj)) or inspect.isclass(obj):
                objects[obj] = None
    found = {}
    for obj in objects:
        if obj.__module__.split(".")[0] != "zerodyn":
            continue
        found[f"{obj.__module__}.{obj.__qualname__}"] = obj
        if inspect.isclass(obj):
            for name, member in vars(obj).items():
                if not name.startswith("_") and (
                        inspect.isfunction(member)
                        or isinstance(member, (classmethod, staticmethod))):
                    found[f"{obj.__module__}.{obj.__qualname__}.{name}"] = getattr(obj, name)
    return dict(sorted(found.items()))


def _class_parameters_missing(obj) -> list[str]:
    """Constructor parameters of a class documented neither under Parameters nor
    (a dataclass's fields) under Attributes."""
    if getattr(obj, "_is_protocol", False):
        return []                       # a typing.Protocol has no constructor of its own
    doc = NumpyDocString(inspect.getdoc(obj) or "")
    documented = {n.strip().lstrip("*") for p in doc["Parameters"] + doc["Attributes"]
                  for n in p.name.split(",")}
    try:
        params = inspect.signature(obj).parameters
    except (TypeError, ValueError):
        return []
    return [p for p in params if p not in documented and p != "self"
            and not p.startswith("_")]


def problems(name: str, obj) -> dict[str, str]:
    """The failing checks of one callable: ``{code: message}``."""
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        report = numpydoc_validate.validate(name)
    out = {}
    for code, message in report["errors"]:
        if code not in CHECKS:
            continue
        if code == "PR01" and inspect.isclass(obj):
            missing = _class_parameters_missing(obj)
            if not missing:
                continue
            message = f"Parameters {missing} not documented"
        out[code] = message
    unknown = sorted({m.group(1) for w in caught
                      if (m := re.match(r"Unknown section (.+?) in the docstring",
                                        str(w.message)))})
    if unknown:
        out["US01"] = f"sections numpydoc does not know: {', '.join(unknown)} (fold into Notes)"
    return out


@pytest.fixture(scope="module")
def found():
    return {name: problems(name, obj) for name, obj in public_callables().items()}


def test_the_walk_covers_the_public_api():
    names = public_callables()
    assert len(names) > 300
    for name in ("zerodyn.task.simulate_task", "zerodyn.reporting.report.build_report",
                 "zerodyn.analysis.along.zero_dynamics_along",
                 "zerodyn.reporting.stability_report.StabilityReport.to_markdown",
                 "zerodyn.params.Params.replace"):
        assert name in names


def test_every_public_callable_documents_its_parameters_and_returns(found):
    failing = {name: p for name, p in found.items() if p}
    assert not failing, ("docstrings to complete (numpydoc, see the module docstring):\n"
                         + "\n".join(f"  {name}: {code} {message}"
                                     for name, p in failing.items()
                                     for code, message in p.items()))


def test_the_checks_see_a_missing_parameter_and_an_unknown_section():
    def documented(a, b):
        """Add.

        Parameters
        ----------
        a : int
            One.

        Returns
        -------
        int
        """
        return a + b

    def custom(a):
        """Add.

        Parameters
        ----------
        a : int

        Derivation
        ----------
        By hand.
        """

    import types

    module = types.ModuleType("zerodyn_docstring_probe")
    module.documented, module.custom = documented, custom
    documented.__module__ = custom.__module__ = module.__name__
    documented.__qualname__, custom.__qualname__ = "documented", "custom"
    import sys

    sys.modules[module.__name__] = module
    try:
        assert set(problems("zerodyn_docstring_probe.documented", documented)) == {"PR01"}
        assert "Derivation" in problems("zerodyn_docstring_probe.custom", custom)["US01"]
    finally:
        del sys.modules[module.__name__]

