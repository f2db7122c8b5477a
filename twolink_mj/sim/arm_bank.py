"""Many compiled plants as one MuJoCo model: N copies of the arm side by side, one MjData.

An :class:`ArmBank` is the batch engine's model. The arm's spec is attached N times to an
empty :class:`mujoco.MjSpec` (each at the world origin, collision-free as the MJCF makes it, so
the arms never touch), compiled once, and then every per-body, per-joint, per-dof, per-actuator
and per-sensor parameter of arm i is copied from plant i's own compiled model, derived
quantities included. One ``mj_step`` of the bank then does, arm by arm, the arithmetic that
``mj_step`` does on each plant alone (tested to the bit), at a fraction of the per-call cost.

What one model cannot hold per arm is its options (gravity, timestep, integrator, …), and a
constraint (Coulomb friction, a joint limit) is solved with a tolerance that depends on the
whole model. :func:`group_plants` therefore puts plants with equal options and no constraints
in one bank, and gives every constrained plant a bank of its own (the plant's model itself).
"""

from __future__ import annotations

import copy
import dataclasses
import functools
from collections.abc import Sequence

import mujoco
import numpy as np

from twolink_mj.errors import ConfigError
from twolink_mj.plant.mjcf import _with_readout, plant_spec, readout_sensors

# Model fields copied per arm, by prefix: (count in one plant, leading entries shared by all).
_KINDS = {"body_": ("nbody", 1), "jnt_": ("njnt", 0), "dof_": ("nv", 0)}
_KINDS |= {"actuator_": ("nu", 0), "sensor_": ("nsensor", 0)}
# Sizes every plant of a bank must share with the template arm.
_SIZES = ("nq", "nv", "nu", "na", "nbody", "njnt", "nsensor", "nsensordata", "ntendon", "neq")


@dataclasses.dataclass(frozen=True)
class ArmBank:
    """N arms in one compiled model.

    Attributes:
        model: the bank's model; arm i has qpos, qvel and ctrl entries 2i and 2i + 1.
        n: number of arms.
        readout: address in ``sensordata`` of each arm's readout block
            (:data:`~twolink_mj.plant.mjcf.READOUT_SIZE` values), (n,).
    """

    model: mujoco.MjModel
    n: int
    readout: np.ndarray


def option_key(model: mujoco.MjModel) -> tuple[object, ...]:
    """Everything of ``model.opt`` as a hashable tuple: plants of one bank share it."""
    opt = model.opt
    names = sorted(n for n in dir(opt) if not n.startswith("_") and not callable(getattr(opt, n)))
    return tuple(
        (
            n,
            tuple(np.ravel(getattr(opt, n)).tolist())
            if np.ndim(getattr(opt, n))
            else getattr(opt, n),
        )
        for n in names
    )


def constrained(model: mujoco.MjModel) -> bool:
    """True if the plant has a constraint MuJoCo's solver handles: Coulomb friction, a limit."""
    return bool(np.any(model.dof_frictionloss > 0) or np.any(model.jnt_limited))


def group_plants(plants: Sequence[mujoco.MjModel]) -> list[list[int]]:
    """Indices of the plants that can share a bank: equal options, unconstrained; in order."""
    groups: dict[object, list[int]] = {}
    for i, plant in enumerate(plants):
        key = ("alone", i) if constrained(plant) else option_key(plant)
        groups.setdefault(key, []).append(i)
    return list(groups.values())


