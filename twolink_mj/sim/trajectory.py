"""What a closed-loop run recorded: the plant's state, the commands, MuJoCo's kinematics."""

from __future__ import annotations

import dataclasses

import numpy as np
from numpy.typing import NDArray

from twolink_mj.errors import ConfigError
from twolink_mj.validate import pair

Array = NDArray[np.float64]

MEMORY_BUDGET = 2 * 1024**3
"""What one run's rows may take in memory [bytes]; a longer run is refused before it starts."""
ROW_BYTES = 512
"""Memory of one recorded row while the run is held [bytes]: the sensor block, the control
output, the noise draws and the final arrays, with Python's overhead (measured about 400)."""
MAX_ROWS = MEMORY_BUDGET // ROW_BYTES
BATCH_ROW_BYTES = 192
"""The same for one run of the batch engine, which holds plain (steps, runs, 2) arrays [bytes]."""


def check_rows(
    rows: float, *, runs: int = 1, what: str = "the run", row_bytes: int = ROW_BYTES
) -> int:
    """Refuse a run (or ``runs`` runs held at once) whose rows would pass :data:`MEMORY_BUDGET`.

    Args:
        rows: rows of one run, round(duration / timestep) + 1.
        runs: runs held in memory together (a batch).
        what: how the message names it.
        row_bytes: memory of one row of one run [bytes].

    Returns:
        ``rows`` as an int.

    Raises:
        ConfigError: naming the rows, the budget and what to change.
    """
    most = MEMORY_BUDGET // (row_bytes * max(1, runs))
    if not np.isfinite(rows) or rows > most:
        shown = f"{rows:.3g}" if np.isfinite(rows) else str(rows)
        raise ConfigError(
            f"{what} would hold {shown} rows"
            + (f" x {runs} runs" if runs > 1 else "")
            + f", over the memory budget of "
            f"{MEMORY_BUDGET / 1024**3:g} GiB (at most {most} rows, {most // 1000} s at a "
            "1 ms timestep); shorten duration or lengthen the timestep",
            param="duration",
        )
    return int(rows)


@dataclasses.dataclass(frozen=True)
class Trajectory:
    """A recorded closed-loop run; every array has n rows, one per physics step.

    Everything here is what the *plant* did, read from MuJoCo: the state, the actuator forces,
    and the elbow and tip from MuJoCo's own kinematics of the plant model (not from the
    controller's nominal parameters, which may differ).

    Attributes:
        t: time [s], (n,).
        q: joint angles [rad], (n, 2).
        qdot: joint rates [rad/s], (n, 2).
        tau: commanded torques [N m], (n, 2).
        tau_applied: torques MuJoCo applied at the start (first stage) of the step that starts
            at row k [N m], (n, 2).
        q_target: desired angles [rad], (n, 2).
        elbow: elbow position (x, y) in the paper's plane [m], (n, 2).
        tip: tip position (x, y) in the paper's plane [m], (n, 2).
        tip_target: the reference's tip (x, y) [m], (n, 2): the path itself for a tip path,
            MuJoCo's kinematics of θd(t) otherwise; None for a set point.
        v: the controller's synthetic accelerations [rad/s^2], (n, 2), or None when the
            controller reports none.
        timestep: physics timestep [s].
        control_every: physics steps per control period.
        complete: False if the run stopped early (divergence or interrupt).
    """

    t: Array
    q: Array
    qdot: Array
    tau: Array
    tau_applied: Array
    q_target: Array
    elbow: Array
    tip: Array
    v: Array | None
    timestep: float
    control_every: int = 1
    complete: bool = True
    tip_target: Array | None = None

    ARRAYS = (
        "t", "q", "qdot", "v", "tau", "tau_applied", "q_target", "elbow", "tip", "tip_target"
    )  # fmt: skip
    OPTIONAL = ("v", "tip_target")

    def __post_init__(self) -> None:
        n = self.t.shape[0]
        if self.t.shape != (n,):
            raise ValueError(f"t must have shape (n,); got {self.t.shape}")
        for name in self.ARRAYS[1:]:
            value = getattr(self, name)
            if value is None and name in self.OPTIONAL:
                continue
            if value.shape != (n, 2):
                raise ValueError(f"{name} must have shape ({n}, 2); got {value.shape}")

    @property
    def n(self) -> int:
        """Number of rows."""
        return int(self.t.shape[0])

    def arrays(self) -> dict[str, Array]:
        """The arrays by name, for saving (an absent ``v`` is left out)."""
        return {k: getattr(self, k) for k in self.ARRAYS if getattr(self, k) is not None}

    @classmethod
    def from_arrays(
        cls,
        arrays: dict[str, Array],
        *,
        timestep: float,
        control_every: int = 1,
        complete: bool = True,
    ) -> Trajectory:
        """Rebuild a trajectory from :meth:`arrays` output (e.g. a loaded ``trajectory.npz``)."""
        missing = [k for k in cls.ARRAYS if k not in arrays and k not in cls.OPTIONAL]
        if missing:
            raise ConfigError(f"trajectory is missing arrays {missing}")
        values = {
            k: (np.asarray(arrays[k], dtype=float) if k in arrays else None) for k in cls.ARRAYS
        }
        return cls(
            **values,  # type: ignore[arg-type]
            timestep=timestep,
            control_every=control_every,
            complete=complete,
        )


@dataclasses.dataclass(frozen=True)
class InitialState:
    """Where a run starts.

    Attributes:
        q: joint angles [rad], (2,).
        qdot: joint rates [rad/s], (2,).
    """

    q: tuple[float, float]
    qdot: tuple[float, float] = (0.0, 0.0)

    def __post_init__(self) -> None:
        object.__setattr__(self, "q", pair("q0", self.q))
        object.__setattr__(self, "qdot", pair("qdot0", self.qdot))


def decimated(traj: Trajectory, stride: int) -> Trajectory:
    """Every ``stride``-th row of a trajectory, and its last row, for lighter recordings."""
    if stride <= 1:
        return traj
    take = np.arange(0, traj.n, stride)
    if take[-1] != traj.n - 1:
        take = np.append(take, traj.n - 1)
    return Trajectory.from_arrays(
        {k: v[take] for k, v in traj.arrays().items()},
        timestep=traj.timestep * stride,
        control_every=max(1, traj.control_every // stride),
        complete=traj.complete,
    )
