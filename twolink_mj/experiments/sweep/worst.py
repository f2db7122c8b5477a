"""``worst.rrd``: the worst runs of a sweep, run again in the scalar loop and overlaid for replay.

Each of the K worst runs (diverged first, then the largest total IAE; see
:func:`~twolink_mj.experiments.sweep.summary.badness`) is resolved from its row exactly as the
sweep resolved it, simulated again, and logged under
``worst/<rank>_<controller>_tau<limit>_s<sample>`` with its plant's arm, one colour per run,
on one timeline.
"""

from __future__ import annotations

import shlex
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import pyarrow as pa
import rerun as rr

from twolink_mj.errors import TwolinkError
from twolink_mj.experiments.catalog.controllers import ControllerEntry
from twolink_mj.experiments.sweep.sample import sample_seed
from twolink_mj.experiments.sweep.summary import badness
from twolink_mj.experiments.sweep.task import SweepSettings, run_sample, setup
from twolink_mj.experiments.sweep.task import nominal_plant as task_plant
from twolink_mj.plant.perturbation import PLANT_KEYS
from twolink_mj.plant.torque_box import TorqueLimits, limit_label
from twolink_mj.runs.config import PAPER_Q0, PAPER_QD
from twolink_mj.runs.staging import atomic_write
from twolink_mj.sim.trajectory import decimated
from twolink_mj.viz.recording import APPLICATION_ID, log_trajectory

WORST = "worst.rrd"
_STRIDE = 10
_COLORS = [(230, 25, 75), (60, 180, 75), (0, 130, 200), (245, 130, 48), (145, 30, 180),
           (70, 240, 240), (240, 50, 230), (128, 128, 0)]  # fmt: skip


def worst_rows(table: pa.Table, k: int) -> list[dict[str, Any]]:
    """The k worst rows that ran (failed setups have nothing to replay)."""
    rows = [r for r in table.to_pylist() if r["status"] != "error"]
    return sorted(rows, key=badness, reverse=True)[:k]


def write_worst(
    path: str | Path,
    table: pa.Table,
    keys: Sequence[str],
    settings: SweepSettings,
    limits: Sequence[TorqueLimits | None],
    controllers: Mapping[str, ControllerEntry],
    *,
    k: int = 5,
) -> Path | None:
    """Re-run and record the k worst runs; None if there is nothing to record.

    ``controllers``: the sweep's, by the label its rows carry.
    """
    path = Path(path)
    chosen = worst_rows(table, k)
    if not chosen:
        return None
    by_label = {limit_label(lim): lim for lim in limits}

    def write(tmp: Path) -> None:
        rec = rr.RecordingStream(APPLICATION_ID)
        rec.save(tmp)
        for rank, row in enumerate(chosen, start=1):
            values = {key: float(row[key]) for key in keys}
            try:
                entry = controllers[row["controller"]]
                s = setup(settings, entry, by_label.get(row["limit"]), values, row["sample"])
            except TwolinkError:  # pragma: no cover - the sweep ran it, so it resolves
                continue
            traj, status = run_sample(settings, s)
            name = f"{rank}_{row['controller']}_tau{row['limit']}_s{row['sample']}"
            log_trajectory(
                rec,
                decimated(traj, _STRIDE) if traj.n > _STRIDE else traj,
                prefix=f"worst/{name}",
                model=s.plant,
                label=f"#{rank} {row['controller']} ({status}) ",
                color=_COLORS[(rank - 1) % len(_COLORS)],
            )
        rec.flush()
        rec.disconnect()

    return atomic_write(path, write)


# Sweep keys that `twolink simulate` takes as its own options (a key's value, as text).
_SIMULATE_KEYS = {
    "q_noise": "--q-noise",
    "qdot_noise": "--qdot-noise",
    "quantization": "--quantization",
    "delay": "--delay",
}


def simulate_command(
    row: Mapping[str, Any],
    keys: Sequence[str],
    settings: SweepSettings,
    entry: ControllerEntry,
) -> str | None:
    """The ``twolink simulate`` command that runs this row's sample again, as one run folder.

    The same plant, nominal model, controller (its spec and parameters), disturbances and
    noise seed, so the run equals the sweep's bit for bit; render or view it as any run. None
    where the sample varies what simulate cannot set (a built-in's tuning: w0, ζ, mpc_*).
    """
    values = {k: float(row[k]) for k in keys}
    if any(k in values for k in ("w0", "zeta", "mpc_q_e", "mpc_q_d", "mpc_r")):
        return None
    spec = entry.spec.named if entry.spec is not None else entry.name
    words = ["twolink", "simulate", "--controller", spec]
    plant = dict(settings.plant.values)
    plant.update({k: v for k, v in values.items() if k in PLANT_KEYS})
    if plant:
        words += ["--plant", ",".join(f"{k}={v!r}" for k, v in plant.items())]
    limit = values.get("tau_max")
    label = str(row["limit"])
    if limit is not None:
        words += ["--limits", repr(limit)]
    elif label != "none":
        words += ["--limits", label.replace("/", ",")]
    d = settings.disturbances
    noisy = False
    for key, flag in _SIMULATE_KEYS.items():
        value = values.get(key, getattr(d, key))
        if value:
            words += [flag, str(int(value)) if key == "delay" else repr(float(value))]
            noisy = noisy or key.endswith("noise")
    m = settings.maneuver
    q0 = (values.get("q0_1", m.q0[0]), values.get("q0_2", m.q0[1]))
    qd = (values.get("qd_1", m.q_target[0]), values.get("qd_2", m.q_target[1]))
    if q0 != PAPER_Q0:
        words.append(f"--q0={q0[0]!r},{q0[1]!r}")
    if qd != PAPER_QD:
        words.append(f"--qd={qd[0]!r},{qd[1]!r}")
    words += ["--duration", repr(settings.compare.duration)]
    if noisy:  # the sample's own noise seed
        words += ["--seed", str(sample_seed(settings.seed, int(row["sample"])))]
    plant_model = task_plant(settings)
    every = entry.control_every(
        settings.compare, float(plant_model.opt.timestep), settings.control_every
    )
    if every != 1:
        words += ["--control-every", str(every)]
    for flag, value in (
        ("--model", settings.model_path),
        ("--gravity", settings.gravity),
        ("--timestep", settings.timestep),
        ("--integrator", settings.integrator),
    ):
        if value is not None:
            words += [flag, value if isinstance(value, str) else repr(value)]
    return " ".join(shlex.quote(w) for w in words)
