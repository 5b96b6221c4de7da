"""The error classes, their exit codes, and fallbacks made visible as warnings."""

import numpy as np
import pytest

from zerodyn import errors
from zerodyn.errors import ZeroDynamicsError, ZerodynWarning, exit_code


def test_every_error_has_its_code_by_class():
    from zerodyn.studies.grid import SweepError
    from zerodyn.control.flexible import SingularConfigurationError
    from zerodyn.model import ModelError
    from zerodyn.params import ParamsError

    assert exit_code(ParamsError("x")) == exit_code(ModelError("x")) == 2
    assert exit_code(SweepError("x")) == exit_code(errors.InfeasibleTaskError("x")) == 2
    assert exit_code(errors.SizeLimitError("x")) == exit_code(errors.OutputPathError("x")) == 2
    assert exit_code(errors.OutputBusyError("x")) == 2
    assert exit_code(ZeroDynamicsError("x")) == exit_code(errors.ClusterError("x")) == 1
    assert exit_code(SingularConfigurationError(0.1, 1e9, 1e8)) == 1
    assert exit_code(ValueError("a stray one")) == 1         # by class, not by ValueError
    assert exit_code(KeyboardInterrupt()) == 130
    # the built-in bases are kept for code written against them
    assert issubclass(ParamsError, ValueError) and issubclass(ZeroDynamicsError, RuntimeError)
    # one class for the engine and the arm's eq (34)
    from zerodyn.analysis import zero_dynamics
    from zerodyn.symbolic import chain, compiled
    assert zero_dynamics.ZeroDynamicsError is compiled.ZeroDynamicsError is ZeroDynamicsError
    assert chain.ZeroDynamicsError is ZeroDynamicsError
    assert issubclass(errors.ClusterError, ConnectionError)
    assert set(errors.EXIT_CODES) == {0, 1, 2, 3, 130}


def test_defective_matrix_modal_basis_warns():
    from zerodyn.analysis.ltv import modal_basis

    with pytest.warns(ZerodynWarning, match="modal basis"):
        V = modal_basis(np.array([[0.0, 1.0], [0.0, 0.0]]))
    np.testing.assert_array_equal(V, np.eye(2))


@pytest.mark.parametrize("progress", ["0", "1"])
def test_warnings_are_one_line_on_the_command(tmp_path, capsys, monkeypatch, progress):
    from zerodyn.cli import main

    monkeypatch.setenv("ZERODYN_PROGRESS", progress)    # a warning never lands inside a bar
    (tmp_path / "c.toml").write_text("[arm]\nIm2 = 3e-4\n")
    assert main(["poles", "--points", "5", "--config", str(tmp_path / "c.toml")]) == 0
    err = [line for line in capsys.readouterr().err.splitlines()
           if line.strip() and not line.startswith("zero dynamics:")]
    assert err == ["zerodyn: warning: negative effective inertia (tip body 1: I1 - (N2 - 1) "
                   "Im2 = 0.0173 - (75 - 1) 0.0003 = -0.0049 kg m^2): the per-link pair "
                   "omega_i^2 = k_i / I_i* of link 1 is real, an unstable zero dynamics "
                   "wherever it is a zero-dynamics pair (always for 2 links); raise the "
                   "tip-body inertia or lower the next motor's ratio or rotor inertia",
                   "zerodyn: warning: the zero dynamics runs away from the task (an "
                   "internal coordinate of z* exceeds 0.5 in magnitude at t = 1 s); "
                   "linearised about z = 0 instead of z*(t)"]
