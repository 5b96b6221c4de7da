"""The sample programs of :mod:`zerodyn.symbolic.sample_program`: what their C says."""

import pytest
import sympy as sp

from zerodyn.symbolic.layout import Layout
from zerodyn.symbolic.sample_program import SampleProgram, block_entries, dot, not_le


def _program(calls=()):
    kernels = {"twice": ((("v", 2),), (("w", (2,)),))}
    return SampleProgram("p", [("a", Layout("a", (("v", (3,)),)))],
                         Layout("out", (("x", ()), ("flag", ()))), kernels, calls)


def test_an_exact_let_keeps_the_order_it_was_written_in():
    prog = _program()
    v = prog.inputs["a"]["v"]
    with sp.evaluate(False):
        s = prog.let("s", [v[2] + v[0] * v[1] + v[0]], exact=True)[0]
        d = prog.let("d", [dot(v, v)], exact=True)[0]
    prog.output({"x": s + d, "flag": sp.Piecewise((1, not_le(s, d)), (0, True))})
    src = prog.c_source()
    # left to right, as written: ((a2 + a0 a1) + a0) and ((a0 a0 + a1 a1) + a2 a2)
    assert "= (a[2] + a[0]*a[1]) + a[0];" in src
    assert "= (a[0]*a[0] + a[1]*a[1]) + a[2]*a[2];" in src
    assert "!(s1_0 <= d2_0)" in src          # true for NaN, unlike d < s


def test_a_call_goes_through_the_declared_kernel_table():
    prog = _program(calls=("twice",))
    v = prog.inputs["a"]["v"]
    w = prog.call("twice", [v[1], v[2]])["w"]
    prog.output({"x": w[0], "flag": 0})
    src = prog.c_source()
    assert "static void p(const void *const *kt," in src
    assert "kt[0])(a + 1, twice1);" in src   # consecutive inputs passed by pointer
    with pytest.raises(ValueError, match="does not hold"):
        _program().call("twice", [v[0], v[1]])


def test_outputs_and_arguments_are_checked_by_name_and_size():
    prog = _program(calls=("twice",))
    v = prog.inputs["a"]["v"]
    with pytest.raises(ValueError, match="argument v needs 2 entries"):
        prog.call("twice", [v[0]])
    with pytest.raises(ValueError, match="missing \\['flag'\\]"):
        prog.output({"x": 0})


def test_block_entries_are_a_nested_blocks_inputs_in_vector_order():
    inner = Layout("inner", (("hold", ()), ("coeffs", (2, 3))))
    lay = Layout("d", (("gain", ()), ("position", inner), ("positions", (2,))))
    prog = SampleProgram("q", [("d", lay)], Layout("out", (("x", ()),)), {})
    got = block_entries(prog.inputs["d"], "position")
    # the block position.* is entries 1 ... 7 of d, and positions (a longer name
    # with the same start) is not part of it
    assert [prog._c_names[s] for s in got] == [sp.Symbol(f"d[{i}]") for i in range(1, 8)]
