"""Recordings read back: the .rrd holds the trajectory, MuJoCo's kinematics and the MJCF.

Every check reads the written file with ``rerun.chunk.RrdReader`` (or runs the ``rerun`` CLI on
it), so it tests what a viewer gets, not what the logging code meant to send.
"""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import textwrap
import time
from pathlib import Path

import mujoco
import numpy as np
import pyarrow as pa
import pytest
import rerun_cli
from rerun.chunk import RrdReader

from twolink_mj.cli.main import main
from twolink_mj.plant.mjcf import DEFAULT_MODEL_PATH
from twolink_mj.runs.config import RunConfig, execute, paper_joints
from twolink_mj.runs.folder import load_trajectory, save_trajectory
from twolink_mj.viz.recording import log_trajectory, new_stream, write_recording

# The CLI binary itself (not the venv's Python wrapper), so that a timeout kills what runs.
RERUN = str(Path(rerun_cli.__file__).with_name("rerun"))
ENV = dict(os.environ, RERUN_ANALYTICS="0")
PLOTS = ("angle/joint1", "angle/joint2", "error", "v", "torque", "tip")


# -- reading a recording back --------------------------------------------------------------------


def chunks(path: Path, *, blueprint: bool = False) -> list:
    reader = RrdReader(path)
    store = reader.blueprints()[0] if blueprint else None
    return reader.stream(store=store).to_chunks()


def temporal(path: Path, entity: str, component: str) -> tuple[np.ndarray, list[pa.Array]]:
    """(sim_time [ns] (n,), one arrow value list per row) of a component, over all chunks."""
    times, rows = [], []
    for c in chunks(path):
        rb = c.to_record_batch()
        if c.entity_path == entity and not c.is_static and component in rb.schema.names:
            times.append(rb.column("sim_time").cast(pa.int64()).to_numpy())
            rows.extend(rb.column(component))
    assert times, f"{entity} has no temporal {component}"
    order = np.argsort(np.concatenate(times), kind="stable")
    return np.concatenate(times)[order], [rows[i] for i in order]


def static(path: Path, entity: str) -> dict[str, list]:
    for c in chunks(path):
        if c.entity_path == entity and c.is_static:
            return {k: v[0] for k, v in c.to_record_batch().to_pydict().items()}
    raise AssertionError(f"no static data at {entity}")


def scalars(path: Path, entity: str) -> tuple[np.ndarray, np.ndarray]:
    t_ns, rows = temporal(path, entity, "Scalars:scalars")
    return t_ns, np.array([r.values.to_numpy() for r in rows])


def vectors(path: Path, entity: str, component: str) -> tuple[np.ndarray, np.ndarray]:
    t_ns, rows = temporal(path, entity, component)
    return t_ns, np.array([np.asarray(r.values.flatten()).reshape(-1) for r in rows], dtype=float)


def verify(path: Path) -> subprocess.CompletedProcess:
    return subprocess.run(
        [RERUN, "rrd", "verify", str(path)], capture_output=True, text=True, env=ENV, timeout=60
    )


def repair(broken: Path, repaired: Path) -> Path:
    """The README's repair: ``rerun rrd merge --continue-on-error``; the result must verify."""
    merge = subprocess.run(
        [RERUN, "rrd", "merge", "--continue-on-error", str(broken), "-o", str(repaired)],
        capture_output=True,
        text=True,
        env=ENV,
        timeout=60,
    )
    assert merge.returncode == 0, merge.stderr
    assert verify(repaired).returncode == 0
    return repaired


def mujoco_poses(model: mujoco.MjModel, q: np.ndarray, *, bodies=(1, 2), site="tip"):
    """World positions, rotation matrices of ``bodies`` and the site position, per row of q."""
    data = mujoco.MjData(model)
    sid = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_SITE, site)
    pos, rot, tip = [], [], []
    for row in q:
        data.qpos[:] = row
        mujoco.mj_kinematics(model, data)
        pos.append(data.xpos[list(bodies)].copy())
        rot.append(data.xmat[list(bodies)].reshape(-1, 3, 3).copy())
        tip.append(data.site_xpos[sid].copy())
    return np.array(pos), np.array(rot), np.array(tip)


def quat_xyzw_to_matrix(q: np.ndarray) -> np.ndarray:
    x, y, z, w = np.moveaxis(np.asarray(q, dtype=float), -1, 0)
    return np.stack(
        [
            np.stack([1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)], -1),
            np.stack([2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)], -1),
            np.stack([2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)], -1),
        ],
        -2,
    )


