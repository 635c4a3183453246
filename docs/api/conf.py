"""Sphinx configuration of the cbf-ompl guide and API reference.

Build (warnings are errors, as in CI)::

    pip install -e '.[docs]'
    sphinx-build -W --keep-going -b html docs/api /tmp/apidocs

The API pages are generated from the numpy-style docstrings by autodoc and
autosummary (into ``docs/api/generated/``, not kept in git) and read by
numpydoc; the Markdown guide pages of ``docs/`` are included through
myst-parser (``docs/api/guide/``).
"""

from __future__ import annotations

import os
import shutil
import types
from pathlib import Path

import cbf_ompl

HERE = Path(__file__).resolve().parent
REPO = HERE.parents[1]



def _stub_text(page: Path, stub: Path) -> str:
    """The MyST include of ``page`` from ``stub``; a page without a ``#`` title is an orphan."""
    text = page.read_text(encoding="utf-8")
    front = "" if text.lstrip().startswith("# ") else "---\norphan: true\n---\n"
    return f"{front}```{{include}} {os.path.relpath(page, stub.parent)}\n:relative-images:\n```\n"


def _write_page_stubs() -> None:
    """Mirror the repository's Markdown pages into the source tree as MyST includes.

    ``README.md``, ``DEVELOPERS.md`` and every ``docs/**/*.md`` (not
    ``docs/api/``) get a stub at the same relative path under ``docs/api/``,
    so the pages' relative links (``scenes.md``, ``../DEVELOPERS.md``,
    ``paper/claims.md``) resolve in Sphinx as they do on GitHub, and a page
    added to ``docs/`` is in the site without editing this file. The stubs
    are generated (``.gitignore``\\ d): the pages stay the one source.
    """
    mirror = HERE / "docs"
    if mirror.exists():
        shutil.rmtree(mirror)  # no stub outlives its page
    pages = [REPO / "README.md", REPO / "DEVELOPERS.md"]
    pages += [p for p in sorted((REPO / "docs").rglob("*.md")) if HERE not in p.parents]
    for page in pages:
        stub = HERE / page.relative_to(REPO)
        stub.parent.mkdir(parents=True, exist_ok=True)
        stub.write_text(_stub_text(page, stub), encoding="utf-8")


_write_page_stubs()


def _skip_type_aliases(app, what, name, obj, skip, options):  # noqa: ANN001, ANN201
    """Leave module-level type aliases (``Edge = tuple[...]``) out of the member lists.

    autodoc takes a ``types.GenericAlias`` for a class and fails on its
    signature; the aliases are documented where the functions that use them are.
    """
    if isinstance(obj, types.GenericAlias):
        return True
    return None


def setup(app):  # noqa: ANN001, ANN201
    app.connect("autodoc-skip-member", _skip_type_aliases)

project = "cbf-ompl"
author = "cbf-ompl developers"
copyright = "2026, cbf-ompl developers"
release = cbf_ompl.__version__
version = release

extensions = [
    "sphinx.ext.autodoc",
    "sphinx.ext.autosummary",
    "sphinx.ext.mathjax",
    "numpydoc",
    "myst_parser",
]

source_suffix = {".rst": "restructuredtext", ".md": "markdown"}
exclude_patterns = ["_build"]
root_doc = "index"

# autodoc / autosummary: one page per public module, members in source order.
autosummary_generate = True
autosummary_imported_members = False
autodoc_default_options = {
    "members": True,
    "member-order": "bysource",
    "show-inheritance": True,
}
autodoc_typehints = "none"  # numpydoc shows the documented types; signatures keep their annotations out
autodoc_class_signature = "separated"
autodoc_preserve_defaults = True

# numpydoc: autosummary already lists members; numpydoc's own member tables
# would list them a second time (and warn on every undocumented attribute).
numpydoc_show_class_members = False
numpydoc_class_members_toctree = False
numpydoc_xref_param_type = False

# myst: the guide pages link to each other as files (``scenes.md``) and to
# repository files outside the guide (``../DEVELOPERS.md``, ``../tests/...``).
myst_heading_anchors = 3
myst_enable_extensions = ["colon_fence"]

html_theme = "alabaster"
html_title = f"cbf-ompl {release}"
html_static_path: list[str] = []
