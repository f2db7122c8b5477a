"""Closed-loop runs in MuJoCo: a controller on the measured state at every control instant.

:func:`simulate` steps one plant's MjData (the batch engine, :mod:`twolink_mj.sim.batch`, steps
many with the same semantics). Row k of a :class:`Trajectory` is the plant's state at t_k = k dt,
MuJoCo's own reading of it, and the control computed there, held for ``control_every``
physics steps: the torque (``hold="torque"``) or the synthetic v (``hold="synthetic"``). What
lies between plant and controller is a :class:`~twolink_mj.sim.disturbance.Disturbances`. The
holds, the readout and divergence are in ``docs/simulation.md`` ("The closed loop").
"""

from __future__ import annotations

import collections
import dataclasses
import itertools
import struct
from collections.abc import Callable
from typing import Protocol

import mujoco
import numpy as np
from numpy.typing import ArrayLike, NDArray

from twolink_mj import validate
from twolink_mj.control.protocol import Controller, ControlOutput, TorqueFn, check_controller
from twolink_mj.control.reference import Reference
from twolink_mj.errors import ConfigError, Interrupted, SimulationDiverged
from twolink_mj.plant.mjcf import READOUT_SIZE, readout_sensors
from twolink_mj.sim.choices import HOLDS as HOLDS
from twolink_mj.sim.choices import Hold as Hold
from twolink_mj.sim.disturbance import DIVERGENCE_RATE, Disturbances, TorqueDisturbance, quantize
from twolink_mj.sim.mujoco_warnings import captured_warnings
from twolink_mj.sim.trajectory import InitialState, Trajectory, check_rows
from twolink_mj.validate import non_negative, pair, positive

Array = NDArray[np.float64]
ControlFn = Callable[[float, float, float, float, float], ControlOutput]

# Column layout of a readout row: q (2), q̇ (2), applied force (2), elbow and tip (x, y, z each).
_ELBOW, _TIP = slice(6, 9, 2), slice(9, 12, 2)  # (x, z) of MuJoCo's world: the paper's plane
_ROW = struct.Struct(f"={READOUT_SIZE}d")  # a row as native float64s, as sensordata holds them
CHUNK_TIME = 0.25
"""Simulated time between two chunks of a run streamed as it runs [s] (``simulate(chunk=...)``)."""


