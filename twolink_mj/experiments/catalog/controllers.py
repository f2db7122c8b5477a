"""The built-in controllers by name, and the tuning shared by the runs of a comparison or sweep.

Each entry of :data:`CONTROLLERS` is a factory of the one signature
(:mod:`twolink_mj.control.factory`) with a name; a user's controller, named by a spec, becomes
an entry the same way. Given a moving reference, the first eight build their tracking versions;
the offset-free ones (``tracks=False``) skip such tasks. The list is in ``docs/controllers.md``
("The catalogue").
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable, Mapping
from typing import Any, Literal

from twolink_mj.control.baselines import computed_torque_pd, lq_controller, one_step_clipped
from twolink_mj.control.design import JointDesign
from twolink_mj.control.factory import ControllerFactory, RunSettings, Target, set_point
from twolink_mj.control.mpc_problem import MPCSpec
from twolink_mj.control.mpc_qp import QP_SOLVERS, ConstrainedMPC, QPSolverName
from twolink_mj.control.nmpc import NMPCSpec, NonlinearMPC
from twolink_mj.control.offset_free import LQIController, OffsetFreeMPC, one_step_offset_free
from twolink_mj.control.reference import Reference
from twolink_mj.control.spec import ControllerSpec, build, from_dict, probe, resolve
from twolink_mj.control.tracking import (
    PreviewMPC,
    ct_pd_tracking,
    lq_tracking,
    one_step_tracking,
)
from twolink_mj.control.tracking_nmpc import TrackingNMPC
from twolink_mj.errors import ConfigError
from twolink_mj.experiments.catalog.menu import DEFAULT_DURATION as DEFAULT_DURATION
from twolink_mj.experiments.catalog.menu import DEFAULT_LIMITS as DEFAULT_LIMITS
from twolink_mj.experiments.catalog.menu import DEFAULT_MPC_TUNING
from twolink_mj.plant.params import ArmParams
from twolink_mj.plant.torque_box import TorqueLimits
from twolink_mj.runs.config import paper_joints
from twolink_mj.sim.metrics import BAND_REFERENCES, BandReference
from twolink_mj.validate import positive

# The multi-step MPC of the comparison (its tuning: menu.DEFAULT_MPC_TUNING).
DEFAULT_MPC = MPCSpec(**DEFAULT_MPC_TUNING._asdict())


@dataclasses.dataclass(frozen=True)
class CompareSettings:
    """Tuning shared by the runs of one comparison.

    Attributes:
        joints: the paper's one-step design of each joint (``one_step``, ``mpc_n1``).
        mpc: the multi-step MPC (``mpc``, ``mpc_pred``).
        nmpc: the nonlinear MPC (``nmpc``; its ``solver`` picks FATROP or IPOPT).
        qp_solver: the QP solver of the constrained MPCs (``mpc_n1``, ``mpc``, ``mpc_pred``,
            ``mpc_of`` and their tracking versions): ``"daqp"`` or ``"osqp"``.
        duration: simulated time of each run [s].
        band: settling band, relative.
        band_reference: what the band is relative to.
    """

    joints: tuple[JointDesign, JointDesign] = dataclasses.field(default_factory=paper_joints)
    mpc: MPCSpec = DEFAULT_MPC
    nmpc: NMPCSpec = dataclasses.field(default_factory=NMPCSpec)
    qp_solver: QPSolverName = "daqp"
    duration: float = DEFAULT_DURATION
    band: float = 0.05
    band_reference: BandReference = "step"

    def __post_init__(self) -> None:
        positive("duration", self.duration)
        positive("band", self.band)
        if self.qp_solver not in QP_SOLVERS:
            raise ConfigError(f"qp_solver = {self.qp_solver!r}; valid: {QP_SOLVERS}")
        if self.band_reference not in BAND_REFERENCES:
            raise ConfigError(f"band_reference = {self.band_reference!r}; valid: {BAND_REFERENCES}")

    def as_dict(self) -> dict[str, object]:
        """JSON-ready form."""
        return {
            "joints": [j.as_dict() for j in self.joints],
            "mpc": self.mpc.as_dict(),
            "nmpc": self.nmpc.as_dict(),
            "qp_solver": self.qp_solver,
            "duration_s": self.duration,
            "band": self.band,
            "band_reference": self.band_reference,
        }


def _none(settings: CompareSettings) -> Mapping[str, Any]:
    del settings
    return {}


@dataclasses.dataclass(frozen=True)
class ControllerEntry:
    """A controller of the catalogue: a factory with a name.

    Attributes:
        name: short name (the label in tables, plots and result rows).
        description: one line.
        factory: ``factory(model, target, limits, run, **params)``
            (:mod:`twolink_mj.control.factory`).
        tuning: the keyword parameters it takes from the shared :class:`CompareSettings`.
        period: its own control period [s] given the settings; None: the run's.
        tracks: it follows a moving reference (a tracking task); False: set points only.
        params: keyword parameters of its own (a config file's ``[controllers.NAME]`` table).
        spec: how it was named (:mod:`twolink_mj.control.spec`); None for a built-in entry of
            ``CONTROLLERS`` itself.
    """

    name: str
    description: str
    factory: ControllerFactory
    tuning: Callable[[CompareSettings], Mapping[str, Any]] = _none
    period: Callable[[CompareSettings], float] | None = None
    tracks: bool = True
    params: Mapping[str, Any] = dataclasses.field(default_factory=dict)
    spec: ControllerSpec | None = None

    def __reduce__(self) -> tuple[Any, ...]:
        """A user's entry pickles as its spec (a sweep's worker imports the factory again)."""
        if self.spec is not None and self.spec.kind != "builtin":
            return (_entry_of, (self.spec,))
        reduced: tuple[Any, ...] = super().__reduce__()  # type: ignore[assignment]
        return reduced

    def control_every(self, settings: CompareSettings, timestep: float, default: int = 1) -> int:
        """Its control period in physics steps of ``timestep`` [s] (``default`` if its own)."""
        if self.period is None:
            return default
        return NMPCSpec(period=self.period(settings)).control_every(timestep)

    def build(
        self,
        model: ArmParams,
        target: Target,
        limits: TorqueLimits | None,
        settings: CompareSettings,
        *,
        timestep: float,
        control_every: int,
    ) -> Any:
        """The controller for one run: the factory on (model, target, limits, run settings)."""
        run = RunSettings(period=control_every * timestep, timestep=timestep)
        if self.spec is None:
            return self.factory(model, target, limits, run, **self.tuning(settings), **self.params)
        return build(self.spec, model, target, limits, run, **self.tuning(settings))

    def probe(
        self,
        model: ArmParams,
        target: Target,
        limits: TorqueLimits | None,
        settings: CompareSettings,
        *,
        timestep: float,
        control_every: int,
        q0: tuple[float, float],
        qdot0: tuple[float, float] = (0.0, 0.0),
    ) -> None:
        """Build a controller and make a run's first calls, before any run (a user's entry).

        Raises:
            ConfigError: naming the spec (see :func:`twolink_mj.control.spec.probe`).
        """
        if self.spec is None or self.spec.kind == "builtin":
            return
        ctrl = self.build(
            model, target, limits, settings, timestep=timestep, control_every=control_every
        )
        probe(self.spec.named, ctrl, 0.0, q0, qdot0)

    def as_dict(self) -> dict[str, Any]:
        """JSON-ready form, for a manifest: the spec, or the built-in's name."""
        if self.spec is None:
            return {"label": self.name, "spec": self.name, "kind": "builtin", "params": {}}
        return self.spec.as_dict()


