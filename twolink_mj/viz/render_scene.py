"""The picture of one instant of a run, rendered offscreen.

MuJoCo's own scene of the arm, plus extra geoms added after ``mjv_updateScene``: a backdrop
behind the arm's plane, a translucent ghost of the target configuration, and the tip's trail;
and optionally text drawn over the frame. :class:`OffscreenRenderer` is the only object here
that touches the GL context and MjrContext; everything else computes geometry from the model.
"""

from __future__ import annotations

import copy
import dataclasses
from collections.abc import Sequence

import mujoco
import numpy as np
from numpy.typing import NDArray

from twolink_mj.errors import ConfigError
from twolink_mj.sim.closed_loop import body_positions
from twolink_mj.validate import finite, positive
from twolink_mj.viz.choices import DEFAULT_QUALITY as DEFAULT_QUALITY
from twolink_mj.viz.choices import QUALITY_PRESETS as QUALITY_PRESETS
from twolink_mj.viz.choices import Quality as Quality
from twolink_mj.viz.gl_backend import open_context
from twolink_mj.viz.overlay_text import (
    _PAD,
    OverlayColumn,
    TextOverlay,
    _Glyph,
    _LinePixels,
    _overlaps,
    font_scale,
    overlay_columns,
)

Array = NDArray[np.float64]

GHOST_RGBA = (0.2, 0.75, 0.35, 0.35)
TRAIL_RGBA = (0.85, 0.2, 0.75, 1.0)
# The reference's tip path: the recording's colour for it (viz/recording.py), a darker green
# than the ghost, whose tip runs along it.
REFERENCE_RGBA = (40 / 255, 170 / 255, 90 / 255, 1.0)
FLOOR_RGBA = (0.66, 0.68, 0.72, 1.0)
GRID_RGBA = (0.48, 0.5, 0.56, 1.0)
SCALE_RGBA = (0.12, 0.12, 0.15, 1.0)
GRID_SPACING = 0.5  # [m]
PATH_WIDTH = 2.5  # a reference path's width, in trail widths
SCALE_LENGTH = 0.5  # [m]
GHOST_INSET = 0.15
# Geoms whose size[0] is a radius and size[1] a half-length.
_RADIUS_FIRST = (
    int(mujoco.mjtGeom.mjGEOM_SPHERE),
    int(mujoco.mjtGeom.mjGEOM_CAPSULE),
    int(mujoco.mjtGeom.mjGEOM_CYLINDER),
)
BACKDROP_RGBA = (0.8, 0.82, 0.86, 1.0)
# The largest frame any GL implementation we target can render offscreen.
MAX_SIZE = 4096


def quality_preset(name: str) -> Quality:
    """The preset called ``name``.

    Raises:
        ConfigError: naming the valid presets.
    """
    if name not in QUALITY_PRESETS:
        raise ConfigError(f"quality = {name!r}; valid: {', '.join(QUALITY_PRESETS)}")
    return QUALITY_PRESETS[name]


@dataclasses.dataclass(frozen=True)
class CameraSpec:
    """The camera to render from: one of the MJCF's cameras by name, or a free camera.

    Free-camera values left as None take MuJoCo's defaults for the model
    (``mjv_defaultFreeCamera``: looking at the model's centre, from the azimuth and elevation
    in the MJCF's ``<visual><global>``).

    Attributes:
        name: a camera in the MJCF; None for a free camera.
        lookat: point the free camera looks at [m], (3,).
        distance: free camera's distance from ``lookat`` [m].
        azimuth: free camera's azimuth about +z [deg]; 90 looks along +y.
        elevation: free camera's elevation [deg]; negative looks down.
    """

    name: str | None = "front"
    lookat: tuple[float, float, float] | None = None
    distance: float | None = None
    azimuth: float | None = None
    elevation: float | None = None

    def __post_init__(self) -> None:
        free = (self.lookat, self.distance, self.azimuth, self.elevation)
        if self.name is not None and any(v is not None for v in free):
            raise ConfigError(
                f"camera {self.name!r} is a named camera; give free-camera values "
                "(lookat, distance, azimuth, elevation) only with a free camera"
            )
        if self.lookat is not None:
            if len(self.lookat) != 3:
                raise ConfigError(f"camera lookat = {self.lookat!r}: give x, y, z [m]")
            lookat = tuple(finite(f"camera lookat[{i}]", v) for i, v in enumerate(self.lookat))
            object.__setattr__(self, "lookat", lookat)
        if self.distance is not None:
            object.__setattr__(self, "distance", positive("camera distance", self.distance))
        for name in ("azimuth", "elevation"):
            value = getattr(self, name)
            if value is not None:
                object.__setattr__(self, name, finite(f"camera {name}", value))


