"""The controller comparison: every controller on every maneuver under every torque limit.

Each run uses the same plant (the MJCF, with the limit set in its actuators by
:func:`twolink_mj.control.saturation.limited_model`), the same metrics and the same recording, so the
rows of the table differ only in the controller. The controllers log their own per-call compute
time and solver status (:mod:`twolink_mj.control.log`); this module reads those logs after each
run.

Controllers (``CONTROLLERS``):

* ``one_step``: the paper's one-step MPC (w0 = 4 rad/s, ζ = √2/2), torque clipped;
* ``mpc_n1``: the same one-step problem as a QP with the torque box as constraints;
* ``mpc``: the N-step MPC with control horizon Nu, box frozen at the current state;
* ``mpc_pred``: the same, box predicted along the previous plan;
* ``lq``: LQ on the linearized arm, clipped;
* ``ct_pd``: computed-torque PD (critically damped), clipped;
* ``nmpc``: nonlinear MPC on the full dynamics (CasADi + IPOPT), at its own period;
* ``nmpc_sqp``: the same problem solved by CasADi's SQP method with qrqp.
"""

from __future__ import annotations

import csv
import dataclasses
import io
import math
import time
from collections.abc import Callable, Mapping, Sequence
from pathlib import Path
from typing import Any

import mujoco
import numpy as np
import rerun as rr

from twolink_mj.control.baselines import computed_torque_pd, lq_controller, one_step_clipped
from twolink_mj.control.design import JointDesign
from twolink_mj.control.log import ControlRecord
from twolink_mj.control.mpc_problem import MPCSpec
from twolink_mj.control.mpc_qp import ConstrainedMPC
from twolink_mj.control.nmpc import NMPCSpec, NonlinearMPC
from twolink_mj.errors import ConfigError, Interrupted, SimulationDiverged
from twolink_mj.plant.params import ArmParams
from twolink_mj.plant.torque_box import TorqueLimits, limit_label, limited_model
from twolink_mj.runs.config import PAPER_Q0, PAPER_QD, paper_joints
from twolink_mj.runs.folder import atomic_write
from twolink_mj.sim.closed_loop import simulate
from twolink_mj.sim.metrics import BAND_REFERENCES, BandReference, RunMetrics, run_metrics
from twolink_mj.sim.trajectory import InitialState, Trajectory
from twolink_mj.validate import pair, positive
from twolink_mj.viz.recording import APPLICATION_ID, TIMELINE, log_trajectory

# The multi-step MPC of the comparison: a 1 s horizon of 50 ms steps, three moves. Tuned so that
# without limits it is about as fast and uses about as much torque as the paper's design
# (settles in 0.77 s vs 0.73 s, peak 143 vs 120 N m on the paper's maneuver).
DEFAULT_MPC = MPCSpec(
    horizon=20, control_horizon=3, step=0.05, q_e=1.0, q_d=0.02, p_e=1.0, p_d=0.02, r=3e-3
)
DEFAULT_LIMITS: tuple[float | None, ...] = (50.0, 100.0, 200.0, None)
DEFAULT_DURATION = 4.0


@dataclasses.dataclass(frozen=True)
class Maneuver:
    """A point-to-point move.

    Attributes:
        name: short name for tables and recordings.
        q0: initial angles [rad], (2,).
        q_target: desired angles θd [rad], (2,).
        description: one line for the README and --help.
    """

    name: str
    q0: tuple[float, float]
    q_target: tuple[float, float]
    description: str = ""

    def __post_init__(self) -> None:
        object.__setattr__(self, "q0", pair("q0", self.q0))
        object.__setattr__(self, "q_target", pair("q_target", self.q_target))
        if any(a == b for a, b in zip(self.q0, self.q_target, strict=True)):
            raise ConfigError(
                f"maneuver {self.name!r}: each joint must move (q0 = {self.q0}, "
                f"qd = {self.q_target}); a zero step has no settling time or overshoot"
            )


