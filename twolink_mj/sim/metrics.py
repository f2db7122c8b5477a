"""Per-joint step-response metrics of a run: settling, overshoot, torque range, errors.

The ±band settling test needs a reference size. Two are common and they differ by 2x on the
paper's maneuver (θd = ∓π/2, a step of π), so the reference is always stated:

* ``"step"``: half-width = band x |θd - θ(0)|, the step size (control-textbook definition);
* ``"final"``: half-width = band x |θd|, the final value (what "5 % of the final value" means).
"""

from __future__ import annotations

import dataclasses
from typing import Literal

import numpy as np
from numpy.typing import NDArray

from twolink_mj.errors import ConfigError
from twolink_mj.sim.trajectory import Trajectory
from twolink_mj.validate import positive

BandReference = Literal["step", "final"]
BAND_REFERENCES: tuple[str, ...] = ("step", "final")

Array = NDArray[np.float64]


@dataclasses.dataclass(frozen=True)
class JointMetrics:
    """Step-response metrics of one joint.

    Attributes:
        settling_time: first time after which θ stays within the band around θd [s]; NaN if
            it never settles within the run.
        band: relative band half-width (0.05 for ±5 %).
        band_reference: what the band is relative to (``"step"`` or ``"final"``).
        band_halfwidth: the band's half-width [rad].
        overshoot: furthest excursion past θd in the direction of the step [rad], >= 0.
        overshoot_pct: ``overshoot`` as a percentage of the step size |θd - θ(0)| [%].
        tau_min: smallest commanded torque [N m].
        tau_max: largest commanded torque [N m].
        final_error: θd - θ at the last row [rad].
        iae: integral of |θd - θ| over the run [rad s].
    """

    settling_time: float
    band: float
    band_reference: str
    band_halfwidth: float
    overshoot: float
    overshoot_pct: float
    tau_min: float
    tau_max: float
    final_error: float
    iae: float


@dataclasses.dataclass(frozen=True)
class RunMetrics:
    """Metrics of both joints.

    Attributes:
        joints: metrics of joint 1 and joint 2.
        duration: simulated time [s].
        complete: False if the run stopped early.
    """

    joints: tuple[JointMetrics, JointMetrics]
    duration: float
    complete: bool

    def as_dict(self) -> dict[str, object]:
        """JSON-ready form (NaN becomes None)."""

        def clean(d: dict[str, object]) -> dict[str, object]:
            return {
                k: (None if isinstance(v, float) and not np.isfinite(v) else v)
                for k, v in d.items()
            }

        return {
            "duration_s": self.duration,
            "complete": self.complete,
            "joint1": clean(dataclasses.asdict(self.joints[0])),
            "joint2": clean(dataclasses.asdict(self.joints[1])),
        }


def settling_time(t: Array, y: Array, target: float, halfwidth: float) -> float:
    """First sample time after which |y - target| <= halfwidth for the rest of the run.

    Args:
        t: times [s], (n,).
        y: response, (n,).
        target: the value settled to.
        halfwidth: band half-width, > 0.

    Returns:
        The time [s], or NaN if the last sample is outside the band.
    """
    outside = np.abs(np.asarray(y) - target) > halfwidth
    if outside[-1]:
        return float("nan")
    idx = np.flatnonzero(outside)
    return float(t[0] if idx.size == 0 else t[idx[-1] + 1])


def overshoot(y: Array, start: float, target: float) -> float:
    """Furthest excursion of y past target, in the direction start -> target, >= 0."""
    direction = np.sign(target - start)
    if direction == 0:
        return 0.0
    return float(max(0.0, np.max(direction * (np.asarray(y) - target))))


def joint_metrics(
    traj: Trajectory, joint: int, *, band: float = 0.05, reference: BandReference = "step"
) -> JointMetrics:
    """Metrics of one joint (0 or 1) of a trajectory; see :class:`JointMetrics`."""
    band = positive("band", band)
    if reference not in BAND_REFERENCES:
        raise ConfigError(f"band reference = {reference!r}; valid: {BAND_REFERENCES}")
    if traj.n == 0:
        nan = float("nan")
        return JointMetrics(nan, band, reference, nan, nan, nan, nan, nan, nan, nan)
    y = traj.q[:, joint]
    target = float(traj.q_target[0, joint])
    start = float(y[0])
    step = abs(target - start)
    size = step if reference == "step" else abs(target)
    halfwidth = band * size
    ts = settling_time(traj.t, y, target, halfwidth) if halfwidth > 0 else float("nan")
    os_rad = overshoot(y, start, target)
    err = target - y
    dt = traj.timestep
    iae = float(np.sum(0.5 * (np.abs(err[1:]) + np.abs(err[:-1]))) * dt) if traj.n > 1 else 0.0
    return JointMetrics(
        settling_time=ts,
        band=band,
        band_reference=reference,
        band_halfwidth=halfwidth,
        overshoot=os_rad,
        overshoot_pct=100.0 * os_rad / step if step > 0 else float("nan"),
        tau_min=float(np.min(traj.tau[:, joint])),
        tau_max=float(np.max(traj.tau[:, joint])),
        final_error=float(err[-1]),
        iae=iae,
    )


def run_metrics(
    traj: Trajectory, *, band: float = 0.05, reference: BandReference = "step"
) -> RunMetrics:
    """Metrics of both joints of a trajectory."""
    return RunMetrics(
        joints=(
            joint_metrics(traj, 0, band=band, reference=reference),
            joint_metrics(traj, 1, band=band, reference=reference),
        ),
        duration=float(traj.t[-1]) if traj.n else 0.0,
        complete=traj.complete,
    )
