"""A run streamed to a viewer while it runs, chunk by chunk (``simulate``'s ``chunk`` callback).

What arrives is what :meth:`~twolink_mj.viz.recording.RunContent.log` writes into the ``.rrd``,
in more pieces.
"""

from __future__ import annotations

import numpy as np
import rerun as rr
import rerun.blueprint as rrb
from numpy.typing import NDArray

from twolink_mj.errors import TwolinkError
from twolink_mj.sim.trajectory import Trajectory
from twolink_mj.viz.recording import RunContent, RunLog, log_text, new_stream
from twolink_mj.viz.scene_log import ArmScene

__all__ = ["LiveRecording", "live_stream"]

Array = NDArray[np.float64]


class LiveRecording:
    """A run streamed while it runs: pass :meth:`send` as ``simulate``'s ``chunk`` callback.

    Each chunk of rows goes out as it comes, so a viewer opened mid-run shows the run so far;
    :meth:`finish` adds what needs the whole run (the metrics, a reference path). What arrives
    is what :meth:`RunContent.log` writes into the ``.rrd``, in more pieces.

    Args:
        rec: a stream already connected to its viewer or server (:func:`live_stream`).
        scene: the plant drawn in 3D.
        ideal: the ideal loop's angles over the whole planned run [rad], (n, 2), or None; its
            rows are plotted beside θ as the chunks come.
    """

    def __init__(self, rec: rr.RecordingStream, scene: ArmScene, *, ideal: Array | None = None):
        self.rec, self.ideal = rec, ideal
        self.log = RunLog(rec, scene=scene)
        self.started = False
        rec.log("/", rr.ViewCoordinates.RIGHT_HAND_Z_UP, static=True)

    def _ideal(self, part: Trajectory) -> Array | None:
        if self.ideal is None or part.n == 0:
            return None
        start = round(float(part.t[0]) / part.timestep)
        return self.ideal[start : start + part.n]

    def send(self, part: Trajectory) -> None:
        """Stream a chunk of rows (``simulate(chunk=...)``)."""
        ideal = self._ideal(part)
        if not self.started:
            self.log.begin(part, ideal)
            self.started = True
        self.log.rows(part, ideal)

    def finish(self, content: RunContent, *, timeout: float = 30.0) -> None:
        """The rest of the run (``content.traj`` is the whole run the chunks were of), sent.

        Raises:
            TwolinkError: if the viewer does not take the data in time.
        """
        self.log.end(content.traj)
        log_text(self.rec, parameters=content.parameters, metrics=content.metrics)
        try:
            self.rec.flush(timeout_sec=timeout)
        except RuntimeError as exc:
            raise TwolinkError(f"could not stream the recording: {exc}") from exc

    def close(self) -> None:
        """Disconnect from the viewer."""
        self.rec.disconnect()


def live_stream(url: str, blueprint: rrb.Blueprint) -> rr.RecordingStream:
    """A fresh recording stream connected to the viewer or server at ``url`` (gRPC)."""
    rec = new_stream()
    rec.connect_grpc(url, default_blueprint=blueprint)
    return rec
