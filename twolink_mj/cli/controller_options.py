"""Controllers named on the command line or in a config file, for simulate, compare and sweep.

``--controller SPEC`` / ``--controllers SPEC,SPEC,...`` take the specs of
:mod:`twolink_mj.control.spec`; a ``--config`` file names them with a list or with one
``[controllers.LABEL]`` table per controller (``spec`` and the factory's keyword parameters),
whose label the command line can then name. The file's form is in ``docs/controllers.md``
("Controllers in a config file").
"""

from __future__ import annotations

# The catalogue (which imports every controller, CasADi's included) is imported only when a
# controller is named, so that a plain `twolink simulate` starts without it; control.spec (numpy,
# MuJoCo) only when a spec is read, so that --help imports neither.
import argparse
import math
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import TYPE_CHECKING, Any

from twolink_mj.cli.config_file import load_toml
from twolink_mj.errors import ConfigError

if TYPE_CHECKING:
    from twolink_mj.control.spec import ControllerSpec
    from twolink_mj.experiments.catalog.controllers import ControllerEntry

SPEC_HELP = (
    "a built-in name, an installed entry point (group twolink_mj.controllers), "
    "path/to/file.py:FACTORY or package.module:FACTORY, each optionally LABEL=SPEC"
)


def spec_list(text: str) -> list[str]:
    """``--controllers``: comma-separated specs, kept as text (found when the command runs)."""
    return [t.strip() for t in text.split(",") if t.strip()]


def config_controllers(config: Path | None) -> tuple[list[str] | None, dict[str, Any]]:
    """A config file's controllers: its list, or its tables ``{label: (spec, params)}``.

    Raises:
        ConfigError: naming the file and the table whose values are not numbers, strings,
            booleans or lists of them.
    """
    if config is None:
        return None, {}
    source = f"config file {str(config)!r}"
    data = load_toml(config)
    value = data.get("controllers", data.get("controller"))
    if value is None:
        return None, {}
    if isinstance(value, str):
        return spec_list(value), {}
    if isinstance(value, list) and all(isinstance(v, str) for v in value):
        return list(value), {}
    if not isinstance(value, Mapping):
        raise ConfigError(f"{source}: controllers must be a list of specs or tables")
    tables: dict[str, tuple[str, dict[str, Any]]] = {}
    for label, table in value.items():
        if not isinstance(table, Mapping) or not all(_plain(v) for v in table.values()):
            raise ConfigError(
                f"{source}: [controllers.{label}] must be a table of numbers, strings, booleans "
                "or lists of them (spec, and the factory's keyword parameters)"
            )
        params = {k: v for k, v in table.items() if k != "spec"}
        spec = table.get("spec", label)
        if not isinstance(spec, str):
            raise ConfigError(f"{source}: [controllers.{label}] spec = {spec!r} must be text")
        tables[str(label)] = (spec, params)
    return None, tables


def _plain(value: Any) -> bool:
    if isinstance(value, list):
        return all(_plain(v) for v in value)
    if isinstance(value, float):
        return math.isfinite(value)
    return isinstance(value, (bool, int, str))


def entries(
    specs: Sequence[str] | None, config: Path | None, default: Sequence[str]
) -> list[ControllerEntry]:
    """The catalogue entries of ``specs`` (None: the config file's, else ``default``).

    A spec that is the label of a config table takes that table's spec and parameters.

    Raises:
        ConfigError: a bad spec (naming it) or a repeated label.
    """
    from twolink_mj.experiments.catalog.controllers import controller_entry

    listed, tables = config_controllers(config)
    chosen = list(specs) if specs is not None else (listed or list(tables) or list(default))
    if not chosen:
        raise ConfigError("give at least one controller")
    out = [controller_entry(*_with_table(text, tables)) for text in chosen]
    labels = [e.name for e in out]
    repeated = sorted({lab for lab in labels if labels.count(lab) > 1})
    if repeated:
        raise ConfigError(
            f"controller label {repeated[0]!r} given twice: name each one with LABEL=SPEC"
        )
    return out


def _with_table(
    text: str, tables: Mapping[str, tuple[str, dict[str, Any]]]
) -> tuple[str, dict[str, Any] | None]:
    """``text`` as a full spec and its parameters: a config table's, if it names one."""
    from twolink_mj.control.spec import split_label

    label, spec = split_label(text)
    if spec not in tables:
        return text, None
    spec_text, params = tables[spec]
    return f"{label}={spec_text}", params


def simulate_spec(text: str | None, config: Path | None) -> ControllerSpec | None:
    """``simulate --controller``'s spec, found (None: the paper's controller).

    Without ``--controller``, a config file's only ``[controllers.LABEL]`` table names it.

    Raises:
        ConfigError: a bad spec, or several config tables and no ``--controller``.
    """
    listed, tables = config_controllers(config)
    if text is None and listed:
        text = listed[0]
    if text is None and tables:
        if len(tables) > 1:
            raise ConfigError(
                f"config file {str(config)!r} has {len(tables)} [controllers.*] tables: "
                f"choose one with --controller ({', '.join(tables)})"
            )
        text = next(iter(tables))
    if text is None:
        return None
    from twolink_mj.control.spec import resolve
    from twolink_mj.experiments.catalog.controllers import BUILTIN_FACTORIES

    full, params = _with_table(text, tables)
    return resolve(full, builtins=BUILTIN_FACTORIES, params=params)


def add_controller(parser: argparse.ArgumentParser | argparse._ArgumentGroup) -> None:
    """``--controller SPEC`` (simulate)."""
    parser.add_argument(
        "--controller",
        default=None,
        metavar="SPEC",
        help=f"the controller: {SPEC_HELP}; a factory's keyword parameters come from a "
        "--config file's [controllers.LABEL] table [default: the paper's controller of the "
        "design options]",
    )
