"""Layers import only downward, the studies stand apart, and no import goes in a circle.

plant -> control -> sim -> runs -> viz -> experiments -> cli, with ``validate`` and ``errors``
at the bottom; compare, paper and sweep import the catalogue and never each other. The checks
are import-linter's own (pyproject.toml); these tests also prove the contracts can fail. The
cycle check reads every import statement (function-level ones too) through grimp, the graph
import-linter builds on.
"""

from __future__ import annotations

import ast
import copy
import re
import shutil
import subprocess
import sys
import textwrap
from pathlib import Path

import grimp
import pytest

ROOT = Path(__file__).resolve().parents[1]


def _lint(cwd: Path, env: dict[str, str] | None = None) -> subprocess.CompletedProcess[str]:
    exe = Path(sys.executable).with_name("lint-imports")
    return subprocess.run(
        [str(exe)], cwd=cwd, capture_output=True, text=True, timeout=120, check=False, env=env
    )


def test_every_layer_imports_only_downward():
    result = _lint(ROOT)
    assert result.returncode == 0, result.stdout + result.stderr
    assert "2 kept, 0 broken" in result.stdout


def test_an_upward_import_breaks_the_contract(tmp_path):
    copy = tmp_path / "repo"
    shutil.copytree(ROOT / "twolink_mj", copy / "twolink_mj")
    shutil.copy(ROOT / "pyproject.toml", copy / "pyproject.toml")
    dynamics = copy / "twolink_mj" / "plant" / "dynamics.py"
    dynamics.write_text(dynamics.read_text() + "\nfrom twolink_mj.sim import metrics  # noqa\n")
    result = _lint(copy, env={"PYTHONPATH": str(copy), "PATH": "/usr/bin:/bin"})
    assert result.returncode != 0
    assert "twolink_mj.plant.dynamics -> twolink_mj.sim.metrics" in result.stdout


def _copy(tmp_path: Path) -> Path:
    copy = tmp_path / "repo"
    shutil.copytree(ROOT / "twolink_mj", copy / "twolink_mj")
    shutil.copy(ROOT / "pyproject.toml", copy / "pyproject.toml")
    return copy


def test_one_study_importing_another_breaks_the_independence_contract(tmp_path):
    copy = _copy(tmp_path)
    task = copy / "twolink_mj" / "experiments" / "sweep" / "task.py"
    task.write_text(
        task.read_text() + "\nfrom twolink_mj.experiments.compare import runner  # noqa\n"
    )
    result = _lint(copy, env={"PYTHONPATH": str(copy), "PATH": "/usr/bin:/bin"})
    assert result.returncode != 0
    assert "studies are independent BROKEN" in result.stdout


def import_cycles(package: str) -> list[list[str]]:
    """The strongly connected sets of more than one module in the package's import graph."""
    graph = grimp.build_graph(package, cache_dir=None)
    edges = {m: sorted(graph.find_modules_directly_imported_by(m)) for m in graph.modules}
    index: dict[str, int] = {}
    low: dict[str, int] = {}
    stack: list[str] = []
    on_stack: set[str] = set()
    cycles: list[list[str]] = []

    def visit(v: str) -> None:  # Tarjan's algorithm
        index[v] = low[v] = len(index)
        stack.append(v)
        on_stack.add(v)
        for w in edges[v]:
            if w not in index:
                visit(w)
                low[v] = min(low[v], low[w])
            elif w in on_stack:
                low[v] = min(low[v], index[w])
        if low[v] == index[v]:
            group = []
            while True:
                w = stack.pop()
                on_stack.discard(w)
                group.append(w)
                if w == v:
                    break
            if len(group) > 1:
                cycles.append(sorted(group))

    for module in sorted(edges):
        if module not in index:
            visit(module)
    return cycles


def test_no_module_of_the_package_imports_itself_in_a_circle():
    assert import_cycles("twolink_mj") == []


