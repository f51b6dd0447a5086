"""Sphinx configuration of the robust_oco_cert documentation.

Build (from the repository root, warnings are errors as in ``.ci/run``)::

    python -m pip install -e ".[docs]"
    sphinx-build -W --keep-going -b html docs docs/_build/html

Two build-time hooks keep the site in step with the code:

* every public name in ``robust_oco_cert.__all__`` that ``api.rst`` does not group by hand is
  listed under "Other public names" at the end of the API reference, so the reference is
  always complete (group such names by hand when convenient);
* Markdown pages that other parts of the project add at the top level of ``docs/`` are listed
  in the "Topics" table of contents of the front page automatically (known pages first, in the
  order of :data:`TOPIC_PAGES`), so a new page is never an orphan (an orphan is a warning,
  hence an error under ``-W``).
"""

from __future__ import annotations

import re
import sys
from pathlib import Path

DOCS = Path(__file__).resolve().parent
sys.path.insert(0, str(DOCS.parent))

import sphinx.ext.autosummary  # noqa: E402

import robust_oco_cert  # noqa: E402

# The summaries in the API tables are the first sentence of each docstring; many of ours cite
# "eq. (label)" early, which autosummary would take for the end of the sentence.
sphinx.ext.autosummary.WELL_KNOWN_ABBREVIATIONS = (
    *sphinx.ext.autosummary.WELL_KNOWN_ABBREVIATIONS, "eq.", "eqs.",
)

project = "robust_oco_cert"
author = "robust_oco_cert developers"
copyright = "2024-2026, robust_oco_cert developers"  # noqa: A001
release = robust_oco_cert.__version__
version = ".".join(release.split(".")[:2])

extensions = [
    "sphinx.ext.autodoc",
    "sphinx.ext.autosummary",
    "sphinx.ext.mathjax",
    "sphinx-mathjax-offline",  # serves MathJax from _static: the pages render math offline
    "sphinx.ext.viewcode",
    "numpydoc",
    "myst_parser",
]

source_suffix = {".rst": "restructuredtext", ".md": "markdown"}
root_doc = "index"
templates_path = ["_templates"]
exclude_patterns = ["_build", "Thumbs.db", ".DS_Store", "**.ipynb_checkpoints"]

# --- MyST (Markdown pages) ------------------------------------------------------------------
myst_enable_extensions = ["dollarmath", "amsmath", "colon_fence", "deflist"]
myst_heading_anchors = 3
myst_dmath_double_inline = True

# --- autodoc / autosummary / numpydoc -------------------------------------------------------
autosummary_generate = True
autosummary_imported_members = True
autodoc_typehints = "none"  # numpydoc shows the documented types; signatures stay readable
add_module_names = False

numpydoc_show_class_members = False
numpydoc_class_members_toctree = False
numpydoc_xref_param_type = False
numpydoc_attributes_as_param_list = True
# Validation: checks whose failure is a real defect of a public docstring (warnings -> errors
# under -W). Left out on purpose: the summary/extended-summary style checks (SS03/SS05/ES01:
# many summaries end in an equation label or start with a formula), "See Also"/"Examples"
# presence (SA01/EX01: not every helper needs them), and the Parameters/Returns completeness
# checks PR01/PR02/RT01 (dataclass fields and keyword options are documented on the class or
# module, which numpydoc cannot see).
numpydoc_validation_checks = {
    "GL02",  # closing quotes on their own line
    "GL03",  # double line break
    "GL05",  # tabs
    "GL06",  # unknown section
    "GL07",  # sections in the wrong order
    "GL10",  # wrong directive syntax
    "PR03",  # parameters in the wrong order
    "PR06",  # wrong parameter type spelling (e.g. "integer" for "int")
    "PR10",  # missing space before the colon of a parameter
    "SS01",  # no summary
}
numpydoc_validation_exclude = {
    # module constants: numpydoc would validate the docstring of their type (tuple)
    r"\.PROJECTION_METHODS$",
    r"\.__repr__$",
    r"\.__str__$",
    r"\.__bool__$",
}

# --- HTML -----------------------------------------------------------------------------------
html_theme = "pydata_sphinx_theme"
html_title = f"robust_oco_cert {release}"
html_static_path = ["_static"]
html_css_files = ["custom.css"]
html_show_sourcelink = False
html_theme_options = {
    "navigation_with_keys": False,
    "show_toc_level": 2,
    "navbar_align": "left",
    "header_links_before_dropdown": 3,
    "secondary_sidebar_items": ["page-toc"],
    "footer_start": ["copyright"],
    "footer_end": ["sphinx-version"],
}
html_context = {"default_mode": "light"}
# no left sidebar on the pages (the navigation bar and the previous/next links suffice, and the
# reports printed in the tutorials need the width), except on the API entries, where it lists
# the other entries
html_sidebars = {"*": [], "tutorials/*": [], "generated/*": ["sidebar-nav-bs"]}

