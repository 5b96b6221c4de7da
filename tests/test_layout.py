"""Named layouts (:mod:`zerodyn.symbolic.layout`), the compiled loop's data packed by
name, and building controllers through the registry."""

import re

import numpy as np
import pytest

from zerodyn.params import load_params
from zerodyn.symbolic.layout import Layout


def _layout():
    inner = Layout("inner", (("a", ()), ("b", (2, 3))))
    return Layout("outer", (("x", (4,)), ("sub", inner), ("y", ())))


def test_offsets_follow_the_order_of_the_blocks():
    lay = _layout()
    assert lay.size == 4 + 1 + 6 + 1
    assert lay.leaves == {"x": (0, (4,)), "sub.a": (4, ()), "sub.b": (5, (2, 3)),
                          "y": (11, ())}
    assert lay.slice("sub") == slice(4, 11) and lay.slice("sub.b") == slice(5, 11)
    assert lay.offset("y") == 11
    with pytest.raises(KeyError, match="no block 'z'"):
        lay.slice("z")


def test_pack_then_unpack_gives_every_block_back():
    lay = _layout()
    b = np.arange(6.0).reshape(2, 3)
    v = lay.pack({"x": [1, 2, 3, 4], "sub": {"a": 7.0, "b": b}, "y": -1.0})
    assert v.tolist() == [1, 2, 3, 4, 7, 0, 1, 2, 3, 4, 5, -1]
    got = lay.unpack(v)
    assert np.array_equal(got["sub.b"], b) and got["y"].shape == ()
    stacked = lay.unpack(np.vstack([v, 2 * v]))      # a stack of vectors
    assert stacked["sub.b"].shape == (2, 2, 3) and stacked["y"][1] == -2.0


@pytest.mark.parametrize("values, message", [
    ({"x": np.zeros(4), "sub": {"a": 0.0, "b": np.zeros((2, 3))}}, "missing blocks y"),
    ({"x": np.zeros(4), "sub.a": 0.0, "sub.b": np.zeros((2, 3)), "y": 0.0, "w": 1.0},
     "unknown blocks w"),
    ({"x": np.zeros(3), "sub": {"a": 0.0, "b": np.zeros((2, 3))}, "y": 0.0},
     "block 'x' must have shape"),
])
def test_pack_refuses_a_missing_unknown_or_misshaped_block(values, message):
    with pytest.raises(ValueError, match=re.escape(message)):
        _layout().pack(values)


def test_c_macros_are_the_offsets():
    lay = _layout()
    macros = dict(line.split()[1:] for line in lay.c_defines("P"))
    assert macros == {"P_SIZE": "12", "P_X": "0", "P_SUB": "4", "P_SUB_A": "4",
                      "P_SUB_B": "5", "P_Y": "11"}


@pytest.mark.parametrize("name", ["flexible", "rigid"])
def test_loop_data_is_packed_by_name(name):
    """The data the compiled loop reads holds, at the offsets of its layout, the
    plant's and the controller's own values."""
    from zerodyn.simulation import compiled_loop_data
    from zerodyn.symbolic.loop import data_layout
    from zerodyn.task import Task

    task = Task.from_params(load_params("three-link"))
    plant, ctl = task.plant(), task.controller(name)
    bounds = np.arange(plant.nstates, dtype=float) + 1.0
    data = compiled_loop_data(plant, ctl, period=0.002, rtol=1e-8, atol=1e-10,
                              bounds=bounds)
    v = data_layout(3, len(plant._p), type(ctl).data_block(3, len(plant._p))).unpack(data)
    assert v["loop.T"] == 0.002 and np.array_equal(v["loop.bounds"], bounds)
    assert np.array_equal(v["loop.env"], plant._env)
    assert np.array_equal(v["controller.p"], task.arm.p)
    pos = v["controller.position.coeffs"]
    assert np.array_equal(pos[0, :len(task.position.coeffs)], task.position.coeffs)
    assert not np.any(pos[0, len(task.position.coeffs):])       # zero-padded
    if name == "flexible":
        assert np.array_equal(v["controller.gains"], ctl.gains)
        assert np.array_equal(v["controller.extra0.c"], ctl.extra[0].c)
        assert v["controller.extra0.degree"] == ctl.extra_degrees[0]
    else:
        k = ctl.gains
        assert np.array_equal(v["controller.gains"], [k.K_v, k.K_p, k.K_nv, k.K_f, k.K_fi])
        assert np.array_equal(v["controller.extra0.row"], ctl._extra_rows[0])


def test_task_builds_a_controller_through_its_registered_builder():
    from zerodyn.control import (ControllerOptions, controller_names, register_controller,
                                 unregister_controller)
    from zerodyn.task import Task

    seen = []

    class Probe:
        requires, period, nstates = (0, 0), 0.002, 0

        @classmethod
        def from_task(cls, task, options):
            seen.append(options)
            return cls()

    task = Task.from_params(load_params(None))
    register_controller("probe", Probe)
    try:
        assert "probe" in controller_names()
        assert isinstance(task.controller("probe", force_rate="filtered"), Probe)
        assert seen == [ControllerOptions(force_rate="filtered",
                                          damping_in=task.params.damping_in)]
        with pytest.raises(ValueError, match="already registered"):
            register_controller("probe", Probe)
    finally:
        unregister_controller("probe")
    with pytest.raises(ValueError, match="not one of flexible, rigid$"):
        task.controller("probe")
    with pytest.raises(ValueError, match="force_rate = 'magic' is not one of"):
        task.controller("flexible", force_rate="magic")