def test_a_lazy_import_in_a_circle_is_a_cycle(tmp_path, monkeypatch):
    copy = _copy(tmp_path)
    batched = copy / "twolink_mj" / "experiments" / "sweep" / "batched.py"
    batched.write_text(
        batched.read_text()
        + "\n\ndef _late():\n    from twolink_mj.experiments.sweep import task\n"
    )
    monkeypatch.syspath_prepend(str(copy))
    for name in [m for m in sys.modules if m == "twolink_mj" or m.startswith("twolink_mj.")]:
        monkeypatch.delitem(sys.modules, name)
    cycles = import_cycles("twolink_mj")
    assert ["twolink_mj.experiments.sweep.batched", "twolink_mj.experiments.sweep.task"] in cycles


# -- no twins: one function serves where two places share logic ------------------------------------

# The pairs that once held the same logic twice: forward kinematics (and its trailing-axis split),
# and the set-point and tracking gain designs.
TWIN_PAIRS = [
    ("plant/dynamics.py", "plant/kinematics.py"),
    ("control/baselines.py", "control/tracking.py"),
]
RUN = 3  # consecutive statements


def _runs(source: str) -> dict[str, str]:
    """Every run of RUN consecutive statements of every block, constants blanked -> a name."""
    tree = ast.parse(source)

    class Blank(ast.NodeTransformer):
        def visit_Constant(self, node: ast.Constant) -> ast.AST:
            return ast.copy_location(ast.Constant(value="?"), node)

    found: dict[str, str] = {}
    for node in ast.walk(tree):
        for field in ("body", "orelse", "finalbody"):
            block = getattr(node, field, None)
            if not isinstance(block, list) or not block or not isinstance(block[0], ast.stmt):
                continue
            if isinstance(node, ast.Module):
                continue  # imports and constants, not logic
            stmts = [
                s
                for s in block
                if not (isinstance(s, ast.Expr) and isinstance(s.value, ast.Constant))
            ]
            for i in range(len(stmts) - RUN + 1):
                key = "\n".join(
                    ast.dump(Blank().visit(copy.deepcopy(s))) for s in stmts[i : i + RUN]
                )
                found.setdefault(key, f"line {stmts[i].lineno}")
    return found


def shared_runs(a: str, b: str) -> list[tuple[str, str]]:
    """(where in a, where in b) of each run of statements that both sources hold."""
    ra, rb = _runs(a), _runs(b)
    return [(ra[k], rb[k]) for k in ra.keys() & rb.keys()]


@pytest.mark.parametrize(("first", "second"), TWIN_PAIRS)
def test_no_pair_of_twins_is_left(first, second):
    a, b = ((ROOT / "twolink_mj" / f).read_text() for f in (first, second))
    assert shared_runs(a, b) == [], (first, second)


def test_a_twin_pasted_back_is_found():
    kinematics = (ROOT / "twolink_mj" / "plant" / "kinematics.py").read_text()
    dynamics = (ROOT / "twolink_mj" / "plant" / "dynamics.py").read_text()
    # The trailing-axis split that dynamics.py held before, its message reworded.
    twin = textwrap.dedent(
        """
        def _split(x):
            a = np.asarray(x, dtype=float)
            if a.shape[-1:] != (2,):
                raise ConfigError(f"expected a trailing axis of 2 joints; got shape {a.shape}")
            return a[..., 0], a[..., 1]
        """
    )
    assert shared_runs(dynamics + twin, kinematics) != []


def test_one_module_writes_the_forward_kinematics():
    # The elbow's x = l1 sin θ1 (eq. 1), as numpy code: dynamics.py wrote it too before.
    elbow_x = re.compile(r"\bl1\s*\*\s*np\.sin\(\s*q1\s*\)")
    writers = sorted(
        str(path.relative_to(ROOT))
        for path in (ROOT / "twolink_mj").rglob("*.py")
        if elbow_x.search(path.read_text())
    )
    assert writers == ["twolink_mj/plant/kinematics.py"]