# --- build-time checks ----------------------------------------------------------------------

#: Pages written alongside the code, in the order they appear under "Topics" when present.
TOPIC_PAGES = (
    "paper_example", "projections", "projection_closed_loop", "conservatism", "soundness",
)

#: Top-level pages that have a fixed place in the front page's tables of contents.
FIXED_PAGES = {"index", "installation", "quickstart", "theory", "examples", "cli", "benchmarks",
               "api", "release_notes", "citing"}

TOPICS_MARKER = "<!-- topics -->"
TOPICS_TOC_MARKER = "<!-- topics-toctree -->"


def topic_pages() -> list[str]:
    """Top-level Markdown pages not placed elsewhere: known ones first, then alphabetically."""
    present = {p.stem for p in DOCS.glob("*.md")} - FIXED_PAGES
    known = [name for name in TOPIC_PAGES if name in present]
    return known + sorted(present - set(known))


def _insert_topics(app, docname, source):  # noqa: ANN001  (Sphinx event signature)
    # the front page lists the topic pages (links) and holds their hidden toctree, which fixes
    # their place in the navigation bar
    if docname == "index" and TOPICS_MARKER in source[0]:
        pages = topic_pages()
        links = "\n".join(f"- {{doc}}`{name}`" for name in pages)
        entries = "\n".join(pages)
        toc = f"```{{toctree}}\n:hidden:\n:caption: Topics\n\n{entries}\n```"
        text = source[0].replace(TOPICS_MARKER, f"**Topics**\n\n{links}" if pages else "")
        source[0] = text.replace(TOPICS_TOC_MARKER, toc if pages else "")


OTHER_API_MARKER = ".. other-public-names"


def ungrouped_api_names() -> list[str]:
    """Public names of ``robust_oco_cert.__all__`` that ``api.rst`` does not list by hand."""
    text = (DOCS / "api.rst").read_text()
    listed = set(re.findall(r"^ {3,}([A-Za-z_][A-Za-z0-9_]*)\s*$", text, flags=re.M))
    listed |= set(re.findall(r"^\.\. auto\w+:: (?:[\w.]+\.)?(\w+)\s*$", text, flags=re.M))
    return [n for n in robust_oco_cert.__all__ if not n.startswith("__") and n not in listed]


def _autodoc_directive(name: str) -> str:
    obj = getattr(robust_oco_cert, name)
    if isinstance(obj, type):
        return f".. autoclass:: {name}\n   :members:\n"
    return f".. autofunction:: {name}\n" if callable(obj) else f".. autodata:: {name}\n"


def _insert_other_api(app, docname, source):  # noqa: ANN001
    # autosummary creates its stub pages from the files on disk, before this event, so the
    # names added here are documented in place with autodoc directives instead
    if docname == "api" and OTHER_API_MARKER in source[0]:
        names = ungrouped_api_names()
        block = ""
        if names:
            body = "\n".join(_autodoc_directive(n) for n in names)
            block = (
                "Other public names\n------------------\n\n"
                "Exported by ``robust_oco_cert`` but not yet grouped above.\n\n" + body
            )
        source[0] = source[0].replace(OTHER_API_MARKER, block)


def _reexported(target: str) -> str | None:
    """Return the documented name of a re-exported object linked by module path or short name."""
    parts = target.split(".")
    if parts[0] in robust_oco_cert.__all__:  # a short name, in a page of another module
        return f"robust_oco_cert.{target}"
    if len(parts) < 3 or parts[0] != "robust_oco_cert" or parts[-1] not in robust_oco_cert.__all__:
        return None
    import importlib

    try:
        obj = getattr(importlib.import_module(".".join(parts[:-1])), parts[-1])
    except (ImportError, AttributeError):
        return None
    return f"robust_oco_cert.{parts[-1]}" if obj is getattr(robust_oco_cert, parts[-1]) else None


def _resolve_reexported(app, env, node, contnode):  # noqa: ANN001
    # a link to a re-exported name by its module path (robust_oco_cert.systems.as_plant) points
    # at the page of the documented name (robust_oco_cert.as_plant)
    if node.get("refdomain") != "py":
        return None
    target = _reexported(node.get("reftarget", ""))
    if target is None:
        return None
    py = env.get_domain("py")
    return py.resolve_xref(env, node["refdoc"], app.builder, node["reftype"], target, node,
                           contnode)


def _outdated(app, env, added, changed, removed):  # noqa: ANN001
    # a page added or removed changes the front page's topics; a new public name changes api
    return ["index", "api"] if (added or removed) else []


def setup(app):  # noqa: ANN001, D103
    app.connect("source-read", _insert_topics)
    app.connect("source-read", _insert_other_api)
    app.connect("env-get-outdated", _outdated)
    app.connect("missing-reference", _resolve_reexported)
    return {"parallel_read_safe": True}
