"""The batch engine: controllers of the batch protocol on N perturbed plants at once.

:func:`simulate_batch` runs what :func:`twolink_mj.sim.closed_loop.simulate` runs, for N samples
stepped together in one MuJoCo model (:mod:`~twolink_mj.sim.arm_bank`) with one batch controller
(:func:`~twolink_mj.control.batch.batch_of`); each sample's :class:`Trajectory` equals the scalar
loop's (tested to round-off). How a diverging sample is isolated from the others is in
``docs/simulation.md`` ("The batch engine").
"""

from __future__ import annotations

import dataclasses
import sys
import threading
from collections.abc import Sequence
from typing import Any

import mujoco
import numpy as np
from numpy.typing import ArrayLike, NDArray

from twolink_mj.control.batch import batch_of
from twolink_mj.errors import ConfigError
from twolink_mj.plant.mjcf import READOUT_SIZE
from twolink_mj.sim.arm_bank import ArmBank, bank_of, group_plants
from twolink_mj.sim.disturbance import DIVERGENCE_RATE, Disturbances
from twolink_mj.sim.mujoco_warnings import captured_warnings
from twolink_mj.sim.trajectory import BATCH_ROW_BYTES, InitialState, Trajectory, check_rows
from twolink_mj.validate import whole

Array = NDArray[np.float64]

_ELBOW, _TIP = slice(6, 9, 2), slice(9, 12, 2)  # (x, z) of MuJoCo's world: the paper's plane
_W = mujoco.mjtWarning
# MuJoCo's warnings that name a bad arm, and how many of their indices one arm has.
_BAD = {int(_W.mjWARN_BADQPOS): 2, int(_W.mjWARN_BADQVEL): 2, int(_W.mjWARN_BADQACC): 2}
_BAD[int(_W.mjWARN_BADCTRL)] = 2


@dataclasses.dataclass(frozen=True)
class BatchResult:
    """What :func:`simulate_batch` recorded, one entry per sample.

    Attributes:
        trajectories: sample i's trajectory; ``complete=False`` if it diverged.
        diverged: whether each sample diverged, (N,).
        messages: why each diverged sample stopped ("" for the others).
    """

    trajectories: tuple[Trajectory, ...]
    diverged: NDArray[np.bool_]
    messages: tuple[str, ...]

    def __len__(self) -> int:
        return len(self.trajectories)

    def __getitem__(self, i: int) -> Trajectory:
        return self.trajectories[i]


