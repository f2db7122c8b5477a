"""The arm in rerun's 3D view, built from the MjModel's bodies and geoms.

Every body becomes an entity under ``world`` whose path follows the kinematic tree
(``world/link1/link2``); its parent-relative pose is logged once per trajectory row with one
``send_columns`` call. Every visible geom becomes a static child entity (``<body>/geoms/<name>``)
with its shape, pose in the body frame and material colour, so an edited MJCF shows up in the
recording without touching this module. The body poses are computed from q in closed form
(vectorized over rows), which matches ``mj_kinematics`` to float32 round-off.
"""

from __future__ import annotations

import dataclasses

import mujoco
import numpy as np
import rerun as rr
from numpy.typing import NDArray

from twolink_mj.errors import ModelError

Array = NDArray[np.float64]

WORLD = "world"
GHOST = "target"
TRAIL = "tip_trail"
GHOST_RGBA = (225, 225, 225, 90)  # a pale translucent arm, told apart from the real one by hue
TRAIL_COLOR = (235, 235, 235, 255)
TRAIL_RADIUS = 0.006  # [m]; thin enough not to hide the tip sphere
TIMELINE = "sim_time"
# Vertical field of view of rerun's default 3D eye [deg]; the screenshot test checks the framing.
RERUN_FOVY = 55.0


@dataclasses.dataclass(frozen=True)
class BodyFrame:
    """How one body's pose relative to its parent follows q.

    Attributes:
        path: entity path relative to the scene root, e.g. ``"link1/link2"``.
        pos: body position in the parent frame [m], (3,).
        quat: body orientation in the parent frame, (w, x, y, z), (4,).
        qposadr: index into q of the body's hinge, or -1 for a body fixed to its parent.
        axis: hinge axis in the body frame, unit, (3,).
        anchor: hinge position in the body frame [m], (3,).
        qpos0: hinge angle of the reference pose [rad].
    """

    path: str
    pos: Array
    quat: Array
    qposadr: int
    axis: Array
    anchor: Array
    qpos0: float

    @property
    def unrotated(self) -> bool:
        """True if the body frame is not rotated relative to its parent at the reference pose."""
        return bool(np.array_equal(self.quat, [1.0, 0.0, 0.0, 0.0]))


@dataclasses.dataclass(frozen=True)
class GeomShape:
    """One visible geom as a static rerun archetype in its body's frame.

    Attributes:
        body: index of the owning body in :attr:`ArmScene.bodies` (-1 for the world body).
        name: entity name (the geom's name, or ``geom<i>``).
        kind: MuJoCo geom type name, e.g. ``"capsule"``.
        rgba: colour, 0-255, (4,).
        pos: geom position in the body frame [m], (3,).
        quat: geom orientation in the body frame, (w, x, y, z), (4,).
        size: MuJoCo ``geom_size`` [m], (3,).
        mesh: (vertices [m] (v, 3), faces (f, 3)) in the body frame for mesh geoms, else None.
    """

    body: int
    name: str
    kind: str
    rgba: tuple[int, int, int, int]
    pos: Array
    quat: Array
    size: Array
    mesh: tuple[Array, NDArray[np.int32]] | None = None


