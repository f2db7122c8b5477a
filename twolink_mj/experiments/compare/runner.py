"""Running the comparison: every controller on every maneuver under every torque limit.

Each run uses the same plant (the MJCF, with the limit set in its actuators, built by
:meth:`PlantOptions.build <twolink_mj.plant.options.PlantOptions.build>`, cached per MJCF
version), the same metrics and the same recording, so the rows of the table differ only in the
controller. The controllers log their own per-call
compute time and solver status (``control_record()``); this module reads those logs after
each run.
"""

from __future__ import annotations

import dataclasses
import time
from collections.abc import Callable, Mapping, Sequence
from typing import Any

import mujoco
import numpy as np

from twolink_mj.control.log import ControlRecord, Timed
from twolink_mj.control.reference import start_state
from twolink_mj.errors import ConfigError, Interrupted, SimulationDiverged
from twolink_mj.experiments.catalog.choices import parse_limits as parse_limits  # re-exported
from twolink_mj.experiments.catalog.choices import select
from twolink_mj.experiments.catalog.controllers import CONTROLLERS, CompareSettings, ControllerEntry
from twolink_mj.experiments.catalog.maneuvers import MANEUVERS, Maneuver
from twolink_mj.plant.options import PlantOptions
from twolink_mj.plant.params import ArmParams
from twolink_mj.plant.perturbation import PlantPerturbation
from twolink_mj.plant.torque_box import TorqueLimits, limit_label
from twolink_mj.sim.closed_loop import simulate
from twolink_mj.sim.metrics import RunMetrics, run_metrics
from twolink_mj.sim.trajectory import InitialState, Trajectory


@dataclasses.dataclass(frozen=True)
class CompareRun:
    """One run of the comparison.

    Attributes:
        maneuver: the move.
        limits: the torque box of plant and controller, or None.
        controller: the controller's name (its label).
        trajectory: the recorded run.
        record: the controller's own per-call log.
        metrics: step-response metrics.
        status: ``"complete"`` or ``"diverged"``.
        wall_s: wall time of the run [s].
    """

    maneuver: Maneuver
    limits: TorqueLimits | None
    controller: str
    trajectory: Trajectory
    record: ControlRecord
    metrics: RunMetrics
    status: str
    wall_s: float

    @property
    def name(self) -> str:
        """``maneuver/limit/controller``, the run's path in the recording."""
        return f"{self.maneuver.name}/tau_{limit_label(self.limits)}/{self.controller}"

    def summary(self) -> RunSummary:
        """The run's row of the table."""
        return summarize(self)


@dataclasses.dataclass(frozen=True)
class RunSummary:
    """The table row of one run; NaN where a quantity does not apply.

    Attributes:
        maneuver: maneuver name.
        limit: torque limit label [N m] or ``"none"``.
        controller: controller name.
        status: run status.
        settling: settling time of joint 1 and joint 2 [s] (NaN: did not settle).
        offset: steady-state offset θd - θ of each joint, the mean over the last 10 % of
            the run [rad]; the band can be wider than it, so read it beside ``settling``.
        overshoot_pct: overshoot of each joint [% of the step].
        peak_tau: largest applied |τ| of each joint [N m].
        violation_cmd: largest commanded |τ| past the limit [N m] (0 if none; NaN without).
        violation_applied: largest applied |τ| past the limit [N m].
        at_limit_pct: control calls with a joint at its limit [%].
        failures: control calls whose solver did not succeed (fallback used).
        compute_median_us: median compute time per call [µs].
        compute_p99_us: 99th percentile of it [µs].
        period_ms: control period [ms].
        final_error: largest |θd - θ| at the end [rad].
        track_rms: a tracking task's RMS error θd - θ per joint [rad] (NaN for a set point).
        track_max: its largest |θd - θ| per joint [rad].
        tip_rms: its tip's RMS distance from the reference tip [m].
        moving: the reference moves: ``settling`` and ``overshoot_pct`` are NaN (a step's
            quantities) and ``offset`` is the mean of θd(t) − θ(t) over the last 10 %.
    """

    maneuver: str
    limit: str
    controller: str
    status: str
    settling: tuple[float, float]
    offset: tuple[float, float]
    overshoot_pct: tuple[float, float]
    peak_tau: tuple[float, float]
    violation_cmd: float
    violation_applied: float
    at_limit_pct: float
    failures: int
    compute_median_us: float
    compute_p99_us: float
    period_ms: float
    final_error: float
    track_rms: tuple[float, float] = (float("nan"), float("nan"))
    track_max: tuple[float, float] = (float("nan"), float("nan"))
    tip_rms: float = float("nan")
    moving: bool = False

    @property
    def settle(self) -> float:
        """The later joint's settling time [s] (NaN if either did not settle)."""
        return max(self.settling) if all(np.isfinite(self.settling)) else float("nan")