def _joints(s: CompareSettings) -> Mapping[str, Any]:
    return {"joints": s.joints}


def _joints_qp(s: CompareSettings) -> Mapping[str, Any]:
    return {"joints": s.joints, "qp_solver": s.qp_solver}


def _mpc(s: CompareSettings) -> Mapping[str, Any]:
    return {"spec": s.mpc, "qp_solver": s.qp_solver}


def _nmpc(s: CompareSettings) -> Mapping[str, Any]:
    return {"spec": s.nmpc}


def _nmpc_sqp(s: CompareSettings) -> Mapping[str, Any]:
    return {"spec": dataclasses.replace(s.nmpc, solver="sqp")}


def _nmpc_period(settings: CompareSettings) -> float:
    return settings.nmpc.period


Limits = TorqueLimits | None


def one_step(
    model: ArmParams,
    target: Target,
    limits: Limits,
    run: RunSettings,
    *,
    joints: tuple[JointDesign, JointDesign] | None = None,
) -> Any:
    """The paper's one-step MPC (``joints``: the paper's design), torque clipped."""
    del run
    joints = paper_joints() if joints is None else joints
    if isinstance(target, Reference):
        return one_step_tracking(model, joints, target, tau_max=limits)
    return one_step_clipped(model, joints, target, tau_max=limits)


