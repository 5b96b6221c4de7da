"""Conveniences of the engine: a zero dynamics built once per process, a numpy path
without a C compiler, signal names on state-space results, the decoupling margin's
units.

The numpy kernels evaluate the same sympy expressions as the generated C; their
values differ only by the rounding of the elementary functions (numpy's and the C
library's sin/cos may differ by an ulp), amplified by the Newton solve and the
linear algebra of the Z blocks: 1e-12 relative bounds it for the cart-pole's
well-conditioned blocks (condition of ∂Φ/∂x ~ 10).
"""

import numpy as np
import pytest
from sets import assert_same_set

from zerodyn.errors import InputError
from test_systems import cart_pole


def test_the_zero_dynamics_is_built_once_per_system_and_arguments():
    sys = cart_pole()
    zd = sys.zero_dynamics()
    assert sys.zero_dynamics() is zd
    x, th, xd, thd = sys.states
    other = sys.zero_dynamics(eta=[th + x / 2, thd - xd])
    assert other is not zd and sys.zero_dynamics(eta=[th + x / 2, thd - xd]) is other


def test_numpy_backend_equals_the_compiled_kernels():
    sys = cart_pole()
    c, n = sys.zero_dynamics(backend="c"), sys.zero_dynamics(backend="numpy")
    assert (c.backend, n.backend) == ("c", "numpy")
    ref = [[0.05, -0.1, 0.3]]
    a, b = c.at([0.3, -0.2], reference=ref), n.at([0.3, -0.2], reference=ref)
    for name in ("state", "input", "rate", "Z1", "Z2", "Z3", "Z4"):
        A, B = getattr(a, name), getattr(b, name)
        assert np.max(np.abs(A - B), initial=0.0) <= 1e-12 * max(np.max(np.abs(A)), 1.0), name


def test_without_a_compiler_auto_runs_numpy_and_writes_no_cache(monkeypatch, tmp_path):
    import zerodyn.symbolic.codegen as codegen

    def no_compiler():
        raise codegen.CodegenError("no C compiler found")

    monkeypatch.setattr(codegen, "_compiler", no_compiler)
    monkeypatch.setenv("ZERODYN_CACHE_DIR", str(tmp_path))
    zd = cart_pole().zero_dynamics()
    assert zd.backend == "numpy"
    w = np.sqrt(9.81 / 0.6)
    assert_same_set(zd.poles(), [-w, w], rtol=1e-10)
    assert list(tmp_path.iterdir()) == []
    with pytest.raises(InputError, match="backend = 'fortran' is not one of"):
        cart_pole().zero_dynamics(backend="fortran")


def test_state_space_results_carry_signal_names_and_the_margin_its_units():
    sys = cart_pole()
    lin = sys.linearize(np.zeros(4))
    assert lin.state_labels == ["x", "theta", "x_dot", "theta_dot"]
    assert lin.input_labels == ["u[0]"] and lin.output_labels == ["y[0]"]
    zl = sys.zero_dynamics().linearize()
    assert zl.state_labels == ["theta", "theta_dot"] and zl.input_labels == ["y[0]^(2)"]
    rd = sys.relative_degree(np.zeros(4))
    assert "units of y/s^2 per unit of u" in rd.message
