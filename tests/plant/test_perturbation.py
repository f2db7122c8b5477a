"""Plant perturbations: each key edits the compiled MjModel as documented, and nothing else.

The reference for every key is MuJoCo's own compiled model (and, where a key changes the
physics, MuJoCo's own mass matrix, passive and actuator forces) against the unedited MJCF.
"""

from __future__ import annotations

import dataclasses

import mujoco
import numpy as np
import pytest

from twolink_mj.errors import ConfigError
from twolink_mj.plant import dynamics
from twolink_mj.plant.builder import build_plant, nominal_params
from twolink_mj.plant.params import ArmParams
from twolink_mj.plant.perturbation import PLANT_KEYS, PlantPerturbation, keys_help
from twolink_mj.plant.torque_box import TorqueLimits
from twolink_mj.runs.config import RunConfig, execute

# The MjModel fields a perturbation may edit; every other one of them must stay as compiled.
FIELDS = (
    "body_mass", "body_pos", "body_ipos", "dof_damping", "dof_frictionloss", "dof_armature",
    "actuator_gear", "actuator_forcerange", "geom_pos", "geom_size", "site_pos", "dof_solimp",
)  # fmt: skip
L1, L2 = 1, 2  # body ids of link1 and link2 (0 is the world)


def fields(model: mujoco.MjModel) -> dict[str, np.ndarray]:
    out = {name: np.array(getattr(model, name)) for name in FIELDS}
    out["gravity"] = np.array(model.opt.gravity)
    return out


def changed(edit: dict[str, float], **kwargs) -> tuple[dict, dict]:
    """(nominal fields, perturbed fields) of the default arm."""
    return fields(build_plant(**kwargs)), fields(
        build_plant(perturbation=PlantPerturbation.of(edit), **kwargs)
    )


def assert_only(nominal: dict, plant: dict, expected: dict[str, np.ndarray]) -> None:
    """``plant`` equals ``nominal`` except the fields of ``expected``, which equal it."""
    for name, value in nominal.items():
        if name in expected:
            np.testing.assert_allclose(
                plant[name], expected[name], rtol=0, atol=1e-15, err_msg=name
            )
            assert not np.array_equal(plant[name], value), f"{name} did not change"
        else:
            np.testing.assert_array_equal(plant[name], value, err_msg=name)


def with_row(a: np.ndarray, index: tuple, value: float) -> np.ndarray:
    b = a.copy()
    b[index] = value
    return b


@pytest.mark.parametrize(
    ("key", "value", "field", "index"),
    [
        ("mass1", 1.7, "body_mass", (L1,)),
        ("mass2", 1.5, "body_mass", (L2,)),
        ("payload", 0.5, "body_mass", (L2,)),  # 1 kg + 0.5 kg
        ("damping1", 0.3, "dof_damping", (0,)),
        ("damping2", 0.4, "dof_damping", (1,)),
        ("friction1", 0.5, "dof_frictionloss", (0,)),
        ("friction2", 0.25, "dof_frictionloss", (1,)),
        ("armature1", 0.05, "dof_armature", (0,)),
        ("armature2", 0.02, "dof_armature", (1,)),
        ("gain1", 0.2, "actuator_gear", (0, 0)),  # gear 1 -> 1.2
        ("gain2", -0.1, "actuator_gear", (1, 0)),
        ("gravity", 11.0, "gravity", (2,)),  # g points down: -11 on z
    ],
)
def test_each_scalar_key_edits_its_field_only(key, value, field, index):
    nominal, plant = changed({key: value})
    expected = {
        "payload": 1.5,
        "gain1": 1.2,
        "gain2": 0.9,
        "gravity": -11.0,
    }.get(key, value)
    assert_only(nominal, plant, {field: with_row(nominal[field], index, expected)})


def test_friction_impedance_sets_d0_and_dwidth_of_both_joints_only():
    nominal, plant = changed({"friction_impedance": 0.9999})
    expected = nominal["dof_solimp"].copy()
    expected[:, 0:2] = 0.9999
    assert_only(nominal, plant, {"dof_solimp": expected})


