"""``--reference`` and its keys: a moving θd(t) for ``twolink simulate`` (and config files)."""

from __future__ import annotations

import argparse
import dataclasses
from pathlib import Path
from typing import TYPE_CHECKING

from twolink_mj.cli.options import number, numbers, run_config_from_args
from twolink_mj.control.choices import CLASSIC_SINE
from twolink_mj.control.choices import REFERENCE_KINDS as KINDS
from twolink_mj.errors import ConfigError
from twolink_mj.plant.choices import ELBOWS

if TYPE_CHECKING:
    from twolink_mj.control.reference import Reference
    from twolink_mj.plant.params import ArmParams
    from twolink_mj.runs.config import RunConfig

DEFAULT_MOVE_TIME = 1.5
_CLASSIC = CLASSIC_SINE
DEFAULT_CENTER = (0.8, 1.0)
DEFAULT_RADIUS = 0.3
DEFAULT_PERIOD = 2.0
DEFAULT_LINE = ((0.4, 1.4), (1.2, 0.6))


def _fmt(values: tuple[float, ...]) -> str:
    return ",".join(f"{x:.6g}" for x in values)


def add_reference(parser: argparse.ArgumentParser) -> None:
    """--reference and the keys of each kind, --elbow, --transient."""
    g = parser.add_argument_group(
        "reference to track (twolink_mj/control/reference.py; pairs are per joint or x,y)"
    )
    g.add_argument(
        "--reference",
        choices=KINDS,
        default="step",
        help="step: the set point --qd (the paper's maneuver); quintic: minimum-jerk move "
        "--q0 -> --qd in --move-time; sine: --offset + --amplitude sin(2 pi --frequency t + "
        "--phase); waypoints: --waypoints FILE.csv; line: tip --line-start -> --line-end in "
        "--move-time; circle: tip around --center, --radius, --period. A moving reference is "
        "tracked by the paper's law with the feed-forward of docs/tracking.md, and the run "
        "starts on it unless --q0/--qdot0 are given [default: step]",
    )
    g.add_argument(
        "--move-time",
        type=number,
        default=DEFAULT_MOVE_TIME,
        metavar="S",
        help=f"quintic and line: duration of the move [s] [default: {DEFAULT_MOVE_TIME:g}]",
    )
    g.add_argument(
        "--offset",
        type=numbers,
        default=_CLASSIC.offset,
        help=f"sine: offset per joint [rad] [default: {_fmt(_CLASSIC.offset)}]",
    )
    g.add_argument(
        "--amplitude",
        type=numbers,
        default=_CLASSIC.amplitude,
        help=f"sine: amplitude per joint [rad] [default: {_fmt(_CLASSIC.amplitude)}, with the "
        "other defaults the classic (pi/6 (1 - cos 2 pi t), pi/4 (1 - cos 2 pi t))]",
    )
    g.add_argument(
        "--frequency",
        type=numbers,
        default=_CLASSIC.frequency,
        help=f"sine: frequency per joint [Hz] [default: {_fmt(_CLASSIC.frequency)}]",
    )
    g.add_argument(
        "--phase",
        type=numbers,
        default=_CLASSIC.phase,
        help=f"sine: phase per joint [rad] [default: {_fmt(_CLASSIC.phase)}]",
    )
    g.add_argument(
        "--waypoints",
        type=Path,
        default=None,
        metavar="FILE.csv",
        help="waypoints: rows t [s], q1 [rad], q2 [rad] (a header line allowed), joined by a "
        "C2 cubic spline at rest at both ends",
    )
    g.add_argument(
        "--center",
        type=numbers,
        default=DEFAULT_CENTER,
        metavar="X,Y",
        help=f"circle: centre of the tip's circle [m] [default: {_fmt(DEFAULT_CENTER)}]",
    )
    g.add_argument(
        "--radius",
        type=number,
        default=DEFAULT_RADIUS,
        metavar="R",
        help=f"circle: radius [m] [default: {DEFAULT_RADIUS:g}]",
    )
    g.add_argument(
        "--period",
        type=number,
        default=DEFAULT_PERIOD,
        metavar="T",
        help=f"circle: time of one turn [s] [default: {DEFAULT_PERIOD:g}]",
    )
    g.add_argument(
        "--line-start",
        type=numbers,
        default=DEFAULT_LINE[0],
        metavar="X,Y",
        help=f"line: first tip point [m] [default: {_fmt(DEFAULT_LINE[0])}]",
    )
    g.add_argument(
        "--line-end",
        type=numbers,
        default=DEFAULT_LINE[1],
        metavar="X,Y",
        help=f"line: last tip point [m] [default: {_fmt(DEFAULT_LINE[1])}]",
    )
    g.add_argument(
        "--elbow",
        choices=ELBOWS,
        default="positive",
        help="line, circle: inverse-kinematics branch, the sign of theta2 [default: positive]",
    )
    g.add_argument(
        "--transient",
        type=number,
        default=0.0,
        metavar="S",
        help="tracking errors (metrics.json 'tracking') count from this time [s] [default: 0]",
    )


