"""One closed-loop run, described by a frozen config and executed from it.

A :class:`RunConfig` carries every parameter of a run; :func:`execute` builds the plant (the
MJCF with the run's perturbations, :func:`~twolink_mj.plant.builder.build_plant`), builds the
controller on the *nominal* model (the unperturbed MJCF,
:func:`~twolink_mj.plant.builder.nominal_params`) and simulates with the run's disturbances.
``twolink simulate`` and the paper's reproduction run through here, so a run folder's manifest
always means the same. The comparison and the sweep build their runs from the catalogue
(:mod:`twolink_mj.experiments.catalog`) instead, their plants through the same cached
:class:`~twolink_mj.plant.options.PlantOptions`.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable
from typing import Any

import mujoco
import numpy as np
from numpy.typing import NDArray

from twolink_mj.control.design import ZETA_PAPER, JointDesign, design_from_spec
from twolink_mj.control.factory import RunSettings
from twolink_mj.control.paper_mpc import FeedbackLinearizedMPC
from twolink_mj.control.reference import Reference, start_state
from twolink_mj.control.spec import ControllerSpec, build
from twolink_mj.errors import ConfigError
from twolink_mj.plant.dynamics import CORIOLIS_VARIANTS, CoriolisVariant
from twolink_mj.plant.options import PlantOptions
from twolink_mj.plant.params import ArmParams
from twolink_mj.plant.perturbation import PlantPerturbation
from twolink_mj.plant.torque_box import TorqueLimits
from twolink_mj.runs.choices import PAPER_DURATION as PAPER_DURATION
from twolink_mj.runs.choices import PAPER_Q0 as PAPER_Q0
from twolink_mj.runs.choices import PAPER_QD as PAPER_QD
from twolink_mj.runs.choices import PAPER_W0 as PAPER_W0
from twolink_mj.sim.closed_loop import HOLDS, Hold, simulate
from twolink_mj.sim.disturbance import Disturbances
from twolink_mj.sim.linear_reference import linear_loop_of
from twolink_mj.sim.metrics import BAND_REFERENCES, BandReference, RunMetrics, run_metrics
from twolink_mj.sim.trajectory import InitialState, Trajectory
from twolink_mj.validate import non_negative, one_of, pair, positive, whole

Array = NDArray[np.float64]


def paper_joints(w0: float = PAPER_W0, zeta: float = ZETA_PAPER) -> tuple[JointDesign, JointDesign]:
    """Both joints designed alike from (w0 [rad/s], ζ), as in the paper."""
    d = design_from_spec(w0, zeta)
    return d, d


@dataclasses.dataclass(frozen=True)
class RunConfig:
    """Every parameter of one closed-loop run.

    Attributes:
        joints: the one-step MPC design of joint 1 and joint 2.
        q0: initial angles [rad], (2,).
        qdot0: initial rates [rad/s], (2,).
        q_target: desired angles θd [rad], (2,).
        duration: simulated time [s].
        model_path: MJCF file, or None for ``models/twolink.xml``.
        gravity: g [m/s^2] of the controller's model and of the plant (unless ``plant``
            changes the plant's); None keeps the MJCF's.
        timestep: physics timestep [s]; None keeps the MJCF's.
        integrator: MuJoCo integrator name; None keeps the MJCF's.
        control_every: control period in physics steps.
        hold: what is held between control instants (``"torque"`` or ``"synthetic"``).
        coriolis: C vector used by the controller (``"lagrangian"`` or ``"printed"``).
        q_noise_std: measurement noise on the angles [rad] (kept for compatibility: the same
            as ``disturbances.q_noise``; give it one way only).
        seed: seed of all randomness in the run.
        band: settling band, relative (0.05 = ±5 %).
        band_reference: what the band is relative to (``"step"`` or ``"final"``).
        plant: edits of the plant that the controller does not know; empty: none.
        disturbances: noise, quantization, delay, external torque; empty: none.
        reference: a moving θd(t) (:mod:`twolink_mj.control.reference`), tracked by the
            paper's law re-derived for it (:func:`~twolink_mj.control.tracking.one_step_tracking`);
            None: the set point ``q_target``.
        transient: tracking errors count from this time [s] (with ``reference``).
        limits: the torque box of the plant's motors, also given to ``controller_spec``'s
            factory; None: no box. (The paper's controller does not clip.)
        controller_spec: a controller named by a spec (:mod:`twolink_mj.control.spec`), built
            by its factory on the nominal model; None: the paper's controller of ``joints``.
    """

    joints: tuple[JointDesign, JointDesign] = dataclasses.field(default_factory=paper_joints)
    q0: tuple[float, float] = PAPER_Q0
    qdot0: tuple[float, float] = (0.0, 0.0)
    q_target: tuple[float, float] = PAPER_QD
    duration: float = PAPER_DURATION
    model_path: str | None = None
    gravity: float | None = None
    timestep: float | None = None
    integrator: str | None = None
    control_every: int = 1
    hold: Hold = "torque"
    coriolis: CoriolisVariant = "lagrangian"
    q_noise_std: float = 0.0
    seed: int = 0
    band: float = 0.05
    band_reference: BandReference = "step"
    plant: PlantPerturbation = dataclasses.field(default_factory=PlantPerturbation)
    disturbances: Disturbances = dataclasses.field(default_factory=Disturbances)
    reference: Reference | None = None
    transient: float = 0.0
    limits: TorqueLimits | None = None
    controller_spec: ControllerSpec | None = None

    def __post_init__(self) -> None:
        if self.reference is not None and not isinstance(self.reference, Reference):
            raise ConfigError(f"reference = {self.reference!r} must be a Reference or None")
        if self.limits is not None and not isinstance(self.limits, TorqueLimits):
            raise ConfigError(f"limits = {self.limits!r} must be a TorqueLimits or None")
        if self.controller_spec is not None and not isinstance(
            self.controller_spec, ControllerSpec
        ):
            raise ConfigError(
                f"controller_spec = {self.controller_spec!r} must be a ControllerSpec"
            )
        if self.reference is not None and self.coriolis != "lagrangian":
            raise ConfigError(
                f"coriolis = {self.coriolis!r} with a reference: the tracking law uses the "
                "derived (lagrangian) C only"
            )
        non_negative("transient", self.transient)
        if len(self.joints) != 2 or not all(isinstance(j, JointDesign) for j in self.joints):
            raise ConfigError("joints must be two JointDesign objects, one per joint")
        for name in ("q0", "qdot0", "q_target"):
            object.__setattr__(self, name, pair(name, getattr(self, name)))
        positive("duration", self.duration)
        positive("band", self.band)
        non_negative("q_noise_std", self.q_noise_std)
        whole("seed", self.seed, 0)
        _ = self.options  # checks model_path, gravity, timestep and integrator
        whole("control_every", self.control_every)
        one_of("hold", self.hold, HOLDS)
        one_of("coriolis", self.coriolis, CORIOLIS_VARIANTS)
        one_of("band_reference", self.band_reference, BAND_REFERENCES)
        if not isinstance(self.plant, PlantPerturbation):
            raise ConfigError(f"plant = {self.plant!r} must be a PlantPerturbation")
        if not isinstance(self.disturbances, Disturbances):
            raise ConfigError(f"disturbances = {self.disturbances!r} must be a Disturbances")
        if self.q_noise_std > 0 and self.disturbances.q_noise > 0:
            raise ConfigError(
                f"q_noise_std = {self.q_noise_std:g} and disturbances.q_noise = "
                f"{self.disturbances.q_noise:g} both given: give the angle noise once"
            )

    @property
    def measurement(self) -> Disturbances:
        """The run's disturbances with ``q_noise_std`` folded in (what :func:`simulate` gets)."""
        if self.q_noise_std > 0:
            return dataclasses.replace(self.disturbances, q_noise=self.q_noise_std)
        return self.disturbances

    @property
    def options(self) -> PlantOptions:
        """The plant's options: ``model_path``, ``gravity``, ``timestep``, ``integrator``."""
        return PlantOptions(self.model_path, self.gravity, self.timestep, self.integrator)

    def load(self) -> mujoco.MjModel:
        """The plant for this run: the MJCF with its perturbations and overrides, checked.

        Cached per MJCF version (:func:`~twolink_mj.plant.builder.build_plant`): the model is
        shared, do not edit it.
        """
        return self.options.build(perturbation=self.plant, limits=self.limits)

    def nominal(self) -> ArmParams:
        """The controller's model: the unperturbed MJCF under the run's nominal g."""
        return self.options.nominal()

    def controller(self, model: mujoco.MjModel | None = None) -> Any:
        """The run's controller on the nominal model (:meth:`nominal`).

        The ``controller_spec``'s factory's, or else the paper's controller (with a
        ``reference``, its tracking law :func:`~twolink_mj.control.tracking.one_step_tracking`).

        Args:
            model: the plant, for its timestep (the controller does not know a perturbed
                plant); None: the timestep of :meth:`load`'s.

        Raises:
            ConfigError: a bad design, or a spec whose factory fails.
        """
        if self.controller_spec is not None:
            dt = float((model if model is not None else self.load()).opt.timestep)
            run = RunSettings(period=self.control_every * dt, timestep=dt)
            target = self.q_target if self.reference is None else self.reference
            return build(self.controller_spec, self.nominal(), target, self.limits, run)
        if self.reference is not None:
            # Imported here: control.tracking brings in OSQP and scipy.sparse (its PreviewMPC),
            # which a step run does not need.
            from twolink_mj.control.tracking import one_step_tracking

            return one_step_tracking(self.nominal(), self.joints, self.reference)
        return FeedbackLinearizedMPC(self.nominal(), self.joints, self.q_target, self.coriolis)

    def simulate(
        self,
        model: mujoco.MjModel,
        *,
        progress: Callable[[float], None] | None = None,
        watch: Callable[[float, mujoco.MjData], None] | None = None,
        watch_every: int = 1,
        chunk: Callable[[Trajectory], None] | None = None,
    ) -> Trajectory:
        """Run this config's closed loop on ``model`` (see :func:`simulate`)."""
        controller = self.controller(model)
        return simulate(
            model,
            controller,
            InitialState(self.q0, self.qdot0),
            duration=self.duration,
            target=self.q_target if self.reference is None else self.reference,
            control_every=self.control_every,
            hold=self.hold,
            linearizing_torque=getattr(controller, "linearizing_torque", None),
            seed=self.seed,
            disturbances=self.measurement,
            progress=progress,
            watch=watch,
            watch_every=watch_every,
            chunk=chunk,
        )

    def as_dict(self) -> dict[str, object]:
        """JSON-ready form, every parameter included."""
        d = dataclasses.asdict(self)
        d["joints"] = [j.as_dict() for j in self.joints]
        d["model_path"] = self.model_path
        d["plant"] = self.plant.as_dict()
        d["disturbances"] = self.disturbances.as_dict()
        if self.reference is None:  # a set point's manifest reads as before
            del d["reference"], d["transient"]
        else:
            d["reference"] = self.reference.as_dict()
        del d["limits"], d["controller_spec"]
        if self.limits is not None:  # as are the paper controller's runs without a box
            d["limits"] = {"tau_max": list(self.limits.tau_max)}
        if self.controller_spec is not None:
            d["controller"] = self.controller_spec.as_dict()
        return d


@dataclasses.dataclass(frozen=True)
class RunResult:
    """A finished run.

    Attributes:
        config: what was run.
        model: the plant it ran on.
        trajectory: the recorded run.
        metrics: its metrics.
        q_linear: the ideal linear loop's angles on the same rows [rad], (n, 2): what the
            design promises, to compare the plant's response with.
        qdot_linear: the ideal linear loop's rates [rad/s], (n, 2).
    """

    config: RunConfig
    model: mujoco.MjModel
    trajectory: Trajectory
    metrics: RunMetrics
    q_linear: Array
    qdot_linear: Array


def execute(config: RunConfig, *, progress: Callable[[float], None] | None = None) -> RunResult:
    """Build the plant, the controller on the nominal model, and run the closed loop.

    Raises:
        ModelError, ConfigError, SimulationDiverged, Interrupted: see :func:`simulate`.
    """
    model = config.load()
    traj = config.simulate(model, progress=progress)
    return result_of(config, model, traj)


def result_of(config: RunConfig, model: mujoco.MjModel, traj: Trajectory) -> RunResult:
    """A :class:`RunResult` for a trajectory of this config (partial runs included).

    With a reference the ideal loop is θd(t) plus the error the design promises: the linear
    loop from the initial error (θ0 - θd(0), θ̇0 - θ̇d(0)) to zero.
    """
    q_lin, qdot_lin = ideal_loop(config, dt=traj.timestep, n=traj.n)
    return RunResult(config, model, traj, metrics_of(config, traj), q_lin, qdot_lin)


def ideal_loop(config: RunConfig, *, dt: float, n: int) -> tuple[Array, Array]:
    """The ideal linear loop's angles [rad] and rates [rad/s], (n, 2) each, on rows k dt.

    Known before the run (what the design promises), so a run streamed as it runs can plot it
    beside θ; its first rows do not depend on ``n``.
    """
    if config.reference is None:
        q_lin, qdot_lin = linear_loop_of(
            config.joints,
            config.q_target,
            config.q0,
            config.qdot0,
            dt=dt,
            n=n,
            control_every=config.control_every,
        )
    else:
        (d1, d2), (e1, e2) = start_state(config.reference)
        x_lin, xdot_lin = linear_loop_of(
            config.joints,
            (0.0, 0.0),
            (config.q0[0] - d1, config.q0[1] - d2),
            (config.qdot0[0] - e1, config.qdot0[1] - e2),
            dt=dt,
            n=n,
            control_every=config.control_every,
        )
        ref_q, ref_w, _ = config.reference.sample(np.arange(x_lin.shape[0]) * dt)
        q_lin, qdot_lin = ref_q + x_lin, ref_w + xdot_lin
    return q_lin, qdot_lin


def metrics_of(config: RunConfig, traj: Trajectory) -> RunMetrics:
    """The run's metrics with the config's band settings."""
    return run_metrics(
        traj,
        band=config.band,
        reference=config.band_reference,
        transient=None if config.reference is None else config.transient,
    )
