"""Per-joint metrics of a run: settling, offset, overshoot, drift, torque use, errors.

Every error is θd(t) − θ(t), against the set point or the moving reference; settling time and
overshoot are step-response quantities, NaN for a moving reference. The settling band's
reference (``"step"`` or ``"final"``) is always stated; why, and why the offset and the torque
use are reported beside it, is in ``docs/simulation.md`` ("Metrics").
"""

from __future__ import annotations

import dataclasses

import numpy as np
from numpy.typing import NDArray

from twolink_mj.control.saturation import AT_LIMIT_TOL
from twolink_mj.errors import ConfigError
from twolink_mj.plant.torque_box import TorqueLimits
from twolink_mj.sim.choices import BAND_REFERENCES as BAND_REFERENCES
from twolink_mj.sim.choices import BandReference as BandReference
from twolink_mj.sim.trajectory import Trajectory
from twolink_mj.validate import non_negative, positive

Array = NDArray[np.float64]

# The steady-state offset is the mean error over this last fraction of the rows.
OFFSET_FRACTION = 0.1
# Hunting: over the last half of the run, at least HUNTING_SWINGS swings of θ, each found with
# a hysteresis of HUNTING_AMPLITUDE [rad], the last within a factor 1/HUNTING_DECAY of the
# first either way (a sustained cycle: neither decaying nor the growing swing of an arrival).
HUNTING_AMPLITUDE = 1e-3
HUNTING_SWINGS = 2
HUNTING_DECAY = 0.5
# Why a moving reference has no settling time or overshoot (stated beside the nulls).
MOVING_REASON = (
    "the reference moves: settling time, settled, band and overshoot are defined for a step "
    "only; the errors are taken against θd(t) (see tracking)"
)
# The fields that are step-only, None in a moving reference's JSON.
STEP_ONLY = ("settling_time", "settled", "band_halfwidth", "overshoot", "overshoot_pct")


