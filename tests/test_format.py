"""The reports' one number formatter and one table writer."""

import math

import pytest

from zerodyn.reporting.format import format_number, table


@pytest.mark.parametrize("value, text", [
    (None, "—"), (True, "yes"), (False, "no"), ("marginal", "marginal"), (0.0, "0"),
    (math.nan, "nan"), (math.inf, "inf"), (160.3816, "160"), (0.011529, "0.0115"),
    (1e-3, "0.001"), (9999.0, "1e+04"), (2.99828e-4, "2.998e-04"), (12345.0, "1.234e+04"),
    (-3.5190249, "-3.52")])
def test_format_number(value, text):
    assert format_number(value) == text


def test_format_number_unicode_exponent_and_digits():
    assert format_number(2.99828e-4, exponent="unicode") == "3.00·10⁻⁴"
    assert format_number(1.067e-6, exponent="unicode") == "1.07·10⁻⁶"
    assert format_number(0.25743, 2) == "0.26"
    with pytest.raises(ValueError, match="exponent = 'tex'"):
        format_number(1.0, exponent="tex")


def test_markdown_table():
    assert table(("a", "b"), [(1, None), ("x", "y")]) == (
        "| a | b |\n|---|---|\n| 1 | None |\n| x | y |\n")


def test_rst_table_escapes_bars_and_empty_cells():
    text = table(("max |e| [m]", "b"), [("", "-")], style="rst", widths=(3, 1))
    assert text.splitlines() == [".. list-table::", "   :header-rows: 1", "   :widths: 3 1",
                                 "", r"   * - max \|e\| [m]", "     - b", "   * - —",
                                 "     - —"]


def test_table_refuses_a_ragged_row_and_unknown_styles():
    with pytest.raises(ValueError, match="row 1 has 1 cells, the header 2"):
        table(("a", "b"), [(1, 2), (3,)])
    with pytest.raises(ValueError, match="style = 'html'"):
        table(("a",), [], style="html")
    with pytest.raises(ValueError, match="widths"):
        table(("a",), [], widths=(1,))
