"""Torque limits |τi| <= τmax,i: in the plant by MJCF actuator limits, in controllers by clipping.

The plant's limits are the MJCF's own actuator limits: :func:`limited_model` edits a copy of
the model file with :class:`mujoco.MjSpec` (``ctrlrange`` and ``forcerange`` of both motors),
so no second copy of the plant's constants exists. MuJoCo then clamps every control to the box,
whatever a controller commands.

The float path (:func:`arm_terms`, :func:`clip`) is what controllers call once per control
period on plain floats; it is tested against :mod:`twolink_mj.plant.dynamics` and MuJoCo.
"""

from __future__ import annotations

import dataclasses
from pathlib import Path

import mujoco

from twolink_mj.control.paper_mpc import linearizing_torque_fn
from twolink_mj.plant.dynamics import float_terms
from twolink_mj.errors import ConfigError
from twolink_mj.plant.mjcf import DEFAULT_MODEL_PATH, ArmParams, check_arm
from twolink_mj.validate import pair, positive

# A torque counts as "at the limit" within this distance of it [N m].
AT_LIMIT_TOL = 1e-9


@dataclasses.dataclass(frozen=True)
class TorqueLimits:
    """A symmetric torque box |τi| <= tau_max[i].

    Attributes:
        tau_max: limit of joint 1 and of joint 2 [N m], each > 0.
    """

    tau_max: tuple[float, float]

    def __post_init__(self) -> None:
        t1, t2 = pair("tau_max", self.tau_max)
        object.__setattr__(
            self, "tau_max", (positive("tau_max[0]", t1), positive("tau_max[1]", t2))
        )

    @classmethod
    def of(cls, tau_max: float | tuple[float, float] | TorqueLimits | None) -> TorqueLimits | None:
        """Normalize a limit given as None (no limit), one value, a pair or a TorqueLimits."""
        if tau_max is None or isinstance(tau_max, TorqueLimits):
            return tau_max
        return cls(pair("tau_max", tau_max))

    def excess(self, tau1: float, tau2: float) -> float:
        """How far (τ1, τ2) [N m] lies outside the box, in the worse joint [N m]; 0 inside."""
        t1, t2 = self.tau_max
        return max(abs(tau1) - t1, abs(tau2) - t2, 0.0)

    def label(self) -> str:
        """Short text for tables: ``"100"`` or ``"100/50"`` [N m]."""
        t1, t2 = self.tau_max
        return f"{t1:g}" if t1 == t2 else f"{t1:g}/{t2:g}"


def limit_label(limits: TorqueLimits | None) -> str:
    """``"none"`` for no limit, else :meth:`TorqueLimits.label`."""
    return "none" if limits is None else limits.label()


def limited_model(
    limits: TorqueLimits | None,
    *,
    base: mujoco.MjModel,
    path: str | Path | None = None,
) -> mujoco.MjModel:
    """The plant with actuator limits set to the box, its options copied from ``base``.

    Args:
        limits: the torque box, or None for the unlimited plant (``base`` itself is returned).
        base: the plant as loaded by :func:`twolink_mj.plant.mjcf.load_model` (with any gravity,
            timestep or integrator overrides); its options are copied into the new model.
        path: the MJCF file ``base`` came from; defaults to ``models/twolink.xml``.

    Returns:
        A compiled, checked model whose motors clamp ctrl and force to ±tau_max.
    """
    if limits is None:
        return base
    spec = mujoco.MjSpec.from_file(str(Path(path) if path is not None else DEFAULT_MODEL_PATH))
    if len(spec.actuators) != 2:
        raise ConfigError(f"torque limits need the arm's 2 actuators; found {len(spec.actuators)}")
    for act, t in zip(spec.actuators, limits.tau_max, strict=True):
        gear = float(act.gear[0])
        if gear <= 0:
            raise ConfigError(
                f"actuator {act.name!r} has gear {gear:g}; torque limits need gear > 0"
            )
        act.ctrllimited = mujoco.mjtLimited.mjLIMITED_TRUE
        act.ctrlrange = [-t / gear, t / gear]
        act.forcelimited = mujoco.mjtLimited.mjLIMITED_TRUE
        act.forcerange = [-t, t]
    model = spec.compile()
    model.opt.gravity[:] = base.opt.gravity
    model.opt.timestep = base.opt.timestep
    model.opt.integrator = base.opt.integrator
    check_arm(model)
    return model


class ArmTerms:
    """M(q) and the bias C(q, q̇) + G(q) of the arm on plain floats (Lagrangian C).

    Attributes:
        params: the arm's nominal parameters.
        torque: τ = M(q) v + C(q, q̇) + G(q) [N m], the simulation's ``linearizing_torque``.
    """

    def __init__(self, params: ArmParams) -> None:
        self.params = params
        self._terms = float_terms(params)
        self.torque = linearizing_torque_fn(params)

    def __call__(
        self, q1: float, q2: float, w1: float, w2: float
    ) -> tuple[float, float, float, float, float]:
        """(M11, M12, M22 [kg m^2], bias1, bias2 [N m]) at angles [rad] and rates [rad/s]."""
        return self._terms(q1, q2, w1, w2)


def clip(tau: float, limit: float) -> float:
    """τ clipped to [-limit, limit]."""
    return -limit if tau < -limit else (limit if tau > limit else tau)


def realized_v(
    m11: float, m12: float, m22: float, bias1: float, bias2: float, tau1: float, tau2: float
) -> tuple[float, float]:
    """The v with M v + bias = τ: what a torque really asks of the linearized arm [rad/s^2]."""
    r1, r2 = tau1 - bias1, tau2 - bias2
    det = m11 * m22 - m12 * m12
    return (m22 * r1 - m12 * r2) / det, (m11 * r2 - m12 * r1) / det


def saturate(
    terms: tuple[float, float, float, float, float],
    limits: TorqueLimits | None,
    tau1: float,
    tau2: float,
    v1: float,
    v2: float,
    *,
    at_limit_tol: float = AT_LIMIT_TOL,
) -> tuple[float, float, float, float, tuple[bool, bool]]:
    """Clip (τ1, τ2) to the box and return the v it realizes, and which joints are at the limit.

    Args:
        terms: (M11, M12, M22, bias1, bias2) at the current state, from :class:`ArmTerms`.
        limits: the box, or None (τ and v are returned as given).
        tau1: torque of joint 1 [N m].
        tau2: torque of joint 2 [N m].
        v1: synthetic control of joint 1 [rad/s^2], returned when nothing is clipped.
        v2: synthetic control of joint 2 [rad/s^2].
        at_limit_tol: distance from the limit that still counts as at it [N m].

    Returns:
        (τ1, τ2, v1, v2, (joint 1 at limit, joint 2 at limit)).
    """
    if limits is None:
        return tau1, tau2, v1, v2, (False, False)
    t1, t2 = limits.tau_max
    c1, c2 = clip(tau1, t1), clip(tau2, t2)
    if c1 != tau1 or c2 != tau2:
        v1, v2 = realized_v(*terms, c1, c2)
    return c1, c2, v1, v2, (abs(c1) >= t1 - at_limit_tol, abs(c2) >= t2 - at_limit_tol)
