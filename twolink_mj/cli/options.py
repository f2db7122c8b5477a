"""Argument groups shared by the subcommands: plant, maneuver, controller design, output.

Its imports are the light modules only (no numpy, no MuJoCo): every ``--help`` builds these
groups, and ``tests/cli/test_startup.py`` checks that it imports neither.
"""

from __future__ import annotations

import argparse
from pathlib import Path
from typing import TYPE_CHECKING

from twolink_mj.cli.converters import (  # number, numbers: also imported from here
    count,
    non_negative_number,
    number,
    numbers,
    periods,
    whole,
)
from twolink_mj.control.design import (
    ZETA_PAPER,
    JointDesign,
    design_from_gains,
    design_from_horizon,
    design_from_spec,
)
from twolink_mj.errors import ConfigError
from twolink_mj.plant.choices import CORIOLIS_VARIANTS, INTEGRATOR_NAMES
from twolink_mj.plant.perturbation import PlantPerturbation, keys_help
from twolink_mj.runs.choices import PAPER_DURATION, PAPER_Q0, PAPER_QD, PAPER_W0
from twolink_mj.sim.choices import BAND_REFERENCES, HOLDS
from twolink_mj.sim.disturbance import Disturbances, TorqueDisturbance

if TYPE_CHECKING:
    from twolink_mj.runs.config import RunConfig

if TYPE_CHECKING:
    from twolink_mj.plant.options import PlantOptions


def plant_edits(text: str) -> str:
    """``--plant``: KEY=VALUE edits, checked (:meth:`PlantPerturbation.parse`), kept as text."""
    try:
        PlantPerturbation.parse(text)
    except ConfigError as exc:
        raise argparse.ArgumentTypeError(str(exc)) from None
    return text.strip()  # as given: the values round-trip exactly through a manifest


def torque_disturbance(text: str) -> str:
    """``--disturbance``: ``step:TAU1,TAU2@START`` or ``pulse:...@START+DURATION``, checked."""
    try:
        TorqueDisturbance.parse(text.strip())
    except ConfigError as exc:
        raise argparse.ArgumentTypeError(str(exc)) from None
    return text.strip()


class KeepLinesFormatter(argparse.HelpFormatter):
    """Help that wraps one-line descriptions but keeps a multi-line epilog's lines."""

    def _fill_text(self, text: str, width: int, indent: str) -> str:
        if "\n" in text:
            return "".join(indent + line for line in text.splitlines(keepends=True))
        return super()._fill_text(text, width, indent)


PLANT_EPILOG = (
    "plant keys of --plant KEY=VALUE,... (the plant changes; the controller keeps the\n"
    "nominal model of the MJCF), with their valid range and unit:\n" + keys_help() + "\n"
)


def add_disturbances(parser: argparse.ArgumentParser) -> None:
    """--plant, --qdot-noise, --quantization, --delay, --disturbance (with --q-noise)."""
    g = parser.add_argument_group(
        "plant != model, and disturbances (semantics: twolink_mj/sim/disturbance.py)"
    )
    g.add_argument(
        "--plant",
        type=plant_edits,
        default="",
        metavar="KEY=VALUE,...",
        help="change the plant, not the controller's model, e.g. mass2=1.5,friction1=0.5 "
        "(keys, units and ranges below) [default: none]",
    )
    g.add_argument(
        "--qdot-noise",
        type=non_negative_number,
        metavar="RAD_S",
        default=0.0,
        help="std of Gaussian noise on measured rates [rad/s] [default: 0]",
    )
    g.add_argument(
        "--quantization",
        type=non_negative_number,
        metavar="RAD",
        default=0.0,
        help="encoder resolution of measured angles [rad], after the noise [default: 0, none]",
    )
    g.add_argument(
        "--delay",
        type=periods,
        metavar="PERIODS",
        default=0,
        help="delay between measuring and applying, in whole control periods "
        "(--control-every steps each); the paper's design is stable up to d* = 15 periods at "
        "10 ms, 158 at 1 ms under --hold torque (17, 183 under synthetic: the delayed torque "
        "delays the gravity compensation too; docs/robustness.md) [default: 0]",
    )
    g.add_argument(
        "--disturbance",
        type=torque_disturbance,
        default=None,
        metavar="KIND:T1,T2@START[+DUR]",
        help="external joint torque [N m] from START [s]: KIND step (for ever) or pulse "
        "(for DUR [s]), e.g. step:5,0@1 or pulse:0,-20@0.5+0.1 [default: none]",
    )
    parser.epilog = PLANT_EPILOG
    parser.formatter_class = KeepLinesFormatter