MANEUVERS: dict[str, Maneuver] = {
    m.name: m
    for m in (
        Maneuver("paper", PAPER_Q0, PAPER_QD, "the paper's (pi/2, -pi/2) -> (-pi/2, pi/2)"),
        Maneuver(
            "asymmetric", (0.3, 0.2), (1.2, -0.8), "(0.3, 0.2) -> (1.2, -0.8): rates not mirrored"
        ),
        Maneuver(
            "swing_up", (math.pi, 0.0), (0.2, -0.4), "hanging (pi, 0) -> near upright (0.2, -0.4)"
        ),
        Maneuver(
            "small", (0.2, -0.1), (0.4, 0.1), "(0.2, -0.1) -> (0.4, 0.1): limits never active"
        ),
    )
}


@dataclasses.dataclass(frozen=True)
class CompareSettings:
    """Tuning shared by the runs of one comparison.

    Attributes:
        joints: the paper's one-step design of each joint (``one_step``, ``mpc_n1``).
        mpc: the multi-step MPC (``mpc``, ``mpc_pred``).
        nmpc: the nonlinear MPC (``nmpc``).
        duration: simulated time of each run [s].
        band: settling band, relative.
        band_reference: what the band is relative to.
    """

    joints: tuple[JointDesign, JointDesign] = dataclasses.field(default_factory=paper_joints)
    mpc: MPCSpec = DEFAULT_MPC
    nmpc: NMPCSpec = dataclasses.field(default_factory=NMPCSpec)
    duration: float = DEFAULT_DURATION
    band: float = 0.05
    band_reference: BandReference = "step"

    def __post_init__(self) -> None:
        positive("duration", self.duration)
        positive("band", self.band)
        if self.band_reference not in BAND_REFERENCES:
            raise ConfigError(f"band_reference = {self.band_reference!r}; valid: {BAND_REFERENCES}")

    def as_dict(self) -> dict[str, object]:
        """JSON-ready form."""
        return {
            "joints": [j.as_dict() for j in self.joints],
            "mpc": self.mpc.as_dict(),
            "nmpc": self.nmpc.as_dict(),
            "duration_s": self.duration,
            "band": self.band,
            "band_reference": self.band_reference,
        }


# A factory returns a controller of the simulation's protocol that also keeps a ``log``.
ControllerFactory = Callable[[ArmParams, Maneuver, "TorqueLimits | None", CompareSettings], Any]


@dataclasses.dataclass(frozen=True)
class ControllerEntry:
    """A controller of the comparison.

    Attributes:
        name: short name.
        description: one line.
        build: makes the controller for (params, maneuver, limits, settings).
        period: its control period [s] given (settings, timestep); None means every step.
    """

    name: str
    description: str
    build: ControllerFactory
    period: Callable[[CompareSettings], float] | None = None


def _nmpc_period(settings: CompareSettings) -> float:
    return settings.nmpc.period


CONTROLLERS: dict[str, ControllerEntry] = {
    e.name: e
    for e in (
        ControllerEntry(
            "one_step",
            "paper's one-step MPC, torque clipped",
            lambda p, m, lim, s: one_step_clipped(p, s.joints, m.q_target, tau_max=lim),
        ),
        ControllerEntry(
            "mpc_n1",
            "paper's one-step MPC as a QP with the torque box",
            lambda p, m, lim, s: ConstrainedMPC(
                p, MPCSpec.paper(s.joints[0]), m.q_target, tau_max=lim
            ),
        ),
        ControllerEntry(
            "mpc",
            "N-step MPC, box frozen at the current state",
            lambda p, m, lim, s: ConstrainedMPC(p, s.mpc, m.q_target, tau_max=lim),
        ),
        ControllerEntry(
            "mpc_pred",
            "N-step MPC, box along the predicted trajectory",
            lambda p, m, lim, s: ConstrainedMPC(
                p, s.mpc, m.q_target, tau_max=lim, constraints="predicted"
            ),
        ),
        ControllerEntry(
            "lq",
            "LQ on the linearized arm, clipped",
            lambda p, m, lim, s: lq_controller(p, m.q_target, tau_max=lim),
        ),
        ControllerEntry(
            "ct_pd",
            "computed-torque PD (critically damped), clipped",
            lambda p, m, lim, s: computed_torque_pd(p, m.q_target, tau_max=lim),
        ),
        ControllerEntry(
            "nmpc",
            "nonlinear MPC, CasADi + IPOPT multiple shooting",
            lambda p, m, lim, s: NonlinearMPC(p, m.q_target, spec=s.nmpc, tau_max=lim),
            period=_nmpc_period,
        ),
        ControllerEntry(
            "nmpc_sqp",
            "nonlinear MPC, CasADi SQP (qrqp) multiple shooting",
            lambda p, m, lim, s: NonlinearMPC(
                p, m.q_target, spec=dataclasses.replace(s.nmpc, solver="sqp"), tau_max=lim
            ),
            period=_nmpc_period,
        ),
    )
}


