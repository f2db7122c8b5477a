"""The MJCF is the paper's arm, parameters come from it, and other models are refused."""

from __future__ import annotations

import mujoco
import numpy as np
import pytest

from twolink_mj.errors import ConfigError, ModelError
from twolink_mj.plant.mjcf import DEFAULT_MODEL_PATH, load_model
from twolink_mj.plant.params import ArmParams


def test_model_is_the_paper_arm(model):
    assert model.opt.timestep == 0.001
    assert model.opt.integrator == mujoco.mjtIntegrator.mjINT_RK4
    np.testing.assert_array_equal(model.opt.gravity, [0, 0, -9.81])
    assert model.vis.global_.offwidth >= 1280 and model.vis.global_.offheight >= 720
    assert np.all(model.dof_damping == 0) and np.all(model.dof_armature == 0)
    assert np.all(model.dof_frictionloss == 0)
    np.testing.assert_array_equal(model.actuator_gear[:, 0], [1, 1])
    assert np.all(model.geom_contype == 0) and np.all(model.geom_conaffinity == 0)
    # The visible base is a world geom.
    assert model.geom("base").bodyid == 0


def test_params_are_read_from_the_model(params):
    assert params == ArmParams(m1=1.0, m2=1.0, l1=1.0, l2=1.0, g=9.81)


def test_theta_zero_points_up(model):
    data = mujoco.MjData(model)
    mujoco.mj_kinematics(model, data)
    np.testing.assert_allclose(data.site("tip").xpos, [0, 0, 2], atol=1e-12)
    data.qpos[:] = (np.pi / 2, 0.0)
    mujoco.mj_kinematics(model, data)
    np.testing.assert_allclose(data.site("tip").xpos, [2, 0, 0], atol=1e-12)


def test_params_follow_an_edited_plant():
    spec = mujoco.MjSpec.from_file(str(DEFAULT_MODEL_PATH))
    spec.body("link2").pos = [0, 0, 0.8]
    spec.body("link1").ipos = [0, 0, 0.8]
    spec.body("link2").mass = 2.5
    p = ArmParams.from_model(spec.compile())
    assert (p.l1, p.m2) == pytest.approx((0.8, 2.5))


def test_overrides(tmp_path):
    m = load_model(gravity=10.0, timestep=0.002, integrator="euler")
    assert ArmParams.from_model(m).g == 10.0
    assert m.opt.timestep == 0.002
    with pytest.raises(ConfigError, match="integrator = 'rk5'"):
        load_model(integrator="rk5")
    with pytest.raises(ConfigError, match="gravity = -1"):
        load_model(gravity=-1)


def _xml(body: str, actuators: str = "") -> str:
    return f"<mujoco><worldbody>{body}</worldbody><actuator>{actuators}</actuator></mujoco>"


ARM = """<body name="a"><joint name="j1" type="hinge" axis="0 1 0"/>
<inertial pos="0 0 1" mass="1" diaginertia="1e-9 1e-9 1e-9"/>
<body name="b" pos="0 0 1"><joint name="j2" type="hinge" axis="0 1 0"/>
<inertial pos="0 0 1" mass="1" diaginertia="1e-9 1e-9 1e-9"/>{extra}</body></body>"""
MOTORS = '<motor joint="j1"/><motor joint="j2"/>'


@pytest.mark.parametrize(
    ("xml", "match"),
    [
        (
            _xml(
                ARM.format(
                    extra='<body pos="0 0 1"><joint type="hinge" axis="0 1 0"/>'
                    '<geom size="0.1"/></body>'
                ),
                MOTORS,
            ),
            r"2 hinge joints.*njnt=3",
        ),
        (_xml(ARM.format(extra=""), '<motor joint="j1"/>'), r"2 actuators.*nu=1"),
        (
            _xml(ARM.format(extra="").replace('axis="0 1 0"', 'axis="0 0 1"', 1), MOTORS),
            r"hinge axes must be \+y",
        ),
        (
            _xml(ARM.format(extra="").replace('type="hinge"', 'type="slide"', 1), MOTORS),
            r"must be hinges.*SLIDE",
        ),
        (
            _xml(ARM.format(extra="").replace('pos="0 0 1" mass', 'pos="0 0 0.5" mass', 1), MOTORS),
            r"point mass must sit at the elbow",
        ),
    ],
)
def test_other_models_are_refused_with_what_was_found(tmp_path, xml, match):
    path = tmp_path / "arm.xml"
    path.write_text(xml)
    with pytest.raises(ModelError, match=match):
        load_model(path)


def test_missing_and_malformed_files(tmp_path):
    with pytest.raises(ModelError, match="MJCF file not found"):
        load_model(tmp_path / "nope.xml")
    bad = tmp_path / "bad.xml"
    bad.write_text("<mujoco><worldbody><body></worldbody>")
    with pytest.raises(ModelError, match="could not load MJCF"):
        load_model(bad)


def test_the_readout_block_reads_the_plant_state_force_and_points(tmp_path):
    # A user's arm with unnamed actuators and a sensor of its own in front still gets the one
    # contiguous block, and each value is MuJoCo's own quantity.
    from twolink_mj.plant.mjcf import READOUT_SIZE, plant_spec, readout_sensors, with_readout

    spec = plant_spec()
    for actuator in spec.actuators:
        actuator.name = ""
    spec.add_sensor(name="mine", type=mujoco.mjtSensor.mjSENS_CLOCK)
    path = tmp_path / "unnamed.xml"
    path.write_text(spec.to_xml())
    model = load_model(path)
    adr = readout_sensors(model)
    assert adr == 1 and model.nsensordata == 1 + READOUT_SIZE
    data = mujoco.MjData(model)
    data.qpos[:] = (0.4, -1.1)
    data.qvel[:] = (2.0, -3.0)
    data.ctrl[:] = (7.0, -5.0)
    mujoco.mj_forward(model, data)
    block = data.sensordata[adr : adr + READOUT_SIZE]
    b2 = int(model.jnt_bodyid[1])
    expected = np.concatenate(
        [data.qpos, data.qvel, data.qfrc_actuator, data.xpos[b2], data.xipos[b2]]
    )
    np.testing.assert_array_equal(block, expected)
    np.testing.assert_array_equal(block[4:6], [7.0, -5.0])
    # A file that already holds the block (saved from a compiled plant) keeps one, not two.
    again = tmp_path / "again.xml"
    again.write_text(with_readout(plant_spec()).to_xml())
    assert load_model(again).nsensordata == READOUT_SIZE