def make_camera(model: mujoco.MjModel, spec: CameraSpec) -> mujoco.MjvCamera:
    """The ``MjvCamera`` that ``spec`` describes.

    Raises:
        ConfigError: if the named camera is not in the model (naming those that are).
    """
    cam = mujoco.MjvCamera()
    if spec.name is not None:
        cam_id = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_CAMERA, spec.name)
        if cam_id < 0:
            names = [
                mujoco.mj_id2name(model, mujoco.mjtObj.mjOBJ_CAMERA, i) for i in range(model.ncam)
            ]
            raise ConfigError(
                f"camera {spec.name!r} is not in the model; its cameras: {names or 'none'} "
                "(or use a free camera)"
            )
        cam.type = mujoco.mjtCamera.mjCAMERA_FIXED
        cam.fixedcamid = cam_id
        return cam
    mujoco.mjv_defaultFreeCamera(model, cam)
    if spec.lookat is not None:
        cam.lookat[:] = spec.lookat
    if spec.distance is not None:
        cam.distance = spec.distance
    if spec.azimuth is not None:
        cam.azimuth = spec.azimuth
    if spec.elevation is not None:
        cam.elevation = spec.elevation
    return cam


@dataclasses.dataclass(frozen=True)
class ExtraGeom:
    """A geom added to the scene, in the model's size convention (as ``geom_size``).

    Attributes:
        type: a ``mujoco.mjtGeom`` value.
        size: geom size [m], (3,).
        pos: centre in world coordinates [m], (3,).
        mat: orientation, row-major rotation matrix, (9,).
        rgba: colour and opacity, (4,).
        matte: no specular highlight, and lit partly by itself, for an evenly lit surface.
        label: text drawn by MuJoCo at the geom's centre; empty for none.
    """

    type: int
    size: Array
    pos: Array
    mat: Array
    rgba: NDArray[np.float32]
    matte: bool = False
    label: str = ""


def arm_geoms(model: mujoco.MjModel) -> list[int]:
    """Ids of the geoms that move with the arm (those not on the world body)."""
    return [g for g in range(model.ngeom) if model.geom_bodyid[g] != 0]


def ghost_geoms(
    model: mujoco.MjModel,
    q: Sequence[float],
    *,
    rgba: Sequence[float] = GHOST_RGBA,
    inset: float = GHOST_INSET,
) -> list[ExtraGeom]:
    """The arm's geoms posed at joint angles ``q`` [rad], (2,), translucent and slightly thinner.

    The cross-section is shrunk by ``inset`` (a fraction) so that where the arm reaches the
    target the ghost lies inside the opaque arm and is hidden by the depth test, instead of
    tinting it.
    """
    data = mujoco.MjData(model)
    data.qpos[:] = q
    mujoco.mj_kinematics(model, data)
    colour = np.asarray(rgba, dtype=np.float32)
    out = []
    for g in arm_geoms(model):
        kind = int(model.geom_type[g])
        size = model.geom_size[g].copy()
        if kind in _RADIUS_FIRST:
            size[0] *= 1.0 - inset  # the radius; the length stays joint to joint
        else:
            size *= 1.0 - inset
        pos, mat = data.geom_xpos[g].copy(), data.geom_xmat[g].copy()
        out.append(ExtraGeom(kind, size, pos, mat, colour))
    return out


