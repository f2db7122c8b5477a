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
from collections.abc import Sequence

import mujoco
import numpy as np

from twolink_mj.errors import ConfigError
from twolink_mj.plant.mjcf import plant_spec, readout_sensors, with_readout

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
    return tuple(
        (n, tuple(value.ravel().tolist()) if isinstance(value, np.ndarray) else value)
        for n in _option_names(model)
        for value in (getattr(opt, n),)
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
        np.concatenate([getattr(p, name)[shared:] for p in plants], out=dst[shared:])
    for name in _option_names(model):
        setattr(model.opt, name, copy.copy(getattr(plants[0].opt, name)))
    # The arms are collision-free (every geom has contype = conaffinity = 0, as each plant's
    # own model has them): skipping the broad phase over N arms' geoms changes no number.
    if model.ngeom and not (model.geom_contype.any() or model.geom_conaffinity.any()):
        model.opt.disableflags |= int(mujoco.mjtDisableBit.mjDSBL_CONTACT)
    stride = arm["nsensordata"]
    readout = np.arange(len(plants)) * stride + int(adr[0])  # type: ignore[arg-type]
    return ArmBank(model, len(plants), readout)


def _option_names(model: mujoco.MjModel) -> tuple[str, ...]:
    """The names of ``model.opt``'s fields (the same for every model)."""
    return _OPTION_NAMES


def _names_of(opt: mujoco.MjOption) -> tuple[str, ...]:
    return tuple(n for n in dir(opt) if not n.startswith("_") and not callable(getattr(opt, n)))


_OPTION_NAMES = _names_of(mujoco.MjOption())


def _fields(plant: mujoco.MjModel) -> dict[str, int]:
    """The per-object model fields to copy (structure, i.e. ids and addresses, left out)."""
    return _fields_of(plant, tuple(getattr(plant, c) for c, _ in _KINDS.values()))


_FIELDS: dict[tuple[int, ...], dict[str, int]] = {}


def _fields_of(plant: mujoco.MjModel, counts: tuple[int, ...]) -> dict[str, int]:
    """:func:`_fields`, computed once per object counts (the fields depend only on them)."""
    if counts in _FIELDS:
        return _FIELDS[counts]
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
    _FIELDS[counts] = out
    return out


def _arm_sizes(spec: mujoco.MjSpec | None) -> dict[str, int]:
    one = _template(1, spec)
    return {s: int(getattr(one, s)) for s in _SIZES}


_TEMPLATES: dict[tuple[int, str | None], mujoco.MjModel] = {}
_TEMPLATES_KEPT = 8


def _template(n: int, spec: mujoco.MjSpec | None) -> mujoco.MjModel:
    """The compiled bank of n unedited arms of ``spec``, cached by the spec's MJCF text.

    Compiling 250 arms costs about 0.1 s; a sweep builds one bank per task, all of the same
    size and spec. The cache's key is the spec's XML (about 1 ms to write), so an edited spec
    gets a template of its own; the last :data:`_TEMPLATES_KEPT` are kept.
    """
    key = (n, None if spec is None else spec.to_xml())
    model = _TEMPLATES.pop(key, None)
    if model is None:
        model = _compile_bank(n, plant_spec() if spec is None else spec)
    _TEMPLATES[key] = model  # most recent last
    while len(_TEMPLATES) > _TEMPLATES_KEPT:
        del _TEMPLATES[next(iter(_TEMPLATES))]
    return model


def _compile_bank(n: int, spec: mujoco.MjSpec) -> mujoco.MjModel:
    """N copies of ``spec``'s arm (with the readout sensors) in one model, in arm order.

    Attaching one spec after another costs O(n) each; attaching doubled banks (1, 2, 4, …
    arms) costs O(n log n) in all: 0.4 s for 1000 arms instead of 30 s.
    """
    arm = with_readout(spec.copy())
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
