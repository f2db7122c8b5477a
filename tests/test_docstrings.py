"""Module docstrings say in a few lines what the module owns; the docs pages they name exist.

Derivations live in ``docs/`` (STYLE.md, convention 14): a module docstring past
``MAX_LINES`` lines is a derivation that belongs on a page, and a docstring that sends the
reader to ``docs/PAGE.md`` ("Heading") must name a page and a heading that are there.
"""

from __future__ import annotations

import ast
import re
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
MODULES = sorted((ROOT / "twolink_mj").rglob("*.py"))
MAX_LINES = 15  # the docstring's lines, its quotes included
LINK = re.compile(r"``docs/([\w-]+\.md)``(?:\s+\(\"([^\"]+)\"\))?")


def _docstring(path: Path) -> ast.Expr | None:
    tree = ast.parse(path.read_text())
    first = tree.body[0] if tree.body else None
    if isinstance(first, ast.Expr) and isinstance(first.value, ast.Constant):
        return first
    return None


def _name(path: Path) -> str:
    return str(path.relative_to(ROOT))


@pytest.mark.parametrize("path", MODULES, ids=_name)
def test_a_module_docstring_is_a_short_summary(path):
    node = _docstring(path)
    assert node is not None, f"{_name(path)} has no module docstring"
    assert node.end_lineno is not None
    lines = node.end_lineno - node.lineno + 1
    assert lines <= MAX_LINES, f"{_name(path)}: {lines} lines; move the derivation to docs/"


def _headings(page: Path) -> set[str]:
    return {line.lstrip("#").strip() for line in page.read_text().splitlines() if line[:1] == "#"}


def test_every_docs_page_a_docstring_names_exists_with_its_heading():
    named = 0
    for path in MODULES:
        node = _docstring(path)
        text = "" if node is None else " ".join(str(ast.literal_eval(node.value)).split())
        for page, heading in LINK.findall(text):
            named += 1
            target = ROOT / "docs" / page
            assert target.is_file(), f"{_name(path)} names docs/{page}, which is not there"
            if heading:
                assert heading in _headings(target), f"{_name(path)}: no {heading!r} in {page}"
    assert named >= 20  # the docstrings that moved their derivations name their pages


def test_a_long_docstring_and_a_missing_heading_fail(tmp_path):
    long = tmp_path / "long.py"
    long.write_text('"""Summary.\n' + "a line of derivation\n" * MAX_LINES + '"""\n')
    node = _docstring(long)
    assert node is not None and node.end_lineno is not None
    assert node.end_lineno - node.lineno + 1 > MAX_LINES
    page = ROOT / "docs" / "simulation.md"
    assert "The closed loop" in _headings(page) and "No such heading" not in _headings(page)
