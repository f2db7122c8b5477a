"""Closed-loop runs in MuJoCo: the controller on the measured state at every control instant.

This module is the only one that steps MjData. Row k of a :class:`Trajectory` is the state at
t_k = k dt and the control computed there; the control is held (zero-order hold) until the next
control instant, ``control_every`` physics steps later.

Two holds:

* ``hold="torque"`` (default): τ is computed at the control instant and held, as a digital
  controller with a DAC would. The arm is then only approximately linear between instants.
* ``hold="synthetic"``: v is held and the linearizing torque τ = M v + C + G is recomputed at
  every integrator stage (through ``mjcb_control``). The plant is then an exact double integrator
  between instants; slower, and meant for cross-checks.
"""

from __future__ import annotations

import dataclasses
import itertools
from collections.abc import Callable
from typing import Literal

import mujoco
import numpy as np
from numpy.typing import NDArray

from twolink_mj.control.paper_mpc import ControlFn, Controller, FeedbackLinearizedMPC
from twolink_mj.plant.dynamics import forward_kinematics
from twolink_mj.errors import ConfigError, Interrupted, SimulationDiverged
from twolink_mj.sim.linear_reference import sampled_data_response
from twolink_mj.sim.mujoco_warnings import captured_warnings
from twolink_mj.validate import non_negative, pair, positive

Array = NDArray[np.float64]
Hold = Literal["torque", "synthetic"]
HOLDS: tuple[str, ...] = ("torque", "synthetic")

# Row layout of the per-step record.
_COLS = 10


