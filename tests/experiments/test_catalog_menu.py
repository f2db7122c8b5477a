"""The catalogue's menu against the catalogue: the names ``--help`` lists are the ones it builds.

The menu (:mod:`twolink_mj.experiments.catalog.menu`) is read without building anything, so
that ``twolink compare --help`` and ``twolink sweep --help`` need neither numpy nor MuJoCo; these
checks keep it from drifting from the controllers and the moves themselves.
"""

from __future__ import annotations

from twolink_mj.experiments.catalog.controllers import CONTROLLERS
from twolink_mj.experiments.catalog.maneuvers import MANEUVERS, TRACKING_TASKS
from twolink_mj.experiments.catalog.menu import (
    CONTROLLER_TRACKS,
    MANEUVERS_FILE,
    TRACKING_TASKS_FILE,
    descriptions,
)


def test_the_controllers_are_the_menus_in_its_order_and_track_as_it_says():
    assert [(name, e.tracks) for name, e in CONTROLLERS.items()] == list(CONTROLLER_TRACKS.items())


def test_the_moves_and_tracking_tasks_have_the_menus_names_and_descriptions():
    assert {n: m.description for n, m in MANEUVERS.items()} == descriptions(MANEUVERS_FILE)
    assert {n: m.description for n, m in TRACKING_TASKS.items()} == descriptions(
        TRACKING_TASKS_FILE
    )
    assert list(MANEUVERS) == list(descriptions(MANEUVERS_FILE))  # the order --help lists
    assert all(not m.tracking for m in MANEUVERS.values())
    assert all(m.tracking for m in TRACKING_TASKS.values())