def simulate(
    model: mujoco.MjModel,
    controller: Controller,
    initial: InitialState,
    *,
    duration: float,
    target: ArrayLike | Reference,
    control_every: int = 1,
    hold: Hold = "torque",
    linearizing_torque: TorqueFn | None = None,
    q_noise_std: float = 0.0,
    seed: int = 0,
    disturbances: Disturbances | None = None,
    progress: Callable[[float], None] | None = None,
    watch: Callable[[float, mujoco.MjData], None] | None = None,
    watch_every: int = 1,
    chunk: Callable[[Trajectory], None] | None = None,
    chunk_time: float = CHUNK_TIME,
) -> Trajectory:
    """Run the closed loop for ``duration`` seconds.

    Args:
        model: the plant (from :func:`twolink_mj.plant.mjcf.load_model` or edited from it).
        controller: see :class:`~twolink_mj.control.protocol.Controller`.
        initial: initial state.
        duration: simulated time [s], > 0; rounded to whole timesteps.
        target: the desired angles θd [rad], (2,), recorded with the run (the controller
            carries its own copy); or a :class:`~twolink_mj.control.reference.Reference`,
            whose θd(t_k) is recorded on row k and whose tip path (``tip_target``) beside
            the plant's tip.
        control_every: control period in physics steps, >= 1.
        hold: ``"torque"`` or ``"synthetic"`` (see the module docstring).
        linearizing_torque: (q1, q2, q̇1, q̇2, v1, v2) -> (τ1, τ2) [N m]; required by
            ``hold="synthetic"``, unused otherwise.
        q_noise_std: standard deviation of Gaussian noise on the measured angles [rad]; the
            same as ``disturbances=Disturbances(q_noise=q_noise_std)``, and refused with
            ``disturbances`` (give the noise there).
        seed: seed of the measurement noise.
        disturbances: noise, quantization, delay and an external torque, with the semantics
            of :mod:`twolink_mj.sim.disturbance`; None or empty for none.
        progress: called with the fraction done, about every 10 %.
        watch: called with (t [s], the MjData at t) every ``watch_every`` steps and at the
            end, e.g. to show the run live; it must not change the data.
        watch_every: physics steps between calls of ``watch``, >= 1.
        chunk: called with the rows recorded since its last call, as a :class:`Trajectory`
            whose ``t`` goes on from the last chunk's, every ``chunk_time`` of simulated time
            and once more with the rest (the last row included), also when the run diverges
            or is interrupted; e.g. to stream the run to a viewer as it runs. Called between
            chunks of steps, like ``progress``: no cost per step. Joined, the chunks are the
            returned trajectory row for row.
        chunk_time: simulated time between calls of ``chunk`` [s], > 0.

    Returns:
        The trajectory, n = round(duration / timestep) + 1 rows.

    Raises:
        SimulationDiverged: MuJoCo warned (bad state, bad control), or a joint's true rate
            |q̇i| exceeded ``DIVERGENCE_RATE`` [rad/s] or is NaN; holds the rows before it.
        Interrupted: KeyboardInterrupt during the run; holds the partial run.
        ConfigError: a parameter is out of range.
    """
    check_controller(controller)
    if not isinstance(initial, InitialState):
        raise ConfigError(
            f"initial = {initial!r} must be an InitialState(q, qdot=(0.0, 0.0)) [rad], [rad/s] "
            "(twolink_mj.sim.trajectory)"
        )
    duration = positive("duration", duration)
    dt = positive("timestep", model.opt.timestep)
    control_every = validate.whole("control_every", control_every)
    validate.whole("watch_every", watch_every)
    chunk_steps = max(1, round(positive("chunk_time", chunk_time) / dt))
    if hold not in HOLDS:
        raise ConfigError(f"hold = {hold!r}; valid: {HOLDS}")
    if hold == "synthetic" and linearizing_torque is None:
        raise ConfigError(
            "hold = 'synthetic' needs linearizing_torque, the (q, q̇, v) -> τ of the controller"
        )
    reference = target if isinstance(target, Reference) else None
    q_target = (
        (0.0, 0.0)
        if reference is not None
        else pair("target", tuple(np.asarray(target, dtype=float).tolist()))
    )
    q_noise_std = non_negative("q_noise_std", q_noise_std)
    if disturbances is not None and not isinstance(disturbances, Disturbances):
        raise ConfigError(f"disturbances = {disturbances!r} must be a Disturbances or None")
    if q_noise_std > 0 and disturbances:
        raise ConfigError(
            f"q_noise_std = {q_noise_std:g} and disturbances = {disturbances!r} both given: "
            "give the angle noise once, as Disturbances(q_noise=...)"
        )
    dist = disturbances if disturbances else Disturbances(q_noise=q_noise_std)
    check_rows(duration / dt + 1)
    n_steps = max(1, round(duration / dt))

    data = mujoco.MjData(model)
    data.qpos[:] = initial.q
    data.qvel[:] = initial.qdot
    controller.reset(0.0, initial.q, initial.qdot)
    control: ControlFn = controller.control
    control = _measuring(control, dist, seed=seed, n_steps=n_steps, every=control_every)
    if dist.delay > 0:
        control = _delayed(control, dist.delay)
    previous_cb = mujoco.get_mjcb_control()
    if hold == "synthetic":
        assert linearizing_torque is not None
        control = _holding_v(control, linearizing_torque, data)
    if control_every > 1:
        control = _held(control, control_every)
    if dist.torque is not None:
        control = _pushed(control, dist.torque, data)
    adr = readout_sensors(model)
    readout: _Readout
    if adr is None:
        readout = _Unsensed(data, control)
        control = readout.control
    else:
        whole = data.sensordata
        # The array itself when the block is all of it: a view costs a little more per step.
        readout = whole if whole.shape[0] == READOUT_SIZE else whole[adr : adr + READOUT_SIZE]
    rows: list[bytes] = []
    outs: list[ControlOutput] = []

    def assemble(rows: list[bytes], outs: list[ControlOutput], complete: bool) -> Trajectory:
        traj = _assemble(
            rows, outs, model, q_target, control_every, sensed=adr is not None, complete=complete
        )
        return traj if reference is None else _with_reference(traj, model, reference)

    chunks = None if chunk is None else _Chunks(chunk, rows, outs, assemble, chunk_steps)
    watching = _watching(watch, int(watch_every), chunks)
    try:
        with captured_warnings() as caught:
            failure, interrupted = _loop(
                model,
                data,
                control,
                readout,
                (rows, outs),
                caught,
                n_steps,
                progress,
                watching,
            )
    finally:
        mujoco.set_mjcb_control(previous_cb)
    traj = assemble(rows, outs, not (failure or interrupted))
    if chunks is not None:
        chunks.rest(traj.complete)
    if failure is not None:
        raise SimulationDiverged(
            f"{failure.strip()} at t = {traj.n * dt:.6g} s; kept the {traj.n} rows before it",
            traj,
        )
    if interrupted:
        raise Interrupted(f"interrupted at t = {traj.n * dt:.6g} s after {traj.n} rows", traj)
    return traj