def simulate_batch(
    plants: Sequence[mujoco.MjModel],
    controllers: Sequence[object],
    initial: InitialState | Sequence[InitialState],
    *,
    duration: float,
    target: ArrayLike | None = None,
    control_every: int = 1,
    disturbances: Disturbances | Sequence[Disturbances | None] | None = None,
    seeds: int | Sequence[int] | None = None,
    spec: mujoco.MjSpec | None = None,
) -> BatchResult:
    """Run sample i = (plants[i], controllers[i], initial[i]) for ``duration`` seconds, all at once.

    Args:
        plants: compiled plants (:func:`~twolink_mj.plant.builder.build_plant`), N of them.
        controllers: controllers of the batch protocol (``reset_batch``, ``control_batch``;
            :mod:`~twolink_mj.control.protocol`), one per plant (the same object may run
            several arms).
        initial: one initial state for all, or one per sample.
        duration: simulated time [s], > 0; rounded to whole timesteps.
        target: the desired angles θd [rad] recorded with each run, (2,) or (N, 2); None: each
            controller's own ``q_target``.
        control_every: control period in physics steps, >= 1.
        disturbances: one for all, or one per sample (None: none).
        seeds: seed of each sample's noise (the scalar loop's ``seed``), one for all or (N,);
            None: 0.
        spec: the MJCF spec the plants were compiled from; defaults to ``models/twolink.xml``.

    Returns:
        The N trajectories and which diverged.

    Raises:
        ConfigError: a controller has no batch protocol, returns the wrong shape, or an
            argument is out of range.
    """
    n = len(plants)
    if n == 0:
        raise ConfigError("simulate_batch needs at least one plant")
    if len(controllers) != n:
        raise ConfigError(f"{len(controllers)} controllers for {n} plants: give one per plant")
    if batch_of(controllers) is None:
        bad = next(type(c).__name__ for c in controllers if batch_of([c]) is None)
        raise ConfigError(
            f"controller {bad} has no batch protocol (reset_batch, control_batch; see "
            "twolink_mj/control/protocol.py): run it with simulate()"
        )
    if not duration > 0:
        raise ConfigError(f"duration = {duration!r} must be > 0 [s]")
    whole("control_every", control_every)
    inits = _per_sample("initial", initial, n, InitialState)
    dists = _per_sample("disturbances", disturbances, n, Disturbances)
    seed_list = _seeds(seeds, n)
    targets = _targets(target, controllers, n)
    q0 = np.array([s.q for s in inits], dtype=float)
    w0 = np.array([s.qdot for s in inits], dtype=float)
    trajs: list[Trajectory | None] = [None] * n
    diverged = np.zeros(n, dtype=bool)
    messages = [""] * n
    for group in group_plants(plants):
        idx = np.array(group, dtype=np.intp)
        bank = bank_of([plants[i] for i in group], spec=spec)
        dt = float(bank.model.opt.timestep)
        check_rows(duration / dt + 1, runs=len(group), what="the batch", row_bytes=BATCH_ROW_BYTES)
        n_steps = max(1, round(duration / dt))
        inputs = _Inputs.of([dists[i] for i in group], [seed_list[i] for i in group], n_steps)
        batch = batch_of([controllers[i] for i in group])
        run = _run(bank, batch, q0[idx], w0[idx], inputs, n_steps, int(control_every))
        for j, i in enumerate(group):
            rows = int(run.rows[j])
            trajs[i] = _trajectory(run, j, rows, targets[i], dt, int(control_every), n_steps)
            diverged[i] = run.messages[j] != ""
            messages[i] = run.messages[j]
    return BatchResult(tuple(t for t in trajs if t is not None), diverged, tuple(messages))


@dataclasses.dataclass(frozen=True)
class _Inputs:
    """The disturbances of a bank's samples, as arrays over its n arms."""

    q_noise: Array | None  # (n_steps + 1, n, 2)
    w_noise: Array | None
    quantum: Array  # (n,)
    delay: NDArray[np.intp]  # (n,)
    tau_ext: Array  # (n, 2)
    start: Array  # (n,)
    end: Array  # (n,)
    noisy_q: NDArray[np.bool_]  # (n,)
    noisy_w: NDArray[np.bool_]  # (n,)
    quantized: bool  # some arm quantizes its angles

    @classmethod
    def of(cls, dists: list[Disturbances], seeds: list[int], n_steps: int) -> _Inputs:
        n = len(dists)
        shape = (n_steps + 1, 2)
        qn = np.zeros((n_steps + 1, n, 2)) if any(d.q_noise > 0 for d in dists) else None
        wn = np.zeros((n_steps + 1, n, 2)) if any(d.qdot_noise > 0 for d in dists) else None
        for j, (d, seed) in enumerate(zip(dists, seeds, strict=True)):
            rng = np.random.default_rng(seed)
            if d.q_noise > 0:
                assert qn is not None
                qn[:, j] = rng.normal(0.0, d.q_noise, shape)
            if d.qdot_noise > 0:
                assert wn is not None
                wn[:, j] = rng.normal(0.0, d.qdot_noise, shape)
        torques = [d.torque for d in dists]
        return cls(
            q_noise=qn,
            w_noise=wn,
            quantum=np.array([d.quantization for d in dists], dtype=float),
            delay=np.array([d.delay for d in dists], dtype=np.intp),
            tau_ext=np.array([(0.0, 0.0) if t is None else t.tau for t in torques]),
            start=np.array([np.inf if t is None else t.start for t in torques]),
            end=np.array([np.inf if t is None else t.start + t.duration for t in torques]),
            noisy_q=np.array([d.q_noise > 0 for d in dists]),
            noisy_w=np.array([d.qdot_noise > 0 for d in dists]),
            quantized=any(d.quantization > 0 for d in dists),
        )

    def measure(self, s: int, q: Array, w: Array) -> tuple[Array, Array]:
        """θ_meas = quantize(θ + n_θ[s]), θ̇_meas = θ̇ + n_θ̇[s] at physics step s.

        Returns ``q`` and ``w`` themselves (no copy) where nothing disturbs them.
        """
        # a std of 0 adds nothing, not even 0.0 (which would turn -0.0 into 0.0)
        if self.q_noise is not None:
            q = np.where(self.noisy_q[:, None], q + self.q_noise[s], q)
        if self.w_noise is not None:
            w = np.where(self.noisy_w[:, None], w + self.w_noise[s], w)
        if self.quantized:
            step = self.quantum[:, None]
            q = np.where(step > 0, step * np.round(q / np.where(step > 0, step, 1.0)), q)
        return q, w


