"""Options from a TOML file (``--config``) and from a saved run's manifest (``--replay``).

A config file holds the command's options by name, long-option spelling with ``-`` or ``_``
(``q0 = [0.3, 0.2]``, ``control-every = 5``, ``hold = "synthetic"``, ``plant = "mass2=1.5"``
or a table ``[plant]`` of numbers, ``delay = 2``, ``disturbance = "step:5,0@1"``);
command-line flags override it. Every value goes through the same conversion as on the
command line, so a file and the same flags give the same run. A manifest stores the options
a run was made with (:func:`replay_options`); ``--replay`` reads them back the same way.
"""

from __future__ import annotations

import argparse
import json
import sys
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

from twolink_mj.errors import ConfigError

# Options that say where a run goes or how it is shown, not what it is: never stored for a
# replay, and not taken from one.
NOT_REPLAYED = frozenset(
    {"out", "overwrite", "config", "replay", "save", "connect", "url", "serve", "grpc_port",
     "web_port", "headless", "command", "quiet", "viewer", "realtime"}
)  # fmt: skip


def add_config_arguments(parser: argparse.ArgumentParser, *, replay: bool = False) -> None:
    """--config FILE.toml (and, with ``replay``, --replay MANIFEST)."""
    parser.add_argument(
        "--config", type=Path, default=None, metavar="FILE.toml",
        help="take options from a TOML file (keys are the long options, e.g. q0 = [0.3, 0.2]); "
        "flags on the command line override it",
    )  # fmt: skip
    if replay:
        parser.add_argument(
            "--replay", type=Path, default=None, metavar="RUN_DIR/manifest.json",
            help="run again with the options of a saved run (its manifest.json or its folder); "
            "flags on the command line override them, e.g. --out",
        )  # fmt: skip


def load_toml(path: Path) -> dict[str, Any]:
    """A TOML file as a dict.

    Raises:
        ConfigError: naming the file and the problem.
    """
    import tomllib  # here: a run without --config or --replay reads no TOML

    try:
        with open(path, "rb") as fh:
            return tomllib.load(fh)
    except FileNotFoundError:
        raise ConfigError(f"config file {str(path)!r} not found") from None
    except (OSError, tomllib.TOMLDecodeError) as exc:
        raise ConfigError(f"config file {str(path)!r} is not valid TOML: {exc}") from exc


def load_replay(path: Path) -> dict[str, Any]:
    """The stored options of a run folder's manifest.

    Raises:
        ConfigError: if the file is not a manifest with stored options.
    """
    path = path / "manifest.json" if path.is_dir() else path
    try:
        info = json.loads(path.read_text())
        options = info["options"]
        if not isinstance(options, dict):
            raise TypeError("options is not a table")
    except FileNotFoundError:
        raise ConfigError(f"--replay: no manifest at {str(path)!r}") from None
    except (OSError, ValueError, KeyError, TypeError) as exc:
        raise ConfigError(
            f"--replay: {str(path)!r} is not a manifest with stored options ({exc}); "
            "replay a folder written by this version of twolink simulate"
        ) from exc
    _warn_on_other_environment(path, info.get("versions"))
    return options


def _warn_on_other_environment(path: Path, recorded: object) -> None:
    """One stderr line naming each version (or the CPU) that differs from the recorded run's.

    A solver's rounding (OSQP, CasADi) depends on both, so such a replay is equal to the
    original run to its tolerance, not to the bit.
    """
    from twolink_mj.runs.environment import differences  # importlib.metadata: not for --help

    if not isinstance(recorded, dict):
        return
    changed = differences(recorded)
    if changed:
        print(
            f"warning: --replay {str(path)!r} was made with other software or another CPU "
            f"({'; '.join(changed)}): runs through OSQP or CasADi may differ in their last "
            "bits; the closed-form laws replay bit for bit",
            file=sys.stderr,
        )


def _actions(parser: argparse.ArgumentParser) -> dict[str, argparse.Action]:
    return {
        a.dest: a
        for a in parser._actions
        if a.option_strings and a.dest not in ("help", "version") and a.dest != argparse.SUPPRESS
    }


def _text(value: Any) -> str:
    """A TOML/JSON scalar or list in the form the command line takes (floats round-trip)."""
    if isinstance(value, bool):
        raise TypeError("a boolean")
    if isinstance(value, float):
        return repr(value)
    if isinstance(value, (int, str)):
        return str(value)
    if isinstance(value, list) and all(
        isinstance(v, (int, float)) and not isinstance(v, bool) for v in value
    ):
        return ",".join(_text(v) for v in value)
    if isinstance(value, dict) and all(
        isinstance(v, (int, float)) and not isinstance(v, bool) for v in value.values()
    ):
        # A table of numbers, as --plant takes it: {mass2 = 1.5} is "mass2=1.5".
        return ",".join(f"{k}={_text(v)}" for k, v in value.items())
    raise TypeError(f"a {type(value).__name__}")


