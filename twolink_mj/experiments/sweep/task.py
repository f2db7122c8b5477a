"""One unit of a sweep's work: a batch of samples for one controller under one torque limit.

A :class:`SweepTask` is small and picklable, so that any executor (this process, a process
pool, a Dask cluster) can run it with :func:`run_task`. Each sample becomes a plant (the MJCF
through :meth:`PlantOptions.build <twolink_mj.plant.options.PlantOptions.build>`, perturbed,
cached per MJCF version: samples that share their plant share one compiled model), a
controller built on the NOMINAL model (the unedited MJCF) by the catalogue's factory, and a
closed-loop run; its row holds every varied value, the status and every metric. Controllers
of the batch protocol (``reset_batch``/``control_batch``: the closed-form ``one_step``,
``lq``, ``ct_pd``, and a user's that has it) run their whole batch at once in the batch
engine; the others run one sample after another in the scalar loop.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Mapping, Sequence
from typing import Any

import mujoco

from twolink_mj.control.batch import has_batch
from twolink_mj.errors import SimulationDiverged, TwolinkError
from twolink_mj.experiments.catalog.controllers import CompareSettings, ControllerEntry
from twolink_mj.experiments.catalog.maneuvers import Maneuver
from twolink_mj.experiments.sweep.batched import run_batched
from twolink_mj.experiments.sweep.sample import SampleSetup, sample_seed
from twolink_mj.plant.builder import model_spec
from twolink_mj.plant.options import PlantOptions
from twolink_mj.plant.perturbation import PLANT_KEYS, PlantPerturbation
from twolink_mj.plant.torque_box import TorqueLimits, limit_label
from twolink_mj.runs.config import paper_joints
from twolink_mj.sim.closed_loop import simulate
from twolink_mj.sim.disturbance import Disturbances
from twolink_mj.sim.metrics import RunMetrics, run_metrics
from twolink_mj.sim.trajectory import InitialState, Trajectory
from twolink_mj.validate import whole

# The metrics of each joint that go into a row, as ``<name>_<joint>``.
JOINT_METRICS = (
    "settled",
    "settling_time",
    "offset",
    "final_error",
    "iae",
    "overshoot",
    "peak_tau",
    "time_at_limit",
    "hunting",
    "drift_rate",
)
_FLAGS = ("settled", "hunting")


@dataclasses.dataclass(frozen=True)
class SweepSettings:
    """What every sample of a sweep shares.

    Attributes:
        maneuver: the move (a sample's q0_*/qd_* override it).
        compare: duration, band, and the controllers' tuning (w0/zeta/mpc_* override it).
        model_path: the MJCF; None for ``models/twolink.xml``.
        gravity: nominal g [m/s^2] of plant and controller; None keeps the MJCF's.
        timestep: physics timestep [s]; None keeps the MJCF's.
        integrator: integrator name; None keeps the MJCF's.
        control_every: control period in physics steps of the controllers without a period of
            their own (the NMPC keeps its own); ``delay`` counts these periods.
        plant: fixed plant edits of every sample (a sample's plant keys override them).
        disturbances: fixed disturbances of every sample (a sample's keys override them).
        seed: the sweep's seed; each sample's noise seed derives from it and the sample id.
    """

    maneuver: Maneuver
    compare: CompareSettings = dataclasses.field(default_factory=CompareSettings)
    model_path: str | None = None
    gravity: float | None = None
    timestep: float | None = None
    integrator: str | None = None
    control_every: int = 1
    plant: PlantPerturbation = PlantPerturbation()
    disturbances: Disturbances = Disturbances()
    seed: int = 0

    def __post_init__(self) -> None:
        whole("control_every", self.control_every)
        _ = self.options  # checks model_path, gravity, timestep and integrator

    @property
    def options(self) -> PlantOptions:
        """The plant's options: ``model_path``, ``gravity``, ``timestep``, ``integrator``."""
        return PlantOptions(self.model_path, self.gravity, self.timestep, self.integrator)


@dataclasses.dataclass(frozen=True)
class SweepTask:
    """A batch of samples for one controller and one torque limit.

    Attributes:
        index: the task's number in the sweep (its part file).
        controller: the catalogue's entry (a built-in, or a user's controller by its spec).
        limits: the torque box, or None (a sample's ``tau_max`` overrides it).
        keys: the varied keys.
        samples: the sample ids, (m,).
        values: the varied values, (m, len(keys)).
        settings: what the samples share.
    """

    index: int
    controller: ControllerEntry
    limits: TorqueLimits | None
    keys: tuple[str, ...]
    samples: tuple[int, ...]
    values: tuple[tuple[float, ...], ...]
    settings: SweepSettings


def setup(
    settings: SweepSettings,
    controller: ControllerEntry,
    limits: TorqueLimits | None,
    values: Mapping[str, float],
    sample: int,
) -> SampleSetup:
    """Resolve one sample: its plant, its controller (on the nominal model), its run options.

    Raises:
        ConfigError, ModelError: a value the plant or the controller refuses.
    """
    plant_values = dict(settings.plant.values)
    plant_values.update({k: v for k, v in values.items() if k in PLANT_KEYS})
    perturbation = PlantPerturbation.of(plant_values)
    if "tau_max" in values:
        limits = TorqueLimits((values["tau_max"], values["tau_max"]))
    d = settings.disturbances
    disturbances = Disturbances(
        q_noise=values.get("q_noise", d.q_noise),
        qdot_noise=values.get("qdot_noise", d.qdot_noise),
        quantization=values.get("quantization", d.quantization),
        delay=int(values.get("delay", d.delay)),
        torque=d.torque,
    )
    m = settings.maneuver
    q0 = (values.get("q0_1", m.q0[0]), values.get("q0_2", m.q0[1]))
    qd = (values.get("qd_1", m.q_target[0]), values.get("qd_2", m.q_target[1]))
    maneuver = Maneuver(m.name, q0, qd, m.description)
    compare = settings.compare
    if "w0" in values or "zeta" in values:
        design = compare.joints[0]
        w0 = values.get("w0", design.w0)
        zeta = values.get("zeta", design.zeta)
        compare = dataclasses.replace(compare, joints=paper_joints(w0, zeta))  # type: ignore[arg-type]
    if any(k in values for k in ("mpc_q_e", "mpc_q_d", "mpc_r")):
        mpc = compare.mpc
        mpc = dataclasses.replace(
            mpc,
            q_e=values.get("mpc_q_e", mpc.q_e),
            q_d=values.get("mpc_q_d", mpc.q_d),
            r=values.get("mpc_r", mpc.r),
        )
        compare = dataclasses.replace(compare, mpc=mpc)
    plant = settings.options.build(perturbation=perturbation, limits=limits)
    nominal = settings.options.nominal()
    entry = controller
    timestep = float(plant.opt.timestep)
    every = entry.control_every(compare, timestep, settings.control_every)
    ctrl = entry.build(
        nominal, maneuver.q_target, limits, compare, timestep=timestep, control_every=every
    )
    return SampleSetup(
        plant=plant,
        controller=ctrl,
        initial=InitialState(q0),
        target=qd,
        limits=limits,
        disturbances=disturbances,
        control_every=every,
        seed=sample_seed(settings.seed, sample),
    )


def run_sample(settings: SweepSettings, s: SampleSetup) -> tuple[Trajectory, str]:
    """The scalar closed loop of one resolved sample: (trajectory, status)."""
    try:
        traj = simulate(
            s.plant,
            s.controller,
            s.initial,
            duration=settings.compare.duration,
            target=s.target,
            control_every=s.control_every,
            disturbances=s.disturbances,
            seed=s.seed,
        )
        return traj, "complete"
    except SimulationDiverged as exc:
        return exc.trajectory, "diverged"


def metrics_row(
    settings: SweepSettings,
    traj: Trajectory,
    status: str,
    limits: TorqueLimits | None,
) -> dict[str, Any]:
    """The status and metric columns of a row."""
    m: RunMetrics = run_metrics(
        traj,
        band=settings.compare.band,
        reference=settings.compare.band_reference,
        limits=limits,
        diverged=status == "diverged",
    )
    row: dict[str, Any] = {"status": status, "diverged": bool(m.diverged), "error": ""}
    for j, joint in enumerate(m.joints, start=1):
        for name in JOINT_METRICS:
            value = getattr(joint, name)
            row[f"{name}_{j}"] = bool(value) if name in _FLAGS else float(value)
    row["settled"] = bool(row["settled_1"] and row["settled_2"] and status == "complete")
    row["iae"] = row["iae_1"] + row["iae_2"]
    row["max_offset"] = max(abs(row["offset_1"]), abs(row["offset_2"]))
    row["peak_tau"] = max(row["peak_tau_1"], row["peak_tau_2"])
    return row


def failed_row(message: str) -> dict[str, Any]:
    """The row of a sample that could not run (a value its plant or controller refused)."""
    row: dict[str, Any] = {"status": "error", "diverged": False, "error": message}
    for j in (1, 2):
        for name in JOINT_METRICS:
            row[f"{name}_{j}"] = False if name in _FLAGS else math.nan
    row.update(settled=False, iae=math.nan, max_offset=math.nan, peak_tau=math.nan)
    return row


def nominal_plant(settings: SweepSettings) -> mujoco.MjModel:
    """The sweep's plant without a sample's edits (for its timestep and options)."""
    return settings.options.build()


def batchable(entry: ControllerEntry, settings: SweepSettings) -> bool:
    """Whether the entry's controller implements the batch protocol (one built to ask).

    It is built on the nominal arm for the sweep's maneuver; a factory that fails here fails
    again per sample, where its rows say why, so the answer is then False.
    """
    timestep = float(nominal_plant(settings).opt.timestep)
    try:
        ctrl = entry.build(
            settings.options.nominal(),
            settings.maneuver.q_target,
            None,
            settings.compare,
            timestep=timestep,
            control_every=entry.control_every(settings.compare, timestep, settings.control_every),
        )
    except TwolinkError:
        return False
    return has_batch(ctrl)


def _shared(setups: Sequence[SampleSetup]) -> list[SampleSetup]:
    """The setups with one controller object per (target, box, period) where it cannot stack.

    A controller of the batch protocol built twice from the same arguments is the same law,
    and one object runs all its arms in one ``control_batch`` call (the closed-form laws
    instead stack their objects into one law, arm by arm).
    """
    if not setups or getattr(type(setups[0].controller), "stack", None) is not None:
        return list(setups)
    first: dict[tuple[Any, ...], Any] = {}
    out = []
    for s in setups:
        key = (s.target, s.limits, s.control_every)
        out.append(dataclasses.replace(s, controller=first.setdefault(key, s.controller)))
    return out


def run_task(task: SweepTask) -> list[dict[str, Any]]:
    """Run a task's samples; one row per sample, in the task's order."""
    settings = task.settings
    rows: list[dict[str, Any] | None] = [None] * len(task.samples)
    setups: list[tuple[int, SampleSetup]] = []
    labels: list[str] = []  # the limit each sample runs under (its tau_max, if varied)
    for i, (sample, vals) in enumerate(zip(task.samples, task.values, strict=True)):
        values = dict(zip(task.keys, vals, strict=True))
        tau = values.get("tau_max")
        labels.append(limit_label(task.limits if tau is None else TorqueLimits((tau, tau))))
        try:
            setups.append((i, setup(settings, task.controller, task.limits, values, sample)))
        except TwolinkError as exc:
            rows[i] = failed_row(str(exc))
    if setups and all(has_batch(s.controller) for _, s in setups):
        results = run_batched(
            _shared([s for _, s in setups]),
            duration=settings.compare.duration,
            spec=model_spec(settings.model_path),
        )
    else:
        results = [run_sample(settings, s) for _, s in setups]
    for (i, s), (traj, status) in zip(setups, results, strict=True):
        rows[i] = metrics_row(settings, traj, status, s.limits)
    out = []
    for sample, vals, row, label in zip(task.samples, task.values, rows, labels, strict=True):
        assert row is not None
        head = {"controller": task.controller.name, "limit": label}
        out.append(
            {"sample": int(sample), **head, **dict(zip(task.keys, vals, strict=True)), **row}
        )
    return out