def world_from_logged(path: Path, entities: list[str]) -> tuple[np.ndarray, np.ndarray]:
    """Compose the logged parent-relative transforms down a chain of entities."""
    pos: np.ndarray | None = None
    rot: np.ndarray | None = None
    for e in entities:
        _, t = vectors(path, e, "Transform3D:translation")
        _, q = vectors(path, e, "Transform3D:quaternion")
        r = quat_xyzw_to_matrix(q)
        if pos is None or rot is None:
            pos, rot = t, r
        else:
            pos = pos + np.einsum("nij,nj->ni", rot, t)
            rot = rot @ r
    assert pos is not None and rot is not None, "no entities"
    return pos, rot


# -- fixtures ------------------------------------------------------------------------------------


@pytest.fixture(scope="module")
def paper_run():
    return execute(RunConfig())


@pytest.fixture(scope="module")
def rrd(tmp_path_factory, paper_run) -> Path:
    path = tmp_path_factory.mktemp("rec") / "run.rrd"
    return write_recording(
        path,
        paper_run.trajectory,
        model=paper_run.model,
        parameters=paper_run.config.as_dict(),
        metrics=paper_run.metrics,
        ideal=paper_run.q_linear,
    )


# -- round trip ----------------------------------------------------------------------------------


def test_rerun_verifies_the_file(rrd):
    result = verify(rrd)
    assert result.returncode == 0, result.stderr


def test_plots_hold_the_trajectory_arrays_on_sim_time(rrd, paper_run):
    traj = paper_run.trajectory
    expected = {
        "angle/joint1": [traj.q[:, 0], traj.q_target[:, 0], paper_run.q_linear[:, 0]],
        "angle/joint2": [traj.q[:, 1], traj.q_target[:, 1], paper_run.q_linear[:, 1]],
        "error": [traj.q_target[:, 0] - traj.q[:, 0], traj.q_target[:, 1] - traj.q[:, 1]],
        "v": [traj.v[:, 0], traj.v[:, 1]],
        "torque": [traj.tau[:, 0], traj.tau_applied[:, 0], traj.tau[:, 1], traj.tau_applied[:, 1]],
        "tip": [traj.tip[:, 0], traj.tip[:, 1]],
    }
    for name, columns in expected.items():
        t_ns, values = scalars(rrd, f"/plots/{name}")
        # The timeline is a duration in ns: the simulated times rounded to the nearest ns.
        np.testing.assert_array_equal(t_ns, np.rint(traj.t * 1e9).astype(np.int64))
        np.testing.assert_array_equal(values, np.column_stack(columns), err_msg=name)
    names = static(rrd, "/plots/torque")["SeriesLines:names"]
    assert names == ["τ1 commanded", "τ1 applied", "τ2 commanded", "τ2 applied"]


def test_time_series_go_in_bulk_one_chunk_per_entity(rrd, paper_run):
    temporal_chunks = {}
    for c in chunks(rrd):
        if not c.is_static:
            temporal_chunks.setdefault(c.entity_path, []).append(c.num_rows)
    for name in PLOTS:
        assert temporal_chunks[f"/plots/{name}"] == [paper_run.trajectory.n]
    assert temporal_chunks["/world/link1"] == [paper_run.trajectory.n]


def test_arm_moves_as_mujoco_kinematics_puts_it(rrd, paper_run):
    traj, model = paper_run.trajectory, paper_run.model
    pos, rot = world_from_logged(rrd, ["/world/link1", "/world/link1/link2"])
    mj_pos, mj_rot, mj_tip = mujoco_poses(model, traj.q)
    link1, link2 = world_from_logged(rrd, ["/world/link1"]), (pos, rot)
    assert np.max(np.abs(link1[0] - mj_pos[:, 0])) < 1e-6
    assert np.max(np.abs(link1[1] - mj_rot[:, 0])) < 1e-6
    assert np.max(np.abs(link2[0] - mj_pos[:, 1])) < 1e-6
    assert np.max(np.abs(link2[1] - mj_rot[:, 1])) < 1e-6
    # The tip (a point 1 m along link 2) through the logged transforms is MuJoCo's tip site.
    tip = link2[0] + link2[1] @ np.array([0.0, 0.0, 1.0])
    assert np.max(np.abs(tip - mj_tip)) < 2e-6


