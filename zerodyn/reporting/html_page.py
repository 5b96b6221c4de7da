"""The report as one self-contained HTML page, made from its Markdown.

:func:`html_page` turns the subset of Markdown that :func:`zerodyn.reporting.render.markdown`
writes (headings, paragraphs, bullets, pipe tables, figures) into HTML with the
figures embedded as data URIs: the page opens offline and loads nothing.
"""

from __future__ import annotations

import base64
import html
import re
from pathlib import Path

__all__ = ["html_page"]


def _inline(text: str) -> str:
    out = html.escape(text)
    out = re.sub(r"\*\*(.+?)\*\*", r"<strong>\1</strong>", out)
    return re.sub(r"`(.+?)`", r"<code>\1</code>", out)


_STYLE = ("body{font-family:sans-serif;max-width:1100px;margin:2em auto;padding:0 1em;"
          "line-height:1.45}table{border-collapse:collapse;margin:1em 0;font-size:0.9em}"
          "td,th{border:1px solid #ccc;padding:3px 8px;text-align:left}"
          "th{background:#f3f3f3}img{max-width:100%}figure{margin:1em 0}"
          "figcaption{color:#555;font-size:0.85em}code{background:#f5f5f5}")


def html_page(md: str, figure_dir: Path) -> str:
    """A self-contained HTML page of the report's Markdown (the subset it writes:
    headings, paragraphs, bullets, pipe tables, figures), figures embedded as data
    URIs.

    Parameters
    ----------
    md : str
        The Markdown of :func:`markdown`.
    figure_dir : Path
        The folder holding the PNG figures the Markdown names.

    Returns
    -------
    str
    """
    body, rows, in_list = [], [], False

    def flush_table():
        if not rows:
            return
        cells = [[c.strip() for c in r.strip("|").split("|")] for r in rows
                 if not re.match(r"^\|[-| ]+\|$", r)]
        head = "".join(f"<th>{_inline(c)}</th>" for c in cells[0])
        data = "".join("<tr>" + "".join(f"<td>{_inline(c)}</td>" for c in r) + "</tr>"
                       for r in cells[1:])
        body.append(f"<table><thead><tr>{head}</tr></thead><tbody>{data}</tbody></table>")
        rows.clear()

    for line in md.splitlines():
        if line.startswith("|"):
            rows.append(line)
            continue
        flush_table()
        if line.startswith("* "):
            if not in_list:
                body.append("<ul>")
                in_list = True
            body.append(f"<li>{_inline(line[2:])}</li>")
            continue
        if in_list:
            body.append("</ul>")
            in_list = False
        m = re.match(r"!\[(.*?)\]\((.*?)\)", line)
        if m:
            data = base64.b64encode((figure_dir / m.group(2)).read_bytes()).decode()
            body.append(f'<figure><img alt="{html.escape(m.group(1))}" '
                        f'src="data:image/png;base64,{data}"><figcaption>'
                        f'{html.escape(m.group(1))}</figcaption></figure>')
        elif line.startswith("## "):
            body.append(f"<h2>{_inline(line[3:])}</h2>")
        elif line.startswith("# "):
            body.append(f"<h1>{_inline(line[2:])}</h1>")
        elif line.strip():
            body.append(f"<p>{_inline(line)}</p>")
    flush_table()
    if in_list:
        body.append("</ul>")
    return ("<!DOCTYPE html><html lang=\"en\"><head><meta charset=\"utf-8\">"
            "<title>zerodyn stability report</title>"
            f"<style>{_STYLE}</style></head><body>" + "\n".join(body) + "</body></html>\n")
