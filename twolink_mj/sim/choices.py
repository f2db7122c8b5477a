"""The closed loop's named options, as plain text: torque holds and settling-band references.

Apart from :mod:`.closed_loop` and :mod:`.metrics`, which import numpy and MuJoCo, so that the
command line's ``--help`` lists them without either: this module imports nothing.
"""

from __future__ import annotations

from typing import Literal

Hold = Literal["torque", "synthetic"]
HOLDS: tuple[str, ...] = ("torque", "synthetic")
BandReference = Literal["step", "final"]
BAND_REFERENCES: tuple[str, ...] = ("step", "final")