def test_ghost_stands_in_the_target_configuration(rrd, paper_run):
    traj, model = paper_run.trajectory, paper_run.model
    t_ns, _ = vectors(rrd, "/world/target/link1", "Transform3D:translation")
    assert list(t_ns) == [0]  # a constant target costs one row
    pos, rot = world_from_logged(rrd, ["/world/target/link1", "/world/target/link1/link2"])
    mj_pos, mj_rot, _ = mujoco_poses(model, traj.q_target[:1])
    assert np.max(np.abs(pos - mj_pos[:, 1])) < 1e-6
    assert np.max(np.abs(rot - mj_rot[:, 1])) < 1e-6
    ghost = static(rrd, "/world/target/link1/link2/geoms/link2")
    assert (ghost["Capsules3D:colors"][0] & 0xFF) < 255  # translucent


def test_trail_runs_through_mujoco_tip_site(rrd, paper_run):
    traj, model = paper_run.trajectory, paper_run.model
    t_ns, points = vectors(rrd, "/world/tip_trail", "Points3D:positions")
    _, _, mj_tip = mujoco_poses(model, traj.q)
    assert points.shape == (traj.n, 3)
    np.testing.assert_array_equal(t_ns, np.rint(traj.t * 1e9).astype(np.int64))
    assert np.max(np.abs(points - mj_tip)) < 2e-6


def test_geoms_follow_an_edited_mjcf(tmp_path, paper_run):
    spec = mujoco.MjSpec.from_file(str(DEFAULT_MODEL_PATH))
    link2 = spec.geom("link2")
    link2.size = [0.05, 0.4, 0]
    link2.fromto = [np.nan] * 6
    link2.pos = [0.0, 0.0, 0.4]
    spec.geom("mass2").size = [0.12, 0, 0]
    box = spec.body("link1").add_geom()
    box.name, box.type = "marker", mujoco.mjtGeom.mjGEOM_BOX
    box.size, box.pos = [0.1, 0.05, 0.02], [0, 0, 0.5]
    box.rgba = [0.0, 1.0, 0.0, 1.0]
    cylinder = spec.body("link1").add_geom()
    cylinder.name, cylinder.type = "cyl", mujoco.mjtGeom.mjGEOM_CYLINDER
    cylinder.size, cylinder.pos = [0.05, 0.1, 0], [0, 0, 0.3]
    tetra = [[0, 0, 0], [0.1, 0, 0], [0, 0.1, 0], [0, 0, 0.1]]
    mesh = spec.add_mesh()
    mesh.name, mesh.uservert = "tetra", np.ravel(tetra)
    mesh.userface = [0, 2, 1, 0, 1, 3, 0, 3, 2, 1, 2, 3]
    geom = spec.body("link2").add_geom()
    geom.name, geom.type, geom.meshname = "tetra", mujoco.mjtGeom.mjGEOM_MESH, "tetra"
    geom.pos = [0, 0, 0.5]
    model = spec.compile()
    path = write_recording(tmp_path / "edited.rrd", paper_run.trajectory, model=model)
    g = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_GEOM, "link2")
    capsule = static(path, "/world/link1/link2/geoms/link2")
    assert capsule["Capsules3D:radii"] == pytest.approx([model.geom_size[g, 0]])
    assert capsule["Capsules3D:lengths"] == pytest.approx([2 * model.geom_size[g, 1]])
    # rerun's capsule starts at its translation; MuJoCo's is centred on geom_pos.
    start = model.geom_pos[g] - np.array([0, 0, model.geom_size[g, 1]])
    assert capsule["Capsules3D:translations"][0] == pytest.approx(start, abs=1e-6)
    m2 = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_GEOM, "mass2")
    sphere = static(path, "/world/link1/link2/geoms/mass2")
    assert sphere["Ellipsoids3D:half_sizes"][0] == pytest.approx([model.geom_size[m2, 0]] * 3)
    marker = static(path, "/world/link1/geoms/marker")
    b = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_GEOM, "marker")
    assert marker["Boxes3D:half_sizes"][0] == pytest.approx(model.geom_size[b], abs=1e-7)
    assert marker["Boxes3D:centers"][0] == pytest.approx(model.geom_pos[b], abs=1e-7)
    assert marker["Boxes3D:colors"] == [0x00FF00FF]  # rgba from the MJCF, packed 0xRRGGBBAA
    cyl = static(path, "/world/link1/geoms/cyl")
    assert cyl["Cylinders3D:lengths"] == pytest.approx([0.2])
    assert cyl["Cylinders3D:radii"] == pytest.approx([0.05])
    # MuJoCo re-centres a mesh on its geom; drawn in the body frame it is where the MJCF put it.
    drawn = np.array(static(path, "/world/link1/link2/geoms/tetra")["Mesh3D:vertex_positions"])
    np.testing.assert_allclose(drawn, np.array(tetra) + [0, 0, 0.5], atol=1e-6)