def test_the_nominal_arm_is_the_mjcf(model):
    assert PlantPerturbation() == PlantPerturbation.parse("")
    nominal, plant = changed({})
    assert_only(nominal, plant, {})
    assert nominal_params() == ArmParams.from_model(model) == ArmParams(1.0, 1.0, 1.0, 1.0, 9.81)
    # A perturbed run keeps the unedited file's model for its controller.
    config = RunConfig(plant=PlantPerturbation.parse("mass2=1.5,length1=1.2,gravity=11"))
    assert config.controller().params == ArmParams(1.0, 1.0, 1.0, 1.0, 9.81)
    assert ArmParams.from_model(config.load()) == ArmParams(1.0, 1.5, 1.2, 1.0, 11.0)


def test_lengths_move_the_elbow_point_masses_geoms_and_sites():
    nominal, plant = changed({"length1": 1.3, "length2": 0.8})
    model = build_plant(perturbation=PlantPerturbation.of({"length1": 1.3, "length2": 0.8}))
    g = {n: model.geom(n).id for n in ("link1", "mass1", "link2", "mass2")}
    expected = {
        "body_ipos": with_row(with_row(nominal["body_ipos"], (L1, 2), 1.3), (L2, 2), 0.8),
        "body_pos": with_row(nominal["body_pos"], (L2, 2), 1.3),  # the elbow
        "site_pos": with_row(nominal["site_pos"], (model.site("tip").id, 2), 0.8),
        # A capsule from 0 to L compiles to its centre L/2 and half-length L/2.
        "geom_pos": nominal["geom_pos"].copy(),
        "geom_size": nominal["geom_size"].copy(),
    }
    for name, length in (("link1", 1.3), ("link2", 0.8)):
        expected["geom_pos"][g[name], 2] = length / 2
        expected["geom_size"][g[name], 1] = length / 2
    expected["geom_pos"][g["mass1"], 2] = 1.3
    expected["geom_pos"][g["mass2"], 2] = 0.8
    assert_only(nominal, plant, expected)
    assert ArmParams.from_model(model) == ArmParams(1.0, 1.0, 1.3, 0.8, 9.81)
    # MuJoCo's kinematics of the stretched arm: the tip at 45°/-45° where the closed form says.
    data = mujoco.MjData(model)
    data.qpos[:] = (np.pi / 4, -np.pi / 4)
    mujoco.mj_kinematics(model, data)
    np.testing.assert_allclose(
        data.site_xpos[model.site("tip").id],
        [1.3 * np.sin(np.pi / 4), 0.0, 1.3 * np.cos(np.pi / 4) + 0.8],
        rtol=0,
        atol=1e-12,
    )


def mujoco_mass_matrix(model: mujoco.MjModel, q) -> np.ndarray:
    data = mujoco.MjData(model)
    data.qpos[:] = q
    mujoco.mj_forward(model, data)
    full = np.zeros((2, 2))
    mujoco.mj_fullM(model, data, full)
    return full


def test_masses_and_armature_reach_mujocos_mass_matrix():
    q = (0.4, -1.1)
    edit = PlantPerturbation.parse("mass1=1.7,mass2=1.5,armature1=0.05,armature2=0.02")
    model = build_plant(perturbation=edit)
    analytic = dynamics.mass_matrix(ArmParams(1.7, 1.5, 1.0, 1.0, 9.81), q)
    np.testing.assert_allclose(
        mujoco_mass_matrix(model, q), analytic + np.diag([0.05, 0.02]), rtol=0, atol=1e-9
    )


def test_damping_and_gain_reach_mujocos_forces():
    model = build_plant(
        perturbation=PlantPerturbation.parse("damping1=0.3,damping2=0.4,gain1=0.2,gain2=-0.1")
    )
    data = mujoco.MjData(model)
    data.qvel[:] = (2.0, -3.0)
    data.ctrl[:] = (5.0, 7.0)
    mujoco.mj_forward(model, data)
    np.testing.assert_allclose(data.qfrc_passive, [-0.6, 1.2], rtol=0, atol=1e-12)
    # The motor's scalar force is its command; the gear turns it into (1 + gain) x on the joint.
    np.testing.assert_array_equal(data.actuator_force, [5.0, 7.0])
    np.testing.assert_allclose(data.qfrc_actuator, [6.0, 6.3], rtol=0, atol=1e-12)


