"""A run streamed chunk by chunk holds what its written recording holds.

The stream is read back with ``rerun.chunk.RrdReader``, as a viewer would get it.
"""

from __future__ import annotations

import numpy as np
import rerun as rr
from rerun_io import entities, read_back

from twolink_mj.runs.config import RunConfig, result_of
from twolink_mj.sim.trajectory import Trajectory
from twolink_mj.viz.live import LiveRecording
from twolink_mj.viz.recording import RunContent, new_stream, write_recording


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

    values, n_chunks = read_back(streamed)
    expected, _ = read_back(written)
    assert len(parts) == 5  # four chunks of 0.25 s and the last row
    assert entities(streamed) == entities(written)
    assert values.keys() == expected.keys() >= {"/plots/torque"}
    for entity, rows in expected.items():
        assert rows.shape[0] == result.trajectory.n, entity
        np.testing.assert_array_equal(values[entity], rows, err_msg=entity)
        assert n_chunks[entity] == len(parts), entity
