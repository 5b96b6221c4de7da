"""Sphinx configuration of the zerodyn documentation.

Build (offline, warnings are errors)::

    python -m sphinx -W -b html docs docs/_build/html

``-D zerodyn_docs_lane=fast`` executes only the quick gallery example (the fast test
lane); see ``docs/README.md``.
"""

from __future__ import annotations

import os
import re
import sys
from pathlib import Path

from sphinx.errors import ConfigError

DOCS = Path(__file__).resolve().parent
ROOT = DOCS.parent
# Document the package of this checkout when the docs sit in one (docs/ beside
# zerodyn/); a copy of docs/ elsewhere documents the importable zerodyn.
if (ROOT / "zerodyn" / "__init__.py").is_file():
    sys.path.insert(0, str(ROOT))
sys.path.insert(0, str(DOCS / "_ext"))

# Figures of the gallery and of the generated pages are drawn off screen.
os.environ.setdefault("MPLBACKEND", "Agg")

import zerodyn  # noqa: E402

project = "zerodyn"
author = "the zerodyn developers"
copyright = "the zerodyn developers"
release = version = zerodyn.__version__
language = "en"

extensions = [
    "sphinx.ext.autodoc",
    "sphinx.ext.autosummary",
    "sphinx.ext.mathjax",
    "sphinx.ext.viewcode",
    "numpydoc",
    "myst_parser",
    "sphinx_gallery.gen_gallery",
    "zerodyn_docs",
]

source_suffix = {".rst": "restructuredtext", ".md": "markdown"}
root_doc = "index"
# _generated/ holds included fragments, examples/ the gallery's sources, and the
# closed-form note is included by theory/closed_form.
exclude_patterns = ["_build", "README.md", "_generated", "examples",
                    "theory_zero_dynamics_poles.md", "reproduction_notes.md",
                    "**.ipynb_checkpoints",
                    "auto_examples/*.ipynb", "auto_examples/*.py",
                    "auto_examples/*.zip", "auto_examples/*.md5",
                    "auto_examples/*.json"]
templates_path = ["_templates"]

# ---------------------------------------------------------------- offline build
# No intersphinx: the build never reaches the network. Cross-references to
# numpy, scipy, python-control and matplotlib stay plain text.
nitpicky = False

# ---------------------------------------------------------------- API reference
autosummary_generate = True
autosummary_imported_members = False
autosummary_ignore_module_all = False
autodoc_default_options = {"members": True, "show-inheritance": True}
autodoc_member_order = "bysource"
autodoc_typehints = "none"
numpydoc_show_class_members = False
numpydoc_class_members_toctree = False
# numpydoc validates every docstring the API reference renders (with -W a failure is
# an error): each parameter documented (PR01), no parameter documented that does not
# exist (PR02), each documented parameter described (PR07), a Returns section for a
# callable that returns a value (RT01), a docstring (GL08). A class that documents its fields (a dataclass's constructor
# parameters) under Attributes passes PR01 here; tests/test_docstrings.py runs the same
# checks on every public callable, per field.
numpydoc_validation_checks = {"PR01", "PR02", "PR07", "RT01", "GL08"}


def _public_data() -> set[str]:
    """The module-level data of the public modules (constants and type aliases in
    ``__all__``, documented by ``#:`` comments): numpydoc's checks are for callables,
    and it takes a data object's docstring from its type (none for a type alias)."""
    import importlib
    import inspect
    import pkgutil

    names = set()
    for info in pkgutil.walk_packages(zerodyn.__path__, "zerodyn."):
        if any(part.startswith("_") for part in info.name.split(".")):
            continue
        module = importlib.import_module(info.name)
        for name in getattr(module, "__all__", ()):
            obj = getattr(module, name)
            if not (inspect.isclass(obj) or inspect.isfunction(inspect.unwrap(obj))):
                names.add(f"{info.name}.{name}")
    return names


