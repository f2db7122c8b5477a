"""The renderer's inputs and text: MuJoCo's kinematics, one loop for the plant's points
(``sim/closed_loop.py``) and the video's tip; overlay text stamped as mjr_overlay draws it;
frames trimmed of work that does not show, against the frames drawn in full."""

from __future__ import annotations

import mujoco
import numpy as np
import pytest

from twolink_mj.sim.closed_loop import body_positions, plant_points
from twolink_mj.viz.overlay_text import TextOverlay
from twolink_mj.viz.render_scene import (
    QUALITY_PRESETS,
    CameraSpec,
    OffscreenRenderer,
    ghost_geoms,
    scenery_geoms,
    tip_positions,
    trims,
)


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


GRID = mujoco.mjtGridPos
TEXTS = [
    TextOverlay("t [s]\ntheta [rad]\ntau [N m]", "0.123\n+1.000, -0.500\n+12.3, -4.5"),
    TextOverlay("settling [s] (5 % step)\noffset", "n/a, 1.2\n-", int(GRID.mjGRID_BOTTOMLEFT)),
    TextOverlay("AbcXYZ_{}|~", "!@#$^&*()", int(GRID.mjGRID_TOPRIGHT)),
    TextOverlay("one column\nending in a newline\n", "", int(GRID.mjGRID_BOTTOMRIGHT)),
]


@pytest.mark.parametrize("size", [(640, 480), (322, 240), (1280, 722)])
def test_stamped_text_has_the_pixels_of_mjr_overlay(model, require_system, size):
    """Letters copied from read-back glyphs give MuJoCo's own overlay, pixel for pixel."""
    require_system("egl")
    data = mujoco.MjData(model)
    data.qpos[:] = [0.4, -0.9]
    mujoco.mj_forward(model, data)
    frames = {}
    for stamp in (True, False):
        with OffscreenRenderer(model, *size, stamp_text=stamp) as renderer:
            frames[stamp] = [renderer.render(data, text=[t]) for t in TEXTS]
            frames[stamp].append(renderer.render(data, text=TEXTS))
            if stamp:  # each overlay was stamped, not handed to mjr_overlay
                assert all(renderer._stamped_columns([t]) is not None for t in TEXTS)
    bare = OffscreenRenderer(model, *size)
    with bare:
        plain = bare.render(data)
    for stamped, drawn in zip(frames[True], frames[False], strict=True):
        np.testing.assert_array_equal(stamped, drawn)
        assert (drawn != plain).any(axis=2).sum() > 50  # the letters are there


def test_text_outside_the_font_goes_to_mjr_overlay(model, require_system):
    require_system("egl")
    with OffscreenRenderer(model, 320, 240) as renderer:
        assert renderer._stamped_columns([TextOverlay("θ [rad]", "1")]) is None
        assert renderer._stamped_columns([TextOverlay("q [rad]", "1")]) is not None


# The front camera of the video, and a free camera from the side and above, from which the
# floor's grid runs off the frame's edges at an angle.
CAMERAS = [CameraSpec(), CameraSpec(name=None, azimuth=60.0, elevation=-25.0, distance=4.0)]


@pytest.mark.parametrize("camera", CAMERAS, ids=["front", "oblique"])
def test_trimmed_frames_are_the_full_frames(model, require_system, camera):
    """Boxes left out as out of view draw nothing, and one quad per box face changes a
    specular highlight by a level: the trimmed frame is the frame drawn in full."""
    require_system("egl")
    data = mujoco.MjData(model)
    data.qpos[:] = [0.6, -0.9]
    mujoco.mj_forward(model, data)
    geoms = scenery_geoms(model) + ghost_geoms(model, [0.3, 0.2])
    with OffscreenRenderer(model, 640, 480, camera=camera) as trimmed:
        assert trimmed.trim and trimmed._mjr is not None
        fast = trimmed.render(data, geoms=geoms)
        kept = trimmed._visible(geoms)
    out = [g for g in geoms if all(g is not k for k in kept)]
    assert len(out) >= 5  # grid lines past the frame's sides
    with OffscreenRenderer(model, 640, 480, camera=camera, trim=False) as full:
        assert not full.trim
        drawn = full.render(data, geoms=geoms)
        # Drawn in full, the boxes judged out of view leave the bare frame as it is.
        np.testing.assert_array_equal(full.render(data, geoms=out), full.render(data))
    diff = np.abs(fast.astype(int) - drawn).max(axis=2)
    assert (diff > 0).sum() < 0.002 * diff.size  # 217 px (front) and 6 px (oblique) of 307200
    # Where a face's triangles now meet elsewhere, an edge pixel of a thin grid line far away
    # may fall on the other side (2 px, oblique).
    assert (diff > 1).sum() <= 10


def test_frames_with_shadows_or_spotlights_are_drawn_in_full(model):
    assert trims(model, QUALITY_PRESETS["fast"])
    assert trims(model, QUALITY_PRESETS["standard"])
    assert not trims(model, QUALITY_PRESETS["high"])
    spot = mujoco.MjSpec.from_string(
        '<mujoco><worldbody><light type="spot" pos="0 0 2"/><geom size="1"/></worldbody></mujoco>'
    ).compile()
    assert not trims(spot, QUALITY_PRESETS["fast"])
