"""A sweep's folder: its plan, one part file per finished task, and the final results.

``sweep.json`` holds the plan (every option that decides the results); ``parts/task-NNNNN.parquet``
holds the rows of one finished task, each written atomically; ``results.parquet`` is the parts
in task order, sorted by (controller, limit, sample). Running the same sweep into a folder that
holds its plan skips the finished tasks (resume); a folder holding another sweep's plan is
refused, and nothing in it is touched.
"""

from __future__ import annotations

import json
import re
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import pyarrow as pa
import pyarrow.parquet as pq

from twolink_mj.errors import ConfigError
from twolink_mj.runs.folder import SWEEP_PLAN
from twolink_mj.runs.staging import atomic_write

PLAN = SWEEP_PLAN
PARTS = "parts"
RESULTS = "results.parquet"
_PART = re.compile(r"^task-(\d{5,})\.parquet$")


def part_path(out: Path, index: int) -> Path:
    """Where task ``index``'s rows go."""
    return out / PARTS / f"task-{index:05d}.parquet"


def check_plan(out: Path, plan: Mapping[str, Any]) -> bool:
    """Write the plan into a new folder, or check it against the one there.

    Returns:
        True if the folder already held this plan (a resume).

    Raises:
        ConfigError: the folder holds another sweep's plan, or an unreadable one.
    """
    path = out / PLAN
    text = json.dumps(plan, indent=1, sort_keys=True) + "\n"
    if path.exists():
        try:
            old = json.loads(path.read_text())
        except (OSError, ValueError) as exc:
            raise ConfigError(
                f"{str(path)!r} is unreadable ({exc}); choose another out", param="out"
            ) from None
        new = json.loads(text)
        if old != new:
            changed = sorted(k for k in set(old) | set(new) if old.get(k) != new.get(k))
            raise ConfigError(
                f"{str(out)!r} holds another sweep (its {', '.join(changed)} differ); run the "
                "same command to resume it, or choose another out",
                param="out",
            )
        return True
    atomic_write(path, lambda tmp: _write_text(tmp, text))
    return False


def _write_text(path: Path, text: str) -> None:
    path.write_text(text)


def done_tasks(out: Path) -> set[int]:
    """The indices of the tasks whose part is on disk (a part is only there once complete)."""
    folder = out / PARTS
    if not folder.is_dir():
        return set()
    found = set()
    for p in folder.iterdir():
        m = _PART.match(p.name)
        if m:
            found.add(int(m.group(1)))
    return found


def write_part(out: Path, index: int, rows: Sequence[Mapping[str, Any]]) -> Path:
    """Task ``index``'s rows, atomically (a crash leaves no half part)."""
    (out / PARTS).mkdir(parents=True, exist_ok=True)
    table = pa.Table.from_pylist([dict(r) for r in rows])
    return atomic_write(part_path(out, index), lambda tmp: pq.write_table(table, tmp))


def read_parts(out: Path, indices: Sequence[int]) -> pa.Table:
    """The parts of ``indices`` as one table, in that order (types unified)."""
    tables = [pq.read_table(part_path(out, i)) for i in indices]
    if not tables:
        return pa.table({})
    return pa.concat_tables(tables, promote_options="permissive")


def write_results(out: Path, table: pa.Table) -> Path:
    """``results.parquet``, atomically."""
    return atomic_write(out / RESULTS, lambda tmp: pq.write_table(table, tmp))
