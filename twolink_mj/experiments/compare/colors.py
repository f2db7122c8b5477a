"""One colour per controller of the comparison, the same in every figure and recording.

The colour follows the controller's place in :data:`CONTROLLERS`, not its place among the
controllers of one comparison, so that ``mpc_qp`` has the same colour whichever subset runs.
"""

from __future__ import annotations

from collections.abc import Iterable

from twolink_mj.experiments.catalog.controllers import CONTROLLERS

Color = tuple[int, int, int]
# tab10, reordered, then two of tab20's light ones: a colour for each of the 12.
PALETTE: tuple[Color, ...] = (
    (31, 119, 180),
    (214, 39, 40),
    (44, 160, 44),
    (148, 103, 189),
    (255, 127, 14),
    (140, 86, 75),
    (227, 119, 194),
    (23, 190, 207),
    (188, 189, 34),
    (127, 127, 127),
    (255, 187, 120),
    (152, 223, 138),
)


def controller_color(name: str) -> Color:
    """The RGB colour (0-255) of controller ``name``; an unknown name gets one after them."""
    names = list(CONTROLLERS)
    i = names.index(name) if name in names else len(names) + sum(map(ord, name))
    return PALETTE[i % len(PALETTE)]


def controller_colors(names: Iterable[str]) -> dict[str, Color]:
    """``{name: colour}`` for each controller in ``names``."""
    return {n: controller_color(n) for n in names}


def mpl(color: Color) -> tuple[float, float, float]:
    """The colour as matplotlib takes it (0-1)."""
    r, g, b = color
    return r / 255, g / 255, b / 255