@dataclasses.dataclass(frozen=True)
class ArmScene:
    """The kinematic tree and the visible geoms of a model, ready to log.

    Attributes:
        bodies: every body but the world, parents before children.
        geoms: every visible geom.
        nq: number of joint coordinates the trajectory's q must have.
        eye: (position, look target, up) of the model's first camera in world coordinates [m],
            or None if the model has no camera.
    """

    bodies: tuple[BodyFrame, ...]
    geoms: tuple[GeomShape, ...]
    nq: int
    eye: tuple[Array, Array, Array] | None

    @classmethod
    def from_model(cls, model: mujoco.MjModel) -> ArmScene:
        """Read the bodies, hinges and geoms of ``model``.

        Raises:
            ModelError: if a body moves by anything but one hinge (the arm's only joint kind).
        """
        names = [_name(model, mujoco.mjtObj.mjOBJ_BODY, b, "body") for b in range(model.nbody)]
        paths = [""] * model.nbody
        bodies = []
        for b in range(1, model.nbody):
            parent = int(model.body_parentid[b])
            paths[b] = f"{paths[parent]}/{names[b]}" if parent else names[b]
            bodies.append(_body_frame(model, b, paths[b]))
        # bodies[i] is body i + 1 (the world body, 0, has no entry).
        geoms = tuple(
            _geom_shape(model, g, int(model.geom_bodyid[g]) - 1)
            for g in range(model.ngeom)
            if _visible(model, g)
        )
        return cls(tuple(bodies), geoms, int(model.nq), _camera_eye(model))

    def local_poses(self, q: Array) -> tuple[Array, Array]:
        """Every body's pose relative to its parent at each row of q.

        Args:
            q: joint angles [rad], (n, nq).

        Returns:
            (translations [m] (n, nbody-1, 3), quaternions (w, x, y, z) (n, nbody-1, 4)).
        """
        q = np.asarray(q, dtype=float)
        if q.ndim != 2 or q.shape[1] != self.nq:
            raise ModelError(f"q must have shape (n, {self.nq}) for this model; got {q.shape}")
        n = q.shape[0]
        pos = np.empty((n, len(self.bodies), 3))
        quat = np.empty((n, len(self.bodies), 4))
        for i, body in enumerate(self.bodies):
            pos[:, i] = body.pos
            quat[:, i] = body.quat
            if body.qposadr < 0:
                continue
            half = 0.5 * (q[:, body.qposadr] - body.qpos0)
            hinge = np.empty((n, 4))
            hinge[:, 0] = np.cos(half)
            hinge[:, 1:] = np.sin(half)[:, None] * body.axis
            quat[:, i] = hinge if body.unrotated else quat_mul(body.quat, hinge)
            if body.anchor.any():
                # The hinge turns about its anchor, so the body origin moves with it.
                offset = body.anchor - quat_rotate(hinge, body.anchor)
                pos[:, i] += quat_rotate(body.quat, offset)
        return pos, quat


def _name(model: mujoco.MjModel, kind: mujoco.mjtObj, i: int, fallback: str) -> str:
    name = mujoco.mj_id2name(model, kind, i) or f"{fallback}{i}"
    return rr.escape_entity_path_part(name)


def _body_frame(model: mujoco.MjModel, b: int, path: str) -> BodyFrame:
    joints = range(model.body_jntadr[b], model.body_jntadr[b] + model.body_jntnum[b])
    kinds = [mujoco.mjtJoint(int(model.jnt_type[j])).name for j in joints]
    if len(kinds) > 1 or (kinds and kinds[0] != "mjJNT_HINGE"):
        raise ModelError(
            f"body {path!r} has joints {kinds}; the recording draws bodies that are fixed or "
            "turn about one hinge"
        )
    pos = np.array(model.body_pos[b], dtype=float)
    quat = np.array(model.body_quat[b], dtype=float)
    if not kinds:
        return BodyFrame(path, pos, quat, -1, np.zeros(3), np.zeros(3), 0.0)
    j = joints[0]
    adr = int(model.jnt_qposadr[j])
    return BodyFrame(
        path,
        pos,
        quat,
        adr,
        np.array(model.jnt_axis[j], dtype=float),
        np.array(model.jnt_pos[j], dtype=float),
        float(model.qpos0[adr]),
    )


def _visible(model: mujoco.MjModel, g: int) -> bool:
    # MuJoCo's viewer shows geom groups 0-2 by default; alpha 0 hides a geom.
    return int(model.geom_group[g]) <= 2 and _rgba(model, g)[3] > 0


def _rgba(model: mujoco.MjModel, g: int) -> tuple[int, int, int, int]:
    mat = int(model.geom_matid[g])
    rgba = model.mat_rgba[mat] if mat >= 0 else model.geom_rgba[g]
    r, gr, b, a = (int(round(255 * float(np.clip(c, 0.0, 1.0)))) for c in rgba)
    return r, gr, b, a


def _geom_shape(model: mujoco.MjModel, g: int, body: int) -> GeomShape:
    kind = mujoco.mjtGeom(int(model.geom_type[g])).name.removeprefix("mjGEOM_").lower()
    pos = np.array(model.geom_pos[g], dtype=float)
    quat = np.array(model.geom_quat[g], dtype=float)
    mesh = None
    if kind == "mesh":
        m = int(model.geom_dataid[g])
        v0, nv = int(model.mesh_vertadr[m]), int(model.mesh_vertnum[m])
        f0, nf = int(model.mesh_faceadr[m]), int(model.mesh_facenum[m])
        verts = np.asarray(model.mesh_vert[v0 : v0 + nv], dtype=float)
        mesh = (pos + quat_rotate(quat, verts), np.asarray(model.mesh_face[f0 : f0 + nf], np.int32))
    elif kind not in _ARCHETYPES:
        raise ModelError(
            f"geom {g} has type {kind!r}; the recording draws {sorted([*_ARCHETYPES, 'mesh'])}"
        )
    return GeomShape(
        body,
        _name(model, mujoco.mjtObj.mjOBJ_GEOM, g, "geom"),
        kind,
        _rgba(model, g),
        pos,
        quat,
        np.array(model.geom_size[g], dtype=float),
        mesh,
    )


