"""The cached plant builder: one compile per MJCF version, a new one after the file changes.

Simulate (``RunConfig``), compare (``run_comparison``) and sweep (``run_task``) all build their
plant and their controller's nominal model through it. Joint 2's row of the point-mass arm's
dynamics (eq. 6) holds m2 alone: M21 = m2 (l2² + l1 l2 cos θ2), M22 = m2 l2², C2 and G2 ∝ m2.
The paper's controller commands τ = M v + C + G with v from its design, which does not depend on
the masses, so doubling the tip mass in the file doubles τ2, the closed loop (perfect model)
follows the same θ(t), and a stale plant or nominal model would show as a ratio of 1.
"""

from __future__ import annotations

import os
import re
import shutil
from pathlib import Path

import mujoco
import pytest

from twolink_mj.experiments.catalog.controllers import CONTROLLERS, CompareSettings
from twolink_mj.experiments.catalog.maneuvers import Maneuver
from twolink_mj.experiments.compare.runner import run_comparison
from twolink_mj.experiments.sweep.task import SweepSettings, SweepTask, run_task
from twolink_mj.plant import builder
from twolink_mj.plant.builder import build_plant, model_spec, nominal_params
from twolink_mj.plant.mjcf import DEFAULT_MODEL_PATH, load_model
from twolink_mj.plant.options import PlantOptions
from twolink_mj.plant.perturbation import PlantPerturbation
from twolink_mj.plant.torque_box import TorqueLimits
from twolink_mj.runs.config import RunConfig, execute

POSE = (0.3, 0.4)
MOVE = Maneuver("nudge", POSE, (0.5, 0.7), "a small move")


@pytest.fixture
def mjcf(tmp_path: Path) -> Path:
    path = tmp_path / "arm.xml"
    shutil.copy(DEFAULT_MODEL_PATH, path)
    return path


def _set_tip_mass(path: Path, mass: str) -> None:
    """Edit link 2's point mass in place (same size), and move the file's mtime on by 1 s.

    A file rewritten within one tick of the clock keeps its mtime; ``touch`` makes sure the
    edit is a new version whatever the file system's resolution.
    """
    text = path.read_text()
    masses = list(re.finditer(r'<inertial pos="0 0 1" mass="(\d)"', text))
    assert len(masses) == 2 and len(mass) == 1  # link 1's, then link 2's
    start, end = masses[1].span(1)
    text = text[:start] + mass + text[end:]
    st = path.stat()
    path.write_text(text)
    os.utime(path, ns=(st.st_atime_ns, st.st_mtime_ns + 1_000_000_000))


def _simulate_tau2(path: Path) -> tuple[float, float]:
    """(τ2 at t = 0 [N m], the plant's m2 [kg]) of a held pose through RunConfig."""
    config = RunConfig(model_path=str(path), q0=MOVE.q0, q_target=MOVE.q_target, duration=0.01)
    result = execute(config)
    return float(result.trajectory.tau[0, 1]), float(result.model.body_mass[2])


def _compare_tau2(path: Path) -> float:
    (run,) = run_comparison(
        PlantOptions(model_path=str(path)),
        maneuvers=["nudge"],
        limits=[None],
        controllers=["one_step"],
        settings=CompareSettings(duration=0.01),
        catalog={"nudge": MOVE},
    )
    return float(run.trajectory.tau[0, 1])


def _sweep_tau2(path: Path) -> float:
    settings = SweepSettings(
        maneuver=MOVE,
        compare=CompareSettings(duration=0.01),
        model_path=str(path),
    )
    task = SweepTask(
        index=0,
        controller=CONTROLLERS["one_step"],
        limits=None,
        keys=("q_noise",),
        samples=(0,),
        values=((0.0,),),
        settings=settings,
    )
    (row,) = run_task(task)
    assert row["status"] == "complete"
    return float(row["peak_tau_2"])


