"""The command line names a library parameter by its flag (cli/flags.py), in one place."""

from __future__ import annotations

import argparse

import pytest

from twolink_mj.cli.flags import as_flags, flag_of
from twolink_mj.cli.main import build_parser, main
from twolink_mj.control.reference import QuinticReference
from twolink_mj.errors import ConfigError
from twolink_mj.experiments.catalog.maneuvers import MANEUVERS
from twolink_mj.experiments.sweep.executors import check_executor
from twolink_mj.experiments.sweep.task import SweepSettings


def _simulate_parser() -> argparse.ArgumentParser:
    parser = build_parser("simulate")
    assert parser._subparsers is not None
    choices = parser._subparsers._group_actions[0].choices
    assert isinstance(choices, dict)
    return choices["simulate"]


def test_the_library_names_the_parameter_and_the_cli_its_flag():
    with pytest.raises(ConfigError) as exc:
        QuinticReference((0.0, 0.0), (1.0, 1.0), -1.0)
    assert str(exc.value) == "move_time = -1 must be > 0" and exc.value.param == "move_time"
    assert as_flags(_simulate_parser(), exc.value) == "--move-time = -1 must be > 0"
    assert as_flags(None, exc.value) == "move_time = -1 must be > 0"


def test_other_parameters_in_keyword_form_become_flags_and_quotes_stay():
    parser = argparse.ArgumentParser()
    for flag in ("--out", "--executor", "--scheduler"):
        parser.add_argument(flag)
    parser.add_argument("--overwrite", action="store_true")
    with pytest.raises(ConfigError) as exc:
        check_executor("local", None, "tcp://x:1")
    assert str(exc.value) == "scheduler needs executor='dask'"
    assert as_flags(parser, exc.value) == "--scheduler needs --executor dask"
    # A path that holds the parameter's name is quoted, and left as it is.
    error = ConfigError(
        "output dir '/tmp/out' holds a sweep: choose another out, or pass overwrite=True",
        param="out",
    )
    assert as_flags(parser, error) == (
        "output dir '/tmp/out' holds a sweep: choose another --out, or pass --overwrite"
    )
    # A parameter the parser has no option for is kept.
    assert as_flags(parser, ConfigError("seed = -1 must be >= 0", param="seed")) == (
        "seed = -1 must be >= 0"
    )
    assert flag_of(parser, "seed") is None and flag_of(parser, "out") == "--out"


def test_sweep_settings_speak_python():
    with pytest.raises(ConfigError, match=r"^control_every = 0 must be a whole number >= 1$"):
        SweepSettings(maneuver=MANEUVERS["paper"], control_every=0)
    with pytest.raises(ConfigError, match=r"^timestep = 0 must be > 0$"):
        SweepSettings(maneuver=MANEUVERS["paper"], timestep=0.0)


def test_simulate_reports_the_flag(tmp_path, capsys):
    out = tmp_path / "never"
    args = ["simulate", "--timestep", "-0.001", "--out", str(out)]
    assert main(args) == 2
    assert "twolink simulate: error: --timestep = -0.001 must be > 0" in capsys.readouterr().err
    assert not out.exists()


def test_the_video_span_names_start_and_end_and_the_cli_its_video_flags():
    from twolink_mj.plant.mjcf import load_model
    from twolink_mj.viz.video import VideoOptions, check_before_run

    with pytest.raises(ConfigError) as exc:
        check_before_run(VideoOptions(end=5.0), load_model(), duration=1.0)
    assert "--" not in str(exc.value) and exc.value.param == "end", str(exc.value)
    assert str(exc.value).endswith("give start= and end= within it")
    assert as_flags(_simulate_parser(), exc.value).endswith(
        "give --video-start and --video-end within it"
    )