def backdrop_geom(model: mujoco.MjModel, *, rgba: Sequence[float] = BACKDROP_RGBA) -> ExtraGeom:
    """A light wall just behind the arm's x-z plane (on +y), sized from the model's extent."""
    extent = float(model.stat.extent)
    centre = np.asarray(model.stat.center, dtype=float)
    return ExtraGeom(
        int(mujoco.mjtGeom.mjGEOM_BOX),
        np.array([3.0 * extent, 0.01, 3.0 * extent]),
        np.array([centre[0], 0.3 * extent, centre[2]]),
        np.eye(3).ravel(),
        np.asarray(rgba, dtype=np.float32),
        matte=True,
    )


@dataclasses.dataclass(frozen=True)
class Workspace:
    """The disk the arm can sweep in its x-z plane, its geoms' thickness included.

    Attributes:
        centre: the shoulder's anchor in world coordinates [m], (3,).
        radius: the farthest any arm geom reaches from it [m].
    """

    centre: Array
    radius: float


def workspace(model: mujoco.MjModel) -> Workspace:
    """The arm's reach from the model: stretched out (joints at 0), plus its thickest geom."""
    data = mujoco.MjData(model)
    mujoco.mj_kinematics(model, data)
    centre = data.xanchor[0].copy()
    arm = arm_geoms(model)
    far = max(
        float(np.linalg.norm(data.geom_xpos[g] - centre)) + float(model.geom_rbound[g]) for g in arm
    )
    return Workspace(centre, far)


def _box(
    size: Sequence[float], pos: Sequence[float], rgba: Sequence[float], **kw: object
) -> ExtraGeom:
    return ExtraGeom(
        int(mujoco.mjtGeom.mjGEOM_BOX),
        np.asarray(size, dtype=float),
        np.asarray(pos, dtype=float),
        np.eye(3).ravel(),
        np.asarray(rgba, dtype=np.float32),
        **kw,  # type: ignore[arg-type]
    )


