"""A run streamed chunk by chunk holds what its written recording holds.

The stream is read back with ``rerun.chunk.RrdReader``, as a viewer would get it.
"""

from __future__ import annotations

from collections import defaultdict
from pathlib import Path

import numpy as np
import pyarrow as pa
import rerun as rr
from rerun.chunk import RrdReader

from twolink_mj.runs.config import RunConfig, result_of
from twolink_mj.sim.trajectory import Trajectory
from twolink_mj.viz.live import LiveRecording
from twolink_mj.viz.recording import RunContent, new_stream, write_recording


def read_back(path: Path) -> tuple[dict[str, np.ndarray], dict[str, int], set[str]]:
    """Each entity's scalars in time order, its number of temporal chunks, and every entity."""
    rows: dict[str, list[tuple[np.ndarray, np.ndarray]]] = defaultdict(list)
    seen = set()
    for chunk in RrdReader(path).stream().to_chunks():
        seen.add(chunk.entity_path)
        rb = chunk.to_record_batch()
        if chunk.is_static or "Scalars:scalars" not in rb.schema.names:
            continue
        t = rb.column("sim_time").cast(pa.int64()).to_numpy()
        values = np.array([v.values.to_numpy() for v in rb.column("Scalars:scalars")])
        rows[chunk.entity_path].append((t, values))
    out = {}
    for entity, parts in rows.items():
        t = np.concatenate([p[0] for p in parts])
        out[entity] = np.concatenate([p[1] for p in parts])[np.argsort(t, kind="stable")]
    return out, {entity: len(parts) for entity, parts in rows.items()}, seen


def test_the_chunks_of_a_live_run_add_up_to_its_written_recording(tmp_path):
    config = RunConfig(duration=1.0)
    model = config.load()
    parts: list[Trajectory] = []
    result = result_of(config, model, config.simulate(model, chunk=parts.append))
    content = RunContent.of(
        result.trajectory, model=model, metrics=result.metrics, ideal=result.q_linear
    )
    written = write_recording(
        tmp_path / "run.rrd", result.trajectory, model=model, metrics=result.metrics,
        ideal=result.q_linear,
    )  # fmt: skip

    rec = new_stream()
    stream = rr.binary_stream(rec)
    live = LiveRecording(rec, content.scene, ideal=result.q_linear)
    for part in parts:
        live.send(part)
    live.finish(content)
    streamed = tmp_path / "live.rrd"
    streamed.write_bytes(stream.read(flush=True) or b"")
    live.close()

    values, n_chunks, seen = read_back(streamed)
    expected, _, expected_seen = read_back(written)
    assert len(parts) == 5  # four chunks of 0.25 s and the last row
    assert seen == expected_seen and values.keys() == expected.keys() >= {"/plots/torque"}
    for entity, rows in expected.items():
        assert rows.shape[0] == result.trajectory.n, entity
        np.testing.assert_array_equal(values[entity], rows, err_msg=entity)
        assert n_chunks[entity] == len(parts), entity
