"""Sphinx configuration of the documentation site (``make docs``: out/site/).

Why Sphinx: the package's docstrings are numpydoc, validated on every test run
(pyproject's ``[tool.numpydoc_validation]``), and Sphinx's autodoc with the numpydoc
extension renders exactly those; MyST-NB reads the Markdown pages as they are on GitHub and
runs the teaching notebook (jupytext's percent format) at build time, so the site shows its
outputs; the pydata theme is the one of numpy, scipy and pandas, with search and navigation.
The build is strict in CI (``make docs-check``: warnings are errors, ``nitpicky`` checks every
cross-reference), and tests/integration/test_site.py checks every internal link of the HTML.
"""

from __future__ import annotations

import re
import sys
from pathlib import Path

HERE = Path(__file__).resolve().parent
ROOT = HERE.parent
sys.path.insert(0, str(ROOT))

import shearzone_graph  # noqa: E402

project = "shearzone-graph"
author = "the shearzone-graph authors"
copyright = "the shearzone-graph authors"
release = version = shearzone_graph.__version__

extensions = [
    "myst_nb",                 # Markdown pages (MyST) and notebooks, executed at build time
    "sphinx.ext.autodoc",      # the API reference from the docstrings
    "sphinx.ext.autosummary",  # one page per public name, from docs/reference.md
    "numpydoc",                # the docstrings' numpydoc sections
    "sphinx.ext.mathjax",      # docs/model.md's formulas
]

# The site's pages: every docs/*.md, the reference (reStructuredText stubs that autosummary
# writes into docs/generated/), and two pages made at each build (ignored by git): the notebook
# docs/teaching/walkthrough.py as MyST-NB text (docs/teaching/notebook.md, so that its links and
# its working folder are the notebook's own), and the README as the quick start
# (docs/quickstart.md). The .py files of docs/ stay files: links to them are downloads.
source_suffix = {".rst": "restructuredtext", ".md": "myst-nb"}
exclude_patterns = ["_build", "_templates", "teaching/*.ipynb", "**/.ipynb_checkpoints"]
root_doc = "index"
templates_path = ["_templates"]
GENERATED = {"notebook": HERE / "teaching" / "notebook.md", "quickstart": HERE / "quickstart.md"}
BANNER = "<!-- made by docs/conf.py at each build from {}; not tracked, do not edit -->"


def _write_if_changed(path: Path, text: str) -> None:
    # unchanged pages keep their time stamp, so that Sphinx does not read them again
    if not path.exists() or path.read_text() != text:
        path.write_text(text)


def make_pages(app=None, config=None) -> None:
    """Write docs/teaching/notebook.md (the notebook) and docs/quickstart.md (the README)."""
    import jupytext

    nb = jupytext.read(HERE / "teaching" / "walkthrough.py", fmt="py:percent")
    nb.metadata.get("jupytext", {}).pop("formats", None)
    text = jupytext.writes(nb, fmt="md:myst")
    head, sep, body = text.partition("\n---\n")   # after the front matter
    _write_if_changed(GENERATED["notebook"],
                      head + sep + BANNER.format("docs/teaching/walkthrough.py") + "\n\n" + body)
    _write_if_changed(GENERATED["quickstart"], "\n".join([
        BANNER.format("README.md"), "",
        "```{include} ../README.md", ":relative-docs: docs/", ":relative-images:", "```", ""]))


_OUTSIDE_MD = re.compile(r"\]\((\.\./[^)#\s]+\.md)((?:#[^)\s]*)?)\)")


def relink(app, docname, source) -> None:
    """Links that are right on GitHub, made right on the site: the index links the README as
    ../README.md, which is the quick start page here; a link to a Markdown file outside docs/
    (an example's README) is a file to download, not a page of the site."""
    if docname == "index":
        source[0] = source[0].replace("](../README.md)", "](quickstart.md)")
    def download(m):
        target = (HERE / docname).parent / m.group(1)
        inside = target.resolve().is_relative_to(HERE)
        return m.group(0) if inside else f"](path:{m.group(1)}{m.group(2)})"

    source[0] = _OUTSIDE_MD.sub(download, source[0])


def setup(app):
    app.connect("config-inited", make_pages)
    app.connect("source-read", relink)


# The notebook runs at every build with its default parameters (a 10 x 5 lattice, about
# 15 s), in its own folder, and a cell that raises fails the build.
nb_execution_mode = "force"
nb_execution_timeout = 600
nb_execution_raise_on_error = True
nb_execution_show_tb = True
nb_merge_streams = True

myst_enable_extensions = ["dollarmath", "amsmath"]
myst_heading_anchors = 4          # [text](page.md#a-heading) links, as GitHub makes them

# The API reference: numpydoc renders the sections; no type hints in the signatures (the
# docstrings' Parameters give the types, and string annotations would be unresolved xrefs).
autosummary_generate = True
autodoc_typehints = "none"
autodoc_member_order = "bysource"
numpydoc_show_class_members = False
numpydoc_class_members_toctree = False
numpydoc_validation_checks = set()      # validated by tests/unit/test_api.py, not again here

# Every cross-reference must resolve (warnings are errors in CI), but for these: names that the
# docstrings mention and the reference does not document, internal helpers and constants of
# the modules, and a class's fields, which its Parameters section lists. They render as code,
# not as links. A reference that is not listed here and does not resolve fails the build.
nitpicky = True
nitpick_ignore = [
    ("py:class", "shearzone_graph.engines.EngineIdentity"),
    ("py:data", "RULES"),
    ("py:data", "TIERS"),
    ("py:func", "plan_against"),
    ("py:func", "shearzone_graph.state_schema.check_checkpoint"),
    ("py:attr", "name"),
    ("py:attr", "notes"),
    ("py:attr", "requires"),
    ("py:attr", "sites"),
    ("py:attr", "tied_ends"),
    ("py:attr", "weight"),
    ("py:class", "FitQuality"),
    ("py:class", "LocalExecutor"),
    ("py:class", "Scene"),
    ("py:class", "shearzone_graph.executor.LocalExecutor"),
    ("py:class", "shearzone_graph.state.BandState"),
    ("py:data", "DEFAULT_OBSERVE"),
    ("py:data", "MAX_BANDS"),
    ("py:data", "P_REJECT"),
    ("py:data", "SCENE_FIELDS"),
    ("py:data", "SUMMARY_FIELDS"),
    ("py:data", "TIE_CONVENTIONS"),
    ("py:data", "shearzone_graph.options.TIE_CONVENTIONS"),
    ("py:func", "combine_replicas"),
    ("py:func", "combine_rows"),
    ("py:func", "fastest_engine"),
    ("py:func", "fit_profile_blocks"),
    ("py:func", "registered"),
    ("py:func", "run_key"),
    ("py:func", "shearzone_graph.analysis.analyse"),
    ("py:func", "shearzone_graph.executor.unguarded_main_call"),
    ("py:func", "shearzone_graph.persist.json_value"),
    ("py:func", "shearzone_graph.sizing.estimate"),
    ("py:func", "shearzone_graph.stats.error_blocks"),
    ("py:func", "shearzone_graph.step.step"),
    ("py:func", "topology"),
]

html_theme = "pydata_sphinx_theme"
html_title = "shearzone-graph"
html_static_path: list[str] = []
html_theme_options = {
    "navigation_with_keys": False,
    "show_toc_level": 2,
    "secondary_sidebar_items": ["page-toc"],
    "footer_start": ["copyright"],
    "footer_end": [],
}
html_sidebars = {"**": ["sidebar-nav-bs"]}
html_show_sourcelink = False
html_copy_source = False
