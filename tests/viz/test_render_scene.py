"""The geometry the renderer draws from: MuJoCo's kinematics, one loop for the plant's points
(``sim/closed_loop.py``) and the video's tip (``viz/render_scene.py``)."""

from __future__ import annotations

import mujoco
import numpy as np

from twolink_mj.sim.closed_loop import body_positions, plant_points
from twolink_mj.viz.render_scene import tip_positions


def test_tip_positions_are_the_plant_points_tip_and_the_closed_form(model, rng):
    q = rng.uniform(-np.pi, np.pi, size=(50, 2))
    tip = tip_positions(model, q)
    elbow_xy, tip_xy = plant_points(model, q)
    # One loop serves both: the same MuJoCo numbers, bit for bit.
    np.testing.assert_array_equal(tip[:, [0, 2]], tip_xy)
    # The MJCF's arm: links of 1 m, theta = 0 straight up, both hinges about +y.
    a, b = q[:, 0], q[:, 0] + q[:, 1]
    np.testing.assert_allclose(elbow_xy, np.column_stack([np.sin(a), np.cos(a)]), atol=1e-12)
    expected = np.column_stack([np.sin(a) + np.sin(b), np.cos(a) + np.cos(b)])
    np.testing.assert_allclose(tip_xy, expected, atol=1e-12)
    np.testing.assert_allclose(tip[:, 1], 0.0, atol=1e-12)


def test_body_positions_of_one_pose_are_mujocos_own(model, rng):
    q = rng.uniform(-np.pi, np.pi, size=2)
    xpos, xipos = body_positions(model, q)
    data = mujoco.MjData(model)
    data.qpos[:] = q
    mujoco.mj_forward(model, data)
    assert xpos.shape == xipos.shape == (1, model.nbody, 3)
    np.testing.assert_array_equal(xpos[0], data.xpos)
    np.testing.assert_array_equal(xipos[0], data.xipos)