def _camera_eye(model: mujoco.MjModel) -> tuple[Array, Array, Array] | None:
    """The first fixed world camera as (eye, look target, up), framing what it frames in MuJoCo.

    The eye moves along the view axis so that rerun's field of view spans what the camera's
    ``fovy`` spans at the look target (aimed at the point of the view axis nearest the model's
    centre).
    """
    for c in range(model.ncam):
        if int(model.cam_bodyid[c]) != 0:
            continue
        eye = np.array(model.cam_pos[c], dtype=float)
        frame = np.empty(9)
        mujoco.mju_quat2Mat(frame, model.cam_quat[c])
        rot = frame.reshape(3, 3)
        forward, up = -rot[:, 2], rot[:, 1]  # MuJoCo cameras look along their -z
        depth = max(float(np.dot(model.stat.center - eye, forward)), 1e-3)
        target = eye + depth * forward
        zoom = np.tan(np.radians(model.cam_fovy[c]) / 2) / np.tan(np.radians(RERUN_FOVY) / 2)
        return target - zoom * depth * forward, target, up
    return None


# --- quaternion helpers, (w, x, y, z), broadcasting over leading axes ---


def quat_mul(a: Array, b: Array) -> Array:
    """Hamilton product a ⊗ b of quaternions (w, x, y, z), (..., 4)."""
    a, b = np.asarray(a, dtype=float), np.asarray(b, dtype=float)
    aw, ax, ay, az = np.moveaxis(a, -1, 0)
    bw, bx, by, bz = np.moveaxis(b, -1, 0)
    return np.stack(
        [
            aw * bw - ax * bx - ay * by - az * bz,
            aw * bx + ax * bw + ay * bz - az * by,
            aw * by - ax * bz + ay * bw + az * bx,
            aw * bz + ax * by - ay * bx + az * bw,
        ],
        axis=-1,
    )


def quat_rotate(quat: Array, v: Array) -> Array:
    """Rotate vectors v (..., 3) by unit quaternions (w, x, y, z) (..., 4)."""
    quat, v = np.asarray(quat, dtype=float), np.asarray(v, dtype=float)
    w = quat[..., :1]
    u = quat[..., 1:]
    t = 2.0 * np.cross(u, v)
    return v + w * t + np.cross(u, t)


def _xyzw(quat: Array) -> Array:
    return np.asarray(quat)[..., [1, 2, 3, 0]]


# --- logging ---


def time_column(t: Array) -> rr.TimeColumn:
    """The ``sim_time`` column of times t [s], (n,), rounded to the nearest ns.

    rerun truncates float seconds to ns, which puts k·dt up to 1 ns early; rounding here keeps
    every row within 0.5 ns of the simulated time.
    """
    ns = np.rint(np.asarray(t, dtype=float) * 1e9).astype("timedelta64[ns]")
    return rr.TimeColumn(TIMELINE, duration=ns)


def _archetype(shape: GeomShape, rgba: tuple[int, int, int, int]) -> rr.AsComponents:
    """The rerun archetype that draws ``shape`` in its body frame."""
    solid = rr.components.FillMode.Solid
    r = float(shape.size[0])
    if shape.kind == "sphere":
        return rr.Ellipsoids3D(
            centers=[shape.pos], half_sizes=[[r, r, r]], colors=[rgba], fill_mode=solid
        )
    if shape.kind == "ellipsoid":
        return rr.Ellipsoids3D(
            centers=[shape.pos],
            half_sizes=[shape.size],
            quaternions=[_xyzw(shape.quat)],
            colors=[rgba],
            fill_mode=solid,
        )
    if shape.kind == "capsule":
        # rerun's capsule runs from its origin along +z; MuJoCo's is centred on the geom.
        half = float(shape.size[1])
        start = shape.pos - quat_rotate(shape.quat, np.array([0.0, 0.0, half]))
        return rr.Capsules3D(
            lengths=[2 * half],
            radii=[r],
            translations=[start],
            quaternions=[_xyzw(shape.quat)],
            colors=[rgba],
            fill_mode=solid,
        )
    if shape.kind == "cylinder":
        return rr.Cylinders3D(
            lengths=[2 * float(shape.size[1])],
            radii=[r],
            centers=[shape.pos],
            quaternions=[_xyzw(shape.quat)],
            colors=[rgba],
            fill_mode=solid,
        )
    if shape.kind in ("box", "plane"):
        # A plane of size 0 is infinite in MuJoCo; draw 5 m of it.
        extent = shape.size.copy()
        if shape.kind == "plane":
            extent = np.array([extent[0] or 5.0, extent[1] or 5.0, 1e-3])
        return rr.Boxes3D(
            centers=[shape.pos],
            half_sizes=[extent],
            quaternions=[_xyzw(shape.quat)],
            colors=[rgba],
            fill_mode=solid,
        )
    assert shape.mesh is not None
    verts, faces = shape.mesh
    return rr.Mesh3D(vertex_positions=verts, triangle_indices=faces, albedo_factor=rgba)


