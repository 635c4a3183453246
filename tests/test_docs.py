"""The guide stays in step with the code: parameter tables, the deviation list, the API index and the links.

The pages' Python examples are run by ``tests/test_readme.py``; the Sphinx
build of the API reference (warnings as errors) runs in ``.ci/run``.
"""

from __future__ import annotations

import ast
import re
from pathlib import Path

import pytest

import cbf_ompl
from cbf_ompl.planning.presets import PAPER_DEVIATIONS

ROOT = Path(__file__).resolve().parents[1]
DOCS = ROOT / "docs"
PAGES = [ROOT / "README.md", *sorted(DOCS.glob("*.md"))]
# [text](target) outside code; images too. Targets with a scheme are external.
_LINK = re.compile(r"!?\[[^\]]*\]\(([^)\s]+)\)")
_FENCE = re.compile(r"^```.*?^```", re.MULTILINE | re.DOTALL)
_CODE = re.compile(r"`[^`\n]*`")


def _table_rows(text: str, header: str) -> list[list[str]]:
    """The cells of the Markdown table whose header row starts with ``header``."""
    lines = text.splitlines()
    start = next(i for i, line in enumerate(lines) if line.startswith(header))
    rows = []
    for line in lines[start + 2 :]:
        if not line.startswith("|"):
            break
        rows.append([c.strip() for c in line.strip().strip("|").split("|")])
    return rows


def test_planner_parameter_table_has_every_parameter_and_its_default() -> None:
    rows = _table_rows((DOCS / "planners.md").read_text(encoding="utf-8"), "| parameter | default |")
    documented: dict[str, str] = {}
    for name_cell, default_cell, *_ in rows:
        names = re.findall(r"`(\w+)`", name_cell)
        defaults = [d.strip().strip("`") for d in default_cell.split(",")]
        assert len(names) == len(defaults), f"row {name_cell!r}: {len(names)} names, {len(defaults)} defaults"
        documented.update(zip(names, defaults))
    params = cbf_ompl.CBFRRTstar.PARAMS
    assert set(documented) == set(params), (
        f"docs/planners.md lacks {sorted(set(params) - set(documented))}, "
        f"names unknown {sorted(set(documented) - set(params))}"
    )
    for name, spec in params.items():
        shown = documented[name]
        if isinstance(spec.default, str):
            assert shown == f'"{spec.default}"', (name, shown, spec.default)
        elif isinstance(spec.default, bool):
            assert shown == str(spec.default), (name, shown, spec.default)
        else:
            assert float(shown.replace(",", "")) == float(spec.default), (name, shown, spec.default)


def test_paper_page_names_every_deviation() -> None:
    text = (DOCS / "paper.md").read_text(encoding="utf-8")
    table = text[text.index("| parameter | paper | default |") :].split("\n\n")[0]
    missing = [d.parameter for d in PAPER_DEVIATIONS if f"`{d.parameter}`" not in table]
    assert missing == [], f"docs/paper.md's deviation table lacks {missing}"


def test_api_reference_lists_the_public_api() -> None:
    text = (DOCS / "api" / "reference.rst").read_text(encoding="utf-8")
    section = text[: text.index("Modules\n-------")]
    listed = re.findall(r"^   ~?(cbf_ompl\.[\w.]+)$", section, re.MULTILINE)
    expected = []
    for name in cbf_ompl.__all__:
        if name == "__version__":
            continue
        obj = getattr(cbf_ompl, name)
        expected.append(f"{obj.__module__}.{obj.__qualname__}")
    assert sorted(listed) == sorted(expected)


def test_api_reference_covers_every_subpackage() -> None:
    text = (DOCS / "api" / "reference.rst").read_text(encoding="utf-8")
    modules = set(re.findall(r"^   (cbf_ompl\.\w+)$", text[text.index("Modules\n-------") :], re.MULTILINE))
    packages = {f"cbf_ompl.{p.parent.name}" for p in (ROOT / "cbf_ompl").glob("*/__init__.py")}
    assert packages <= modules, f"not in the API reference: {sorted(packages - modules)}"
    assert "cbf_ompl.exceptions" in modules


def _links(page: Path) -> list[str]:
    text = _CODE.sub("", _FENCE.sub("", page.read_text(encoding="utf-8")))
    return [t for t in _LINK.findall(text) if not re.match(r"[a-z]+:", t)]


@pytest.mark.parametrize("page", PAGES, ids=[p.name for p in PAGES])
def test_relative_links_resolve(page: Path) -> None:
    """Every relative link and image of the README and the guide names an existing file (and heading)."""
    broken = []
    for target in _links(page):
        path, _, anchor = target.partition("#")
        file = (page.parent / path).resolve() if path else page
        if not file.exists():
            broken.append(target)
            continue
        if anchor and file.suffix == ".md":
            slugs = {_slug(h) for h in re.findall(r"^#{1,6} (.+)$", _FENCE.sub("", file.read_text(encoding="utf-8")), re.MULTILINE)}
            if anchor not in slugs:
                broken.append(target)
    assert broken == [], f"{page.relative_to(ROOT)}: broken links {broken}"


def _slug(heading: str) -> str:
    """GitHub's (and myst's) anchor of a heading: lower case, punctuation dropped, spaces to hyphens."""
    s = heading.strip().lower().replace("`", "")
    s = re.sub(r"[^\w\- ]", "", s)
    return s.replace(" ", "-")


def test_every_test_the_guide_names_exists() -> None:
    for page in DOCS.glob("*.md"):
        text = page.read_text(encoding="utf-8")
        for path, name in re.findall(r"(tests/\w+\.py)::(\w+)", text):
            source = (ROOT / path).read_text(encoding="utf-8")
            assert re.search(rf"def {name}\b", source), f"{page.name} names {path}::{name}, which does not exist"
