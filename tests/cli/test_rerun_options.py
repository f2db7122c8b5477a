"""--connect streams the run as it runs, in chunks of simulated time, and the .rrd is unchanged.

The viewer here is ``rerun --save``: a gRPC server that writes what it receives to a file, which
is read back with ``rerun.chunk.RrdReader`` beside the run's own ``run.rrd``.
"""

from __future__ import annotations

import os
import subprocess
import time
from pathlib import Path

import numpy as np
import pytest
import rerun_cli
from rerun_io import entities, free_port, listening, read_back

from twolink_mj.cli.main import main

RERUN = str(Path(rerun_cli.__file__).with_name("rerun"))
ENV = dict(os.environ, RERUN_ANALYTICS="0", RUST_LOG="error")
DURATION = 1.0  # [s]: four chunks of 0.25 s and the last row


@pytest.mark.filterwarnings("ignore:RRD file has no footer")  # rerun --save writes none
def test_connect_streams_chunks_that_add_up_to_the_saved_recording(tmp_path):
    port = free_port()
    live = tmp_path / "live.rrd"
    saver = subprocess.Popen(
        [RERUN, "--port", str(port), "--save", str(live)],
        env=ENV, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL,
    )  # fmt: skip
    try:
        deadline = time.monotonic() + 30
        while not listening(port):
            assert saver.poll() is None and time.monotonic() < deadline, (
                "rerun --save did not start"
            )
            time.sleep(0.05)
        url = f"rerun+http://127.0.0.1:{port}/proxy"
        run = ["simulate", "--duration", str(DURATION)]
        assert main([*run, "--out", str(tmp_path / "streamed"), "--connect", "--url", url]) == 0
    finally:
        saver.terminate()
        saver.wait(timeout=30)
    assert main([*run, "--out", str(tmp_path / "plain")]) == 0
    streamed, plain = tmp_path / "streamed" / "run.rrd", tmp_path / "plain" / "run.rrd"

    # The saved recording is the same with and without streaming.
    saved_values, saved_chunks = read_back(streamed)
    plain_values, _ = read_back(plain)
    assert entities(streamed) == entities(plain)
    assert saved_values.keys() == plain_values.keys() >= {"/plots/torque", "/plots/error"}
    for entity, values in plain_values.items():
        np.testing.assert_array_equal(saved_values[entity], values, err_msg=entity)

    # What the viewer got: the same entities and values, in a chunk per 0.25 s of the run.
    live_values, live_chunks = read_back(live)
    assert entities(live) == entities(streamed)
    assert live_values.keys() == saved_values.keys()
    for entity, values in saved_values.items():
        assert values.shape[0] == round(DURATION / 1e-3) + 1
        np.testing.assert_array_equal(live_values[entity], values, err_msg=entity)
        assert saved_chunks[entity] == 1 and live_chunks[entity] == 5, entity
