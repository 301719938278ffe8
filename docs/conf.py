"""Sphinx configuration: MyST Markdown pages, autodoc API reference, furo theme.

Why Sphinx + MyST rather than mkdocs-material: Sphinx's autodoc renders the API
reference straight from the package's Google-style docstrings (napoleon), the
project is actively maintained, and MyST keeps every page in Markdown; mkdocs-
material 9.8 announces its end of life for May 2027 and MkDocs core had its last
release in 2024. The build is offline and runs with warnings as errors
(``sphinx-build -W``); it never trains a model — results pages are rendered from
committed result files by ``python -m rgp_zoo.bench report``.

Offline: equations are typeset by a vendored MathJax 3.2.2 (``_static/mathjax``:
the single-file ``tex-svg-full.js`` combined component from the npm package
``mathjax@3.2.2``, Apache-2.0, licence beside it), never by a CDN. SVG output
needs no web fonts and the ``-full`` component every TeX extension, so nothing is
fetched at view time, even from ``file://``.

Tables: the generated result pages print cells as ``mean ± s.e.``. At build time
(:func:`_split_mean_se`) each such cell becomes the mean and a ``<span class="pm">``
holding ``± s.e.`` (and a ``span.pm-ref`` for what follows, e.g. the thesis's
number in parentheses), which ``_static/rgp_zoo.css`` sets on lines of their own
in a smaller font; numeric cells get the class ``num`` (no wrapping) and their
table the class ``numbers`` (which may widen into the free space beside the text).
The generator (``rgp_zoo/bench/report.py``) stays plain Markdown.
"""

from __future__ import annotations

import importlib.util
import re

from docutils import nodes

project = "rgp_zoo"
author = "rgp_zoo developers"
extensions = [
    "myst_parser",
    "sphinx.ext.autodoc",
    "sphinx.ext.napoleon",
    "sphinx.ext.mathjax",
]
myst_enable_extensions = ["dollarmath", "amsmath", "colon_fence"]
source_suffix = {".md": "markdown", ".rst": "restructuredtext"}
exclude_patterns = ["_build", "README*"]
autodoc_member_order = "bysource"
autodoc_typehints = "description"
autodoc_default_options = {"members": True, "show-inheritance": False}
napoleon_google_docstring = True
napoleon_numpy_docstring = False
suppress_warnings = ["myst.header"]
nitpicky = False
html_theme = "furo" if importlib.util.find_spec("furo") else "alabaster"
html_title = "rgp_zoo"
html_static_path = ["_static"]
html_css_files = ["rgp_zoo.css"]
# the vendored renderer (see the module docstring); the path is relative to _static
mathjax_path = "mathjax/tex-svg-full.js"
mathjax3_config = {"svg": {"fontCache": "global"}}

#: a table cell "0.457 ± 0.013" or "0.432 ± 0.002 (0.458)": mean, ± s.e., the rest
_MEAN_SE = re.compile(r"^(\S+) (± \S+)(?: (.+))?$")
#: a cell that holds a number (or the dash of a missing one), however marked up
_NUMERIC = re.compile(r"^[-+−]?(\d|\.\d|inf|nan|—|–)", re.IGNORECASE)


def _split_mean_se(app, doctree: nodes.document, docname: str) -> None:  # noqa: ANN001
    """Mark numeric table cells ``num``; put a cell's ``± s.e.`` in ``span.pm``."""
    for entry in doctree.findall(nodes.entry):
        text = entry.astext().strip()
        if not _NUMERIC.match(text.lstrip("*")):
            continue
        words = re.search(r"[A-Za-z]{2,}", text)  # "— not in suite (0.337)"
        if words is None or _MEAN_SE.match(text):
            entry["classes"].append("num")
            table = entry.parent
            while table is not None and not isinstance(table, nodes.table):
                table = table.parent
            if table is not None and "numbers" not in table["classes"]:
                table["classes"].append("numbers")
        for leaf in list(entry.findall(nodes.Text)):
            m = _MEAN_SE.match(str(leaf).strip())
            if m is None:
                continue
            parts = [nodes.Text(m.group(1)),
                     nodes.inline("", m.group(2), classes=["pm"])]
            if m.group(3):  # e.g. the thesis's number in parentheses
                parts.append(nodes.inline("", m.group(3), classes=["pm-ref"]))
            leaf.parent.replace(leaf, parts)


def setup(app):  # noqa: ANN001, ANN201
    """Register the table-cell pass."""
    app.connect("doctree-resolved", _split_mean_se)
    return {"parallel_read_safe": True, "parallel_write_safe": True}
