"""Text over a frame as MuJoCo's ``mjr_overlay`` draws it: the overlay, its layout, its pixels.

:class:`TextOverlay` is what a caller asks for; :func:`overlay_columns` is where
``mjr_overlay`` puts it (the arithmetic of MuJoCo's ``draw_overlay``), and the glyph records
let :class:`~twolink_mj.viz.render_scene.OffscreenRenderer` stamp the same pixels itself.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Sequence

import mujoco
import numpy as np
from numpy.typing import NDArray


@dataclasses.dataclass(frozen=True)
class TextOverlay:
    """Two columns of text in one corner of the frame.

    Attributes:
        labels: the left column, lines separated by newlines.
        values: the right column, as many lines.
        corner: a ``mujoco.mjtGridPos`` value.
    """

    labels: str
    values: str
    corner: int = int(mujoco.mjtGridPos.mjGRID_TOPLEFT)


def font_scale(height: int) -> int:
    """A ``mjtFontScale`` value that keeps text at about the same share of frames of 480 px or more.

    MuJoCo's smallest normal font is scale 100 (18 px lines), so smaller frames get more text.
    """
    return int(min(300, max(100, 50 * round(height / 480 * 100 / 50))))


_PAD = 5  # mjr_overlay's padding [px] (MuJoCo's render_gl2.c, draw_overlay)
_MAX_OVERLAY = 500  # the longest text mjr_overlay draws (mjMAXOVERLAY)
_LEFT_CORNERS = (int(mujoco.mjtGridPos.mjGRID_TOPLEFT), int(mujoco.mjtGridPos.mjGRID_BOTTOMLEFT))
_TOP_CORNERS = (int(mujoco.mjtGridPos.mjGRID_TOPLEFT), int(mujoco.mjtGridPos.mjGRID_TOPRIGHT))


@dataclasses.dataclass(frozen=True)
class OverlayColumn:
    """One column of ``mjr_overlay`` as it draws it: a half-black box, then lines of text.

    Attributes:
        box: the box as a GL viewport (left, bottom, width, height) [px], rows from the bottom.
        lines: each line's text and its raster position (x, y) [px], rows from the bottom.
        grey: the labels' grey (0.7) rather than white.
    """

    box: tuple[int, int, int, int]
    lines: tuple[tuple[str, int, int], ...]
    grey: bool


def overlay_columns(
    overlay: TextOverlay, width: int, height: int, char_width: Sequence[int], char_height: int
) -> list[OverlayColumn]:
    """Where ``mjr_overlay`` draws ``overlay`` (``mjFONT_NORMAL``) in a frame of that size [px].

    The arithmetic of MuJoCo's ``draw_overlay`` (render_gl2.c): labels in grey and values in
    white side by side from the corner, each column a box of ``_PAD`` + text + 8 px whose lines
    are ``_PAD`` px apart; a line is drawn at each newline and at the last character.
    """
    pair = [(overlay.labels, True), (overlay.values, False)]
    if not overlay.values:
        columns = [(overlay.labels, False)]
    else:
        columns = pair if overlay.corner in _LEFT_CORNERS else pair[::-1]
    out = []
    skip = 0
    for text, grey in columns:
        text = text[:_MAX_OVERLAY]
        segments = text.split("\n")
        rows = char_height + (len(segments) - 1) * (_PAD + char_height)
        nc = max(sum(int(char_width[ord(c)]) for c in segment) for segment in segments)
        w, h = _PAD + nc + 8, _PAD + rows
        left = skip + _PAD if overlay.corner in _LEFT_CORNERS else width - skip - 1 - _PAD - w
        bottom = height - 1 - _PAD - h if overlay.corner in _TOP_CORNERS else _PAD
        drawn = segments if text and not text.endswith("\n") else segments[:-1]
        lines = tuple(
            (line, left + 3, bottom + h - char_height - k * (_PAD + char_height))
            for k, line in enumerate(drawn)
        )
        out.append(OverlayColumn((left, bottom, w, h), lines, grey))
        skip = w - 2
    return out


@dataclasses.dataclass(frozen=True)
class _Glyph:
    """A character of MuJoCo's normal font as ``mjr_overlay`` draws it.

    Attributes:
        dx: columns of the pixels it sets, right of the raster position [px], (n,).
        dy: their rows, up from the raster position [px], (n,).
    """

    dx: NDArray[np.int64]
    dy: NDArray[np.int64]


@dataclasses.dataclass(frozen=True)
class _LinePixels:
    """The pixels a line of text sets, from its raster position.

    Attributes:
        dx: columns to the right [px], (n,).
        dy: rows up [px], (n,).
        box: their bounding box (left, bottom, width, height) [px]; None for no pixel.
    """

    dx: NDArray[np.int64]
    dy: NDArray[np.int64]
    box: tuple[int, int, int, int] | None


def _overlaps(a: tuple[int, int, int, int], b: tuple[int, int, int, int]) -> bool:
    """Whether two rectangles (left, bottom, width, height) share a pixel."""
    return a[0] < b[0] + b[2] and b[0] < a[0] + a[2] and a[1] < b[1] + b[3] and b[1] < a[1] + a[3]