class _Chunks:
    """The ``chunk`` callback of :func:`simulate`: the rows since the last call, as a trajectory."""

    def __init__(
        self,
        send: Callable[[Trajectory], None],
        rows: list[bytes],
        outs: list[ControlOutput],
        assemble: Callable[[list[bytes], list[ControlOutput], bool], Trajectory],
        steps: int,
    ) -> None:
        self.send, self.rows, self.outs, self.assemble, self.steps = (
            send,
            rows,
            outs,
            assemble,
            steps,
        )
        self.sent = 0

    def _send(self, n: int, complete: bool) -> None:
        part = self.assemble(self.rows[self.sent : n], self.outs[self.sent : n], complete)
        # k dt, the same floats as the whole trajectory's t.
        t = np.arange(self.sent, n, dtype=float) * part.timestep
        part = dataclasses.replace(part, t=t)
        self.sent = n
        self.send(part)

    def __call__(self, _t: float, _data: mujoco.MjData) -> None:
        n = len(self.outs)
        if n - self.sent >= self.steps:
            self._send(n, False)

    def rest(self, complete: bool) -> None:
        """Send the rows not sent yet (the last one included)."""
        n = len(self.outs)
        if n > self.sent:
            self._send(n, complete)


def _watching(
    watch: Callable[[float, mujoco.MjData], None] | None, every: int, chunks: _Chunks | None
) -> tuple[Callable[[float, mujoco.MjData], None] | None, int]:
    """The loop's one between-chunks hook: ``watch``, ``chunks`` or both at their own periods."""
    if chunks is None:
        return watch, every
    if watch is None:
        return chunks, chunks.steps
    outs = chunks.outs

    def both(t: float, data: mujoco.MjData) -> None:
        if len(outs) % every == 0:
            watch(t, data)
        chunks(t, data)

    return both, np.gcd(every, chunks.steps).item()


def _measuring(
    control: ControlFn, dist: Disturbances, *, seed: int, n_steps: int, every: int
) -> ControlFn:
    """``control`` on the measured state: noise, then quantization; or ``control`` itself.

    The semantics are those of :mod:`twolink_mj.sim.disturbance`.

    The noise rows are drawn here, once, from ``np.random.default_rng(seed)``: the angles'
    (n_steps + 1, 2) first, then the rates', each only when its std is > 0. The wrapper is
    called at the control instants only, so it takes every ``every``-th row: row s at
    physics step s.
    """
    if dist.q_noise <= 0 and dist.qdot_noise <= 0 and dist.quantization == 0:
        return control  # no generator made: numpy.random is not even imported
    rng = np.random.default_rng(seed)
    q_rows = (
        rng.normal(0.0, dist.q_noise, (n_steps + 1, 2))[::every].tolist()
        if dist.q_noise > 0
        else None
    )
    w_rows = (
        rng.normal(0.0, dist.qdot_noise, (n_steps + 1, 2))[::every].tolist()
        if dist.qdot_noise > 0
        else None
    )
    step = dist.quantization
    if q_rows is not None and w_rows is None and step == 0:
        return _with_noise(control, q_rows)
    if q_rows is None and w_rows is None and step == 0:
        return control
    q_noise = iter(q_rows) if q_rows is not None else itertools.repeat((0.0, 0.0))
    w_noise = iter(w_rows) if w_rows is not None else itertools.repeat((0.0, 0.0))
    # Noise of std 0 is not added at all, so that a rate without noise is the plant's to the bit
    # (x + 0.0 is x anyway, except -0.0 + 0.0).
    add_q, add_w = q_rows is not None, w_rows is not None

    def measured(t: float, q1: float, q2: float, w1: float, w2: float) -> ControlOutput:
        if add_q:
            n1, n2 = next(q_noise)
            q1, q2 = q1 + n1, q2 + n2
        if add_w:
            m1, m2 = next(w_noise)
            w1, w2 = w1 + m1, w2 + m2
        return control(t, quantize(q1, step), quantize(q2, step), w1, w2)

    return measured