@dataclasses.dataclass(frozen=True)
class JointMetrics:
    """Metrics of one joint; the errors are θd(t) − θ(t), for a step or a moving reference.

    Attributes:
        settling_time: first time after which θ stays within the band around θd [s]; NaN if
            it never settles within the run, or if the reference moves.
        band: relative band half-width (0.05 for ±5 %).
        band_reference: what the band is relative to (``"step"`` or ``"final"``).
        band_halfwidth: the band's half-width [rad]; NaN if the reference moves.
        overshoot: furthest excursion past θd in the direction of the step [rad], >= 0;
            NaN if the reference moves.
        overshoot_pct: ``overshoot`` as a percentage of the step size |θd - θ(0)| [%].
        tau_min: smallest commanded torque [N m].
        tau_max: largest commanded torque [N m].
        final_error: θd(T) - θ(T) at the last row [rad].
        iae: integral of |θd(t) - θ(t)| over the run [rad s].
        settled: True only if θ enters the band and stays in it to the last row (then
            ``settling_time`` is finite) and the joint does not hunt; False if the reference
            moves.
        offset: steady-state offset, the mean of θd(t) - θ(t) over the last 10 % of the rows
            (at least one) [rad]; read it beside ``settling_time``, since the band can be wider.
        peak_tau: largest |applied torque| (``Trajectory.tau_applied``) [N m].
        time_at_limit: time during which |applied torque| is at the torque limit, within
            :data:`~twolink_mj.control.saturation.AT_LIMIT_TOL` [s]: each row at the limit
            counts one timestep (the step that row starts; the last row starts none). 0.0
            without a limit.
        hunting: a sustained oscillation about the end state, such as the stick-slip limit
            cycle of integral action against Coulomb friction, or a quantization limit
            cycle; see :func:`hunting`. The band may contain it, so it is reported apart.
        drift_rate: how fast θ(t) − θd(t) still changes at the end, its mean rate over the
            last 10 % of the run (:func:`drift_rate`) [rad/s]: the creep of MuJoCo's soft
            ``frictionloss``, or an approach still under way, that a run which "settled" can hide.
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
    settled: bool = False
    offset: float = float("nan")
    peak_tau: float = float("nan")
    time_at_limit: float = 0.0
    hunting: bool = False
    drift_rate: float = float("nan")


@dataclasses.dataclass(frozen=True)
class RunMetrics:
    """Metrics of both joints.

    Attributes:
        joints: metrics of joint 1 and joint 2.
        duration: simulated time [s].
        complete: False if the run stopped early.
        diverged: True if it stopped early because it diverged (not, e.g., an interrupt).
        tracking: the tracking errors of a run on a moving reference, or None.
        moving: the reference moves (θd(t) is not the same on every row): the step-only
            fields (:data:`STEP_ONLY`) are NaN / False, None in :meth:`as_dict`.
    """

    joints: tuple[JointMetrics, JointMetrics]
    duration: float
    complete: bool
    diverged: bool = False
    tracking: TrackingMetrics | None = None
    moving: bool = False

    def as_dict(self) -> dict[str, object]:
        """JSON-ready form (NaN becomes None; bools stay bools).

        For a moving reference the step-only fields are None, and ``step_only_null`` says why.
        """

        def clean(d: dict[str, object]) -> dict[str, object]:
            out = {
                k: (None if isinstance(v, float) and not np.isfinite(v) else v)
                for k, v in d.items()
            }
            if self.moving:
                out.update(dict.fromkeys(STEP_ONLY))
            return out

        out: dict[str, object] = {
            "duration_s": self.duration,
            "complete": self.complete,
            "diverged": self.diverged,
            "reference": "moving" if self.moving else "step",
            "joint1": clean(dataclasses.asdict(self.joints[0])),
            "joint2": clean(dataclasses.asdict(self.joints[1])),
        }
        if self.moving:
            out["step_only_null"] = {"fields": list(STEP_ONLY), "reason": MOVING_REASON}
        if self.tracking is not None:
            out["tracking"] = self.tracking.as_dict()
        return out


@dataclasses.dataclass(frozen=True)
class TrackingMetrics:
    """How closely a run followed a moving reference, after a transient window.

    Attributes:
        transient: the window left out at the start [s]: errors count from t >= transient.
        rms: RMS of θd - θ per joint over the counted rows [rad].
        max: largest |θd - θ| per joint over the counted rows [rad].
        tip_rms: RMS of the tip's distance from the reference tip [m] (NaN without one).
        tip_max: largest distance of the tip from the reference tip [m].
        peak_tau: largest |applied torque| per joint over the whole run [N m].
        rows: rows counted.
    """

    transient: float
    rms: tuple[float, float]
    max: tuple[float, float]
    tip_rms: float
    tip_max: float
    peak_tau: tuple[float, float]
    rows: int

    def as_dict(self) -> dict[str, object]:
        """JSON-ready form, units in the keys (NaN becomes None)."""

        def num(x: float) -> float | None:
            return x if np.isfinite(x) else None

        return {
            "transient_s": self.transient,
            "rms_rad": [num(x) for x in self.rms],
            "max_rad": [num(x) for x in self.max],
            "tip_rms_m": num(self.tip_rms),
            "tip_max_m": num(self.tip_max),
            "peak_tau_nm": [num(x) for x in self.peak_tau],
            "rows": self.rows,
        }


# Tracking errors count from this time [s] by default: the paper's loop (w0 = 4 rad/s) has
# forgotten 99.9 % of an initial error after about 2 s; a run that starts on the reference
# has no transient, and a caller says so with transient = 0.
TRACKING_TRANSIENT = 0.0


def tracking_metrics(traj: Trajectory, *, transient: float = TRACKING_TRANSIENT) -> TrackingMetrics:
    """RMS and maximum tracking errors per joint and of the tip for t >= ``transient``.

    Args:
        traj: the run; ``q_target`` holds θd(t) per row, ``tip_target`` the reference tip.
        transient: the window left out [s], >= 0.

    Raises:
        ConfigError: a negative or non-finite window.
    """
    transient = non_negative("transient", transient)
    nan = float("nan")
    keep = traj.t >= transient - 1e-12 if traj.n else np.zeros(0, dtype=bool)
    peak = (
        tuple(float(x) for x in np.max(np.abs(traj.tau_applied), axis=0)) if traj.n else (nan, nan)
    )
    rows = int(np.count_nonzero(keep))
    if rows == 0:
        return TrackingMetrics(transient, (nan, nan), (nan, nan), nan, nan, peak, 0)  # type: ignore[arg-type]
    err = (traj.q_target - traj.q)[keep]
    rms = np.sqrt(np.mean(err**2, axis=0))
    big = np.max(np.abs(err), axis=0)
    if traj.tip_target is not None:
        dist = np.hypot(*(traj.tip - traj.tip_target)[keep].T)
        tip_rms, tip_max = float(np.sqrt(np.mean(dist**2))), float(np.max(dist))
    else:
        tip_rms = tip_max = nan
    return TrackingMetrics(
        transient=transient,
        rms=(float(rms[0]), float(rms[1])),
        max=(float(big[0]), float(big[1])),
        tip_rms=tip_rms,
        tip_max=tip_max,
        peak_tau=peak,  # type: ignore[arg-type]
        rows=rows,
    )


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


def steady_offset(err: Array, fraction: float = OFFSET_FRACTION) -> float:
    """Mean of err over its last ``fraction`` of the rows, at least one row; NaN if empty.

    Args:
        err: tracking error θd - θ [rad], (n,).
        fraction: the share of the rows at the end, in (0, 1].
    """
    n = len(err)
    if n == 0:
        return float("nan")
    k = min(n, max(1, int(np.ceil(fraction * n - 1e-9))))
    return float(np.mean(err[n - k :]))


def drift_rate(t: Array, x: Array, fraction: float = OFFSET_FRACTION) -> float:
    """Mean rate of ``x`` over the last ``fraction`` of the run [unit of x / s]; NaN if too short.

    Over the rows :func:`steady_offset` averages (at least the last two):
    (x[-1] − x[s]) / (t[-1] − t[s]) with s the first of them.

    Args:
        t: times [s], (n,).
        x: the quantity, e.g. θ − θd [rad], (n,).
        fraction: the share of the rows at the end, in (0, 1].
    """
    n = len(x)
    if n < 2:
        return float("nan")
    k = min(n, max(1, int(np.ceil(fraction * n - 1e-9))))
    start = min(n - k, n - 2)
    span = float(t[-1] - t[start])
    return float((x[-1] - x[start]) / span) if span > 0 else float("nan")


def is_moving(traj: Trajectory) -> bool:
    """Whether the run's reference moves: θd differs between rows (a set point's is tiled)."""
    return bool(traj.n > 1 and np.any(traj.q_target != traj.q_target[0]))


def time_at_limit(tau_applied: Array, limit: float, timestep: float) -> float:
    """Time during which |τ| is at the limit (within ``AT_LIMIT_TOL``) [s].

    Args:
        tau_applied: applied torque of one joint at each row [N m], (n,); row k is applied
            over the step from row k to row k + 1, so the last row counts no time.
        limit: the torque limit [N m], > 0.
        timestep: physics timestep [s].
    """
    held = np.abs(np.asarray(tau_applied)[:-1]) >= limit - AT_LIMIT_TOL
    return float(np.count_nonzero(held)) * timestep


def joint_metrics(
    traj: Trajectory,
    joint: int,
    *,
    band: float = 0.05,
    reference: BandReference = "step",
    limit: float | None = None,
) -> JointMetrics:
    """Metrics of one joint (0 or 1) of a trajectory; see :class:`JointMetrics`.

    Args:
        traj: the run.
        joint: 0 or 1.
        band: relative band half-width, > 0 (0.05 for ±5 %).
        reference: what the band is relative to, ``"step"`` or ``"final"``.
        limit: this joint's torque limit [N m], > 0, or None (``time_at_limit`` is 0.0).
    """
    band = positive("band", band)
    if reference not in BAND_REFERENCES:
        raise ConfigError(f"band reference = {reference!r}; valid: {BAND_REFERENCES}")
    if limit is not None:
        limit = positive("limit", limit)
    if traj.n == 0:
        nan = float("nan")
        return JointMetrics(nan, band, reference, nan, nan, nan, nan, nan, nan, nan)
    y = traj.q[:, joint]
    dt = traj.timestep
    tail = dict(
        peak_tau=float(np.max(np.abs(traj.tau_applied[:, joint]))),
        time_at_limit=(
            0.0
            if limit is None
            else time_at_limit(traj.tau_applied[:, joint], limit, traj.timestep)
        ),
    )
    if is_moving(traj):
        # Against θd(t) row by row; no step, so no band, settling or overshoot.
        nan = float("nan")
        err = traj.q_target[:, joint] - y
        hunts = hunting(err, traj.qdot[:, joint])
        return JointMetrics(
            settling_time=nan,
            band=band,
            band_reference=reference,
            band_halfwidth=nan,
            overshoot=nan,
            overshoot_pct=nan,
            tau_min=float(np.min(traj.tau[:, joint])),
            tau_max=float(np.max(traj.tau[:, joint])),
            final_error=float(err[-1]),
            iae=_iae(err, dt),
            settled=False,
            offset=steady_offset(err),
            hunting=hunts,
            drift_rate=drift_rate(traj.t, -err),
            **tail,
        )
    target = float(traj.q_target[0, joint])
    start = float(y[0])
    step = abs(target - start)
    size = step if reference == "step" else abs(target)
    halfwidth = band * size
    ts = settling_time(traj.t, y, target, halfwidth) if halfwidth > 0 else float("nan")
    os_rad = overshoot(y, start, target)
    err = target - y
    hunts = hunting(y, traj.qdot[:, joint])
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
        iae=_iae(err, dt),
        settled=bool(np.isfinite(ts)) and not hunts,
        offset=steady_offset(err),
        hunting=hunts,
        drift_rate=drift_rate(traj.t, y),
        **tail,
    )


def _iae(err: Array, dt: float) -> float:
    """∫ |err| dt by the trapezoid rule over rows ``dt`` apart [rad s]."""
    if len(err) < 2:
        return 0.0
    return float(np.sum(0.5 * (np.abs(err[1:]) + np.abs(err[:-1]))) * dt)


def hunting(y: Array, w: Array) -> bool:
    """Whether a joint hunts at the end of a run: it swings back and forth without decaying.

    Over the last half of the rows, the swings of θ are found with a hysteresis of
    ``HUNTING_AMPLITUDE``: an extreme counts once θ has come back from it by that much, so
    jitter smaller than that makes no swing. The joint hunts when there are at least
    ``HUNTING_SWINGS`` swings and the last is within a factor 1 / ``HUNTING_DECAY`` of the
    first, either way: the cycle is sustained. A transient still ringing at the end decays
    faster than that (the paper's loop, ζ w0 = 2.8 1/s, by 10x in 0.8 s), a slow arrival's
    last swing is far larger than the first, and sensor-noise jitter is below the amplitude.
    The last half must hold more than a cycle, so a slow cycle needs a long run.

    Args:
        y: angle of one joint [rad], (n,).
        w: its rate [rad/s], (n,); unused, kept so that a caller can pass both.
    """
    del w
    tail = np.asarray(y[len(y) // 2 :], dtype=float)
    if tail.size < 3 or not np.all(np.isfinite(tail)):
        return False
    extremes = _zigzag(tail, HUNTING_AMPLITUDE)
    swings = np.abs(np.diff(extremes))
    if swings.size < HUNTING_SWINGS:
        return False
    ratio = swings[-1] / swings[0]
    return bool(HUNTING_DECAY <= ratio <= 1.0 / HUNTING_DECAY)


def _zigzag(y: Array, threshold: float) -> Array:
    """The turning points of ``y`` that it leaves by at least ``threshold`` (not its start)."""
    extremes: list[float] = []
    hi = lo = float(y[0])
    direction = 0  # +1 rising from the last minimum, -1 falling from the last maximum
    for x in y.tolist():
        hi, lo = max(hi, x), min(lo, x)
        if direction == 0:  # the start is no turning point: only find the first direction
            if x - lo >= threshold:
                direction, hi = 1, x
            elif hi - x >= threshold:
                direction, lo = -1, x
        elif direction > 0 and hi - x >= threshold:
            extremes.append(hi)
            direction, lo = -1, x
        elif direction < 0 and x - lo >= threshold:
            extremes.append(lo)
            direction, hi = 1, x
    return np.array(extremes)


def run_metrics(
    traj: Trajectory,
    *,
    band: float = 0.05,
    reference: BandReference = "step",
    limits: TorqueLimits | None = None,
    diverged: bool = False,
    transient: float | None = None,
) -> RunMetrics:
    """Metrics of both joints of a trajectory.

    Args:
        traj: the run.
        band: relative band half-width, > 0 (0.05 for ±5 %).
        reference: what the band is relative to, ``"step"`` or ``"final"``.
        limits: the torque box the plant ran under, or None (``time_at_limit`` is 0.0).
        diverged: whether the run stopped because it diverged. Only the caller knows (an
            incomplete trajectory may also be an interrupted one), so it says so; it needs
            ``traj.complete`` to be False.
        transient: the window [s] before tracking errors count (:func:`tracking_metrics`);
            None: 0 for a run on a moving reference (``traj.tip_target`` set), and no
            tracking metrics for a set point.

    Raises:
        ConfigError: on a bad band or reference, or ``diverged`` for a complete run.
    """
    tracking = None
    if transient is not None or traj.tip_target is not None:
        tracking = tracking_metrics(traj, transient=0.0 if transient is None else transient)
    if diverged and traj.complete:
        raise ConfigError("diverged = True for a complete trajectory; a diverged run is cut short")
    tau_max = (None, None) if limits is None else limits.tau_max
    return RunMetrics(
        joints=(
            joint_metrics(traj, 0, band=band, reference=reference, limit=tau_max[0]),
            joint_metrics(traj, 1, band=band, reference=reference, limit=tau_max[1]),
        ),
        duration=float(traj.t[-1]) if traj.n else 0.0,
        complete=traj.complete,
        diverged=bool(diverged),
        tracking=tracking,
        moving=is_moving(traj),
    )