def test_text_lists_parameters_and_metrics(rrd, paper_run):
    (text,) = static(rrd, "/info")["TextDocument:text"]
    joint1, joint2 = paper_run.metrics.joints
    # The metrics: a column per joint and one for the unit, no raw keys.
    assert "| | joint 1 | joint 2 | unit |" in text
    assert (
        f"| settling time (±5 % of the step size) | {joint1.settling_time:.4g} | "
        f"{joint2.settling_time:.4g} | s |"
    ) in text
    assert f"| peak applied abs(τ) | {joint1.peak_tau:.4g} | {joint2.peak_tau:.4g} | N·m |" in text
    assert f"| overshoot | {joint1.overshoot_pct:.4g} | {joint2.overshoot_pct:.4g} | % of" in text
    assert "settling_time" not in text and "3 s simulated, complete." in text
    metric_rows = [ln for ln in text.split("## Parameters")[0].splitlines() if ln.startswith("| ")]
    assert len(metric_rows) == 15 and all(ln.count("|") == 5 for ln in metric_rows)
    drift1, drift2 = joint1.drift_rate, joint2.drift_rate
    assert f"| drift, last 10 % | {drift1:.4g} | {drift2:.4g} | rad/s |" in text
    assert f"| joints[0].w0 | {paper_run.config.joints[0].w0:.6g} |" in text
    assert f"| duration | {paper_run.config.duration:.6g} |" in text
    assert "| q_target | -1.5708, 1.5708 |" in text


def _blueprint_values(path: Path, component: str) -> list:
    """Every row's value list of a blueprint component."""
    out: list[object] = []
    for c in chunks(path, blueprint=True):
        rb = c.to_record_batch()
        if component in rb.schema.names:
            out.extend(v for v in rb.column(component).to_pylist() if v is not None)
    return out


def test_blueprint_puts_the_3d_view_beside_the_plots(rrd, paper_run):
    classes = [v[0] for v in _blueprint_values(rrd, "ViewBlueprint:class_identifier")]
    assert sorted(classes) == sorted(["3D", "TextDocument"] + ["TimeSeries"] * 6)
    assert _blueprint_values(rrd, "TimePanelBlueprint:timeline") == [["sim_time"]]
    # The 3D eye looks along the MJCF's front camera axis (+y) at the shoulder's height.
    (eye,) = _blueprint_values(rrd, "EyeControls3D:position")[0]
    (target,) = _blueprint_values(rrd, "EyeControls3D:look_target")[0]
    assert eye[0] == pytest.approx(0) and eye[2] == pytest.approx(0)
    assert target[1] > eye[1]


def test_plots_stand_three_rows_of_two_with_every_legend_shown(rrd):
    # Six plots stacked in one column left each a sixth of the height: τ's legend showed three
    # of its four entries and the error and v axes a single tick.
    def first(c, component: str):
        rb = c.to_record_batch()
        return rb.column(component).to_pylist()[0] if component in rb.schema.names else None

    kinds = {1: "tabs", 2: "horizontal", 3: "vertical"}
    containers, plot_of = {}, {}
    for c in chunks(rrd, blueprint=True):
        path = c.entity_path.strip("/")
        items = first(c, "ContainerBlueprint:contents")
        if items is not None:
            kind = first(c, "ContainerBlueprint:container_kind")[0]
            containers[path] = (kinds.get(kind), items)
        query = first(c, "ViewContents:query")
        if query is not None and "plots/" in query[0]:
            plot_of[path.removesuffix("/ViewContents")] = query[0]
    (grid,) = [
        items for kind, items in containers.values()
        if kind == "vertical" and all(containers.get(i, ("",))[0] == "horizontal" for i in items)
    ]  # fmt: skip
    rows = [[plot_of[v] for v in containers[i][1]] for i in grid]
    assert rows == [
        ["/plots/angle/joint1", "/plots/angle/joint2"],
        ["/plots/error", "/plots/v"],
        ["/plots/torque", "/plots/tip"],
    ]
    assert _blueprint_values(rrd, "PlotLegend:visible") == [[True]] * 6
    names = static(rrd, "/plots/torque")["SeriesLines:names"]
    assert names == ["τ1 commanded", "τ1 applied", "τ2 commanded", "τ2 applied"]


