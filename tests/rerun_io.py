"""What the rerun tests share: free local ports, and a recording's scalars read back.

A recording is read with ``rerun.chunk.RrdReader``, as a viewer gets it. (A helper module, not a
test: the folder of ``tests/conftest.py`` is on the path, so ``import rerun_io`` finds it.)
"""

from __future__ import annotations

import socket
from collections import defaultdict
from pathlib import Path

import numpy as np
import pyarrow as pa
from rerun.chunk import RrdReader


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


def listening(port: int) -> bool:
    try:
        with socket.create_connection(("127.0.0.1", port), timeout=0.5):
            return True
    except OSError:
        return False


def read_back(path: Path) -> tuple[dict[str, np.ndarray], dict[str, int]]:
    """Each entity's scalars in time order, (rows, series), and its number of temporal chunks."""
    rows: dict[str, list[tuple[np.ndarray, np.ndarray]]] = defaultdict(list)
    for chunk in RrdReader(path).stream().to_chunks():
        rb = chunk.to_record_batch()
        if chunk.is_static or "Scalars:scalars" not in rb.schema.names:
            continue
        t = rb.column("sim_time").cast(pa.int64()).to_numpy()
        values = np.array([v.values.to_numpy() for v in rb.column("Scalars:scalars")])
        rows[chunk.entity_path].append((t, values))
    out = {}
    for entity, parts in rows.items():
        t = np.concatenate([p[0] for p in parts])
        values = np.concatenate([p[1] for p in parts])
        out[entity] = values[np.argsort(t, kind="stable")]
    return out, {entity: len(parts) for entity, parts in rows.items()}


def entities(path: Path) -> set[str]:
    return {c.entity_path for c in RrdReader(path).stream().to_chunks()}