@pytest.mark.parametrize("run", [_compare_tau2, _sweep_tau2, lambda p: _simulate_tau2(p)[0]])
def test_an_edited_mjcf_is_built_again_in_the_same_process(mjcf, run):
    before = run(mjcf)
    assert abs(before) > 1.0
    _set_tip_mass(mjcf, "2")
    # Twice the tip mass, twice τ2 (the peak over the run for the sweep: the same θ(t), up to
    # MuJoCo's rounding of another mass matrix).
    assert run(mjcf) == pytest.approx(2.0 * before, rel=1e-9)
    _set_tip_mass(mjcf, "1")
    assert run(mjcf) == pytest.approx(before, rel=1e-9)


def test_simulate_runs_on_the_edited_plant_and_the_edited_nominal_model(mjcf):
    tau2, m2 = _simulate_tau2(mjcf)
    assert m2 == 1.0
    _set_tip_mass(mjcf, "3")
    tau2_new, m2_new = _simulate_tau2(mjcf)
    assert m2_new == 3.0 and nominal_params(mjcf).m2 == 3.0
    assert tau2_new == pytest.approx(3.0 * tau2, rel=1e-12)
    # The same number as an uncached compile of the edited file.
    assert build_plant(mjcf).body_mass[2] == load_model(mjcf).body_mass[2] == 3.0


def test_an_unchanged_file_is_not_compiled_again(mjcf):
    edits = dict(perturbation=PlantPerturbation.of({"payload": 0.5}), limits=TorqueLimits((50, 50)))
    first = build_plant(mjcf, **edits)
    misses = builder._compiled.cache_info().misses
    spec_misses = builder._spec.cache_info().misses
    again = build_plant(str(mjcf), **edits)  # the same file, named as text
    assert again is first
    assert model_spec(mjcf) is model_spec(mjcf)
    config = RunConfig(model_path=str(mjcf))
    assert config.load() is config.load()
    assert builder._spec.cache_info().misses == spec_misses
    assert builder._compiled.cache_info().misses == misses + 1  # config.load()'s own edits
    # Other edits of the same file are compiled once each, from the spec parsed once.
    other = build_plant(mjcf, limits=TorqueLimits((50, 50)))
    assert other is not first and builder._spec.cache_info().misses == spec_misses


def test_minus_zero_is_a_plant_of_its_own():
    # -0.0 == 0.0 and they hash alike; the cache key tells them apart by their repr, so a
    # plant built from the one never stands in for the other.
    plus = build_plant(perturbation=PlantPerturbation.of({"damping1": 0.0}))
    minus = build_plant(perturbation=PlantPerturbation.of({"damping1": -0.0}))
    assert plus is not minus
    assert isinstance(plus, mujoco.MjModel)


def test_a_missing_file_is_not_cached(tmp_path):
    from twolink_mj.errors import ModelError

    path = tmp_path / "later.xml"
    with pytest.raises(ModelError, match="not found"):
        build_plant(path)
    shutil.copy(DEFAULT_MODEL_PATH, path)
    assert build_plant(path).body_mass[2] == 1.0


def test_the_plant_is_built_and_cached_in_plant_alone():
    # One way to build a plant (build_plant, through PlantOptions) and one cache of plants:
    # above plant/, nothing parses or compiles an MJCF, and nothing keeps a cache of its own,
    # but the batch engine, which compiles one bank of N arms from the spec its plants came from.
    root = Path(builder.__file__).resolve().parents[1]
    found = []
    for path in sorted(root.rglob("*.py")):
        where = path.relative_to(root).as_posix()
        if where.startswith("plant/"):
            continue
        for line in path.read_text().splitlines():
            if re.search(r"\b(compile_plant|plant_spec|limited_model|base_spec)\(|lru_cache", line):
                found.append(f"{where}: {line.strip()}")
    assert found == [
        "sim/arm_bank.py: model = _compile_bank(n, plant_spec() if spec is None else spec)"
    ], found
