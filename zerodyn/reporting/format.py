"""The number formatter and the table writer of every report zerodyn writes.

:func:`format_number` prints a number of a result the same way in the stability
report (Markdown, HTML), the command's console summary and the docs' results page;
:func:`table` writes a table as Markdown or as a reStructuredText ``list-table``.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

__all__ = ["format_number", "table", "EXPONENT_STYLES", "TABLE_STYLES"]

#: How :func:`format_number` writes a power of ten: ``"e"`` (``2.998e-04``, plain
#: text, Markdown, the console) or ``"unicode"`` (``3.00·10⁻⁴``, typeset pages).
EXPONENT_STYLES = ("e", "unicode")
#: What :func:`table` writes: ``"markdown"`` (a pipe table) or ``"rst"`` (a
#: reStructuredText ``list-table`` directive).
TABLE_STYLES = ("markdown", "rst")

_SUPERSCRIPT = str.maketrans("-0123456789", "⁻⁰¹²³⁴⁵⁶⁷⁸⁹")


def _choice(value: str, allowed: tuple, option: str) -> str:
    if value not in allowed:
        raise ValueError(f"{option} = {value!r} is not one of {', '.join(allowed)}")
    return value


def format_number(value, digits: int = 3, *, exponent: str = "e") -> str:
    """A number of a result as the reports print it.

    Parameters
    ----------
    value : float, int, bool, str or None
        ``None`` (not measured, or not finite in the summary) prints as ``—``; a bool
        as ``yes``/``no``; a string unchanged.
    digits : int
        Significant digits.
    exponent : {"e", "unicode"}
        How a number outside ``[1e-3, 1e4)`` writes its power of ten (see
        :data:`EXPONENT_STYLES`).

    Returns
    -------
    str
        ``0.0115``, ``2.998e-04`` (``3.00·10⁻⁴`` with ``exponent="unicode"``),
        ``nan``, ``—``.

    Raises
    ------
    ValueError
        ``exponent`` is not one of :data:`EXPONENT_STYLES`.

    Examples
    --------
    >>> format_number(2.99828e-4), format_number(160.38), format_number(None)
    ('2.998e-04', '160', '—')
    >>> format_number(2.99828e-4, exponent="unicode")
    '3.00·10⁻⁴'
    """
    _choice(exponent, EXPONENT_STYLES, "exponent")
    if value is None:
        return "—"
    if isinstance(value, bool):
        return "yes" if value else "no"
    if isinstance(value, str):
        return value
    v = float(value)
    if v == 0 or not math.isfinite(v):
        return f"{v:g}"
    if 1e-3 <= abs(v) < 1e4:
        return f"{v:.{digits}g}"
    if exponent == "e":
        return f"{v:.{digits}e}"
    mantissa, power = f"{v:.{digits - 1}e}".split("e")
    return f"{mantissa}·10{str(int(power)).translate(_SUPERSCRIPT)}"


def _rst_cell(text: str) -> str:
    text = text.replace("|", "\\|").replace("^2", "²")
    # an empty cell, or one that reStructuredText would read as a bullet
    return "—" if text.strip() in ("", "-", "*", "+") else text


def table(header: Sequence[str], rows: Sequence[Sequence], *, style: str = "markdown",
          widths: Sequence[int] | None = None) -> str:
    """A table of text cells.

    Parameters
    ----------
    header : sequence of str
        The column titles.
    rows : sequence of sequences
        One sequence of cells per row, as many as ``header``; a cell is written with
        ``str()`` (format numbers with :func:`format_number` first).
    style : {"markdown", "rst"}
        A Markdown pipe table, or a reStructuredText ``list-table`` (``|`` in a cell
        escaped, an empty cell written as ``—``).
    widths : sequence of int, optional
        Relative column widths (``"rst"`` only).

    Returns
    -------
    str
        The table, ending with a newline.

    Raises
    ------
    ValueError
        ``style`` is unknown, ``widths`` is given for Markdown, or a row has not as
        many cells as ``header``.

    Examples
    --------
    >>> print(table(("a", "b"), [(1, "x")]), end="")
    | a | b |
    |---|---|
    | 1 | x |
    """
    _choice(style, TABLE_STYLES, "style")
    header = [str(h) for h in header]
    rows = [[str(c) for c in row] for row in rows]
    for k, row in enumerate(rows):
        if len(row) != len(header):
            raise ValueError(f"row {k} has {len(row)} cells, the header {len(header)}")
    if style == "markdown":
        if widths is not None:
            raise ValueError("widths are for style='rst' only")
        lines = ["| " + " | ".join(header) + " |", "|" + "---|" * len(header)]
        lines += ["| " + " | ".join(row) + " |" for row in rows]
        return "\n".join(lines) + "\n"
    lines = [".. list-table::", "   :header-rows: 1"]
    if widths:
        lines.append("   :widths: " + " ".join(str(int(w)) for w in widths))
    lines.append("")
    for row in [header, *rows]:
        lines += [("   * - " if k == 0 else "     - ") + _rst_cell(c)
                  for k, c in enumerate(row)]
    return "\n".join(lines) + "\n"
