"""The catalogue's menu: what a comparison or sweep can choose, without building any of it.

The built-in controllers by name (and whether each tracks a moving reference), the moves and
tracking tasks as their data files give them, and the comparison's defaults. Building a
controller imports numpy, MuJoCo, CasADi and OSQP, and making a move numpy; the command
line's ``--help`` lists them from here, with neither. :mod:`.controllers` builds its entries
over these names and :mod:`.maneuvers` its moves from these tables; ``tests/experiments/
test_catalog_menu.py`` checks that the menu and the catalogue agree.
"""

from __future__ import annotations

import tomllib
from importlib import resources
from typing import Any, NamedTuple

# The built-in controllers in the catalogue's order: True if it has a tracking version.
CONTROLLER_TRACKS: dict[str, bool] = {
    "one_step": True,
    "mpc_n1": True,
    "mpc": True,
    "mpc_pred": True,
    "lq": True,
    "ct_pd": True,
    "nmpc": True,
    "nmpc_sqp": True,
    "one_step_of": False,
    "one_step_of_ao": False,
    "mpc_of": False,
    "lqi": False,
}
MANEUVERS_FILE = "maneuvers.toml"
TRACKING_TASKS_FILE = "tracking_tasks.toml"
DEFAULT_LIMITS: tuple[float | None, ...] = (50.0, 100.0, 200.0, None)  # [N m], None: no limit
DEFAULT_DURATION = 4.0  # [s]


class MPCTuning(NamedTuple):
    """The comparison's multi-step MPC, as the keywords of MPCSpec (their units there)."""

    horizon: int
    control_horizon: int
    step: float
    q_e: float
    q_d: float
    p_e: float
    p_d: float
    r: float


# A 1 s horizon of 50 ms steps, three moves. Tuned so that without limits it is about as fast
# and uses about as much torque as the paper's design (settles in 0.77 s vs 0.73 s, peak 143 vs
# 120 N m on the paper's maneuver).
DEFAULT_MPC_TUNING = MPCTuning(
    horizon=20, control_horizon=3, step=0.05, q_e=1.0, q_d=0.02, p_e=1.0, p_d=0.02, r=3e-3
)


def task_tables(name: str) -> dict[str, Any]:
    """The tables of one of the catalogue's data files (``MANEUVERS_FILE``, ...), by task name."""
    return tomllib.loads(resources.files(__package__).joinpath(name).read_text())


def descriptions(name: str) -> dict[str, str]:
    """Each task's one-line description in the data file ``name``, in the file's order."""
    return {task: str(table.get("description", "")) for task, table in task_tables(name).items()}
