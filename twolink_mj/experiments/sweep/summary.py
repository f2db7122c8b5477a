"""``summary.md`` of a sweep: success rate, metric percentiles and worst samples.

Per controller and torque limit.
A run *succeeds* when it completed and both joints settled (entered the band and stayed in it
to the end). Percentiles are over the runs that did not diverge; "worst" ranks diverged runs
first, then the largest total IAE.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import Any

import numpy as np
import pyarrow as pa

# (column, label, unit) of the summary's percentile table.
SUMMARY_METRICS = (
    ("max_offset", "max |offset|", "rad"),
    ("iae", "IAE, both joints", "rad s"),
    ("settling_time_1", "settling, joint 1", "s"),
    ("settling_time_2", "settling, joint 2", "s"),
    ("peak_tau", "peak |τ|", "N m"),
    ("time_at_limit_1", "at limit, joint 1", "s"),
    ("time_at_limit_2", "at limit, joint 2", "s"),
)
PERCENTILES = (5, 50, 95)


def groups(table: pa.Table) -> list[tuple[str, str, list[dict[str, Any]]]]:
    """(controller, limit, rows) in the table's order."""
    out: dict[tuple[str, str], list[dict[str, Any]]] = {}
    for row in table.to_pylist():
        out.setdefault((row["controller"], row["limit"]), []).append(row)
    return [(c, lim, rows) for (c, lim), rows in out.items()]


def badness(row: dict[str, Any]) -> tuple[int, float]:
    """Sort key, worst first when sorted descending: diverged or failed, then total IAE."""
    iae = row.get("iae")
    value = -math.inf if iae is None or not math.isfinite(iae) else float(iae)
    return (1 if row["status"] != "complete" else 0, value)


def worst(rows: Sequence[dict[str, Any]], k: int) -> list[dict[str, Any]]:
    """The k worst rows of one group."""
    return sorted(rows, key=badness, reverse=True)[:k]


def _fmt(x: Any) -> str:
    if x is None:
        return "–"
    if isinstance(x, bool):
        return "yes" if x else "no"
    if isinstance(x, float):
        return "–" if not math.isfinite(x) else f"{x:.4g}"
    return str(x)


def summary_markdown(
    table: pa.Table, keys: Sequence[str], *, title: str, worst_k: int = 3, notes: str = ""
) -> str:
    """The whole ``summary.md``."""
    lines = [f"# {title}", ""]
    if notes:
        lines += [notes, ""]
    lines += [
        "| controller | τmax [N m] | runs | success | diverged | errors |",
        "| --- | ---: | ---: | ---: | ---: | ---: |",
    ]
    grouped = groups(table)
    for ctrl, lim, rows in grouped:
        n = len(rows)
        ok = sum(1 for r in rows if r["settled"])
        div = sum(1 for r in rows if r["status"] == "diverged")
        err = sum(1 for r in rows if r["status"] == "error")
        lines.append(f"| {ctrl} | {lim} | {n} | {100 * ok / n:.1f} % | {div} | {err} |")
    lines += [
        "",
        "A run succeeds when it completes and both joints settle in the band to the end.",
        "",
    ]
    for ctrl, lim, rows in grouped:
        lines += [f"## {ctrl}, τmax = {lim} N m", ""]
        head = " | ".join(f"p{p}" for p in PERCENTILES)
        lines += [f"| metric | {head} |", "| --- |" + " ---: |" * len(PERCENTILES)]
        alive = [r for r in rows if r["status"] == "complete"]
        for col, label, unit in SUMMARY_METRICS:
            vals = np.array([r[col] for r in alive if r.get(col) is not None], dtype=float)
            vals = vals[np.isfinite(vals)]
            cells = (
                [f"{np.percentile(vals, p):.4g}" for p in PERCENTILES]
                if vals.size
                else ["–"] * len(PERCENTILES)
            )
            unsettled = ""
            if col.startswith("settling_time"):
                missing = len(alive) - vals.size
                unsettled = f" ({missing} not settled)" if missing else ""
            lines.append(f"| {label} [{unit}]{unsettled} | " + " | ".join(cells) + " |")
        lines += ["", f"Worst {min(worst_k, len(rows))}:", ""]
        cols = ["sample", *keys, "status", "max_offset", "iae", "peak_tau"]
        lines += ["| " + " | ".join(cols) + " |", "|" + " --- |" * len(cols)]
        for r in worst(rows, worst_k):
            lines.append("| " + " | ".join(_fmt(r.get(c)) for c in cols) + " |")
        lines.append("")
    return "\n".join(lines)