def _xy(name: str, values: tuple[float, ...]) -> tuple[float, float]:
    if len(values) != 2:
        raise ConfigError(f"{name} = {_fmt(values)}: give a point as X,Y [m]")
    return values[0], values[1]


def reference_from_args(
    args: argparse.Namespace, params: ArmParams, q0: tuple[float, float]
) -> Reference | None:
    """The reference the arguments ask for, or None for ``step`` (the set point).

    Args:
        args: parsed arguments of :func:`add_reference`.
        params: the controller's nominal model (the link lengths of a tip path).
        q0: where a quintic move starts [rad].

    Raises:
        ConfigError: naming the bad value (an unreachable or too fast path included).
    """
    from twolink_mj.control.reference import (
        QuinticReference,
        SineReference,
        TipCircle,
        TipLine,
        WaypointReference,
    )

    kind = getattr(args, "reference", "step") or "step"
    lengths = (params.l1, params.l2)
    if kind == "step":
        return None
    if kind == "quintic":
        return QuinticReference(q0, args.qd, args.move_time)
    if kind == "sine":
        return SineReference(args.offset, args.amplitude, args.frequency, args.phase)
    if kind == "waypoints":
        if args.waypoints is None:
            raise ConfigError("--reference waypoints needs --waypoints FILE.csv")
        return WaypointReference.from_csv(args.waypoints)
    if kind == "line":
        return TipLine(
            _xy("--line-start", args.line_start),
            _xy("--line-end", args.line_end),
            args.move_time,
            lengths=lengths,
            elbow=args.elbow,
        )
    if kind == "circle":
        return TipCircle(
            _xy("--center", args.center),
            args.radius,
            args.period,
            lengths=lengths,
            elbow=args.elbow,
        )
    raise ConfigError(f"--reference {kind!r}; valid: {KINDS}")  # pragma: no cover


def run_config_with_reference(args: argparse.Namespace) -> RunConfig:
    """:func:`~twolink_mj.cli.options.run_config_from_args` with the reference of the args.

    A moving reference starts the run on it (θd(0), θ̇d(0)) unless --q0 / --qdot0 are given.

    Raises:
        ConfigError: naming the bad value.
    """
    from twolink_mj.control.reference import start_state

    config = run_config_from_args(args)
    q0 = config.q0
    ref = reference_from_args(args, config.nominal(), q0)
    if ref is None:
        return config
    (d1, d2), (e1, e2) = start_state(ref)
    return dataclasses.replace(
        config,
        reference=ref,
        q0=(d1, d2) if getattr(args, "q0", None) is None else q0,
        qdot0=(e1, e2) if getattr(args, "qdot0", None) is None else config.qdot0,
        transient=getattr(args, "transient", 0.0),
    )
