"""The documentation builds offline, with warnings as errors, and renders in a browser.

Each lane builds a copy of ``docs/`` in a temporary folder (the source tree is not
written to) with ``python -m sphinx -W`` and opens pages in headless Chromium:

* fast lane (default): ``-D zerodyn_docs_lane=fast`` executes only the quick gallery
  example (``plot_closed_form_poles.py``) and renders the others as code; the results
  page (which runs the report), the command-line page and the API reference are
  built as in the full build. Chromium opens the index, the results page and the
  executed example.
* slow lane (``-m slow``): the full build, every example executed; Chromium opens the
  index, the results page and every gallery page.

Both check that every image on the opened pages loaded, that MathJax typeset the
equations from the site's own copy, and that no page loads anything from the network.
"""

from __future__ import annotations

import os
import re
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

from browser import render

ROOT = Path(__file__).resolve().parents[1]
DOCS = ROOT / "docs"
#: What a build writes into the docs folder: never copied into the test's copy.
GENERATED = ("_build", "_generated", "auto_examples", "gen_modules", "generated",
             "sg_execution_times.rst", "__pycache__")
NEEDED = ("sphinx", "sphinx_gallery", "numpydoc", "pydata_sphinx_theme", "myst_parser")
FAST_EXAMPLE = "plot_closed_form_poles"
EXAMPLES = sorted(p.stem for p in (DOCS / "examples").glob("plot_*.py"))
_EXTERNAL = re.compile(r"""<(?:script|img|iframe)[^>]*\ssrc="(?:https?:)?//"""
                       r"""|<link[^>]*\shref="(?:https?:)?//""", re.IGNORECASE)


def _require_tools():
    import importlib.util

    missing = [m for m in NEEDED if importlib.util.find_spec(m) is None]
    assert not missing, (
        f"the docs build needs {', '.join(missing)}: pip install '.[docs,dask]' "
        "myst-parser (and MathJax: apt-get install libjs-mathjax)")


def build_site(tmp: Path, *options: str) -> Path:
    """Build a copy of docs/ into tmp/html with warnings as errors; returns tmp/html."""
    _require_tools()
    src = tmp / "docs"
    shutil.copytree(DOCS, src, ignore=shutil.ignore_patterns(*GENERATED))
    out = tmp / "html"
    env = dict(os.environ, MPLBACKEND="Agg",
               PYTHONPATH=os.pathsep.join(filter(None, [str(ROOT),
                                                        os.environ.get("PYTHONPATH")])))
    proc = subprocess.run(
        [sys.executable, "-m", "sphinx", "-W", "--keep-going", "-b", "html", *options,
         str(src), str(out)], capture_output=True, text=True, env=env, timeout=3000)
    assert proc.returncode == 0, (f"sphinx failed ({proc.returncode}):\n"
                                  f"{proc.stdout[-3000:]}\n{proc.stderr[-6000:]}")
    return out


def assert_offline(site: Path) -> None:
    """No built page loads a script, style sheet, image or frame from the network."""
    offenders = [str(p.relative_to(site)) for p in site.rglob("*.html")
                 if _EXTERNAL.search(p.read_text(errors="replace"))]
    assert not offenders, f"pages loading from the network: {offenders}"
    assert (site / "_static" / "mathjax" / "MathJax.js").is_file()
    assert (site / "_static" / "mathjax" / "config" / "TeX-AMS_CHTML.js").is_file()


def assert_renders(page: Path, tmp: Path, *, min_images: int = 1, math: bool = False,
                   text: str | None = None) -> dict:
    assert page.is_file(), f"{page} was not built"
    seen = render(page, tmp)
    assert seen["images"] >= min_images, f"{page.name}: {seen['images']} images"
    assert seen["loaded"] == seen["images"], (
        f"{page.name}: only {seen['loaded']} of {seen['images']} images loaded")
    assert seen["height"] > 400, f"{page.name} rendered {seen['height']} px high"
    if math:
        assert "mjx-chtml" in seen["dom"], f"{page.name}: MathJax did not typeset"
    if text is not None:
        assert text in seen["dom"], f"{page.name}: {text!r} not shown"
    return seen


def test_api_reference_lists_every_module():
    """A new module of zerodyn gets its API page (docs/api.rst lists them by room)."""
    import pkgutil

    listed = set(re.findall(r"^\s+(zerodyn(?:\.\w+)+)\s*$", (DOCS / "api.rst").read_text(),
                            re.MULTILINE))
    modules = {m.name for m in pkgutil.walk_packages([str(ROOT / "zerodyn")], "zerodyn.")
               if not m.ispkg and not any(part.startswith("_") for part in m.name.split("."))}
    assert modules - listed == set(), "add these modules to docs/api.rst"
    assert listed - modules == set(), "docs/api.rst lists modules that do not exist"


@pytest.fixture(scope="module")
def fast_site(tmp_path_factory):
    tmp = tmp_path_factory.mktemp("docs-fast")
    return build_site(tmp, "-D", "zerodyn_docs_lane=fast")


@pytest.mark.system
def test_fast_build_is_complete_and_offline(fast_site):
    assert_offline(fast_site)
    for page in ("index", "getting_started", "results", "cli", "api", "development",
                 "theory/model", "theory/controller", "theory/zero_dynamics",
                 "theory/stability", "theory/closed_form", "theory/assumptions",
                 "auto_examples/index"):
        assert (fast_site / f"{page}.html").is_file(), f"{page}.html missing"
    for name in EXAMPLES:                 # every example has its page, run or not
        assert (fast_site / "auto_examples" / f"{name}.html").is_file(), name
    api = fast_site / "api" / "generated" / "zerodyn.analysis.stability.html"
    assert "zero_dynamics_study" in api.read_text()
    results = (fast_site / "results.html").read_text()
    assert "Undefined substitution" not in results and "agrees" in results
    cli = (fast_site / "cli.html").read_text()
    assert "--scheduler" in cli and "--force-rate" in cli


@pytest.mark.browser
def test_fast_pages_render_with_their_images(fast_site, tmp_path):
    assert_renders(fast_site / "index.html", tmp_path, text="zerodyn")
    assert_renders(fast_site / "results.html", tmp_path, min_images=5, math=True,
                   text="Results against the paper")
    assert_renders(fast_site / "auto_examples" / f"{FAST_EXAMPLE}.html", tmp_path,
                   math=True, text="Closed-form zero-dynamics poles")


@pytest.mark.slow
@pytest.mark.browser
def test_full_site_builds_and_every_gallery_page_renders(tmp_path):
    site = build_site(tmp_path)
    assert_offline(site)
    assert_renders(site / "index.html", tmp_path)
    assert_renders(site / "results.html", tmp_path, min_images=5, math=True)
    for name in EXAMPLES:
        assert_renders(site / "auto_examples" / f"{name}.html", tmp_path)