@dataclasses.dataclass(frozen=True)
class CompareRun:
    """One run of the comparison.

    Attributes:
        maneuver: the move.
        limits: the torque box of plant and controller, or None.
        controller: the controller's name in ``CONTROLLERS``.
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
    """

    maneuver: str
    limit: str
    controller: str
    status: str
    settling: tuple[float, float]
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
    return RunSummary(
        maneuver=run.maneuver.name,
        limit=limit_label(run.limits),
        controller=run.controller,
        status=run.status,
        settling=(m1.settling_time, m2.settling_time),
        overshoot_pct=(m1.overshoot_pct, m2.overshoot_pct),
        peak_tau=tuple(float(x) for x in np.max(np.abs(traj.tau_applied), axis=0)),  # type: ignore[arg-type]
        violation_cmd=v_cmd,
        violation_applied=v_app,
        at_limit_pct=at_limit,
        failures=rec.failures(),
        compute_median_us=float(np.median(us)) if rec.n else float("nan"),
        compute_p99_us=float(np.percentile(us, 99)) if rec.n else float("nan"),
        period_ms=1e3 * traj.timestep * traj.control_every,
        final_error=float(np.max(final)),
    )


def run_one(
    base: mujoco.MjModel,
    maneuver: Maneuver,
    limits: TorqueLimits | None,
    controller: str,
    settings: CompareSettings,
    *,
    model_path: str | Path | None = None,
    plant: mujoco.MjModel | None = None,
) -> CompareRun:
    """Run one controller on one maneuver under one limit.

    Args:
        base: the unlimited plant (options such as gravity already applied).
        maneuver: the move.
        limits: the torque box, or None.
        controller: a name in ``CONTROLLERS``.
        settings: shared tuning.
        model_path: the MJCF ``base`` came from (for the limited copy).
        plant: the limited plant, if already built.
    """
    if controller not in CONTROLLERS:
        raise ConfigError(f"controller {controller!r}; valid: {sorted(CONTROLLERS)}")
    entry = CONTROLLERS[controller]
    model = plant if plant is not None else limited_model(limits, base=base, path=model_path)
    params = ArmParams.from_model(model)
    ctrl = entry.build(params, maneuver, limits, settings)
    every = 1
    if entry.period is not None:
        every = NMPCSpec(period=entry.period(settings)).control_every(model.opt.timestep)
    start = time.perf_counter()
    status = "complete"
    try:
        traj = simulate(
            model,
            ctrl,
            InitialState(maneuver.q0),
            duration=settings.duration,
            target=maneuver.q_target,
            control_every=every,
        )
    except SimulationDiverged as exc:
        traj, status = exc.trajectory, "diverged"
    wall = time.perf_counter() - start
    record = ctrl.control_record()
    metrics = run_metrics(traj, band=settings.band, reference=settings.band_reference)
    return CompareRun(maneuver, limits, controller, traj, record, metrics, status, wall)