numpydoc_validation_exclude = {rf"^{re.escape(name)}$" for name in sorted(_public_data())}
numpydoc_validation_overrides = {"PR01": [r"(?m)^\s*Attributes\n\s*----------$"]}
numpydoc_xref_param_type = False

# ---------------------------------------------------------------------- MathJax
# MathJax is served from the built site itself (_static/mathjax), never from a
# CDN. It comes from Debian's libjs-mathjax (MathJax 2.7) or from the folder named
# by ZERODYN_MATHJAX_DIR; zerodyn_docs copies the files the pages load.
_MATHJAX_CANDIDATES = [os.environ.get("ZERODYN_MATHJAX_DIR", ""),
                       "/usr/share/javascript/mathjax", "/usr/share/mathjax"]


def _find_mathjax() -> Path:
    for candidate in _MATHJAX_CANDIDATES:
        if candidate and (Path(candidate) / "MathJax.js").is_file() and (
                Path(candidate) / "config" / "TeX-AMS_CHTML.js").is_file():
            return Path(candidate)
    tried = ", ".join(c for c in _MATHJAX_CANDIDATES if c)
    raise ConfigError(
        "MathJax 2 was not found (looked for MathJax.js and config/TeX-AMS_CHTML.js in "
        f"{tried}). The site serves MathJax itself so that it works offline: install "
        "it with `apt-get update && apt-get install libjs-mathjax`, or point "
        "ZERODYN_MATHJAX_DIR at an unpacked MathJax 2.7 folder.")


zerodyn_mathjax_dir = str(_find_mathjax())
mathjax_path = "mathjax/MathJax.js?config=TeX-AMS_CHTML"
mathjax2_config = {
    "tex2jax": {"inlineMath": [["\\(", "\\)"]], "displayMath": [["\\[", "\\]"]],
                "processEscapes": True, "ignoreClass": "document",
                "processClass": "math|output_area"},
    "menuSettings": {"zoom": "None"},
    "messageStyle": "none",
    "CommonHTML": {"linebreaks": {"automatic": False}},
}

# ------------------------------------------------------------------------ MyST
myst_enable_extensions = ["dollarmath", "amsmath"]
myst_heading_anchors = 3
# MathJax 2 is configured above; MyST's MathJax 3 settings would not apply to it
myst_update_mathjax = False

# ------------------------------------------------------------------- gallery
sphinx_gallery_conf = {
    "examples_dirs": "examples",
    "gallery_dirs": "auto_examples",
    # every example runs at build time (the fast lane narrows this, see
    # zerodyn_docs.FAST_LANE_PATTERN)
    "filename_pattern": r"/plot_",
    "within_subsection_order": "zerodyn_docs.gallery_order",
    "backreferences_dir": "gen_modules/backreferences",
    "doc_module": ("zerodyn",),
    "abort_on_example_error": True,
    "download_all_examples": False,
    "remove_config_comments": True,
    "image_scrapers": ("matplotlib",),
    "min_reported_time": 1,
    # the timing page loads jQuery and DataTables from a CDN: not written
    "write_computation_times": False,
    "show_memory": False,
    "run_stale_examples": False,
    "capture_repr": ("_repr_html_", "__repr__"),
    "matplotlib_animations": False,
}

# ----------------------------------------------------------------------- HTML
html_theme = "pydata_sphinx_theme"
html_title = f"zerodyn {release}"
html_static_path = ["_static"]
html_css_files = ["zerodyn.css"]
html_show_sourcelink = False
html_theme_options = {
    "navigation_with_keys": False,
    "show_toc_level": 2,
    "header_links_before_dropdown": 5,
    "secondary_sidebar_items": ["page-toc"],
    "footer_start": ["copyright"],
    "footer_end": [],
    "navbar_end": ["theme-switcher"],
}
html_sidebars = {"**": ["sidebar-nav-bs"], "index": [], "results": [],
                 "getting_started": []}
html_context = {"default_mode": "light"}
