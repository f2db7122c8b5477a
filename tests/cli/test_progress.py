"""Progress on stderr: a bar with count, rate and time left on a terminal, plain lines
elsewhere, nothing with ``quiet``; and ``twolink compare`` using it."""

from __future__ import annotations

import io
import re
from pathlib import Path

from twolink_mj.cli.main import main
from twolink_mj.cli.progress import Progress


class Terminal(io.StringIO):
    def isatty(self) -> bool:
        return True


def test_a_terminal_gets_a_bar_with_count_rate_and_time_left():
    out = Terminal()
    progress = Progress("compare", "runs", stream=out)
    for k in range(1, 5):
        progress(k, 4, f"run {k} done")
    text = out.getvalue()
    assert "\r" in text  # a bar redrawn in place
    assert re.search(r"compare: 100%\|.*\| 4/4 \[.*<00:00", text), text
    assert "runs/s" in text
    assert [ln for ln in text.splitlines() if ln.startswith("  run ")] == [
        f"  run {k} done" for k in range(1, 5)
    ]


def test_elsewhere_plain_lines_with_count_rate_and_time_left():
    out = io.StringIO()
    progress = Progress("render", "frames", stream=out)
    for k in range(1, 101):
        progress(k, 100)
    lines = out.getvalue().splitlines()
    assert "\r" not in out.getvalue()
    assert len(lines) == 11  # every 10 % and the first
    assert all(
        re.fullmatch(r"  render \[ *\d+/100\] \S+ frames/s, (\d+ s|…) left", ln) for ln in lines
    )
    assert lines[-1].startswith("  render [100/100]") and lines[-1].endswith(" 0 s left")


def test_a_note_gets_its_line_and_quiet_prints_nothing():
    out = io.StringIO()
    progress = Progress("compare", stream=out)
    progress(1, 3, "paper/tau_50/mpc settle 0.9 s")
    assert re.fullmatch(
        r"  compare \[1/3\] .* left  paper/tau_50/mpc settle 0.9 s\n", out.getvalue()
    )
    for stream in (io.StringIO(), Terminal()):
        quiet = Progress("compare", quiet=True, stream=stream)
        quiet(1, 3, "x")
        quiet(3, 3, "y")
        assert stream.getvalue() == ""


def test_compare_prints_progress_lines_and_none_with_quiet(tmp_path, capsys, no_compare_figures):
    """Two whole comparisons, with and without --quiet (without their figures: the lines are
    what is checked)."""
    args = ["compare", "--quick", "--controllers", "lq", "--no-recording"]
    assert main([*args, "--out", str(tmp_path / "a")]) == 0
    err = capsys.readouterr().err
    assert re.search(r"compare \[1/2\] .* runs/s, .* left  paper/tau_50/lq", err), err
    assert main([*args, "--out", str(tmp_path / "b"), "--quiet"]) == 0
    captured = capsys.readouterr()
    assert "compare [" not in captured.err and "| paper | 50 | lq |" in captured.out


def _progress_lines(err: str, what: str) -> list[str]:
    return [ln for ln in err.splitlines() if ln.startswith(f"  {what} [")]


def test_sweep_prints_plain_lines_with_count_rate_and_time_left_and_none_with_quiet(
    tmp_path, capsys
):
    args = ["sweep", "--vary", "mass2=1,1.5", "--controllers", "one_step", "--duration", "0.2"]
    args += ["--executor", "local", "--worst", "0", "--no-plots"]
    assert main([*args, "--out", str(tmp_path / "a")]) == 0
    lines = _progress_lines(capsys.readouterr().err, "sweep")
    assert lines and all(
        re.fullmatch(r"  sweep \[ *\d+/2\] \S+ runs/s, (\d+ s|…) left", ln) for ln in lines
    ), lines
    assert lines[-1].startswith("  sweep [2/2]")
    assert main([*args, "--out", str(tmp_path / "b"), "--quiet"]) == 0
    captured = capsys.readouterr()
    assert "sweep [" not in captured.err and "2 runs of 2 samples" in captured.out


def test_reproduce_paper_counts_its_stages(tmp_path, capsys, monkeypatch):
    # Slow by nature: the stage lines are those of a real reproduction (27 closed loops);
    # tests/experiments/test_paper_reproduce.py's run is --quiet, and checks the figures (here
    # each is an empty file, as matplotlib's drawing is no stage of its own).
    # Its --quiet is checked on the end-to-end run of tests/experiments/test_paper_reproduce.py.
    from twolink_mj.experiments.paper import figures
    from twolink_mj.experiments.paper.reproduce import STAGES

    def empty_png(data: figures.FigureData, folder: str | Path) -> Path:
        path = Path(folder) / f"{data.name}.png"
        path.touch()
        return path

    monkeypatch.setattr(figures, "save", empty_png)

    assert main(["reproduce-paper", "--out", str(tmp_path / "a")]) == 0
    captured = capsys.readouterr()
    lines = _progress_lines(captured.err, "reproduce-paper")
    assert [int(re.search(r"\[(\d+)/", ln)[1]) for ln in lines] == list(range(STAGES + 1))
    assert "running the 4 designs under g = 9.81" in lines[0]
    assert re.fullmatch(
        rf"  reproduce-paper \[{STAGES}/{STAGES}\] .* stages/s, 0 s left", lines[-1]
    )
    assert "reproduced Table I" in captured.out


def test_render_counts_frames_and_is_silent_with_quiet(tmp_path, capsys, require_system):
    require_system("egl")
    run = tmp_path / "run"
    assert main(["simulate", "--out", str(run), "--duration", "0.5"]) == 0
    args = ["render", str(run), "--fps", "20", "--resolution", "64x48"]
    assert main([*args, "-o", str(tmp_path / "a.mp4")]) == 0
    captured = capsys.readouterr()
    lines = _progress_lines(captured.err, "render")
    frames = int(re.search(r"rendered (\d+) frames", captured.out)[1])
    assert frames == 10  # 0.5 s at 20 fps
    assert [int(re.search(r"\[ *(\d+)/", ln)[1]) for ln in lines] == list(range(1, frames + 1))
    assert all(re.search(rf"/{frames}\] \S+ frames/s, (\d+ s|…) left$", ln) for ln in lines)
    assert main([*args, "-o", str(tmp_path / "b.mp4"), "--quiet"]) == 0
    captured = capsys.readouterr()
    assert "render [" not in captured.err and "rendered 10 frames" in captured.out