class _RecordPool:
    """The record memory of this process's last run, reused once no trajectory views it.

    A run of 1000 arms for 3 s records about 0.4 GB. The first write to freshly allocated
    memory faults its pages in, which costs up to 0.3 ms a step for 1000 arms under
    transparent huge pages (``defrag=madvise``: the kernel compacts memory at the fault),
    against 20 µs a step into memory already in use. The pool therefore keeps the last
    record's buffer, and hands it to the next run when every trajectory of its run is gone:
    the buffer's reference count tells, since each trajectory array is a view of it
    (``ndarray.base``). A sweep's worker, one batch after another, so faults its record in
    once. :func:`release_record_memory` drops the buffer.
    """

    KEEP_BYTES = 2 << 30  # larger records are not kept [bytes]

    def __init__(self) -> None:
        self._lock = threading.Lock()
        # The count of a buffer nothing else references, as take() sees it (the pool's
        # reference, its local's and getrefcount's own; measured, not assumed).
        self._buffer: Array | None = np.empty(0)
        buf = self._buffer
        self._free_refs = sys.getrefcount(buf)
        self._buffer = None

    def take(self, size: int) -> Array:
        """A float64 buffer of ``size`` values that nothing else uses (uninitialized)."""
        with self._lock:
            buf = self._buffer
            if buf is not None and buf.size >= size and sys.getrefcount(buf) <= self._free_refs:
                return buf[:size]
            del buf
            fresh = np.empty(size)
            self._buffer = fresh if fresh.nbytes <= self.KEEP_BYTES else None
            return fresh

    def release(self) -> None:
        """Forget the kept buffer (its memory goes once no trajectory views it)."""
        with self._lock:
            self._buffer = None


_POOL = _RecordPool()


def release_record_memory() -> None:
    """Let go of the record memory the batch engine keeps for its next run (see _RecordPool)."""
    _POOL.release()


@dataclasses.dataclass(frozen=True)
class _Run:
    rec: Array  # (n_steps + 1, n, READOUT_SIZE): the readout rows
    out: Array  # (n_steps + 1, 4, n): applied τ1, τ2 [N m] and v1, v2 [rad/s^2], joint-major
    rows: NDArray[np.intp]  # (n,): rows recorded
    messages: list[str]
    width: int  # 2: the controller gave τ only (v not recorded), 4: τ and v