def summarize(run: CompareRun) -> RunSummary:
    """The table row of a run."""
    traj, rec = run.trajectory, run.record
    m1, m2 = run.metrics.joints
    if run.limits is None:
        v_cmd = v_app = float("nan")
    else:
        tmax = np.asarray(run.limits.tau_max)
        v_cmd = float(np.max(np.maximum(np.abs(traj.tau) - tmax, 0.0), initial=0.0))
        v_app = float(np.max(np.maximum(np.abs(traj.tau_applied) - tmax, 0.0), initial=0.0))
    at_limit = float(100.0 * np.mean(np.any(rec.at_limit, axis=1))) if rec.n else float("nan")
    us = rec.compute_s * 1e6
    final = np.abs(traj.q_target[-1] - traj.q[-1])
    tr = run.metrics.tracking
    nan2 = (float("nan"), float("nan"))
    return RunSummary(
        maneuver=run.maneuver.name,
        limit=limit_label(run.limits),
        controller=run.controller,
        status=run.status,
        settling=(m1.settling_time, m2.settling_time),
        offset=(m1.offset, m2.offset),
        overshoot_pct=(m1.overshoot_pct, m2.overshoot_pct),
        peak_tau=(m1.peak_tau, m2.peak_tau),
        violation_cmd=v_cmd,
        violation_applied=v_app,
        at_limit_pct=at_limit,
        failures=rec.failures(),
        compute_median_us=float(np.median(us)) if rec.n else float("nan"),
        compute_p99_us=float(np.percentile(us, 99)) if rec.n else float("nan"),
        period_ms=1e3 * traj.timestep * traj.control_every,
        final_error=float(np.max(final)),
        track_rms=nan2 if tr is None else tr.rms,
        track_max=nan2 if tr is None else tr.max,
        tip_rms=float("nan") if tr is None else tr.tip_rms,
        moving=run.metrics.moving,
    )


def plant_options(base: PlantOptions | mujoco.MjModel) -> PlantOptions:
    """``base`` itself, or the options a model of ``models/twolink.xml`` was compiled with."""
    return base if isinstance(base, PlantOptions) else PlantOptions.of_model(base)