def disturbances_from_args(args: argparse.Namespace) -> tuple[PlantPerturbation, Disturbances]:
    """The plant perturbation and the disturbances (without --q-noise) the arguments ask for.

    Raises:
        ConfigError: a value is out of range.
    """
    plant = PlantPerturbation.parse(getattr(args, "plant", "") or "")
    torque = getattr(args, "disturbance", None)
    dist = Disturbances(
        qdot_noise=getattr(args, "qdot_noise", 0.0),
        quantization=getattr(args, "quantization", 0.0),
        delay=getattr(args, "delay", 0),
        torque=None if torque is None else TorqueDisturbance.parse(torque),
    )
    return plant, dist


def _fmt(pair: tuple[float, float]) -> str:
    return ",".join(f"{x:.6g}" for x in pair)


def add_plant(parser: argparse.ArgumentParser) -> None:
    """--model, --gravity, --timestep, --integrator."""
    g = parser.add_argument_group("plant (defaults come from the MJCF)")
    g.add_argument(
        "--model", type=Path, default=None, help="MJCF file [default: models/twolink.xml]"
    )
    g.add_argument(
        "--gravity",
        type=number,
        default=None,
        help="g [m/s^2], pointing down [default: MJCF, 9.81]",
    )
    g.add_argument(
        "--timestep", type=number, default=None, help="physics timestep [s] [default: MJCF, 0.001]"
    )
    g.add_argument(
        "--integrator", choices=sorted(INTEGRATOR_NAMES), default=None, help="[default: MJCF, rk4]"
    )


def plant_options(args: argparse.Namespace) -> PlantOptions:
    """The plant's options of --model, --gravity, --timestep and --integrator, checked.

    Raises:
        ConfigError: a value out of range (naming its parameter, which the CLI maps to the flag).
    """
    from twolink_mj.plant.options import PlantOptions

    return PlantOptions(
        model_path=None if args.model is None else str(args.model.resolve()),
        gravity=args.gravity,
        timestep=args.timestep,
        integrator=args.integrator,
    )


def add_control_every(group: argparse._ActionsContainer, note: str = "") -> None:
    """--control-every: the control period in physics steps (``note``: what else it does)."""
    group.add_argument(
        "--control-every",
        type=whole,
        default=1,
        help=f"control period in physics steps, zero-order hold between{note} [default: 1]",
    )


def add_maneuver(parser: argparse.ArgumentParser) -> None:
    """--q0, --qdot0, --qd, --duration."""
    g = parser.add_argument_group("maneuver (pairs are comma-separated: --q0 -1,1 or --q0=-1,1)")
    g.add_argument(
        "--q0",
        type=numbers,
        default=None,
        help=f"initial angles [rad] [default: {_fmt(PAPER_Q0)}; with a moving --reference, "
        "its theta_d(0)]",
    )
    g.add_argument(
        "--qdot0",
        type=numbers,
        default=None,
        help="initial rates [rad/s] [default: 0,0; with a moving --reference, its rate at 0]",
    )
    g.add_argument(
        "--qd",
        type=numbers,
        default=PAPER_QD,
        help=f"target angles θd [rad] [default: {_fmt(PAPER_QD)}]",
    )
    g.add_argument(
        "--duration",
        type=number,
        default=PAPER_DURATION,
        help=f"simulated time [s]; a run may hold at most 2 GiB of rows (about 4.2e6 rows, "
        f"4194 s at a 1 ms timestep), a longer one is refused [default: {PAPER_DURATION:g}]",
    )


def add_design(parser: argparse.ArgumentParser) -> None:
    """--w0/--zeta, or --h/--rho, or --gains, per joint."""
    g = parser.add_argument_group(
        "controller design: give (w0, zeta), or (h, rho), or gains; one value or two (per joint)"
    )
    g.add_argument(
        "--w0",
        type=numbers,
        default=None,
        help=f"closed-loop natural frequency [rad/s] [default: {PAPER_W0:g}]",
    )
    g.add_argument(
        "--zeta",
        type=numbers,
        default=None,
        help=f"closed-loop damping ratio, >= sqrt(2)/2 [default: {ZETA_PAPER:.6f}]",
    )
    g.add_argument("--h", type=numbers, default=None, help="prediction horizon h [s] (eq. 15)")
    g.add_argument(
        "--rho",
        type=numbers,
        default=None,
        help="velocity-error weight rho [s^2], >= 0 (eq. 15) [default with --h: 0]",
    )
    g.add_argument(
        "--gains",
        type=numbers,
        nargs="+",
        metavar="K",
        default=None,
        help="gains directly: k1 k2 [k3], each one value or two (per joint) [1/s^2, 1/s, 1/s^2]",
    )
    g.add_argument(
        "--coriolis",
        choices=CORIOLIS_VARIANTS,
        default="lagrangian",
        help="C vector in the controller: derived (lagrangian) or the paper's printed one "
        "[default: lagrangian]",
    )
    add_control_every(g)
    g.add_argument(
        "--hold",
        choices=HOLDS,
        default="torque",
        help="hold torque (digital controller) or v (linearizing torque at every integrator "
        "stage) [default: torque]",
    )


