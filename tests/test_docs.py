"""The figures the docs quote are what the documented commands print.

Two forms. A fenced block in README.md or ``docs/*.md`` whose info string carries ``doctest``
(```` ```bash doctest ```` or ```` ```python doctest ````) is run, and the ```` ```text output ````
block right after it is what it must print. Each line of that block must appear in the output,
in order: the words as written, ``...`` for anything (a time, a path), and every number equal
to the printed one within the block's tolerance, ``rel=`` and ``abs=`` on its info string
(```` ```text output rel=1e-3 abs=1e-6 ````; exact when neither is given). A bash block runs in a
fresh folder where ``examples/``, ``models/`` and ``docs/`` of the tree are linked and the
venv's ``twolink`` and ``python`` come first on the PATH. ``test_an_edited_figure_fails``
shows that a documented number off by more than its tolerance fails.

The other form holds prose or a table that a command writes (Table I, the errata): the
markdown between ``<!-- doctest abs=0.005: COMMAND -->`` and ``<!-- /doctest -->`` is what
``COMMAND`` (bash, as above) must print, line by line as above.
"""

from __future__ import annotations

import dataclasses
import math
import os
import re
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
PAGES = [ROOT / "README.md", *sorted((ROOT / "docs").glob("*.md"))]
FENCE = re.compile(r"^```(\S*)(.*)$")
NUMBER = r"[-+]?(?:\d+\.?\d*|\.\d+)(?:[eE][-+]?\d+)?"
TOKEN = re.compile(rf"(\.\.\.)|({NUMBER})|([^\s\d.+-]+|\S)")
LINKED = ("examples", "models", "docs")
REGION = re.compile(r"^<!-- doctest((?: \w+=\S+)*): (.*) -->$")
REGION_END = "<!-- /doctest -->"


@dataclasses.dataclass(frozen=True)
class DocExample:
    """A documented command, what it must print and the tolerance of its numbers."""

    page: Path
    line: int
    language: str
    code: str
    expected: str
    rel: float
    abs: float

    @property
    def name(self) -> str:
        return f"{self.page.relative_to(ROOT)}:{self.line}"


def _blocks(page: Path) -> list[tuple[int, str, str, str]]:
    """(line, language, info, body) of every fenced block of ``page``."""
    blocks, lines, i = [], page.read_text().splitlines(), 0
    while i < len(lines):
        m = FENCE.match(lines[i])
        if not m or not m[1]:
            i += 1
            continue
        start, body = i + 1, []
        i += 1
        while i < len(lines) and lines[i].rstrip() != "```":
            body.append(lines[i])
            i += 1
        blocks.append((start, m[1], m[2], "\n".join(body)))
        i += 1
    return blocks


def _tolerance(info: str, key: str) -> float:
    m = re.search(rf"\b{key}=({NUMBER})", info)
    return float(m[1]) if m else 0.0


def examples() -> list[DocExample]:
    """Every ``doctest`` block of the docs, with the output block that follows it."""
    found = []
    for page in PAGES:
        blocks = _blocks(page)
        for k, (line, language, info, code) in enumerate(blocks):
            if "doctest" not in info.split():
                continue
            nxt = blocks[k + 1] if k + 1 < len(blocks) else None
            if nxt is None or nxt[1] != "text" or "output" not in nxt[2].split():
                raise AssertionError(
                    f"{page.name}:{line}: a doctest block needs a text output block"
                )
            rel, abs_ = _tolerance(nxt[2], "rel"), _tolerance(nxt[2], "abs")
            found.append(DocExample(page, line, language, code, nxt[3], rel, abs_))
        lines = page.read_text().splitlines()
        for i, text in enumerate(lines):
            m = REGION.match(text)
            if not m:
                continue
            end = lines.index(REGION_END, i)
            body = "\n".join(lines[i + 1 : end])
            rel, abs_ = _tolerance(m[1], "rel"), _tolerance(m[1], "abs")
            found.append(DocExample(page, i + 1, "bash", m[2], body, rel, abs_))
    return found


def _tokens(line: str) -> list[tuple[str, str]]:
    out = []
    for m in TOKEN.finditer(line):
        kind = "any" if m[1] else "number" if m[2] else "word"
        out.append((kind, m[0]))
    return out


def _line_matches(expected: str, actual: str, rel: float, abs_: float) -> bool:
    """Whether ``actual`` holds ``expected``'s words in order and its numbers within tolerance."""
    pattern, numbers = [], []
    for kind, text in _tokens(expected):
        if kind == "any":
            pattern.append(r".*?")
        elif kind == "number":
            pattern.append(rf"({NUMBER})")
            numbers.append(float(text))
        else:
            pattern.append(re.escape(text))
    m = re.search(r"\s*".join(pattern), actual)
    if m is None:
        return False
    return all(
        math.isclose(float(got), want, rel_tol=rel, abs_tol=abs_)
        for got, want in zip(m.groups(), numbers, strict=True)
    )


