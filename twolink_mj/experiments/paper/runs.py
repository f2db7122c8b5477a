"""The runs of the reproduction: the four designs of Table I on the paper's maneuver.

The paper's controller is continuous: eq. 8 turns the arm into exact double integrators.
Its closest counterpart here is ``hold="synthetic"``, which recomputes τ = M v + C + G at every
integrator stage, so that the MuJoCo arm is an exact double integrator between 1 ms control
instants. The digital alternative (τ held for 1 ms) is one of the errata's candidates.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable, Sequence

from twolink_mj.control.design import JointDesign
from twolink_mj.experiments.paper.table1 import Table1Row, row_from_run
from twolink_mj.runs.config import PAPER_DURATION, RunConfig, RunResult, execute, paper_joints
from twolink_mj.sim.closed_loop import Hold

PAPER_W0S: tuple[float, ...] = (1.0, 4.0, 8.0, 9.0)
CHOSEN_W0 = 4.0
GRAVITIES: tuple[float, ...] = (9.81, 10.0)
PAPER_HOLD: Hold = "synthetic"
# Runs last 12 / w0 s (at least the paper's 3 s): the slowest design settles at 6.19 s.
_SETTLE_SPAN = 12.0


def run_duration(w0: float) -> float:
    """How long a design's run lasts [s]: the paper's 3 s, or 12/w0 where that is longer."""
    return max(PAPER_DURATION, _SETTLE_SPAN / w0)


def paper_config(w0: float, gravity: float, **overrides: object) -> RunConfig:
    """The run of design ``w0`` [rad/s] under ``gravity`` [m/s^2] on the paper's maneuver."""
    fields: dict[str, object] = {
        "joints": paper_joints(w0),
        "gravity": gravity,
        "duration": run_duration(w0),
        "hold": PAPER_HOLD,
    }
    fields.update(overrides)
    return RunConfig(**fields)  # type: ignore[arg-type]


@dataclasses.dataclass(frozen=True)
class DesignRun:
    """One design of Table I, run.

    Attributes:
        w0: the design's natural frequency [rad/s].
        gravity: g [m/s^2].
        result: the run.
    """

    w0: float
    gravity: float
    result: RunResult

    @property
    def design(self) -> JointDesign:
        """Joint 1's design (both joints are designed alike)."""
        return self.result.config.joints[0]

    @property
    def row(self) -> Table1Row:
        """Our Table I column for this run."""
        return row_from_run(self.design, self.result.trajectory)


Runner = Callable[[RunConfig], RunResult]
"""What runs a config: :func:`~twolink_mj.runs.config.execute`, or one that ran it ahead
(:class:`~twolink_mj.experiments.paper.ahead.RunsAhead`)."""


def run_designs(
    w0s: Sequence[float] = PAPER_W0S,
    gravity: float = 10.0,
    *,
    configure: Callable[[float], RunConfig] | None = None,
    run: Runner = execute,
) -> tuple[DesignRun, ...]:
    """Run each design; ``configure(w0)`` replaces :func:`paper_config` where given."""
    runs = []
    for w0 in w0s:
        config = paper_config(w0, gravity) if configure is None else configure(w0)
        g = gravity if config.gravity is None else config.gravity
        runs.append(DesignRun(w0, float(g), run(config)))
    return tuple(runs)