def _with_noise(control: ControlFn, rows: list[list[float]]) -> ControlFn:
    """Wrap ``control`` so that it sees noisy angles, one noise row per call."""
    noise = iter(rows)

    def noisy(t: float, q1: float, q2: float, w1: float, w2: float) -> ControlOutput:
        n1, n2 = next(noise)
        return control(t, q1 + n1, q2 + n2, w1, w2)

    return noisy


def _delayed(control: ControlFn, delay: int) -> ControlFn:
    """Wrap ``control`` (called once per control instant) to return an older output.

    At instant k it returns the output of instant k - ``delay``; the first output before
    instant ``delay``.
    """
    line: collections.deque[ControlOutput] = collections.deque()

    def delayed(t: float, q1: float, q2: float, w1: float, w2: float) -> ControlOutput:
        out = control(t, q1, q2, w1, w2)
        if not line:  # instant 0: the arm was held by this output before t = 0
            line.extend([out] * delay)
        line.append(out)
        return line.popleft()

    return delayed


def _pushed(control: ControlFn, torque: TorqueDisturbance, data: mujoco.MjData) -> ControlFn:
    """Wrap ``control`` (called once per physics step, at its start t) to push the arm.

    ``qfrc_applied`` is the disturbance torque on the steps with start <= t < start +
    duration and 0 elsewhere; it is written only when that changes.
    """
    qfrc = data.qfrc_applied
    tau = list(torque.tau)
    start, end = torque.start, torque.start + torque.duration
    on = [False]

    def pushed(t: float, q1: float, q2: float, w1: float, w2: float) -> ControlOutput:
        now = start <= t < end
        if now is not on[0]:
            qfrc[:] = tau if now else (0.0, 0.0)
            on[0] = now
        return control(t, q1, q2, w1, w2)

    return pushed


def _held(control: ControlFn, every: int) -> ControlFn:
    """Wrap ``control`` so that it is evaluated on every ``every``-th call and held between."""
    count = [0]
    last: list[ControlOutput] = [(0.0, 0.0)]

    def held(t: float, q1: float, q2: float, w1: float, w2: float) -> ControlOutput:
        if count[0] % every == 0:
            last[0] = control(t, q1, q2, w1, w2)
        count[0] += 1
        return last[0]

    return held


def _holding_v(control: ControlFn, torque_at: TorqueFn, data: mujoco.MjData) -> ControlFn:
    """Install an ``mjcb_control`` that applies ``torque_at(q, q̇, v)`` at every stage.

    Returns ``control`` wrapped to remember the v it computes; the callback reads it. The
    torque the loop writes into ``ctrl`` is then overwritten at each stage.

    The callback runs four times per RK4 step, so it reads and writes ``data``'s arrays
    through memoryviews taken once: plain floats, the same bits as ``tolist`` and numpy's
    item assignment, for a quarter of their cost or less. It serves this run's MjData only.
    """
    held = [0.0, 0.0]

    def remember(t: float, q1: float, q2: float, w1: float, w2: float) -> ControlOutput:
        out = control(t, q1, q2, w1, w2)
        if len(out) != 4:
            raise ConfigError("hold = 'synthetic' needs a controller that returns (τ1, τ2, v1, v2)")
        held[0], held[1] = out[2], out[3]
        return out

    qpos, qvel, ctrl = (
        memoryview(a).cast("B").cast("d") for a in (data.qpos, data.qvel, data.ctrl)
    )

    def stage_control(_m: mujoco.MjModel, _d: mujoco.MjData) -> None:
        q1, q2 = qpos
        w1, w2 = qvel
        ctrl[0], ctrl[1] = torque_at(q1, q2, w1, w2, held[0], held[1])

    mujoco.set_mjcb_control(stage_control)
    return remember


class _Readout(Protocol):
    def tobytes(self) -> bytes: ...