def _constrained(
    model: ArmParams,
    spec: MPCSpec,
    target: Target,
    limits: Limits,
    constraints: Literal["frozen", "predicted"],
    qp_solver: QPSolverName,
) -> Any:
    """The constrained MPC of ``spec``, or its tracking version for a moving reference."""
    if isinstance(target, Reference):
        return PreviewMPC(
            model, spec, target, tau_max=limits, constraints=constraints, qp_solver=qp_solver
        )
    return ConstrainedMPC(
        model, spec, target, tau_max=limits, constraints=constraints, qp_solver=qp_solver
    )


def mpc_n1(
    model: ArmParams,
    target: Target,
    limits: Limits,
    run: RunSettings,
    *,
    joints: tuple[JointDesign, JointDesign] | None = None,
    qp_solver: QPSolverName = "daqp",
) -> Any:
    """The paper's one-step problem as a QP with the torque box."""
    del run
    spec = MPCSpec.paper((paper_joints() if joints is None else joints)[0])
    return _constrained(model, spec, target, limits, "frozen", qp_solver)


def mpc(
    model: ArmParams,
    target: Target,
    limits: Limits,
    run: RunSettings,
    *,
    spec: MPCSpec = DEFAULT_MPC,
    qp_solver: QPSolverName = "daqp",
) -> Any:
    """The N-step MPC, its torque box frozen at the current state."""
    del run
    return _constrained(model, spec, target, limits, "frozen", qp_solver)


def mpc_pred(
    model: ArmParams,
    target: Target,
    limits: Limits,
    run: RunSettings,
    *,
    spec: MPCSpec = DEFAULT_MPC,
    qp_solver: QPSolverName = "daqp",
) -> Any:
    """The N-step MPC, its torque box along the predicted trajectory."""
    del run
    return _constrained(model, spec, target, limits, "predicted", qp_solver)


def lq(model: ArmParams, target: Target, limits: Limits, run: RunSettings) -> Any:
    """LQ on the linearized arm, clipped."""
    del run
    if isinstance(target, Reference):
        return lq_tracking(model, target, tau_max=limits)
    return lq_controller(model, target, tau_max=limits)


def ct_pd(model: ArmParams, target: Target, limits: Limits, run: RunSettings) -> Any:
    """Computed-torque PD (critically damped), clipped."""
    del run
    if isinstance(target, Reference):
        return ct_pd_tracking(model, target, tau_max=limits)
    return computed_torque_pd(model, target, tau_max=limits)


def nmpc(
    model: ArmParams,
    target: Target,
    limits: Limits,
    run: RunSettings,
    *,
    spec: NMPCSpec | None = None,
) -> Any:
    """Nonlinear MPC on the full dynamics (CasADi + ``spec.solver``, FATROP by default)."""
    del run
    spec = NMPCSpec() if spec is None else spec
    if isinstance(target, Reference):
        return TrackingNMPC(model, target, spec=spec, tau_max=limits)
    return NonlinearMPC(model, target, spec=spec, tau_max=limits)


def one_step_of(
    model: ArmParams,
    target: Target,
    limits: Limits,
    run: RunSettings,
    *,
    joints: tuple[JointDesign, JointDesign] | None = None,
    feedback: str = "measured",
) -> Any:
    """The paper's one-step law minus a disturbance observer's d̂ (offset-free), clipped."""
    del run
    joints = paper_joints() if joints is None else joints
    qd = set_point(target, "one_step_of")
    return one_step_offset_free(model, joints, qd, tau_max=limits, feedback=feedback)  # type: ignore[arg-type]