_ARCHETYPES = ("sphere", "ellipsoid", "capsule", "cylinder", "box", "plane")


def _geom_path(scene: ArmScene, root: str, shape: GeomShape) -> str:
    body = scene.bodies[shape.body].path if shape.body >= 0 else ""
    return f"{root}/{body}/geoms/{shape.name}" if body else f"{root}/geoms/{shape.name}"


def log_geoms(
    rec: rr.RecordingStream,
    scene: ArmScene,
    root: str,
    *,
    tint: tuple[int, int, int, int] | None = None,
    moving_only: bool = False,
) -> None:
    """Log every geom of the scene as static shapes under ``root``.

    Args:
        rec: where to log.
        scene: the model's scene.
        root: entity path of the scene root (the world body).
        tint: RGBA (0-255) replacing the moving geoms' colours, e.g. a run's colour in a
            comparison or the ghost's; None keeps the MJCF's colours.
        moving_only: skip geoms fixed to the world (a ghost needs no second base).
    """
    for shape in scene.geoms:
        if moving_only and shape.body < 0:
            continue
        rgba = tint if tint is not None and shape.body >= 0 else shape.rgba
        rec.log(_geom_path(scene, root, shape), _archetype(shape, rgba), static=True)


def log_body_motion(
    rec: rr.RecordingStream,
    scene: ArmScene,
    root: str,
    t: Array,
    q: Array,
    *,
    previous: Array | None = None,
) -> None:
    """Log each body's parent-relative transform over time: one ``send_columns`` per body.

    Rows that repeat the previous row's q are left out: the viewer shows the latest pose at or
    before the cursor, so a constant target costs one row instead of n.

    Args:
        rec: where to log.
        scene: the model's scene.
        root: entity path of the scene root.
        t: time of each row [s], (n,).
        q: joint angles [rad], (n, nq).
        previous: the row logged before these (a run logged in chunks), (nq,), or None; a
            first row that repeats it is left out too.
    """
    q = np.asarray(q, dtype=float)
    keep = np.ones(q.shape[0], dtype=bool)
    keep[1:] = np.any(q[1:] != q[:-1], axis=1)
    if previous is not None and q.shape[0]:
        keep[0] = bool(np.any(q[0] != previous))
    if not keep.any():
        return
    pos, quat = scene.local_poses(q[keep])
    pos32 = pos.astype(np.float32)
    quat32 = _xyzw(quat).astype(np.float32)
    times = time_column(np.asarray(t)[keep])
    for i, body in enumerate(scene.bodies):
        rec.send_columns(
            f"{root}/{body.path}",
            indexes=[times],
            columns=rr.Transform3D.columns(translation=pos32[:, i], quaternion=quat32[:, i]),
        )


def log_trail(
    rec: rr.RecordingStream,
    path: str,
    times: rr.TimeColumn,
    points: Array,
    *,
    color: tuple[int, int, int, int] = TRAIL_COLOR,
    style: bool = True,
) -> None:
    """Log a trail as one point per row.

    Shown with a visible time range from the start to the cursor (see the blueprint), the points
    add up to the path travelled so far; at one point per physics step they touch. (One line
    segment per row would read the same but makes ``rerun rrd verify`` quadratic in the rows.)

    Args:
        rec: where to log.
        path: entity path of the trail.
        times: the timeline column, n rows.
        points: world positions [m], (n, 3).
        color: RGBA, 0-255.
        style: also log the colour and radius (static); False for the later chunks of a run
            logged in chunks.
    """
    if style:
        rec.log(path, rr.Points3D.from_fields(colors=[color], radii=[TRAIL_RADIUS]), static=True)
    rec.send_columns(
        path,
        indexes=[times],
        columns=rr.Points3D.columns(positions=np.asarray(points, dtype=np.float32)),
    )
