"""Sphinx configuration of the spd-dmp documentation site.

Build it with ``python -m sphinx -W -b html docs docs/_build/html`` (extra ``docs``):
the pages of this folder (MyST Markdown), an API reference generated from the
docstrings of the public modules, and a gallery of examples run at build time.
"""

import os
import re
import sys
import types
from pathlib import Path

import numpy as np

import spd_envs

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))
os.environ.setdefault("MPLBACKEND", "Agg")

project = "spd-dmp"
author = "spd-dmp developers"
copyright = "2026, spd-dmp developers"
release = version = spd_envs.__version__

extensions = [
    "myst_parser",
    "numpydoc",
    "sphinx.ext.autodoc",
    "sphinx.ext.autosummary",
    "sphinx.ext.mathjax",
    "sphinx.ext.viewcode",
    "sphinx_gallery.gen_gallery",
    "sphinx-mathjax-offline",  # MathJax served with the site: the pages need no network
]

source_suffix = {".rst": "restructuredtext", ".md": "markdown"}
exclude_patterns = ["_build", "_static", "examples/README.txt", "CITATION.cff"]
myst_enable_extensions = ["dollarmath", "colon_fence"]
myst_heading_anchors = 3
suppress_warnings = ["myst.xref_missing"]

autosummary_generate = True
autosummary_imported_members = False
# A package's page lists its modules; each name is documented once, in the module
# that defines it (the packages' __all__ re-export names for users, not for this page).
autodoc_default_options = {"members": True, "show-inheritance": True, "ignore-module-all": True}
autodoc_typehints = "none"
numpydoc_show_class_members = False
numpydoc_class_members_toctree = False
numpydoc_validation_checks = set()
numpydoc_xref_param_type = False


sphinx_gallery_conf = {
    "examples_dirs": "examples",
    "gallery_dirs": "auto_examples",
    "filename_pattern": r"/plot_",
    "download_all_examples": False,
    "remove_config_comments": True,
    "within_subsection_order": "FileNameSortKey",
    "abort_on_example_error": True,
    "show_memory": False,
}

html_theme = "pydata_sphinx_theme"
html_title = f"spd-dmp {release}"
html_theme_options = {
    "navigation_with_keys": False,
    "header_links_before_dropdown": 4,
    "show_toc_level": 2,
    "secondary_sidebar_items": ["page-toc"],
}
# Pages without sub-pages get no (empty) section navigation on the left.
html_sidebars = {page: [] for page in (
    "index", "install", "experiments", "conventions", "baselines", "stable-skills", "rlasa",
    "learning", "robot", "manipulability", "adding-a-method", "changelog")}
html_static_path = ["_static"]
html_css_files = ["custom.css"]


# --------------------------------------------------------------------------- env cards
# An environment's class docstring is its Gymnasium env card, written in Markdown
# ("## Description", pipe tables, fenced examples) as Gymnasium's own cards are. The
# API reference renders it by turning that Markdown into reStructuredText.

_TICK = re.compile(r"(?<![`\w])`([^`\n]+)`(?![`\w])")


def _table(rows):
    cells = [[c.strip() for c in r.strip().strip("|").split("|")] for r in rows]
    cells = [c for c in cells if not all(set(x) <= set("-: ") for x in c)]
    out = [".. list-table::", "   :header-rows: 1", ""]
    for row in cells:
        out += [f"   * - {row[0]}"] + [f"     - {c}" for c in row[1:]]
    return out + [""]


def markdown_card_to_rst(lines):
    """The reStructuredText of a Markdown env card (headings, tables, code, literals)."""
    out, i = [], 0
    while i < len(lines):
        line = lines[i]
        if line.startswith("## "):
            out += [f".. rubric:: {line[3:].strip()}", ""]
        elif line.startswith("|"):
            rows = []
            while i < len(lines) and lines[i].startswith("|"):
                rows.append(_TICK.sub(r"``\1``", lines[i]))
                i += 1
            out += _table(rows)
            continue
        elif line.startswith("```"):
            language = line[3:].strip() or "text"
            out += [f".. code-block:: {language}", ""]
            i += 1
            while i < len(lines) and not lines[i].startswith("```"):
                out.append("   " + lines[i] if lines[i] else "")
                i += 1
        elif line.startswith("    ") and (not out or not out[-1].strip()):
            out += ["::", ""]
            while i < len(lines) and (lines[i].startswith("    ") or not lines[i].strip()):
                out.append(lines[i])
                i += 1
            continue
        else:
            out.append(_TICK.sub(r"``\1``", line))
        i += 1
    return out


def _env_card(app, what, name, obj, options, lines):
    if what == "class" and lines and lines[0].startswith("## "):
        lines[:] = markdown_card_to_rst(list(lines))


def _skip(app, what, name, obj, skip, options):
    # type aliases and numpy ufuncs bound as class attributes have no signature to show
    if isinstance(obj, (types.GenericAlias, np.ufunc)):
        return True
    return None


def setup(app):
    app.connect("autodoc-process-docstring", _env_card, priority=400)
    app.connect("autodoc-skip-member", _skip)