class _Unsensed:
    """The row source of a model without the readout sensors.

    Its ``control`` wraps the loop's and remembers the state it was called on (the state at
    the start of the step); ``tolist`` then gives that state, MjData's actuator force, and
    zeros for the elbow and the tip, which :func:`plant_points` fills in after the run; as
    raw float64 bytes, like the sensors' row.
    """

    def __init__(self, data: mujoco.MjData, control: ControlFn) -> None:
        self._force = data.actuator_force
        self._state = [0.0, 0.0, 0.0, 0.0]

        def seen(t: float, q1: float, q2: float, w1: float, w2: float) -> ControlOutput:
            self._state = [q1, q2, w1, w2]
            return control(t, q1, q2, w1, w2)

        self.control: ControlFn = seen

    def tobytes(self) -> bytes:
        return _ROW.pack(*self._state, *self._force.tolist(), 0.0, 0.0, 0.0, 0.0, 0.0, 0.0)


def _loop(
    model: mujoco.MjModel,
    data: mujoco.MjData,
    control: ControlFn,
    readout: _Readout,
    record: tuple[list[bytes], list[ControlOutput]],
    caught: list[str],
    n_steps: int,
    progress: Callable[[float], None] | None,
    watching: tuple[Callable[[float, mujoco.MjData], None] | None, int] = (None, 1),
) -> tuple[str | None, bool]:
    """The hot loop: returns (why the run diverged or None, interrupted).

    Diverged: MuJoCo warned during a step (the row the step started from is not kept), or the
    true rate of a joint at a row is outside ±``DIVERGENCE_RATE`` or NaN (that row is not
    kept, and the controller is not called on it): one comparison chain per step.

    ``control`` is called at every step (a slower control period is a wrapper, see
    :func:`_held`). After each step, ``readout.tobytes()`` is the row of the state the step
    started from (the sensors' raw float64s: a third of the cost of ``tolist``, and joined in
    one copy) and the control is its output. Kept lean on purpose, about 1 µs of Python per
    6 µs RK4 step: no branch that the common case does not need, progress reported between
    chunks.
    """
    step = mujoco.mj_step
    qpos, qvel, ctrl = data.qpos, data.qvel, data.ctrl
    read = readout.tobytes
    append_row, append_out = record[0].append, record[1].append
    dt = float(model.opt.timestep)
    chunk = max(1, n_steps // 10) if progress is not None else n_steps
    watch = watching[0]
    if watch is not None:
        chunk = min(chunk, watching[1])
    rate = DIVERGENCE_RATE
    try:
        start = 0
        while start < n_steps:
            stop = min(n_steps, start + chunk)
            # t_k = k dt, the same floats as Trajectory.t, without a multiply per step.
            for t in (np.arange(start, stop) * dt).tolist():
                q1, q2 = qpos.tolist()
                w1, w2 = qvel.tolist()
                if not abs(w1) <= rate >= abs(w2):  # False for NaN too
                    return _too_fast(w1, w2), False
                out = control(t, q1, q2, w1, w2)
                ctrl[0] = out[0]
                ctrl[1] = out[1]
                step(model, data)
                if caught:
                    return f"MuJoCo flagged the run: {caught[0].strip()}", False
                append_row(read())
                append_out(out)
            start = stop
            if progress is not None:
                progress(stop / n_steps)
            if watch is not None:
                watch(float(np.float64(stop) * dt), data)
        # The last row: the state reached, and what the controller would apply from it.
        q1, q2 = qpos.tolist()
        w1, w2 = qvel.tolist()
        if not abs(w1) <= rate >= abs(w2):
            return _too_fast(w1, w2), False
        out = control(float(np.float64(n_steps) * dt), q1, q2, w1, w2)
        ctrl[:] = out[:2]
        mujoco.mj_forward(model, data)
        if caught:
            return f"MuJoCo flagged the run: {caught[0].strip()}", False
        append_row(read())
        append_out(out)
    except KeyboardInterrupt:
        return None, True
    except ConfigError:
        raise
    except (IndexError, TypeError, ValueError) as exc:
        # Where the output is taken apart (here or in a wrapper of this module): not a pair of
        # floats. An error inside the controller's own code is raised as it is.
        if _raised_in_this_module(exc):
            got = repr(out) if "out" in locals() else "an output"
            raise ConfigError(
                f"controller.control returned {got[:80]} ({type(exc).__name__}: {exc}); it must "
                "return (tau1, tau2) [N m] or (tau1, tau2, v1, v2), floats, at every call"
            ) from None
        raise
    return None, False


def _raised_in_this_module(exc: BaseException) -> bool:
    tb = exc.__traceback__
    while tb is not None and tb.tb_next is not None:
        tb = tb.tb_next
    return tb is not None and tb.tb_frame.f_code.co_filename == __file__


def _too_fast(w1: float, w2: float) -> str:
    return (
        f"the plant's rates (q̇1, q̇2) = ({w1:.6g}, {w2:.6g}) rad/s left "
        f"±DIVERGENCE_RATE = ±{DIVERGENCE_RATE:g} rad/s"
    )


def _assemble(
    rows: list[bytes],
    outs: list[ControlOutput],
    model: mujoco.MjModel,
    q_target: tuple[float, float],
    control_every: int,
    *,
    sensed: bool,
    complete: bool,
) -> Trajectory:
    dt = float(model.opt.timestep)
    n = len(outs)
    width = len(outs[0]) if outs else 2
    if width not in (2, 4) or sum(map(len, outs)) != n * width:
        lengths = sorted({len(o) for o in outs})
        raise ConfigError(
            f"controller.control returned tuples of length {lengths}; it must return "
            "(τ1, τ2) or (τ1, τ2, v1, v2) at every call"
        )
    rec = np.frombuffer(b"".join(rows), dtype=np.float64).reshape(n, READOUT_SIZE).copy()
    # fromiter over the flattened tuples is about 30 % faster than np.asarray(outs).
    flat = itertools.chain.from_iterable(outs)
    out = np.fromiter(flat, dtype=float, count=n * width).reshape(n, width)
    q = rec[:, 0:2]
    if sensed:
        elbow, tip = rec[:, _ELBOW], rec[:, _TIP]
    else:
        elbow, tip = plant_points(model, q)
    return Trajectory(
        t=np.arange(n, dtype=float) * dt,
        q=q,
        qdot=rec[:, 2:4],
        tau=out[:, 0:2],
        tau_applied=rec[:, 4:6],
        q_target=np.tile(np.asarray(q_target, dtype=float), (n, 1)),
        elbow=elbow,
        tip=tip,
        v=out[:, 2:4] if width == 4 else None,
        timestep=dt,
        control_every=control_every,
        complete=complete,
    )


def _with_reference(traj: Trajectory, model: mujoco.MjModel, reference: Reference) -> Trajectory:
    """``traj`` with θd(t_k) on every row and the reference's tip beside the plant's."""
    q_target, tip_target = reference_tip(model, reference, traj.t)
    return dataclasses.replace(traj, q_target=q_target, tip_target=tip_target)


def reference_tip(model: mujoco.MjModel, reference: Reference, t: ArrayLike) -> tuple[Array, Array]:
    """θd(t) [rad], (n, 2), and the reference's tip (x, y) [m], (n, 2), at times ``t`` [s], (n,).

    The tip is the path itself for a tip path (one with ``tip_at``), MuJoCo's kinematics of
    θd(t) on ``model`` otherwise.
    """
    times = np.atleast_1d(np.asarray(t, dtype=float))
    q_target = reference.sample(times)[0]
    tip_at = getattr(reference, "tip_at", None)
    tip = tip_at(times) if tip_at is not None else plant_points(model, q_target)[1]
    return q_target, tip


def plant_points(model: mujoco.MjModel, q: ArrayLike) -> tuple[Array, Array]:
    """Elbow and tip (x, y) in the paper's plane [m], (n, 2) each, by MuJoCo's kinematics.

    The elbow is the origin of the arm's second body (``xpos``), the tip its point mass
    (``xipos``): what the ``framepos`` sensors of :func:`twolink_mj.plant.mjcf.load_model` read.
    """
    b2 = int(model.jnt_bodyid[1])
    xpos, xipos = body_positions(model, q)
    return xpos[:, b2][:, [0, 2]], xipos[:, b2][:, [0, 2]]


def body_positions(model: mujoco.MjModel, q: ArrayLike) -> tuple[Array, Array]:
    """Every body's frame origin and centre of mass at each row of ``q``, by ``mj_kinematics``.

    Args:
        model: the arm.
        q: joint angles [rad], (n, nq) or (nq,).

    Returns:
        ``(xpos, xipos)`` in world coordinates [m], each (n, nbody, 3): MjData's own values,
        copied row by row.
    """
    q = np.atleast_2d(np.asarray(q, dtype=float))
    data = mujoco.MjData(model)
    xpos = np.empty((q.shape[0], model.nbody, 3))
    xipos = np.empty((q.shape[0], model.nbody, 3))
    for i, qi in enumerate(q):
        data.qpos[:] = qi
        mujoco.mj_kinematics(model, data)
        xpos[i] = data.xpos
        xipos[i] = data.xipos
    return xpos, xipos