def parse_limits(values: Sequence[str | float | None]) -> tuple[TorqueLimits | None, ...]:
    """Limits from numbers [N m] or ``"none"``; both joints get the same limit.

    Raises:
        ConfigError: on a value that is neither ``"none"`` nor a positive number.
    """
    out: list[TorqueLimits | None] = []
    for v in values:
        if v is None or (isinstance(v, str) and v.strip().lower() == "none"):
            out.append(None)
            continue
        try:
            x = float(v)
        except ValueError:
            raise ConfigError(f"torque limit {v!r}: give a number of N m > 0, or 'none'") from None
        out.append(TorqueLimits((x, x)))
    if not out:
        raise ConfigError("give at least one torque limit")
    return tuple(out)


def select(names: Sequence[str], registry: Mapping[str, object], what: str) -> tuple[str, ...]:
    """Names checked against a registry, order kept, duplicates dropped.

    Raises:
        ConfigError: naming an unknown entry and the valid ones.
    """
    unknown = [n for n in names if n not in registry]
    if unknown:
        raise ConfigError(f"unknown {what} {unknown}; valid: {list(registry)}")
    if not names:
        raise ConfigError(f"give at least one {what}; valid: {list(registry)}")
    return tuple(dict.fromkeys(names))


def run_comparison(
    base: mujoco.MjModel,
    *,
    maneuvers: Sequence[str],
    limits: Sequence[TorqueLimits | None],
    controllers: Sequence[str],
    settings: CompareSettings,
    model_path: str | Path | None = None,
    progress: Callable[[int, int, CompareRun], None] | None = None,
) -> list[CompareRun]:
    """Every controller on every maneuver under every limit, in that nesting.

    Raises:
        Interrupted: on Ctrl-C; ``trajectory`` holds the runs finished so far.
    """
    chosen_m = select(maneuvers, MANEUVERS, "maneuver")
    chosen_c = select(controllers, CONTROLLERS, "controller")
    total = len(chosen_m) * len(limits) * len(chosen_c)
    runs: list[CompareRun] = []
    try:
        for m_name in chosen_m:
            for lim in limits:
                plant = limited_model(lim, base=base, path=model_path)
                for c_name in chosen_c:
                    run = run_one(
                        base,
                        MANEUVERS[m_name],
                        lim,
                        c_name,
                        settings,
                        model_path=model_path,
                        plant=plant,
                    )
                    runs.append(run)
                    if progress is not None:
                        progress(len(runs), total, run)
    except (KeyboardInterrupt, Interrupted):
        raise Interrupted(f"interrupted after {len(runs)} of {total} runs", runs) from None
    return runs


# -- the table ---------------------------------------------------------------------------------

COLUMNS = (
    ("maneuver", "maneuver", ""),
    ("limit", "τmax [N·m]", ""),
    ("controller", "controller", ""),
    ("status", "status", ""),
    ("settle1", "settle 1 [s]", ".3f"),
    ("settle2", "settle 2 [s]", ".3f"),
    ("overshoot1", "OS 1 [%]", ".2f"),
    ("overshoot2", "OS 2 [%]", ".2f"),
    ("peak_tau1", "peak τ1 (abs) [N·m]", ".1f"),
    ("peak_tau2", "peak τ2 (abs) [N·m]", ".1f"),
    ("violation_cmd", "viol. cmd [N·m]", ".1e"),
    ("violation_applied", "viol. applied [N·m]", ".1e"),
    ("at_limit_pct", "at limit [% calls]", ".1f"),
    ("failures", "solver failures", "d"),
    ("compute_median_us", "compute median [µs]", ".1f"),
    ("compute_p99_us", "compute p99 [µs]", ".1f"),
    ("period_ms", "period [ms]", "g"),
    ("final_error", "final error (abs) [rad]", ".1e"),
)


def row_values(s: RunSummary) -> dict[str, object]:
    """A summary as the flat columns of the table."""
    return {
        "maneuver": s.maneuver,
        "limit": s.limit,
        "controller": s.controller,
        "status": s.status,
        "settle1": s.settling[0],
        "settle2": s.settling[1],
        "overshoot1": s.overshoot_pct[0],
        "overshoot2": s.overshoot_pct[1],
        "peak_tau1": s.peak_tau[0],
        "peak_tau2": s.peak_tau[1],
        "violation_cmd": s.violation_cmd,
        "violation_applied": s.violation_applied,
        "at_limit_pct": s.at_limit_pct,
        "failures": s.failures,
        "compute_median_us": s.compute_median_us,
        "compute_p99_us": s.compute_p99_us,
        "period_ms": s.period_ms,
        "final_error": s.final_error,
    }