def add_run_extras(parser: argparse.ArgumentParser) -> None:
    """--q-noise, --seed, --band, --band-reference."""
    g = parser.add_argument_group("measurement and metrics")
    g.add_argument(
        "--q-noise",
        type=number,
        default=0.0,
        help="std of noise on measured angles [rad] [default: 0]",
    )
    g.add_argument(
        "--seed",
        type=count,
        default=0,
        help="seed of all randomness in the run, a whole number >= 0 [default: 0]",
    )
    add_metrics(parser, g)


def add_metrics(
    parser: argparse.ArgumentParser, group: argparse._ArgumentGroup | None = None
) -> None:
    """--band, --band-reference (into ``group``, or a new "metrics" group)."""
    g = group if group is not None else parser.add_argument_group("metrics")
    g.add_argument(
        "--band",
        type=number,
        default=0.05,
        help="settling band, relative (0.05 = ±5 %%) [default: 0.05]",
    )
    g.add_argument(
        "--band-reference",
        choices=BAND_REFERENCES,
        default="step",
        help="band relative to the step size |θd-θ0| or to the final value |θd| [default: step]",
    )


def _per_joint(values: tuple[float, ...] | None, default: float) -> tuple[float, float]:
    if values is None:
        return default, default
    return (values[0], values[0]) if len(values) == 1 else (values[0], values[1])


def joints_from_args(args: argparse.Namespace) -> tuple[JointDesign, JointDesign]:
    """The two joint designs the arguments ask for.

    Raises:
        ConfigError: on a mix of design styles or a value out of range.
    """
    spec = args.w0 is not None or args.zeta is not None
    horizon = args.h is not None or args.rho is not None
    gains = args.gains is not None
    if spec + horizon + gains > 1:
        raise ConfigError("give the design one way: --w0/--zeta, or --h/--rho, or --gains")
    if horizon:
        if args.h is None:
            raise ConfigError("--rho needs --h")
        hs, rhos = _per_joint(args.h, 0.0), _per_joint(args.rho, 0.0)
        return design_from_horizon(hs[0], rhos[0]), design_from_horizon(hs[1], rhos[1])
    if gains:
        if len(args.gains) not in (2, 3):
            raise ConfigError(f"--gains takes k1 k2 [k3]; got {len(args.gains)} values")
        ks = [_per_joint(k, 0.0) for k in args.gains]
        k3 = ks[2] if len(ks) == 3 else (None, None)
        return (
            design_from_gains(ks[0][0], ks[1][0], k3[0]),
            design_from_gains(ks[0][1], ks[1][1], k3[1]),
        )
    w0 = _per_joint(args.w0, PAPER_W0)
    zeta = _per_joint(args.zeta, ZETA_PAPER)
    return design_from_spec(w0[0], zeta[0]), design_from_spec(w0[1], zeta[1])


def run_config_from_args(args: argparse.Namespace) -> RunConfig:
    """A :class:`RunConfig` from the plant, maneuver, design, disturbance and extras groups."""
    from twolink_mj.runs.config import RunConfig

    plant, disturbances = disturbances_from_args(args)
    options = plant_options(args)
    return RunConfig(
        joints=joints_from_args(args),
        q0=PAPER_Q0 if args.q0 is None else args.q0,
        qdot0=(0.0, 0.0) if args.qdot0 is None else args.qdot0,
        q_target=args.qd,
        duration=args.duration,
        model_path=options.model_path,
        gravity=options.gravity,
        timestep=options.timestep,
        integrator=options.integrator,
        control_every=args.control_every,
        hold=args.hold,
        coriolis=args.coriolis,
        q_noise_std=args.q_noise,
        seed=args.seed,
        band=args.band,
        band_reference=args.band_reference,
        plant=plant,
        disturbances=disturbances,
    )
