"""``twolink reproduce-paper`` end to end: every output, and the errata backing every miss."""

from __future__ import annotations

import contextlib
import csv
import io
import json
from pathlib import Path

import matplotlib.image
import numpy as np
import pytest

from twolink_mj.cli.main import main
from twolink_mj.experiments.paper.table1 import LABELS, TORQUE_KEYS, load_published
from twolink_mj.runs.folder import load_trajectory

DOCS = Path(__file__).resolve().parents[2] / "docs" / "reproducing-the-paper.md"
FILES = [
    "table1.md",
    "table1.csv",
    "errata.md",
    *(f"fig{i}.png" for i in range(4, 10)),
    "chosen-design.rrd",
    "chosen-design/trajectory.npz",
    "manifest.json",
]


@pytest.fixture(scope="module")
def out(tmp_path_factory, require_system):
    require_system("egl")  # for --video
    # Slow by nature: the whole reproduction (27 closed loops, side by side on every core, and
    # the figures), once for the module.
    folder = tmp_path_factory.mktemp("paper")
    # A tiny video keeps the rendering cheap; the video module's own tests cover its content.
    argv = [
        "reproduce-paper",
        "--out",
        str(folder),
        "--video",
        "--video-fps",
        "4",
        "--video-resolution",
        "64x48",
        "--quiet",
    ]
    err = io.StringIO()
    with contextlib.redirect_stderr(err):
        assert main(argv) == 0
    (folder / "stderr.txt").write_text(err.getvalue())
    return folder


def test_quiet_prints_nothing_on_stderr(out):
    # --quiet silences the progress (tests/cli/test_progress.py checks the lines without it).
    assert (out / "stderr.txt").read_text() == ""


def _csv(out):
    with open(out / "table1.csv", newline="", encoding="utf-8") as fh:
        return list(csv.DictReader(fh))


def test_every_output_is_written(out):
    for name in FILES:
        assert (out / name).stat().st_size > 0, name
    manifest = json.loads((out / "manifest.json").read_text())
    assert manifest["parameters"]["fitting_gravity_m_s2"] == 10.0
    assert set(FILES) - {"manifest.json"} <= set(manifest["files"])
    assert 0 < manifest["wall_time_s"] < 60
    for i in range(4, 10):
        rgb = matplotlib.image.imread(out / f"fig{i}.png")[..., :3]
        assert rgb.std() > 0.05


def test_table_has_every_column_under_both_g(out):
    rows = _csv(out)
    published = load_published()
    keys = {r["quantity"] for r in rows}
    assert keys == set(LABELS)
    assert {r["g_m_s2"] for r in rows} == {"9.81", "10"}
    assert len(rows) == 2 * len(published.rows) * len(LABELS)
    for r in rows:
        pub = published.row(float(r["w0_rad_s"])).value(r["quantity"])
        assert float(r["published"]) == pub
        assert float(r["difference"]) == pytest.approx(float(r["ours"]) - pub, abs=1e-12)
    md = (out / "table1.md").read_text()
    assert "| min τ1 [N·m] | 4 | -120.50 |" in md


def test_every_torque_miss_is_explained_in_the_errata(out):
    errata = (out / "errata.md").read_text()
    misses = [
        r
        for r in _csv(out)
        if r["g_m_s2"] == "10" and r["quantity"] in TORQUE_KEYS and r["within_tolerance"] == "false"
    ]
    assert len(misses) <= 2
    for r in misses:
        name = f"{LABELS[r['quantity']][0]} at w0 = {r['w0_rad_s']}"
        diff = f"{float(r['difference']):+.2f} N·m ({float(r['relative_difference_pct']):+.2f} %)"
        assert f"| {name} | " in errata and diff in errata, name
    assert "what was tried" in errata


def test_errata_settles_each_claim_with_this_runs_numbers(out):
    errata = (out / "errata.md").read_text()
    for heading in (
        "## 1. The double root",
        "## 2. Which g",
        "## 3. What the overshoot",
        "## 4. Which settling-time",
        "## 5. The printed Coriolis",
    ):
        assert heading in errata
    assert "**g = 10 m/s².**" in errata
    assert "**100 × the overshoot in rad.**" in errata
    assert "±0.05 rad" in errata.split("## 4.")[1].split("\n\n")[1]
    # The recorded chosen design is the one the figures show.
    traj = load_trajectory(out / "chosen-design" / "trajectory.npz")
    assert traj.t[-1] == pytest.approx(3.0)
    np.testing.assert_allclose(traj.q[0], [np.pi / 2, -np.pi / 2])


def test_docs_page_shows_this_commands_table(out):
    # The docs embed the generated table; it must be what the command writes today.
    md = (out / "table1.md").read_text()
    ours = md[md.index("## Ours, in the paper's layout") : md.index("## Beside the printed table")]
    docs = DOCS.read_text()
    for line in ours.splitlines():
        if line.startswith("|"):
            assert line in docs, line
    for i in range(4, 10):
        assert f"](../runs/paper/fig{i}.png)" in docs


def test_video_of_the_chosen_design(out):
    with open(out / "chosen-design.mp4", "rb") as fh:
        head = fh.read(12)
    assert head[4:8] == b"ftyp"  # an MP4 container


def test_bad_video_options_are_refused_before_any_work(tmp_path, capsys):
    out = tmp_path / "never"
    assert main(["reproduce-paper", "--out", str(out), "--video", "--video-fps", "0"]) == 2
    assert "fps" in capsys.readouterr().err
    assert not out.exists()


def test_an_unwritable_out_is_refused_before_any_work(tmp_path, capsys):
    blocker = tmp_path / "a-file"
    blocker.write_text("keep me")
    assert main(["reproduce-paper", "--out", str(blocker / "sub")]) == 2
    assert "cannot be written" in capsys.readouterr().err
    assert blocker.read_text() == "keep me"