def run_one(
    base: PlantOptions | mujoco.MjModel,
    maneuver: Maneuver,
    limits: TorqueLimits | None,
    controller: str | ControllerEntry,
    settings: CompareSettings,
    *,
    plant: mujoco.MjModel | None = None,
    nominal: ArmParams | None = None,
) -> CompareRun:
    """Run one controller on one maneuver under one limit (its tracking version on a task).

    Args:
        base: the plant's options, or an unlimited plant of ``models/twolink.xml`` whose
            options (g, timestep, integrator) the limited plant takes.
        maneuver: the move.
        limits: the torque box, or None.
        controller: a name in ``CONTROLLERS``, or an entry (a user's controller).
        settings: shared tuning.
        plant: the limited plant, if already built.
        nominal: the controller's model; None: the plant's own (``ArmParams.from_model``).
    """
    entry = _entry(controller)
    model = plant if plant is not None else plant_options(base).build(limits=limits)
    params = ArmParams.from_model(model) if nominal is None else nominal
    target: Any = maneuver.q_target
    initial = InitialState(maneuver.q0)
    if maneuver.tracking:
        if not entry.tracks:
            raise ConfigError(f"controller {entry.name!r} has no tracking version")
        target = maneuver.reference_for(params)
        initial = InitialState(*start_state(target))
    every = entry.control_every(settings, model.opt.timestep)
    ctrl = entry.build(
        params, target, limits, settings, timestep=model.opt.timestep, control_every=every
    )
    if not hasattr(ctrl, "control_record"):  # a user's controller: timed from outside
        ctrl = Timed(ctrl, None if limits is None else limits.tau_max)
    start = time.perf_counter()
    status = "complete"
    try:
        traj = simulate(
            model,
            ctrl,
            initial,
            duration=settings.duration,
            target=target,
            control_every=every,
        )
    except SimulationDiverged as exc:
        traj, status = exc.trajectory, "diverged"
    wall = time.perf_counter() - start
    record = ctrl.control_record()
    metrics = run_metrics(
        traj,
        band=settings.band,
        reference=settings.band_reference,
        limits=limits,
        diverged=status == "diverged",
    )
    return CompareRun(maneuver, limits, entry.name, traj, record, metrics, status, wall)


def _entry(controller: str | ControllerEntry) -> ControllerEntry:
    if isinstance(controller, ControllerEntry):
        return controller
    if controller not in CONTROLLERS:
        raise ConfigError(f"controller {controller!r}; valid: {sorted(CONTROLLERS)}")
    return CONTROLLERS[controller]


def run_comparison(
    base: PlantOptions | mujoco.MjModel,
    *,
    maneuvers: Sequence[str],
    limits: Sequence[TorqueLimits | None],
    controllers: Sequence[str | ControllerEntry],
    settings: CompareSettings,
    progress: Callable[[int, int, CompareRun], None] | None = None,
    catalog: Mapping[str, Maneuver] = MANEUVERS,
    plant: PlantPerturbation | None = None,
) -> list[CompareRun]:
    """Every controller on every maneuver under every limit, in that nesting.

    ``base`` is the plant's options, or an unlimited plant of ``models/twolink.xml`` whose
    options the runs take. ``maneuvers`` are names in ``catalog`` (the built-in
    ``maneuvers.toml`` by default);
    ``controllers`` are names in ``CONTROLLERS`` or entries (a user's controller). With
    ``plant``, every controller runs on the same changed plant and keeps the nominal model of
    the unchanged one.

    Raises:
        Interrupted: on Ctrl-C; ``trajectory`` holds the runs finished so far.
    """
    chosen_m = select(maneuvers, catalog, "maneuver")
    names = [c for c in controllers if isinstance(c, str)]
    select(names or ["one_step"], CONTROLLERS, "controller")
    if not controllers:
        raise ConfigError(f"give at least one controller; valid: {list(CONTROLLERS)}")
    chosen_c = list({e.name: e for e in map(_entry, controllers)}.values())
    total = len(limits) * sum(
        1 for m in chosen_m for c in chosen_c if not (catalog[m].tracking and not c.tracks)
    )
    options = plant_options(base)
    changed = plant is not None and bool(plant.values)
    nominal = options.nominal() if changed else None
    runs: list[CompareRun] = []
    try:
        for m_name in chosen_m:
            for lim in limits:
                model = options.build(perturbation=plant if changed else None, limits=lim)
                for entry in chosen_c:
                    if catalog[m_name].tracking and not entry.tracks:
                        continue  # no tracking version (the offset-free controllers)
                    run = run_one(
                        options, catalog[m_name], lim, entry, settings, plant=model, nominal=nominal
                    )
                    runs.append(run)
                    if progress is not None:
                        progress(len(runs), total, run)
    except (KeyboardInterrupt, Interrupted):
        raise Interrupted(f"interrupted after {len(runs)} of {total} runs", runs) from None
    return runs