def mismatches(expected: str, output: str, rel: float, abs_: float) -> list[str]:
    """The expected lines that the output does not hold (in order), within the tolerance."""
    lines = output.splitlines()
    missing, at = [], 0
    # A heading's level is the page's, not the output's: "### Ours" matches "## Ours".
    for want in (ln.lstrip("#").strip() for ln in expected.splitlines() if ln.strip()):
        for j in range(at, len(lines)):
            if _line_matches(want, lines[j], rel, abs_):
                at = j + 1
                break
        else:
            missing.append(want)
    return missing


def run_example(example: DocExample, folder: Path) -> str:
    """Run the block in ``folder``; its stdout and stderr together."""
    for name in LINKED:
        (folder / name).symlink_to(ROOT / name)
    env = dict(os.environ, RERUN_ANALYTICS="0", MPLBACKEND="Agg")
    env["PATH"] = f"{Path(sys.executable).parent}{os.pathsep}{env.get('PATH', '')}"
    if example.language == "python":
        cmd = [sys.executable, "-c", example.code]
    else:
        cmd = ["bash", "-euo", "pipefail", "-c", example.code]
    proc = subprocess.run(cmd, cwd=folder, env=env, capture_output=True, text=True, timeout=300)
    output = proc.stdout + proc.stderr
    assert proc.returncode == 0, f"{example.name} exited {proc.returncode}:\n{output}"
    return output


EXAMPLES = examples()
_PRINTED: dict[tuple[str, str], str] = {}  # one run of a command that several places quote


def _by_command(examples: list[DocExample]) -> list:
    """The examples as parameters, those of one command in one xdist group (named by the
    first), so that the command runs once while the others spread over the workers."""
    first: dict[tuple[str, str], str] = {}
    return [
        pytest.param(
            e,
            id=e.name,
            marks=pytest.mark.xdist_group(
                f"tests/test_docs.py:{first.setdefault((e.language, e.code), e.name)}"
            ),
        )
        for e in examples
    ]


@pytest.mark.parametrize("example", _by_command(EXAMPLES))
def test_the_documented_figures_are_what_the_commands_print(example, tmp_path):
    """Each block runs as a reader runs it, in a fresh process (a bash block's commands each
    in their own): the slow ones are the docs' own runs (reproduce-paper, two 60 s friction
    runs, the delay limits' root search), each run once for every place that quotes it."""
    key = (example.language, example.code)
    if key not in _PRINTED:
        _PRINTED[key] = run_example(example, tmp_path)
    output = _PRINTED[key]
    missing = mismatches(example.expected, output, example.rel, example.abs)
    within = f"rel={example.rel}, abs={example.abs}"
    assert missing == [], f"{example.name}: not printed ({within}):\n" + "\n".join(missing)


def test_the_docs_have_figures_under_test():
    assert len(EXAMPLES) >= 3
    assert {e.page.name for e in EXAMPLES} >= {"README.md"}


def test_an_edited_figure_fails():
    expected = "joint 1: final error [rad] = 0.153218 (rel 1e-3)\nbeside ... done in 1.5 s"
    printed = "joint 1: final error [rad] = 0.153301 (rel 1e-3)\nbeside the run, done in 1.5 s"
    assert mismatches(expected, printed, rel=1e-3, abs_=0.0) == []
    # Off by more than the tolerance, in a number or a word: not printed.
    assert mismatches(expected.replace("0.153218", "0.1535"), printed, 1e-3, 0.0) == [
        "joint 1: final error [rad] = 0.1535 (rel 1e-3)"
    ]
    assert mismatches(expected.replace("joint 1", "joint 2"), printed, 1e-3, 0.0) != []
    # Lines must come in order.
    swapped = "\n".join(reversed(expected.splitlines()))
    assert mismatches(swapped, printed, 1e-3, 0.0) != []
    # And every documented block: a number moved by ten times its tolerance fails it.
    for example in EXAMPLES:
        numbers = [m for m in re.finditer(NUMBER, example.expected)]
        if not numbers:
            continue
        m = numbers[0]
        value = float(m[0])
        moved = value + 10 * max(example.abs, example.rel * abs(value), 1e-12) + 1e-9
        edited = example.expected[: m.start()] + repr(moved) + example.expected[m.end() :]
        assert mismatches(edited, example.expected, example.rel, example.abs) != [], example.name
