"""The video's and the viewer's named options: rendering presets, file name, fps, speeds.

Apart from :mod:`.render_scene` and :mod:`.video`, which import numpy and MuJoCo, so that the
command line's ``--help`` lists and prints them without either.
"""

from __future__ import annotations

import dataclasses

VIDEO = "video.mp4"
MAX_FPS = 240.0
# The viewer's replay speeds [simulated s per wall-clock s]; + / - step through them.
SPEEDS = (1 / 16, 1 / 8, 1 / 4, 1 / 2, 1.0, 2.0, 4.0, 8.0)


@dataclasses.dataclass(frozen=True)
class Quality:
    """A rendering preset; shadows and multisampling dominate the cost on a CPU renderer.

    Attributes:
        name: the preset's name.
        shadows: shadow mapping (and reflections) on.
        multisamples: multisample anti-aliasing samples per pixel, 0 for none.
    """

    name: str
    shadows: bool
    multisamples: int


QUALITY_PRESETS: dict[str, Quality] = {
    "fast": Quality("fast", shadows=False, multisamples=0),
    "standard": Quality("standard", shadows=False, multisamples=4),
    "high": Quality("high", shadows=True, multisamples=4),
}
DEFAULT_QUALITY = "fast"