def test_gain_scales_what_a_torque_box_lets_through_once():
    model = build_plant(
        limits=TorqueLimits((50.0, 50.0)), perturbation=PlantPerturbation.parse("gain1=0.2")
    )
    # The motor's limits are in its own units, before the gear: unchanged by the gain error.
    np.testing.assert_allclose(model.actuator_forcerange, [[-50.0, 50.0], [-50.0, 50.0]])
    data = mujoco.MjData(model)
    data.ctrl[:] = (1000.0, 1000.0)
    mujoco.mj_forward(model, data)
    # ctrl is clamped to ±50 (the box, made at gear 1), and the gear 1.2 gives 60 N m.
    np.testing.assert_allclose(data.qfrc_actuator, [60.0, 50.0], rtol=0, atol=1e-12)


def test_payload_is_mass2_to_the_bit():
    payload, mass2 = PlantPerturbation.parse("payload=0.5"), PlantPerturbation.parse("mass2=1.5")
    a, b = build_plant(perturbation=payload), build_plant(perturbation=mass2)
    for name in ("body_mass", "body_ipos", "body_inertia", "body_subtreemass"):
        np.testing.assert_array_equal(getattr(a, name), getattr(b, name), err_msg=name)
    base = RunConfig(duration=1.0)
    run_a = execute(dataclasses.replace(base, plant=payload)).trajectory.arrays()
    run_b = execute(dataclasses.replace(base, plant=mass2)).trajectory.arrays()
    assert run_a.keys() == run_b.keys()
    for name in run_a:
        np.testing.assert_array_equal(run_a[name], run_b[name], err_msg=name)
    # ... and it differs from the nominal run: the mass reached the plant.
    assert not np.array_equal(run_a["q"], execute(base).trajectory.q)


@pytest.mark.parametrize(
    ("text", "match"),
    [
        ("mass2=0", r"mass2 = 0\.0 is out of range: valid is \(0, 100\] \[kg\]"),
        ("friction1=-0.1", r"friction1 = -0\.1 is out of range: valid is \[0, 1000\] \[N m\]"),
        ("gain2=-1", r"gain2 = -1\.0 is out of range: valid is \[-0\.99, 10\]"),
        ("gravity=nan", r"gravity = nan is out of range"),
        ("mass3=1", r"unknown plant key 'mass3'; valid keys: mass1, mass2"),
        ("mass2", r"'mass2' must be KEY=VALUE"),
        ("mass2=heavy", r"mass2 = 'heavy' is not a number"),
        ("mass2=1,mass2=2", r"mass2 is given twice"),
    ],
)
def test_bad_keys_are_refused_naming_the_value(text, match):
    with pytest.raises(ConfigError, match=match):
        PlantPerturbation.parse(text)


def test_help_lists_every_key_with_unit_and_range():
    text = keys_help()
    for key in PLANT_KEYS.values():
        line = next(li for li in text.splitlines() if li.split()[0] == key.name)
        assert f"[{key.unit}]" in line and key.range_text() in line


def test_a_gain_error_shows_in_the_recorded_applied_torque():
    # The controller commands τ; the joint gets (1 + gain) τ, and that is what is recorded.
    from twolink_mj.runs.config import RunConfig

    config = RunConfig(duration=0.05, plant=PlantPerturbation.parse("gain1=0.2,gain2=-0.1"))
    traj = config.simulate(config.load())
    np.testing.assert_allclose(traj.tau_applied[:, 0], 1.2 * traj.tau[:, 0], rtol=1e-15)
    np.testing.assert_allclose(traj.tau_applied[:, 1], 0.9 * traj.tau[:, 1], rtol=1e-15)