def _convert(action: argparse.Action, value: Any) -> Any:
    """``value`` as argparse would have stored it from the command line."""
    if value is None:
        return None
    if isinstance(action, (argparse._StoreTrueAction, argparse._StoreFalseAction)):
        if not isinstance(value, bool):
            raise TypeError("expected true or false")
        return value
    if isinstance(action, argparse._AppendAction):
        # vary = ["mass2=1:2:3", "delay=0,1"]: each item as one repetition of the flag.
        return [_one(action, item) for item in (value if isinstance(value, list) else [value])]
    if action.nargs in ("+", "*") or isinstance(action.nargs, int):
        items = value if isinstance(value, list) else [value]
        if action.nargs == "+" and all(not isinstance(v, list) for v in items):
            # [16, 8] means k1 k2, each one value; [[16, 20], [8, 9]] per joint.
            items = [[v] if not isinstance(v, list) else v for v in items]
        return [_one(action, item) for item in items]
    return _one(action, value)


def _one(action: argparse.Action, value: Any) -> Any:
    if value is None:
        return None
    text = _text(value)
    converted = action.type(text) if callable(action.type) else text
    if action.choices is not None and converted not in action.choices:
        raise ValueError(f"{text!r} is not one of {list(action.choices)}")
    return converted


def apply_defaults(
    parser: argparse.ArgumentParser,
    values: Mapping[str, Any],
    *,
    source: str,
    ignore: Sequence[str] = (),
) -> None:
    """Set ``values`` as the parser's defaults, each converted as on the command line.

    Args:
        parser: the subcommand's parser.
        values: option name (``-`` or ``_``) -> TOML/JSON value.
        source: what the values came from, for messages (a file name).
        ignore: keys that the caller handles itself (e.g. compare's ``maneuvers`` tables).

    Raises:
        ConfigError: naming the key, the source and what would be valid.
    """
    actions = _actions(parser)
    defaults: dict[str, Any] = {}
    for key, value in values.items():
        if key in ignore:
            continue
        dest = key.replace("-", "_")
        if dest not in actions or dest in ("config", "replay"):
            valid = sorted(k.replace("_", "-") for k in actions if k not in ("config", "replay"))
            raise ConfigError(f"{source}: unknown key {key!r}; valid keys: {', '.join(valid)}")
        try:
            defaults[dest] = _convert(actions[dest], value)
        except (TypeError, ValueError, argparse.ArgumentTypeError) as exc:
            raise ConfigError(f"{source}: bad value for {key!r}: {exc}") from None
    parser.set_defaults(**defaults)


def apply_stored(
    parser: argparse.ArgumentParser, values: Mapping[str, Any], *, source: str
) -> None:
    """Set the option values a manifest stored (already converted) as the parser's defaults.

    They are what argparse stored for the run, through JSON: floats come back exactly, lists
    become the tuples the options hold, and paths become paths again.

    Raises:
        ConfigError: on a key this command does not have.
    """
    actions = _actions(parser)
    defaults: dict[str, Any] = {}
    for key, value in values.items():
        if key not in actions or key in NOT_REPLAYED:
            raise ConfigError(f"{source}: stored option {key!r} is not an option of this command")
        defaults[key] = _revive(actions[key], value)
    parser.set_defaults(**defaults)


def _revive(action: argparse.Action, value: Any) -> Any:
    if value is None:
        return None
    if action.type is Path:
        return Path(value)
    if isinstance(value, list):
        if action.nargs in ("+", "*") or isinstance(action.nargs, int):
            return [tuple(v) if isinstance(v, list) else v for v in value]
        return tuple(value)
    return value


def replay_options(args: argparse.Namespace) -> dict[str, Any]:
    """The options of a run as JSON values, for its manifest (read back by ``--replay``)."""
    out: dict[str, Any] = {}
    for key, value in vars(args).items():
        if key.startswith("_") or key in NOT_REPLAYED:
            continue
        out[key] = _plain(value)
    return out


def _plain(value: Any) -> Any:
    if isinstance(value, Path):
        return str(value.resolve())
    if isinstance(value, (list, tuple)):
        return [_plain(v) for v in value]
    return value
