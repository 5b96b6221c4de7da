"""The public entry points exported by ``zerodyn`` itself (lazily: ``import zerodyn``
stays light, see tests/test_architecture.py)."""

import importlib
import subprocess
import sys

import pytest

import zerodyn


def test_every_exported_name_is_the_object_of_its_module():
    for name, module in zerodyn._LAZY.items():
        assert getattr(zerodyn, name) is getattr(importlib.import_module(module), name), name
    assert set(zerodyn._LAZY) <= set(zerodyn.__all__) and set(zerodyn.__all__) <= set(dir(zerodyn))


def test_an_unknown_name_is_an_attribute_error_naming_it():
    with pytest.raises(AttributeError, match="no_such_thing"):
        zerodyn.no_such_thing


def test_the_usual_workflow_needs_no_deep_import():
    code = ("import sys, zerodyn\n"
            "p = zerodyn.load_params('paper')\n"
            "assert 'sympy' not in sys.modules and 'zerodyn.task' not in sys.modules\n"
            "t = zerodyn.Task.from_params(p)\n"
            "assert isinstance(t.arm, zerodyn.ArmModel)\n"
            "assert sorted(zerodyn.shipped_configs()) == ['deluca-siciliano', 'paper', 'three-link', 'uniform-beam']\n"
            "assert issubclass(zerodyn.ParamsError, zerodyn.InputError)\n"
            "assert issubclass(zerodyn.InputError, zerodyn.ZerodynError)\n"
            "print('ok')\n")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                         timeout=300)
    assert out.returncode == 0 and out.stdout.strip() == "ok", out.stderr[-2000:]