def bank_of(plants: Sequence[mujoco.MjModel], *, spec: mujoco.MjSpec | None = None) -> ArmBank:
    """One model holding ``plants`` (compiled by :func:`~twolink_mj.plant.mjcf.compile_plant`).

    Args:
        plants: compiled plants with equal options (see :func:`group_plants`).
        spec: the MJCF spec the plants were compiled from; defaults to ``models/twolink.xml``.

    Raises:
        ConfigError: a plant lacks the readout sensors or has another structure than the spec.
    """
    adr = [readout_sensors(p) for p in plants]
    if any(a is None for a in adr):
        raise ConfigError(
            "every plant of a batch needs the readout sensors: compile it with "
            "twolink_mj.plant.mjcf.compile_plant or build_plant"
        )
    if len(plants) == 1:
        return ArmBank(plants[0], 1, np.array(adr, dtype=np.intp))
    model = copy.copy(_template(len(plants), spec))
    arm = _arm_sizes(spec)
    for i, plant in enumerate(plants):
        for size in _SIZES:
            if getattr(plant, size) != arm[size]:
                raise ConfigError(
                    f"plant {i} has {size} = {getattr(plant, size)}, the arm's spec has "
                    f"{arm[size]}: pass spec= the MjSpec the plants were compiled from"
                )
    for name, shared in _fields(plants[0]).items():
        dst = getattr(model, name)
        src = np.stack([getattr(p, name)[shared:] for p in plants])
        dst[shared:] = src.reshape(-1, *dst.shape[1:])
    for name in _option_names(model):
        setattr(model.opt, name, copy.copy(getattr(plants[0].opt, name)))
    # The arms are collision-free (every geom has contype = conaffinity = 0, as each plant's
    # own model has them): skipping the broad phase over N arms' geoms changes no number.
    if model.ngeom and not (model.geom_contype.any() or model.geom_conaffinity.any()):
        model.opt.disableflags |= int(mujoco.mjtDisableBit.mjDSBL_CONTACT)
    stride = arm["nsensordata"]
    readout = np.arange(len(plants)) * stride + int(adr[0])  # type: ignore[arg-type]
    return ArmBank(model, len(plants), readout)


def _option_names(model: mujoco.MjModel) -> list[str]:
    opt = model.opt
    return [n for n in dir(opt) if not n.startswith("_") and not callable(getattr(opt, n))]


def _fields(plant: mujoco.MjModel) -> dict[str, int]:
    """The per-object model fields to copy (structure, i.e. ids and addresses, left out)."""
    out = {}
    for name in dir(plant):
        for prefix, (count, shared) in _KINDS.items():
            value = getattr(plant, name) if name.startswith(prefix) else None
            if not isinstance(value, np.ndarray) or value.shape[:1] != (getattr(plant, count),):
                continue
            if not value.size:
                continue
            if value.dtype.kind in "iu" and name.endswith(("adr", "num", "id", "type")):
                continue
            out[name] = shared
    return out


def _arm_sizes(spec: mujoco.MjSpec | None) -> dict[str, int]:
    one = _template(1, spec)
    return {s: int(getattr(one, s)) for s in _SIZES}


@functools.lru_cache(maxsize=8)
def _template_cached(n: int) -> mujoco.MjModel:
    return _compile_bank(n, plant_spec())


def _template(n: int, spec: mujoco.MjSpec | None) -> mujoco.MjModel:
    return _template_cached(n) if spec is None else _compile_bank(n, spec)


def _compile_bank(n: int, spec: mujoco.MjSpec) -> mujoco.MjModel:
    """N copies of ``spec``'s arm (with the readout sensors) in one model, in arm order.

    Attaching one spec after another costs O(n) each; attaching doubled banks (1, 2, 4, …
    arms) costs O(n log n) in all: 0.4 s for 1000 arms instead of 30 s.
    """
    arm = _with_readout(spec.copy())
    pieces = {1: arm}
    size = 1
    while 2 * size <= n:
        pieces[2 * size] = _joined([pieces[size], pieces[size]])
        size *= 2
    parts = []
    left = n
    for size in sorted(pieces, reverse=True):
        if left >= size:
            parts.append(pieces[size])
            left -= size
    return _joined(parts).compile()


def _joined(parts: list[mujoco.MjSpec]) -> mujoco.MjSpec:
    """A spec with each of ``parts`` attached at the world origin, in order."""
    parent = mujoco.MjSpec()
    parent.copy_during_attach = True
    first = parts[0]
    parent.option.timestep = first.option.timestep
    parent.option.integrator = first.option.integrator
    parent.option.gravity = first.option.gravity
    for k, part in enumerate(parts):
        parent.attach(part, frame=parent.worldbody.add_frame(), prefix=f"p{k}_")
    return parent