def test_runs_logged_under_their_prefixes_keep_their_own_data(tmp_path, paper_run):
    # Several runs in one stream, as the sweep's worst runs are logged: each under its prefix,
    # with its label and colour.
    fast = execute(RunConfig(joints=paper_joints(8.0), duration=1.0))
    runs = {"w0-4": paper_run.trajectory, "w0-8": fast.trajectory}
    path = tmp_path / "two.rrd"
    rec = new_stream()
    rec.save(path)
    for (name, traj), color in zip(runs.items(), [(31, 119, 180), (214, 39, 40)], strict=True):
        log_trajectory(
            rec, traj, prefix=f"runs/{name}", model=paper_run.model, label=name, color=color
        )
    rec.flush()
    rec.disconnect()
    assert verify(path).returncode == 0
    for name, traj in runs.items():
        t_ns, values = scalars(path, f"/runs/{name}/plots/angle/joint1")
        np.testing.assert_array_equal(values[:, 0], traj.q[:, 0])
        assert len(t_ns) == traj.n
        chain = [f"/runs/{name}/world/link1", f"/runs/{name}/world/link1/link2"]
        pos, _ = world_from_logged(path, chain)
        assert np.max(np.abs(pos[:, [0, 2]] - traj.elbow)) < 1e-6
    lines = static(path, "/runs/w0-8/plots/angle/joint1")
    assert lines["SeriesLines:names"][0] == "w0-8: θ1"


# -- the command line ----------------------------------------------------------------------------


def test_default_simulate_writes_the_full_recording_and_never_spawns(tmp_path, monkeypatch):
    import rerun as rr

    def refuse(*_a, **_k):
        raise AssertionError("a viewer was spawned")

    monkeypatch.setattr(rr, "spawn", refuse)
    monkeypatch.setattr(rr.RecordingStream, "spawn", refuse)
    out = tmp_path / "run"
    assert main(["simulate", "--out", str(out), "--duration", "0.5"]) == 0
    traj = load_trajectory(out / "trajectory.npz")
    _, values = scalars(out / "run.rrd", "/plots/torque")
    np.testing.assert_array_equal(values[:, 0], traj.tau[:, 0])
    assert static(out / "run.rrd", "/world/link1/geoms/link1")["Capsules3D:radii"]


def test_save_flag_writes_the_recording_elsewhere(tmp_path):
    out, target = tmp_path / "run", tmp_path / "elsewhere" / "mine.rrd"
    assert main(["simulate", "--out", str(out), "--duration", "0.2", "--save", str(target)]) == 0
    assert not (out / "run.rrd").exists()
    assert verify(target).returncode == 0
    assert json.loads((out / "manifest.json").read_text())["files"][-1] == str(target)


@pytest.mark.parametrize(
    ("flags", "message"),
    [
        (["--save", "run.txt"], "must name a .rrd file"),
        (["--connect", "--url", "http://127.0.0.1:9876/proxy"], "not a rerun viewer URL"),
        (["--connect", "--url", "rerun+http://127.0.0.1:{port}/proxy"], "no rerun viewer is"),
    ],
)
def test_bad_rerun_flags_are_refused_before_the_run(tmp_path, capsys, flags, message):
    import socket

    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        port = s.getsockname()[1]
    out = tmp_path / "run"
    args = [f.format(port=port) for f in flags]
    assert main(["simulate", "--out", str(out), *args]) == 2
    assert message in capsys.readouterr().err
    assert not (out / "trajectory.npz").exists()


# -- faults --------------------------------------------------------------------------------------


def _twolink(*args: str, **kw) -> subprocess.Popen:
    return subprocess.Popen(
        [sys.executable, "-m", "twolink_mj", *args],
        env=ENV,
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        **kw,
    )