def _run(
    bank: ArmBank,
    batch: Any,
    q0: Array,
    w0: Array,
    inputs: _Inputs,
    n_steps: int,
    every: int,
) -> _Run:
    """The hot loop over one bank: the scalar loop's steps, on all its arms at once.

    ``batch`` is a batch controller (:func:`~twolink_mj.control.batch.batch_of`); one with
    ``control_into(t, q, qdot, out)`` (the closed-form laws) writes into the loop's (4, n)
    array, the others return theirs from ``control_batch`` on copies of the measured state.

    Per step, when every arm is running and nothing is disturbed, the loop is one divergence
    check, one law evaluation into preallocated arrays, one copy into ``ctrl``, the state saved
    for a MuJoCo warning (three copies), ``mj_step`` and one slice copy of the whole bank's
    readout and of the applied (τ, v) into the record: about 150 µs of Python and numpy for
    1000 arms (half of it the law's sines and cosines), against about 1.3 ms of ``mj_step``.
    The record comes from :data:`_POOL`: memory already faulted in, after a first run.
    """
    model, n = bank.model, bank.n
    data = mujoco.MjData(model)
    qpos, qvel = data.qpos.reshape(n, 2), data.qvel.reshape(n, 2)
    ctrl, push = data.ctrl.reshape(n, 2), data.qfrc_applied.reshape(n, 2)
    qpos[:], qvel[:] = q0, w0
    whole = data.sensordata
    contiguous = whole.shape[0] == n * READOUT_SIZE and np.array_equal(
        bank.readout, np.arange(n) * READOUT_SIZE
    )
    readout = whole.reshape(n, READOUT_SIZE) if contiguous else None
    cols = bank.readout[:, None] + np.arange(READOUT_SIZE)
    n_rec = (n_steps + 1) * n * READOUT_SIZE
    memory = _POOL.take(n_rec + (n_steps + 1) * 4 * n)
    rec = memory[:n_rec].reshape(n_steps + 1, n, READOUT_SIZE)
    out = memory[n_rec:].reshape(n_steps + 1, 4, n)
    rows = np.full(n, n_steps + 1, dtype=np.intp)
    messages = [""] * n
    active = np.ones(n, dtype=bool)
    all_active = True
    frozen_q = np.zeros((n, 2))
    depth = int(inputs.delay.max()) + 1
    history = np.zeros((depth, 4, n))
    arms = np.arange(n)
    computed = np.zeros((4, n))  # the law's (τ, v) at the last control instant
    applied = computed if depth == 1 else np.zeros((4, n))  # what the plant gets
    into = getattr(batch, "control_into", None)
    width = 4 if into is not None else 0  # known at the first call otherwise

    def evaluate(t: float, q: Array, w: Array, out: Array) -> None:
        nonlocal width
        if into is not None:
            into(t, q, w, out)
            return
        got = np.asarray(batch.control_batch(t, q.copy(), w.copy()), dtype=float)
        if got.ndim != 2 or got.shape[0] != n or got.shape[1] not in (2, 4):
            raise ConfigError(
                f"{type(batch).__name__}.control_batch returned shape {got.shape}; give "
                f"({n}, 2) torques [N m] or ({n}, 4) torques and v"
            )
        if width and got.shape[1] != width:
            raise ConfigError(
                f"{type(batch).__name__}.control_batch returned {got.shape[1]} columns after "
                f"{width}: the same width at every call"
            )
        width = got.shape[1]
        np.copyto(out[0:width], got.T)

    batch.reset_batch(0.0, q0.copy(), w0.copy())
    rates = np.empty((n, 2))
    pushed = np.isfinite(inputs.start).any()
    saved = (np.empty_like(data.qpos), np.empty_like(data.qvel), np.empty_like(data.qacc_warmstart))
    times = (np.arange(n_steps + 1) * float(model.opt.timestep)).tolist()
    counts = np.array([w.number for w in data.warning])

    def stop(j: int, k: int, why: str) -> None:  # sample j stops with k rows
        nonlocal all_active
        active[j] = False
        all_active = False
        rows[j] = k
        messages[j] = why
        q = qpos[j]
        frozen_q[j] = q if np.all(np.isfinite(q)) else 0.0

    with captured_warnings() as caught:
        for k in range(n_steps + 1):
            t = times[k]
            if not all_active:
                qpos[~active], qvel[~active] = frozen_q[~active], 0.0
            np.abs(qvel, out=rates)
            if not rates.max() <= DIVERGENCE_RATE:  # NaN too
                fast = ~(rates <= DIVERGENCE_RATE)
                for j in np.flatnonzero(fast.any(axis=1) & active).tolist():
                    stop(
                        j,
                        k,
                        f"|qdot| = {np.abs(qvel[j]).max():.3g} rad/s > {DIVERGENCE_RATE:g} "
                        f"at t = {t:.6g} s",
                    )
                    qvel[j] = 0.0
                if not active.any():
                    break
            if k % every == 0:
                evaluate(t, *inputs.measure(k, qpos, qvel), computed)
                if depth > 1:
                    instant = k // every
                    history[instant % depth] = computed
                    lagged = history[np.maximum(instant - inputs.delay, 0) % depth, :, arms]
                    np.copyto(applied, lagged.T)
            np.copyto(ctrl, applied[0:2].T)
            if not all_active:
                ctrl[~active] = 0.0
            if pushed:
                on = (inputs.start <= t) & (t < inputs.end) & active
                push[:] = np.where(on[:, None], inputs.tau_ext, 0.0)
            np.copyto(saved[0], data.qpos)
            np.copyto(saved[1], data.qvel)
            np.copyto(saved[2], data.qacc_warmstart)
            clock = data.time
            while True:
                if k < n_steps:
                    mujoco.mj_step(model, data)
                else:
                    mujoco.mj_forward(model, data)
                if not caught:
                    break
                bad = _flagged(data, counts, n)
                caught.clear()
                counts = np.array([w.number for w in data.warning])
                data.qpos[:], data.qvel[:] = saved[0], saved[1]
                data.qacc_warmstart[:], data.time = saved[2], clock
                for j in bad or np.flatnonzero(active).tolist():
                    if active[j]:
                        stop(j, k, f"MuJoCo flagged the run at t = {t:.6g} s")
                        qvel[j] = 0.0
                        ctrl[j] = 0.0
                        push[j] = 0.0
                qpos[~active], qvel[~active] = frozen_q[~active], 0.0
                if not active.any():
                    break
            rec[k] = readout if readout is not None else whole[cols]
            out[k] = applied
    return _Run(rec, out, rows, messages, width or 4)