@dataclasses.dataclass(frozen=True)
class Trajectory:
    """A recorded closed-loop run; every array has n rows, one per physics step.

    Attributes:
        t: time [s], (n,).
        q: joint angles [rad], (n, 2).
        qdot: joint rates [rad/s], (n, 2).
        v: synthetic controls [rad/s^2], (n, 2).
        tau: commanded torques [N m], (n, 2).
        tau_applied: torques MuJoCo applied over the step that starts at row k [N m], (n, 2).
        q_target: desired angles [rad], (n, 2).
        elbow: elbow position (x, y) in the paper's plane [m], (n, 2).
        tip: tip position (x, y) in the paper's plane [m], (n, 2).
        q_linear: the ideal linear loop's angles [rad], (n, 2); NaN if the controller has none.
        qdot_linear: the ideal linear loop's rates [rad/s], (n, 2).
        timestep: physics timestep [s].
        control_every: physics steps per control period.
        complete: False if the run stopped early (divergence or interrupt).
    """

    t: Array
    q: Array
    qdot: Array
    v: Array
    tau: Array
    tau_applied: Array
    q_target: Array
    elbow: Array
    tip: Array
    q_linear: Array
    qdot_linear: Array
    timestep: float
    control_every: int = 1
    complete: bool = True

    ARRAYS = (
        "t", "q", "qdot", "v", "tau", "tau_applied", "q_target",
        "elbow", "tip", "q_linear", "qdot_linear",
    )  # fmt: skip

    def __post_init__(self) -> None:
        n = self.t.shape[0]
        if self.t.shape != (n,):
            raise ValueError(f"t must have shape (n,); got {self.t.shape}")
        for name in self.ARRAYS[1:]:
            shape = getattr(self, name).shape
            if shape != (n, 2):
                raise ValueError(f"{name} must have shape ({n}, 2); got {shape}")

    @property
    def n(self) -> int:
        """Number of rows."""
        return int(self.t.shape[0])

    def arrays(self) -> dict[str, Array]:
        """The arrays by name, for saving."""
        return {name: getattr(self, name) for name in self.ARRAYS}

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
        missing = [k for k in cls.ARRAYS if k not in arrays]
        if missing:
            raise ConfigError(f"trajectory is missing arrays {missing}")
        return cls(
            **{k: np.asarray(arrays[k], dtype=float) for k in cls.ARRAYS},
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


def simulate(
    model: mujoco.MjModel,
    controller: Controller,
    initial: InitialState,
    *,
    duration: float,
    control_every: int = 1,
    hold: Hold = "torque",
    q_noise_std: float = 0.0,
    seed: int = 0,
    progress: Callable[[float], None] | None = None,
) -> Trajectory:
    """Run the closed loop for ``duration`` seconds.

    Args:
        model: the plant (checked by :func:`twolink_mj.plant.mjcf.check_arm`).
        controller: maps the measured state to torques; see :class:`Controller`.
        initial: initial state.
        duration: simulated time [s], > 0; rounded to whole timesteps.
        control_every: control period in physics steps, >= 1.
        hold: ``"torque"`` or ``"synthetic"`` (see the module docstring).
        q_noise_std: standard deviation of Gaussian noise on the measured angles [rad].
        seed: seed of the measurement noise.
        progress: called with the fraction done, about every 10 %.

    Returns:
        The trajectory, n = round(duration / timestep) + 1 rows.

    Raises:
        SimulationDiverged: MuJoCo warned (bad state, bad control); holds the partial run.
        Interrupted: KeyboardInterrupt during the run; holds the partial run.
        ConfigError: a parameter is out of range.
    """
    duration = positive("duration", duration)
    dt = positive("timestep", model.opt.timestep)
    if int(control_every) != control_every or control_every < 1:
        raise ConfigError(f"control_every = {control_every!r} must be a whole number >= 1")
    control_every = int(control_every)
    if hold not in HOLDS:
        raise ConfigError(f"hold = {hold!r}; valid: {HOLDS}")
    q_noise_std = non_negative("q_noise_std", q_noise_std)
    n_steps = max(1, round(duration / dt))

    data = mujoco.MjData(model)
    data.qpos[:] = initial.q
    data.qvel[:] = initial.qdot
    noise = (
        np.random.default_rng(seed).normal(0.0, q_noise_std, (n_steps + 1, 2)).tolist()
        if q_noise_std > 0
        else None
    )
    rows: list[tuple[float, ...]] = []
    control = controller.control
    if noise is not None:
        control = _with_noise(control, noise, control_every)
    previous_cb = mujoco.get_mjcb_control()
    if hold == "synthetic":
        control = _holding_v(model, controller, control)
    if control_every > 1:
        control = _held(control, control_every)
    try:
        with captured_warnings() as caught:
            failure, interrupted = _loop(
                model, data, control, rows, caught, n_steps, progress
            )
    finally:
        mujoco.set_mjcb_control(previous_cb)
    traj = _assemble(
        rows, model, controller, initial, control_every, complete=not (failure or interrupted)
    )
    if failure is not None:
        raise SimulationDiverged(
            f"MuJoCo flagged the run at t = {traj.n * dt:.6g} s: {failure.strip()}; "
            f"kept the {traj.n} rows before it",
            traj,
        )
    if interrupted:
        raise Interrupted(f"interrupted at t = {traj.n * dt:.6g} s after {traj.n} rows", traj)
    return traj


def _with_noise(control: ControlFn, noise: list[list[float]], every: int) -> ControlFn:
    """Wrap ``control`` so that it sees noisy angles, noise row k at step k."""
    rows = iter(noise[::every])

    def noisy(q1: float, q2: float, w1: float, w2: float) -> tuple[float, float, float, float]:
        n1, n2 = next(rows)
        return control(q1 + n1, q2 + n2, w1, w2)

    return noisy


def _held(control: ControlFn, every: int) -> ControlFn:
    """Wrap ``control`` so that it is evaluated on every ``every``-th call and held between."""
    count = [0]
    last = [(0.0, 0.0, 0.0, 0.0)]

    def held(q1: float, q2: float, w1: float, w2: float) -> tuple[float, float, float, float]:
        if count[0] % every == 0:
            last[0] = control(q1, q2, w1, w2)
        count[0] += 1
        return last[0]

    return held


def _holding_v(model: mujoco.MjModel, controller: Controller, control: ControlFn) -> ControlFn:
    """Install an ``mjcb_control`` that applies M v + C + G at every integrator stage.

    Returns ``control`` wrapped to remember the v it computes; the callback reads it. The
    torque the loop writes into ``ctrl`` is then overwritten at each stage.
    """
    held = [0.0, 0.0]
    torque_at = controller.linearizing_torque

    def remember(q1: float, q2: float, w1: float, w2: float) -> tuple[float, float, float, float]:
        out = control(q1, q2, w1, w2)
        held[0], held[1] = out[2], out[3]
        return out

    def stage_control(_m: mujoco.MjModel, d: mujoco.MjData) -> None:
        q1, q2 = d.qpos.tolist()
        w1, w2 = d.qvel.tolist()
        d.ctrl[:] = torque_at(q1, q2, w1, w2, held[0], held[1])

    mujoco.set_mjcb_control(stage_control)
    return remember


def _loop(
    model: mujoco.MjModel,
    data: mujoco.MjData,
    control: ControlFn,
    rows: list[tuple[float, ...]],
    caught: list[str],
    n_steps: int,
    progress: Callable[[float], None] | None,
) -> tuple[str | None, bool]:
    """The hot loop: returns (first MuJoCo warning or None, interrupted).

    ``control`` is called at every step (a slower control period is a wrapper, see
    :func:`_held`). Kept lean on purpose, about 1 µs of Python per 6 µs RK4 step: no branch
    that the common case does not need, progress reported between chunks.
    """
    step = mujoco.mj_step
    qpos, qvel, ctrl, force = data.qpos, data.qvel, data.ctrl, data.actuator_force
    append = rows.append
    chunk = max(1, n_steps // 10) if progress is not None else n_steps
    try:
        start = 0
        while start < n_steps:
            stop = min(n_steps, start + chunk)
            for _ in range(start, stop):
                q1, q2 = qpos.tolist()
                w1, w2 = qvel.tolist()
                tau1, tau2, v1, v2 = control(q1, q2, w1, w2)
                ctrl[0] = tau1
                ctrl[1] = tau2
                step(model, data)
                if caught:
                    return caught[0], False
                f1, f2 = force.tolist()
                append((q1, q2, w1, w2, v1, v2, tau1, tau2, f1, f2))
            start = stop
            if progress is not None:
                progress(stop / n_steps)
        # The last row: the state reached, and what the controller would apply from it.
        q1, q2 = qpos.tolist()
        w1, w2 = qvel.tolist()
        tau1, tau2, v1, v2 = control(q1, q2, w1, w2)
        ctrl[:] = (tau1, tau2)
        mujoco.mj_forward(model, data)
        if caught:
            return caught[0], False
        f1, f2 = force.tolist()
        append((q1, q2, w1, w2, v1, v2, tau1, tau2, f1, f2))
    except KeyboardInterrupt:
        return None, True
    return None, False


def _assemble(
    rows: list[tuple[float, ...]],
    model: mujoco.MjModel,
    controller: Controller,
    initial: InitialState,
    control_every: int,
    *,
    complete: bool,
) -> Trajectory:
    dt = float(model.opt.timestep)
    # fromiter over the flattened rows is about 30 % faster than np.asarray(rows).
    flat = itertools.chain.from_iterable(rows)
    rec = np.fromiter(flat, dtype=float, count=len(rows) * _COLS).reshape(-1, _COLS)
    n = rec.shape[0]
    q = rec[:, 0:2]
    elbow, tip = forward_kinematics(controller.params, q)
    target = getattr(controller, "q_target", (np.nan, np.nan))
    if isinstance(controller, FeedbackLinearizedMPC):
        q_lin, qdot_lin, _ = sampled_data_response(
            controller.joints,
            controller.q_target,
            initial.q,
            initial.qdot,
            dt=dt,
            n_steps=max(n - 1, 0),
            control_every=control_every,
        )
        q_lin, qdot_lin = q_lin[:n], qdot_lin[:n]
    else:
        q_lin = qdot_lin = np.full((n, 2), np.nan)
    return Trajectory(
        t=np.arange(n, dtype=float) * dt,
        q=q,
        qdot=rec[:, 2:4],
        v=rec[:, 4:6],
        tau=rec[:, 6:8],
        tau_applied=rec[:, 8:10],
        q_target=np.tile(np.asarray(target, dtype=float), (n, 1)),
        elbow=elbow,
        tip=tip,
        q_linear=q_lin,
        qdot_linear=qdot_lin,
        timestep=dt,
        control_every=control_every,
        complete=complete,
    )