def mpc_of(
    model: ArmParams,
    target: Target,
    limits: Limits,
    run: RunSettings,
    *,
    spec: MPCSpec = DEFAULT_MPC,
    qp_solver: QPSolverName = "daqp",
) -> Any:
    """The offset-free N-step MPC, its target shifted by the observer's disturbance."""
    del run
    qd = set_point(target, "mpc_of")
    return OffsetFreeMPC(model, spec, qd, tau_max=limits, qp_solver=qp_solver)


def lqi(model: ArmParams, target: Target, limits: Limits, run: RunSettings) -> Any:
    """LQ with integral action and conditional integration, clipped."""
    del run
    return LQIController(model, set_point(target, "lqi"), tau_max=limits)


def _one_step_of_ao(
    model: ArmParams,
    target: Target,
    limits: Limits,
    run: RunSettings,
    *,
    joints: tuple[JointDesign, JointDesign] | None = None,
) -> Any:
    return one_step_of(model, target, limits, run, joints=joints, feedback="observer")


E = ControllerEntry
CONTROLLERS: dict[str, ControllerEntry] = {
    e.name: e
    for e in (
        E("one_step", "paper's one-step MPC, torque clipped", one_step, _joints),
        E("mpc_n1", "paper's one-step MPC as a QP with the torque box", mpc_n1, _joints_qp),
        E("mpc", "N-step MPC, box frozen at the current state", mpc, _mpc),
        E("mpc_pred", "N-step MPC, box along the predicted trajectory", mpc_pred, _mpc),
        E("lq", "LQ on the linearized arm, clipped", lq),
        E("ct_pd", "computed-torque PD (critically damped), clipped", ct_pd),
        E(
            "nmpc",
            "nonlinear MPC, CasADi + FATROP (or IPOPT) multiple shooting",
            nmpc,
            _nmpc,
            _nmpc_period,
        ),
        E(
            "nmpc_sqp",
            "nonlinear MPC, CasADi SQP (qrqp) multiple shooting",
            nmpc,
            _nmpc_sqp,
            _nmpc_period,
        ),
        E(
            "one_step_of",
            "paper's one-step MPC minus the observer's disturbance, clipped",
            one_step_of,
            _joints,
            tracks=False,
        ),
        E(
            "one_step_of_ao",
            "offset-free one-step MPC, angles only (θ, θ̇ from the observer)",
            _one_step_of_ao,
            _joints,
            tracks=False,
        ),
        E(
            "mpc_of",
            "offset-free N-step MPC, target shifted by the observer's disturbance",
            mpc_of,
            _mpc,
            tracks=False,
        ),
        E("lqi", "LQ with integral action, conditional integration, clipped", lqi, tracks=False),
    )
}


BUILTIN_FACTORIES: dict[str, ControllerFactory] = {n: e.factory for n, e in CONTROLLERS.items()}


def controller_entry(text: str, params: Mapping[str, Any] | None = None) -> ControllerEntry:
    """The entry of a controller spec: a built-in name or a user's factory (``control/spec.py``).

    Args:
        text: ``[LABEL=]NAME``, ``[LABEL=]path/file.py:FACTORY`` or ``[LABEL=]module:FACTORY``.
        params: keyword parameters for the factory (a config file's ``[controllers.LABEL]``).

    Raises:
        ConfigError: naming the spec and what is valid.
    """
    return _entry_of(resolve(text, builtins=BUILTIN_FACTORIES, params=params))


def recorded_entry(record: Mapping[str, Any]) -> ControllerEntry:
    """The entry a manifest recorded (:meth:`ControllerEntry.as_dict`), its source checked.

    Raises:
        ConfigError: the factory cannot be imported, or its source file changed or is gone.
    """
    return _entry_of(from_dict(record, builtins=BUILTIN_FACTORIES))


def _entry_of(spec: ControllerSpec) -> ControllerEntry:
    if spec.kind == "builtin":
        base = CONTROLLERS[spec.text]
        if spec.label == base.name and not spec.params:
            return base
        return dataclasses.replace(base, name=spec.label, params=spec.params, spec=spec)
    factory: Any = spec.factory
    return ControllerEntry(
        spec.label, f"{spec.text} ({spec.kind})", factory, params=spec.params, spec=spec
    )
