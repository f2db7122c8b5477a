"""The ``twolink`` entry point: the command table against the modules, help without imports,
and negative values without ``=``."""

from __future__ import annotations

import argparse
import importlib
import json
import pkgutil
import subprocess
import sys

import numpy as np
import pytest

import twolink_mj.cli as cli_pkg
from twolink_mj.cli.argv import attach_negative_values, looks_negative
from twolink_mj.cli.commands import COMMANDS
from twolink_mj.cli.main import main


def test_the_table_is_what_the_modules_say():
    mods = []
    for info in pkgutil.iter_modules(cli_pkg.__path__):
        mod = importlib.import_module(f"twolink_mj.cli.{info.name}")
        if hasattr(mod, "COMMAND") and hasattr(mod, "run"):
            mods.append((getattr(mod, "ORDER", 100), mod.COMMAND, info.name, mod.HELP))
    table = [(c.name, c.module, c.help) for c in COMMANDS]
    assert table == [(name, module, help_) for _, name, module, help_ in sorted(mods)]


def test_top_level_help_lists_every_command_and_imports_none():
    code = (
        "import sys, contextlib, io\n"
        "from twolink_mj.cli.main import main\n"
        "buf = io.StringIO()\n"
        "with contextlib.redirect_stdout(buf):\n"
        "    try:\n"
        "        main(['--help'])\n"
        "    except SystemExit:\n"
        "        pass\n"
        "loaded = [m for m in sys.modules if m.startswith('twolink_mj.cli.') and m not in\n"
        "          ('twolink_mj.cli.main', 'twolink_mj.cli.argv', 'twolink_mj.cli.commands')]\n"
        "heavy = ('mujoco', 'matplotlib', 'casadi', 'osqp', 'rerun')\n"
        "heavy = [m for m in heavy if m in sys.modules]\n"
        "print(repr((loaded, heavy)))\n"
        "print(buf.getvalue())\n"
    )
    proc = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    first, _, text = proc.stdout.partition("\n")
    assert first == repr(([], [])), first
    for cmd in COMMANDS:
        assert cmd.name in text


@pytest.mark.parametrize(
    "word", ["-1", "-1,1", "-pi/2,pi/2", "-.5", "-3*pi/4,0", "-inf", "-1e-3", "-π/2"]
)
def test_negative_values_look_negative(word):
    assert looks_negative(word)


@pytest.mark.parametrize("word", ["-o", "--out", "-h", "--q0", "-", "--", "-x1"])
def test_options_do_not(word):
    assert not looks_negative(word)


def _toy() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser()
    p.add_argument("--q0")
    p.add_argument("--gains", nargs="+", type=float)
    p.add_argument("-o")
    p.add_argument("--flag", action="store_true")
    p.add_argument("pos", nargs="?")
    return p


@pytest.mark.parametrize(
    ("words", "want"),
    [
        (["--q0", "-1,1"], ["--q0=-1,1"]),
        (["--q", "-1,1"], ["--q=-1,1"]),  # argparse's unique prefix
        (["--q0=-1,1"], ["--q0=-1,1"]),
        (["--gains", "1", "-2", "3"], ["--gains", "1", " -2", "3"]),
        (["--flag", "-1"], ["--flag", "-1"]),  # a flag takes no value: left to argparse
        (["--q0", "1", "-o", "x"], ["--q0", "1", "-o", "x"]),
        (["--", "--q0", "-1"], ["--", "--q0", "-1"]),
    ],
)
def test_attach_rewrites_only_values_of_options(words, want):
    assert attach_negative_values(_toy(), words) == want


def test_the_toy_parser_reads_them():
    p = _toy()
    args = p.parse_args(attach_negative_values(p, ["--q0", "-1,1", "--gains", "-2", "-3.5"]))
    assert args.q0 == "-1,1" and args.gains == [-2.0, -3.5]


@pytest.mark.parametrize(
    ("flags", "q0", "qd"),
    [
        (["--q0", "-1,1"], (-1.0, 1.0), (-np.pi / 2, np.pi / 2)),
        (["--qd", "-pi/2,pi/2", "--q0", "0.5,-0.25"], (0.5, -0.25), (-np.pi / 2, np.pi / 2)),
        (["--q0=-1,1", "--qd", "-0.5,-pi/4"], (-1.0, 1.0), (-0.5, -np.pi / 4)),
    ],
)
def test_simulate_takes_negative_pairs_without_equals(tmp_path, flags, q0, qd):
    out = tmp_path / "run"
    assert main(["simulate", "--out", str(out), "--duration", "0.05", *flags]) == 0
    params = json.loads((out / "manifest.json").read_text())["parameters"]
    np.testing.assert_allclose(params["q0"], q0)
    np.testing.assert_allclose(params["q_target"], qd)


def test_a_signal_lost_in_an_import_callback_still_stops_the_command(tmp_path, capsys, monkeypatch):
    """A signal whose KeyboardInterrupt lands in a weakref callback (an import's module lock,
    as seen once under load in CI) is printed as "Exception ignored" and lost by Python; the
    command must still stop, with the one line and exit 130, having written nothing."""
    import signal
    import weakref

    import twolink_mj.cli.main as entry
    import twolink_mj.signals

    real = entry.build_parser

    def loading(command):
        parser = real(command)

        class Held:
            pass

        held = Held()
        ref = weakref.ref(held, lambda _ref: signal.raise_signal(signal.SIGINT))
        del held  # the callback runs now; its KeyboardInterrupt cannot propagate
        assert ref() is None
        return parser

    monkeypatch.setattr(entry, "build_parser", loading)
    # The signal stays recorded after the command; cleared again at teardown, or every later
    # solve in this process (tests/control/test_compiled.py's NMPC) raises KeyboardInterrupt.
    monkeypatch.setattr(twolink_mj.signals, "_received", None)
    try:
        code = main(["simulate", "--duration", "0.1", "--out", str(tmp_path / "run")])
    finally:
        signal.signal(signal.SIGINT, signal.default_int_handler)
        signal.signal(signal.SIGTERM, signal.SIG_DFL)
    err = capsys.readouterr().err
    assert code == 130
    assert err.strip() == "twolink simulate: interrupted", err
    assert not (tmp_path / "run").exists()