def test_sigint_leaves_a_valid_partial_recording_and_a_second_run_is_refused(tmp_path, capsys):
    # Slow by nature: a real `twolink` process and a real SIGINT, and a second run (in this
    # process: the lock is the first process') while the first still runs.
    out = tmp_path / "long"
    # Long enough (about 5 s of wall time) that the first run is always still running.
    first = _twolink("simulate", "--duration", "600", "--out", str(out))
    # Progress lines end in \r; wait for 10 % so that rows have been computed.
    seen = ""
    deadline = time.monotonic() + 60
    while "10.0 %" not in seen:
        assert time.monotonic() < deadline and first.poll() is None, seen
        seen += first.stderr.read(1)
    capsys.readouterr()
    assert main(["simulate", "--duration", "0.1", "--out", str(out)]) == 2
    assert "in use by another run" in capsys.readouterr().err
    assert first.poll() is None, "the first run ended before the second was refused"
    first.send_signal(signal.SIGINT)
    first.communicate(timeout=60)
    assert first.returncode == 130
    manifest = json.loads((out / "manifest.json").read_text())
    assert manifest["status"] == "interrupted"
    traj = load_trajectory(out / "trajectory.npz")
    assert 60_000 <= traj.n < 600_001
    assert verify(out / "run.rrd").returncode == 0
    t_ns, values = scalars(out / "run.rrd", "/plots/angle/joint1")
    np.testing.assert_array_equal(values[:, 0], traj.q[:, 0])
    assert t_ns[-1] == round(traj.t[-1] * 1e9)
    assert not list(out.glob(".*tmp*"))


_WRITER = textwrap.dedent(
    """
    import sys
    from twolink_mj.viz.recording import write_recording
    from twolink_mj.runs.folder import load_trajectory, save_trajectory
    traj = load_trajectory(sys.argv[1])
    for _ in range(int(sys.argv[3])):
        write_recording(sys.argv[2], traj)
    """
)


def test_two_writers_of_one_path_never_leave_a_corrupt_file(tmp_path):
    # Slow by nature: two 10 s runs, so that the two writers' recordings differ and overlap.
    trajs = {}
    for w0 in (4.0, 8.0):
        result = execute(RunConfig(joints=paper_joints(w0), duration=10.0))
        trajs[w0] = tmp_path / f"w0-{w0:g}.npz"
        save_trajectory(trajs[w0], result.trajectory)
    target = tmp_path / "shared.rrd"
    writers = [
        subprocess.Popen([sys.executable, "-c", _WRITER, str(p), str(target), "6"], env=ENV)
        for p in trajs.values()
    ]
    # While both write, every look at the path finds a complete file or none.
    looks = 0
    while any(w.poll() is None for w in writers):
        if target.exists() and looks < 3:
            snapshot = tmp_path / f"look{looks}.rrd"
            snapshot.write_bytes(target.read_bytes())
            assert verify(snapshot).returncode == 0
            looks += 1
        time.sleep(0.05)
    assert all(w.returncode == 0 for w in writers)
    assert verify(target).returncode == 0
    _, values = scalars(target, "/plots/angle/joint1")
    candidates = [load_trajectory(p).q[:, 0] for p in trajs.values()]
    assert any(np.array_equal(values[:, 0], c) for c in candidates)
    assert not list(tmp_path.glob(".shared.tmp-*"))


_KILLED_WRITER = textwrap.dedent(
    """
    import os, signal, sys
    import rerun as rr
    from twolink_mj.viz.recording import write_recording
    from twolink_mj.runs.folder import load_trajectory, save_trajectory

    send = rr.RecordingStream.send_columns
    calls = []

    def send_then_die(self, *args, **kwargs):
        send(self, *args, **kwargs)
        calls.append(1)
        if len(calls) == int(sys.argv[3]):
            self.flush()
            os.kill(os.getpid(), signal.SIGKILL)

    rr.RecordingStream.send_columns = send_then_die
    write_recording(sys.argv[2], load_trajectory(sys.argv[1]))
    """
)


def test_a_killed_writer_leaves_no_file(tmp_path, paper_run):
    # The recording is encoded in memory and written by this process after: a writer killed
    # while logging leaves neither the final name nor a partial temporary file.
    npz = save_trajectory(tmp_path / "traj.npz", paper_run.trajectory)
    target = tmp_path / "run.rrd"
    killed = subprocess.run(
        [sys.executable, "-c", _KILLED_WRITER, str(npz), str(target), "3"], env=ENV, timeout=60
    )
    assert killed.returncode == -signal.SIGKILL
    assert not target.exists()
    assert list(tmp_path.glob(".run.tmp-*.rrd")) == []


def test_a_truncated_file_is_repaired_by_rrd_merge(tmp_path, rrd, paper_run):
    data = rrd.read_bytes()
    broken = tmp_path / "broken.rrd"
    broken.write_bytes(data[: int(0.6 * len(data))])
    assert verify(broken).returncode != 0
    repaired = repair(broken, tmp_path / "repaired.rrd")
    _, values = scalars(repaired, "/plots/angle/joint1")
    np.testing.assert_array_equal(values[:, 0], paper_run.trajectory.q[:, 0])
