"""Catching MuJoCo's warnings instead of letting them go to stdout and ``MUJOCO_LOG.TXT``.

MuJoCo does not stop on bad numbers: a NaN control is zeroed and a NaN or huge state resets
the data and rewinds time, with only a warning. Installing a user warning handler both keeps
MuJoCo from writing ``MUJOCO_LOG.TXT`` into the working directory and lets the simulation loop
stop at the first warning at the cost of one list test per step.
"""

from __future__ import annotations

import contextlib
from collections.abc import Iterator

import mujoco


@contextlib.contextmanager
def captured_warnings() -> Iterator[list[str]]:
    """Collect MuJoCo warnings into a list for the duration of the block.

    The handler is global to the process; the previous one is restored on exit.

    Yields:
        The list that receives each warning's text as it is raised.
    """
    caught: list[str] = []
    previous = mujoco.get_mju_user_warning()
    mujoco.set_mju_user_warning(caught.append)
    try:
        yield caught
    finally:
        mujoco.set_mju_user_warning(previous)
