"""Plant limits through the MJCF actuators, and the float path against MuJoCo."""

from __future__ import annotations

import mujoco
import numpy as np
import pytest

from twolink_mj.control.linearization import ArmTerms
from twolink_mj.control.saturation import realized_v
from twolink_mj.errors import ConfigError
from twolink_mj.plant.builder import build_plant
from twolink_mj.plant.mjcf import load_model
from twolink_mj.plant.options import PlantOptions
from twolink_mj.plant.torque_box import TorqueLimits


def test_limited_plant_clamps_the_applied_torque(model):
    plant = build_plant(limits=TorqueLimits((30.0, 10.0)))
    data = mujoco.MjData(plant)
    data.qpos[:] = (0.4, -0.3)
    for ctrl, expected in (((100.0, -100.0), (30.0, -10.0)), ((12.5, 3.0), (12.5, 3.0))):
        data.ctrl[:] = ctrl
        mujoco.mj_forward(plant, data)
        np.testing.assert_allclose(data.actuator_force, expected, atol=1e-12)
    # Nothing else changed: same mass matrix and bias as the unlimited plant.
    free = mujoco.MjData(model)
    free.qpos[:] = data.qpos
    mujoco.mj_forward(model, free)
    np.testing.assert_allclose(data.qfrc_bias, free.qfrc_bias, atol=1e-12)


def test_limited_plant_keeps_the_base_options():
    base = load_model(gravity=10.0, timestep=0.002, integrator="euler")
    box = TorqueLimits((50.0, 40.0))
    for plant in (
        build_plant(limits=box, gravity=10.0, timestep=0.002, integrator="euler"),
        PlantOptions.of_model(base).build(limits=box),
    ):
        assert plant.opt.timestep == 0.002
        assert plant.opt.integrator == base.opt.integrator
        np.testing.assert_array_equal(plant.opt.gravity, base.opt.gravity)
        np.testing.assert_array_equal(plant.actuator_forcerange, [[-50.0, 50.0], [-40.0, 40.0]])
        np.testing.assert_array_equal(plant.body_mass, base.body_mass)


def test_arm_terms_match_mujoco(model, params, rng):
    terms = ArmTerms(params)
    data = mujoco.MjData(model)
    full = np.zeros((2, 2))
    for q1, q2, w1, w2 in rng.uniform(-4, 4, (30, 4)):
        data.qpos[:] = (q1, q2)
        data.qvel[:] = (w1, w2)
        mujoco.mj_forward(model, data)
        mujoco.mj_fullM(model, data, full)
        m11, m12, m22, b1, b2 = terms(q1, q2, w1, w2)
        np.testing.assert_allclose([[m11, m12], [m12, m22]], full, rtol=1e-8, atol=1e-8)
        np.testing.assert_allclose((b1, b2), data.qfrc_bias, rtol=1e-8, atol=1e-8)
        v = realized_v(m11, m12, m22, b1, b2, 7.0, -3.0)
        np.testing.assert_allclose(full @ v + data.qfrc_bias, (7.0, -3.0), atol=1e-8)


def test_bad_limits_are_refused():
    with pytest.raises(ConfigError, match=r"tau_max\[1\]"):
        TorqueLimits((10.0, 0.0))
    with pytest.raises(ConfigError, match="tau_max"):
        TorqueLimits.of(float("nan"))
    assert TorqueLimits.of(20.0) == TorqueLimits((20.0, 20.0))
    assert TorqueLimits((20.0, 5.0)).label() == "20/5"


def test_excess_is_the_worse_joints_distance_outside_the_box():
    box = TorqueLimits((50.0, 20.0))
    assert box.excess(49.0, -19.0) == 0.0
    assert box.excess(-53.0, 21.0) == 3.0
    assert box.excess(10.0, -26.5) == 6.5
