"""Sweep axes over per-link values of an n-link arm (``--vary links.3.EI=...``)."""

from __future__ import annotations

import pytest

from zerodyn.studies.grid import NUMERIC_PARAMETERS, expand_grid, parse_vary
from zerodyn.params import ParamsError, load_params


def test_per_link_axis_builds_the_cases():
    base = load_params("three-link")
    cases = expand_grid(base, [parse_vary("links.3.EI=5:20:4")])
    assert [c.params.links[2].EI for c in cases] == [5.0, 10.0, 15.0, 20.0]
    assert all(c.params.links[:2] == base.links[:2] for c in cases)
    assert len({c.digest for c in cases}) == 4


def test_per_link_axis_names_an_existing_link():
    with pytest.raises(ParamsError, match="links.4.EI"):
        expand_grid(load_params("three-link"), [parse_vary("links.4.EI=5:20:2")])


def test_tuple_fields_are_not_numeric_axes():
    assert not {"further_links", "extra_outputs", "initial_joints"} & set(NUMERIC_PARAMETERS)