def floor_geoms(model: mujoco.MjModel) -> list[ExtraGeom]:
    """A floor just below the lowest reach, its 0.5 m grid, and a 0.5 m scale mark.

    The floor runs from in front of the arm back to the backdrop; the scale bar lies in the
    arm's plane, in the workspace's lower-right corner where the arm never reaches, labelled.
    """
    ws = workspace(model)
    cx, cy, cz = (float(v) for v in ws.centre)
    r = ws.radius
    wall = float(backdrop_geom(model).pos[1]) - 0.01
    top = cz - r - 0.1
    front = cy - r
    half_x = 3.0 * r  # past the sides of a 16:9 window too
    out = [
        _box(
            [half_x, 0.5 * (wall - front), 0.01],
            [cx, 0.5 * (wall + front), top - 0.01],
            FLOOR_RGBA,
            matte=True,
        )
    ]
    line = 0.006  # half-width [m]
    lifted = top + 0.003  # 1 mm clear of the floor: no depth fighting with it
    n = int(half_x // GRID_SPACING)
    for k in range(-n, n + 1):
        out.append(
            _box(
                [line, 0.5 * (wall - front), 0.002],
                [cx + k * GRID_SPACING, 0.5 * (wall + front), lifted],
                GRID_RGBA,
                matte=True,
            )
        )
    y = cy + GRID_SPACING * np.ceil((front - cy) / GRID_SPACING)
    while y < wall:
        out.append(_box([half_x, line, 0.002], [cx, y, lifted], GRID_RGBA, matte=True))
        y += GRID_SPACING
    # The scale mark: outside the disk (its nearest point is 1.12 r from the shoulder).
    x0, z0 = cx + 0.6 * r, cz - 0.95 * r
    half = 0.5 * SCALE_LENGTH
    out.append(_box([half, 0.01, 0.012], [x0 + half, cy, z0], SCALE_RGBA))
    # The label on an invisible geom above the bar: MuJoCo writes it at the geom's centre.
    clear = (0.0, 0.0, 0.0, 0.0)
    out.append(
        _box([0.01] * 3, [x0 + 0.3 * half, cy, z0 + 0.1], clear, label=f"{SCALE_LENGTH:g} m")
    )
    for x in (x0, x0 + SCALE_LENGTH):
        out.append(_box([0.012, 0.01, 0.05], [x, cy, z0], SCALE_RGBA))
    return out


def scenery_geoms(model: mujoco.MjModel) -> list[ExtraGeom]:
    """What every picture of the arm shows around it: backdrop, floor with grid, scale mark."""
    return [backdrop_geom(model), *floor_geoms(model)]


def add_geoms(scene: mujoco.MjvScene, geoms: Sequence[ExtraGeom]) -> None:
    """Append ``geoms`` to ``scene`` (after ``mjv_updateScene``, or to a viewer's ``user_scn``).

    Raises:
        RuntimeError: if the scene has no room left.
    """
    for g in geoms:
        geom = _next_geom(scene)
        mujoco.mjv_initGeom(geom, g.type, g.size, g.pos, g.mat, g.rgba)
        if g.matte:
            geom.specular = 0.0
            geom.emission = 0.25
        if g.label:
            geom.label = g.label
        scene.ngeom += 1


def add_polyline(
    scene: mujoco.MjvScene, points: Array, *, width: float, rgba: Sequence[float]
) -> None:
    """Append lines joining ``points`` [m], (m, 3), ``width`` [px] wide, to ``scene``.

    Raises:
        RuntimeError: if the scene has no room left.
    """
    # Lines, not capsules: a capsule is ~1000 triangles, and 40 of them cost a software
    # renderer more than the arm itself.
    line = int(mujoco.mjtGeom.mjGEOM_LINE)
    colour = np.asarray(rgba, dtype=np.float32)
    zeros, eye = np.zeros(3), np.eye(3).ravel()
    for a, b in zip(points[:-1], points[1:], strict=True):
        geom = _next_geom(scene)
        mujoco.mjv_initGeom(geom, line, zeros, zeros, eye, colour)
        mujoco.mjv_connector(geom, line, width, a, b)
        scene.ngeom += 1


def _next_geom(scene: mujoco.MjvScene) -> mujoco.MjvGeom:
    if scene.ngeom >= scene.maxgeom:
        raise RuntimeError(f"scene is full ({scene.maxgeom} geoms); raise max_extra_geoms")
    return scene.geoms[scene.ngeom]


def behind_plane(model: mujoco.MjModel, xy: Array) -> Array:
    """Points (x, y) of the paper's plane [m], (n, 2), as world points (x, y, z), (n, 3).

    They lie 1 cm behind the arm's plane (+y, away from the front camera), so that the trail,
    in the plane, draws over a reference path it follows instead of flickering with it.
    """
    plane_y = float(workspace(model).centre[1]) + 0.01
    return np.column_stack([xy[:, 0], np.full(len(xy), plane_y), xy[:, 1]])


def tip_positions(model: mujoco.MjModel, q: Array) -> Array:
    """World positions of the tip mass (the last body's centre of mass) [m], (n, 3).

    Args:
        model: the arm.
        q: joint angles [rad], (n, 2).
    """
    return body_positions(model, q)[1][:, int(model.jnt_bodyid[-1])]


def trims(model: mujoco.MjModel, quality: Quality) -> bool:
    """Whether frames can skip work: no shadows, reflections or spotlights.

    Then every pixel shows only the geoms drawn into it, lit per vertex by directional lights,
    whose light is the same at every vertex of a flat face.
    """
    directional = int(mujoco.mjtLightType.mjLIGHT_DIRECTIONAL)
    return not quality.shadows and bool(np.all(model.light_type == directional))


def in_view(camera: mujoco.MjvGLCamera, geoms: Sequence[ExtraGeom], aspect: float) -> NDArray:
    """Which of ``geoms`` may show in a frame from ``camera``, (n,) bool.

    A box is out of view when its 8 corners all lie outside one plane of the camera's frustum
    (widened by 1 %); other geoms and labelled ones (their text can reach into the frame) are
    always in view.

    Args:
        camera: the scene's camera, as ``mjr_render`` uses it (``mjv_averageCamera``).
        geoms: the extra geoms.
        aspect: the frame's width over its height.
    """
    keep = np.ones(len(geoms), dtype=bool)
    box = int(mujoco.mjtGeom.mjGEOM_BOX)
    boxes = [i for i, g in enumerate(geoms) if g.type == box and not g.label]
    if not boxes:
        return keep
    signs = np.array(np.meshgrid([-1, 1], [-1, 1], [-1, 1])).reshape(3, 8).T  # (8, 3)
    size = np.array([geoms[i].size for i in boxes])  # (m, 3)
    mat = np.array([geoms[i].mat for i in boxes]).reshape(-1, 3, 3)
    pos = np.array([geoms[i].pos for i in boxes])
    corners = pos[:, None, :] + np.einsum("mij,mkj->mki", mat, signs[None] * size[:, None, :])
    forward, up = np.asarray(camera.forward, float), np.asarray(camera.up, float)
    rel = corners - np.asarray(camera.pos, float)
    x, y, z = rel @ np.cross(forward, up), rel @ up, rel @ forward  # (m, 8) each
    bottom, top = float(camera.frustum_bottom), float(camera.frustum_top)
    half = float(camera.frustum_width) or 0.5 * aspect * (top - bottom)
    centre, near, far = (float(camera.frustum_center), float(camera.frustum_near),
                         float(camera.frustum_far))  # fmt: skip
    margin = 0.01 * max(half, top - bottom)
    left, right = centre - half - margin, centre + half + margin
    bottom, top = bottom - margin, top + margin
    # Perspective: a point shows where near * (x, y) / z is inside the near plane's rectangle;
    # orthographic: where (x, y) is.
    depth = np.ones_like(z) if camera.orthographic else z / near
    outside = (
        (x < left * depth).all(axis=1)
        | (x > right * depth).all(axis=1)
        | (y < bottom * depth).all(axis=1)
        | (y > top * depth).all(axis=1)
        | (z < near).all(axis=1)
        | (z > far).all(axis=1)
    )
    keep[boxes] = ~outside
    return keep


class OffscreenRenderer:
    """Renders frames of one model offscreen: the scene at ``data`` plus extra geoms and text.

    Renders from a copy of the model whose offscreen buffer and multisampling are set for this
    renderer, so the caller's model is not changed. Use as a context manager, or call
    :meth:`close`.

    Args:
        model: the arm.
        width: frame width [px].
        height: frame height [px].
        quality: a rendering preset.
        camera: which camera to render from.
        max_extra_geoms: room in the scene for geoms added per frame.
        stamp_text: draw text as ``mjr_overlay`` does, its boxes in GL and its letters copied
            from bitmaps read back once: the same pixels, at a fraction of the cost on a
            software renderer. False calls ``mjr_overlay`` for every frame.
        trim: skip drawing work that cannot change a frame without shadows or reflections
            (see :func:`trims`): extra boxes wholly outside the view are left out (the same
            pixels), and box faces are drawn as one quad each instead of subdivided by the
            MJCF's ``numquads`` (the same pixels on matte boxes; a specular box's highlight,
            interpolated from fewer vertices, may move by one level). False draws everything.

    Raises:
        ConfigError: for a size out of range or an unknown camera.
        RenderError: if no GL context can be created (see :mod:`twolink_mj.viz.gl_backend`).
    """

    def __init__(
        self,
        model: mujoco.MjModel,
        width: int,
        height: int,
        *,
        quality: Quality = QUALITY_PRESETS[DEFAULT_QUALITY],
        camera: CameraSpec | None = None,
        max_extra_geoms: int = 1000,
        stamp_text: bool = True,
        trim: bool = True,
    ) -> None:
        for name, value in (("width", width), ("height", height)):
            if int(value) != value or not 1 <= value <= MAX_SIZE:
                raise ConfigError(
                    f"frame {name} = {value!r} must be a whole number of pixels in 1..{MAX_SIZE}"
                )
        self.width, self.height = int(width), int(height)
        self.model = copy.copy(model)
        vis = self.model.vis
        # The frame's size, not the MJCF's (1920x1080): a smaller buffer to allocate and clear.
        vis.global_.offwidth, vis.global_.offheight = self.width, self.height
        vis.quality.offsamples = quality.multisamples
        self.quality = quality
        self.trim = trim and trims(self.model, quality)
        if self.trim:
            vis.quality.numquads = 1
        self.camera = make_camera(self.model, camera if camera is not None else CameraSpec())
        self.option = mujoco.MjvOption()
        self.scene = mujoco.MjvScene(self.model, maxgeom=self.model.ngeom + 10 + max_extra_geoms)
        self.scene.flags[mujoco.mjtRndFlag.mjRND_SHADOW] = quality.shadows
        self.scene.flags[mujoco.mjtRndFlag.mjRND_REFLECTION] = quality.shadows
        self.rect = mujoco.MjrRect(0, 0, self.width, self.height)
        self._pixels = np.empty((self.height, self.width, 3), dtype=np.uint8)
        self._gl, self._mjr = open_context(
            self.model, self.width, self.height, font_scale(self.height)
        )
        self.stamp_text = stamp_text
        # The font's advances as Python ints [px]: indexing the context's array per character
        # costs more than the text's own arithmetic.
        self._char_width = [int(w) for w in self._mjr.charWidth]
        self._glyphs: dict[str, _Glyph] = {}
        self._colours: dict[bool, NDArray[np.uint8]] = {}
        self._lines: dict[str, _LinePixels] = {}
        # Whether each extra geom (kept alive here, so its id is not reused) is in the view of
        # the camera pose _view_key: a fixed camera's scenery is tested once.
        self._view_key: tuple[float, ...] = ()
        self._in_view: dict[int, tuple[ExtraGeom, bool]] = {}

    def render(
        self,
        data: mujoco.MjData,
        *,
        geoms: Sequence[ExtraGeom] = (),
        trail: Array | None = None,
        trail_width: float | None = None,
        trail_rgba: Sequence[float] = TRAIL_RGBA,
        paths: Sequence[tuple[Array, Sequence[float]]] = (),
        text: Sequence[TextOverlay] = (),
    ) -> NDArray[np.uint8]:
        """One frame of ``data`` (after ``mj_forward``), top row first, (height, width, 3).

        Args:
            data: the state to draw; its kinematics must be current.
            geoms: extra geoms to draw.
            trail: points joined by lines, [m], (m, 3); None or fewer than 2 for none.
            trail_width: line width [px]; None for 3 px per 480 px of frame height.
            trail_rgba: colour of the trail, (4,).
            paths: more polylines, as (points [m] (m, 3), rgba (4,)), drawn under the trail
                and ``PATH_WIDTH`` times as wide, so that both show where they coincide.
            text: text overlays.
        """
        if self._mjr is None:
            raise RuntimeError("render() called after close()")
        self._gl.make_current()
        scene = self.scene
        mujoco.mjv_updateScene(
            self.model, data, self.option, None, self.camera, mujoco.mjtCatBit.mjCAT_ALL, scene
        )
        add_geoms(scene, self._visible(geoms) if self.trim else geoms)
        width = self.line_width(trail_width)
        for points, rgba in paths:
            add_polyline(scene, points, width=PATH_WIDTH * width, rgba=rgba)
        if trail is not None and len(trail) >= 2:
            add_polyline(scene, trail, width=width, rgba=trail_rgba)
        columns = self._stamped_columns(text)
        mujoco.mjr_render(self.rect, scene, self._mjr)
        if columns is None:
            for t in text:
                mujoco.mjr_overlay(
                    mujoco.mjtFont.mjFONT_NORMAL, t.corner, self.rect, t.labels, t.values, self._mjr
                )
        else:
            for column in columns:
                mujoco.mjr_rectangle(mujoco.MjrRect(*column.box), 0.0, 0.0, 0.0, 0.5)
        mujoco.mjr_readPixels(self._pixels, None, self.rect, self._mjr)
        # OpenGL's rows start at the bottom.
        frame = self._pixels[::-1].copy()
        for column in columns or ():
            self._stamp(frame, column)
        return frame

    def _visible(self, geoms: Sequence[ExtraGeom]) -> list[ExtraGeom]:
        """``geoms`` less the boxes that lie wholly outside the view of ``self.scene``'s camera."""
        cam = mujoco.mjv_averageCamera(self.scene.camera[0], self.scene.camera[1])
        key = (*cam.pos, *cam.forward, *cam.up, cam.frustum_center, cam.frustum_width,
               cam.frustum_bottom, cam.frustum_top, cam.frustum_near, cam.frustum_far,
               cam.orthographic)  # fmt: skip
        if key != self._view_key or len(self._in_view) > 4096:
            self._view_key, self._in_view = key, {}
        new = [g for g in geoms if id(g) not in self._in_view]
        if new:
            seen = in_view(cam, new, self.width / self.height)
            for g, s in zip(new, seen.tolist(), strict=True):
                self._in_view[id(g)] = (g, s)
        return [g for g in geoms if self._in_view[id(g)][1]]

    def _stamped_columns(self, text: Sequence[TextOverlay]) -> list[OverlayColumn] | None:
        """The columns of ``text`` if their letters can be stamped; None to call mjr_overlay.

        Stamping gives mjr_overlay's pixels when every character is in the font and no box
        covers letters drawn before it (the boxes are drawn first, the letters after the
        read-back).
        """
        if not text or not self.stamp_text:
            return None
        mjr = self._mjr
        chars = set("".join(t.labels + t.values for t in text)) - {"\n"}
        if any(not 32 <= ord(c) < 127 for c in chars):
            return None
        columns = [
            column
            for t in text
            for column in overlay_columns(
                t, self.width, self.height, self._char_width, mjr.charHeight
            )
        ]
        if not self._calibrate(chars):
            return None
        for i, column in enumerate(columns):
            boxes = [self._letter_box(line) for line in column.lines]
            for later in columns[i + 1 :]:
                if any(box is not None and _overlaps(box, later.box) for box in boxes):
                    return None
        return columns

    def _line_pixels(self, text: str) -> _LinePixels:
        """The pixels a line's letters set, from its raster position (cached by text)."""
        pixels = self._lines.get(text)
        if pixels is None:
            xs, ys = [np.zeros(0, np.int64)], [np.zeros(0, np.int64)]
            x = 0
            for c in text:
                glyph = self._glyphs[c]
                xs.append(glyph.dx + x)
                ys.append(glyph.dy)
                x += self._char_width[ord(c)]
            dx, dy = np.concatenate(xs), np.concatenate(ys)
            box = None
            if dx.size:
                box = (int(dx.min()), int(dy.min()), int(np.ptp(dx)) + 1, int(np.ptp(dy)) + 1)
            if len(self._lines) > 256:  # the values change from frame to frame
                self._lines.clear()
            pixels = self._lines[text] = _LinePixels(dx, dy, box)
        return pixels

    def _letter_box(self, line: tuple[str, int, int]) -> tuple[int, int, int, int] | None:
        """The pixels a line's letters set, (left, bottom, width, height) [px]; None if none."""
        text, x, y = line
        box = self._line_pixels(text).box
        return None if box is None else (x + box[0], y + box[1], box[2], box[3])

    def _line_box(self, line: tuple[str, int, int]) -> tuple[int, int, int, int]:
        """Where a line's letters may fall, (left, bottom, width, height) [px], with margin."""
        text, x, y = line
        h = int(self._mjr.charHeight)
        width = sum(self._char_width[ord(c)] for c in text)
        return x - 2, y - 2, width + 4, h + 4

    def _calibrate(self, chars: set[str]) -> bool:
        """Read back the glyphs of ``chars`` not yet known; False if the frame is too small.

        mjr_overlay itself draws them on black, one per line in both columns of a top-left
        overlay, and each one's pixels are kept relative to its raster position. The colours
        of the two columns are read off a first overlay of "0" and "0".
        """
        mjr = self._mjr
        missing = sorted(chars - set(self._glyphs))
        if not missing and self._colours:
            return True
        per_column = (self.height - 1 - 3 * _PAD) // (_PAD + int(mjr.charHeight))
        if per_column < 1 or self.width < 100:
            return False
        probes = [TextOverlay("0", "0")] if not self._colours else []
        while missing:
            batch, missing = missing[: 2 * per_column], missing[2 * per_column :]
            probes.append(TextOverlay("\n".join(batch[:per_column]), "\n".join(batch[per_column:])))
        pixels = np.empty((self.height, self.width, 3), dtype=np.uint8)
        for probe in probes:
            mujoco.mjr_rectangle(self.rect, 0.0, 0.0, 0.0, 1.0)
            mujoco.mjr_overlay(
                mujoco.mjtFont.mjFONT_NORMAL, probe.corner, self.rect, probe.labels,
                probe.values, mjr,
            )  # fmt: skip
            mujoco.mjr_readPixels(pixels, None, self.rect, mjr)
            for column in overlay_columns(
                probe, self.width, self.height, self._char_width, mjr.charHeight
            ):
                for line in column.lines:
                    self._read_glyph(pixels, line, column.grey)
        return True

    def _read_glyph(
        self, pixels: NDArray[np.uint8], line: tuple[str, int, int], grey: bool
    ) -> None:
        """Keep the glyph of a one-character ``line`` drawn in ``pixels`` (rows from the bottom)."""
        char, x, y = line
        left, bottom, w, h = self._line_box(line)
        x0, y0 = max(left, 0), max(bottom, 0)
        cell = pixels[y0 : bottom + h, x0 : min(left + w, self.width)]
        lit = cell.any(axis=2)
        dy, dx = np.nonzero(lit)
        self._glyphs.setdefault(char, _Glyph(dx + (x0 - x), dy + (y0 - y)))
        if dx.size:
            self._colours.setdefault(grey, cell[dy[0], dx[0]].copy())

    def _stamp(self, frame: NDArray[np.uint8], column: OverlayColumn) -> None:
        """Set ``column``'s letters in ``frame`` (rows from the top), as glBitmap sets them."""
        colour = self._colours[column.grey]
        for line in column.lines:
            box = self._letter_box(line)
            if box is None:
                continue
            pixels = self._line_pixels(line[0])
            cols, rows = line[1] + pixels.dx, self.height - 1 - (line[2] + pixels.dy)
            left, bottom, w, h = box
            if left < 0 or bottom < 0 or left + w > self.width or bottom + h > self.height:
                keep = (cols >= 0) & (cols < self.width) & (rows >= 0) & (rows < self.height)
                cols, rows = cols[keep], rows[keep]
            frame[rows, cols] = colour

    def line_width(self, width: float | None = None) -> float:
        """``width`` [px], or 3 px per 480 px of frame height (at least 2) for None."""
        return max(2.0, 3.0 * self.height / 480) if width is None else width

    def close(self) -> None:
        """Free the GL and MuJoCo rendering contexts (idempotent)."""
        if self._mjr is not None:
            self._gl.make_current()
            self._mjr.free()
            self._mjr = None
            self._gl.free()

    def __enter__(self) -> OffscreenRenderer:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()