def _fmt(value: object, spec: str) -> str:
    if isinstance(value, float) and not math.isfinite(value):
        return "—"
    return format(value, spec) if spec else str(value)


def table_markdown(summaries: Sequence[RunSummary]) -> str:
    """The comparison as a Markdown table ("—": did not settle, or no limit)."""
    head = "| " + " | ".join(c[1] for c in COLUMNS) + " |"
    rule = "|" + "|".join("---" if not c[2] else "---:" for c in COLUMNS) + "|"
    lines = [head, rule]
    for s in summaries:
        vals = row_values(s)
        lines.append("| " + " | ".join(_fmt(vals[k], f) for k, _, f in COLUMNS) + " |")
    return "\n".join(lines) + "\n"


def table_csv(summaries: Sequence[RunSummary]) -> str:
    """The comparison as CSV, full precision, empty cells for NaN."""
    buf = io.StringIO()
    writer = csv.writer(buf, lineterminator="\n")
    writer.writerow([c[0] for c in COLUMNS])
    for s in summaries:
        vals = row_values(s)
        writer.writerow(
            [
                "" if isinstance(v, float) and not math.isfinite(v) else v
                for v in (vals[c[0]] for c in COLUMNS)
            ]
        )
    return buf.getvalue()


# -- the recording -----------------------------------------------------------------------------


# The recording keeps one row in this many of each trajectory (10 ms at the MJCF's 1 ms step):
# 128 runs at full rate make a 130 MB file, and 10 ms still resolves every transient here.
RECORDING_STRIDE = 10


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


def log_run(rec: rr.RecordingStream, run: CompareRun, *, stride: int = RECORDING_STRIDE) -> None:
    """Log one run under ``runs/<maneuver>/tau_<limit>/<controller>/``.

    The trajectory's series and the applied torques, one row in ``stride``; the controller's
    compute time [µs] and its at-limit and fallback flags at every call, since a 1 ms
    controller's compute-time spikes are what its p99 is made of.
    """
    prefix = f"runs/{run.name}/"
    traj, record = run.trajectory, run.record
    light = decimated(traj, stride)
    log_trajectory(rec, light, prefix=prefix)
    n_calls = min(record.n, (traj.n - 1) // traj.control_every + 1)
    rows = [rr.TimeColumn(TIMELINE, duration=light.t)]
    calls = [rr.TimeColumn(TIMELINE, duration=traj.t[:: traj.control_every][:n_calls])]
    series = [
        ("plots/tau_applied/joint1", rows, light.tau_applied[:, 0]),
        ("plots/tau_applied/joint2", rows, light.tau_applied[:, 1]),
        ("plots/compute_us", calls, 1e6 * record.compute_s[:n_calls]),
        ("plots/at_limit", calls, np.any(record.at_limit[:n_calls], axis=1).astype(float)),
        ("plots/fallback", calls, record.fallback[:n_calls].astype(float)),
    ]
    for path, index, values in series:
        rr.send_columns(
            f"{prefix}{path}",
            indexes=index,
            columns=rr.Scalars.columns(scalars=np.asarray(values, dtype=float)),
            recording=rec,
        )


def write_compare_recording(
    path: str | Path, runs: Sequence[CompareRun], *, stride: int = RECORDING_STRIDE
) -> Path:
    """All runs in one ``.rrd`` on one timeline, written atomically.

    Args:
        path: the file.
        runs: the comparison's runs.
        stride: trajectory rows kept per logged row (the controller series keep every call).
    """

    def write(tmp: Path) -> None:
        rec = rr.RecordingStream(APPLICATION_ID)
        rec.save(tmp)
        for run in runs:
            log_run(rec, run, stride=stride)
        rec.flush()
        rec.disconnect()

    return atomic_write(Path(path), write)