def _flagged(data: mujoco.MjData, counts: NDArray[np.int_], n: int) -> list[int]:
    """The arms MuJoCo named in the warnings raised since ``counts``; [] if none can be told."""
    bad = []
    for kind, per_arm in _BAD.items():
        w = data.warning[kind]
        if w.number > counts[kind]:
            bad.append(min(int(w.lastinfo) // per_arm, n - 1))
    return sorted(set(bad))


def _trajectory(
    run: _Run, j: int, rows: int, target: tuple[float, float], dt: float, every: int, n_steps: int
) -> Trajectory:
    rec, out = run.rec[:rows, j], run.out[:rows, :, j]
    return Trajectory(
        t=np.arange(rows, dtype=float) * dt,
        q=rec[:, 0:2],
        qdot=rec[:, 2:4],
        tau=out[:, 0:2],
        tau_applied=rec[:, 4:6],
        q_target=np.tile(np.asarray(target, dtype=float), (rows, 1)),
        elbow=rec[:, _ELBOW],
        tip=rec[:, _TIP],
        v=out[:, 2:4] if run.width == 4 else None,
        timestep=dt,
        control_every=every,
        complete=rows == n_steps + 1 and not run.messages[j],
    )


def _per_sample(name: str, value: Any, n: int, kind: type) -> list[Any]:
    """``value`` as a list of n items: one shared item, or a sequence of n (None: default)."""
    if value is None or isinstance(value, kind):
        return [value if value is not None else kind()] * n
    items = list(value)
    if len(items) != n:
        raise ConfigError(f"{name}: {len(items)} given for {n} samples; give one or one each")
    return [kind() if v is None else v for v in items]


def _seeds(seeds: int | Sequence[int] | None, n: int) -> list[int]:
    if seeds is None:
        return [0] * n
    if isinstance(seeds, int | np.integer):
        return [int(seeds)] * n
    out = [int(s) for s in seeds]
    if len(out) != n:
        raise ConfigError(f"seeds: {len(out)} given for {n} samples; give one or one each")
    return out


def _targets(
    target: ArrayLike | None, controllers: Sequence[object], n: int
) -> list[tuple[float, float]]:
    """The recorded θd of each sample [rad]: ``target`` or each controller's own ``q_target``."""
    if target is None:
        try:
            return [(float(c.q_target[0]), float(c.q_target[1])) for c in controllers]  # type: ignore[attr-defined]
        except (AttributeError, TypeError, IndexError):
            raise ConfigError(
                "target: give the recorded θd [rad], (2,) or (N, 2); a controller has no q_target"
            ) from None
    arr = np.asarray(target, dtype=float)
    if arr.shape == (2,):
        return [(float(arr[0]), float(arr[1]))] * n
    if arr.shape == (n, 2):
        return [(a, b) for a, b in arr.tolist()]
    raise ConfigError(f"target has shape {arr.shape}; give (2,) or ({n}, 2) angles [rad]")
