"""The batch protocol: any controller with control_batch runs in the batch engine and the sweep.

A user's controller (the sliding-mode example, ``examples/sliding_mode.py``) in the batch
engine equals its scalar runs bit for bit, on perturbed plants, under disturbances, and with a
diverging sample; in ``twolink sweep`` its rows equal those of the same law behind a
scalar-only wrapper (run one sample at a time on the process pool).
"""

from __future__ import annotations

import importlib.util
import textwrap
from pathlib import Path

import numpy as np
import pyarrow.parquet as pq
import pytest

from twolink_mj.cli.main import main
from twolink_mj.control.baselines import LinearLawController, lq_controller
from twolink_mj.control.batch import Grouped, batch_of, has_batch
from twolink_mj.control.factory import RunSettings
from twolink_mj.control.vector_law import LawBatch
from twolink_mj.errors import ConfigError, SimulationDiverged
from twolink_mj.plant.builder import build_plant, nominal_params
from twolink_mj.plant.perturbation import PlantPerturbation
from twolink_mj.plant.torque_box import TorqueLimits
from twolink_mj.runs.config import PAPER_Q0, PAPER_QD
from twolink_mj.sim.batch import simulate_batch
from twolink_mj.sim.closed_loop import simulate
from twolink_mj.sim.disturbance import Disturbances
from twolink_mj.sim.trajectory import InitialState, Trajectory

EXAMPLE = Path(__file__).resolve().parents[2] / "examples" / "sliding_mode.py"
LIMITS = TorqueLimits((80.0, 60.0))
PERTURBED = [{}, {"mass1": 0.01, "mass2": 0.01}, {"mass2": 1.5}, {"payload": 0.4, "length1": 1.1}]
INITIAL = InitialState(PAPER_Q0)


def _example():
    spec = importlib.util.spec_from_file_location("sliding_mode_example", EXAMPLE)
    assert spec is not None and spec.loader is not None
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def _smc(limits: TorqueLimits | None = LIMITS, **params):
    run = RunSettings(period=0.01, timestep=0.001)
    return _example().sliding_mode(nominal_params(), PAPER_QD, limits, run, **params)


def _assert_same(batch: Trajectory, scalar: Trajectory) -> None:
    assert (batch.n, batch.complete) == (scalar.n, scalar.complete)
    for name in Trajectory.ARRAYS:
        np.testing.assert_array_equal(getattr(batch, name), getattr(scalar, name), err_msg=name)


def _scalar(plant, ctrl, every: int, **kwargs) -> Trajectory:
    try:
        return simulate(
            plant, ctrl, INITIAL, duration=1.0, target=PAPER_QD, control_every=every, **kwargs
        )
    except SimulationDiverged as exc:
        return exc.trajectory


@pytest.mark.parametrize(
    "dist", [Disturbances(), Disturbances(delay=2, qdot_noise=0.02, quantization=1e-3)]
)
def test_a_users_batch_controller_equals_its_scalar_runs_bit_for_bit(dist):
    plants = [build_plant(perturbation=PlantPerturbation.of(p)) for p in PERTURBED]
    ctrl = _smc(limits=None)  # one object for every arm: the batch protocol's usual case
    result = simulate_batch(
        plants, [ctrl] * len(plants), INITIAL, duration=1.0, control_every=10,
        disturbances=dist, seeds=[3, 4, 5, 6],
    )  # fmt: skip
    assert result.diverged.tolist() == [False, True, False, False]  # the feather-light arm
    for i, plant in enumerate(plants):
        scalar = _scalar(plant, ctrl, 10, disturbances=dist, seed=3 + i)
        _assert_same(result[i], scalar)
    assert result[1].n < 1001 and not result[1].complete


def test_torques_only_record_no_v_as_the_scalar_loop():
    class TorqueOnly:
        def __init__(self, inner):
            self.inner = inner

        def reset(self, t0, q, qdot):
            self.inner.reset(t0, q, qdot)

        def control(self, t, q1, q2, w1, w2):
            return self.inner.control(t, q1, q2, w1, w2)[:2]

        def reset_batch(self, t0, q, qdot):
            self.inner.reset_batch(t0, q, qdot)

        def control_batch(self, t, q, qdot):
            return self.inner.control_batch(t, q, qdot)[:, :2]

    plant = build_plant(limits=LIMITS)
    ctrl = TorqueOnly(_smc())
    batch = simulate_batch([plant], [ctrl], INITIAL, duration=0.3, target=PAPER_QD)[0]
    assert batch.v is None
    _assert_same(batch, simulate(plant, ctrl, INITIAL, duration=0.3, target=PAPER_QD))


def test_distinct_objects_run_their_own_arms():
    soft, stiff = _smc(k=5.0), _smc(k=20.0)
    plants = [build_plant(limits=LIMITS)] * 3
    result = simulate_batch(plants, [soft, stiff, soft], INITIAL, duration=0.5)
    assert isinstance(batch_of([soft, stiff, soft]), Grouped)
    for ctrl, traj in zip([soft, stiff, soft], result.trajectories, strict=True):
        _assert_same(traj, simulate(plants[0], ctrl, INITIAL, duration=0.5, target=PAPER_QD))
    assert not np.array_equal(result[0].tau, result[1].tau)


def test_the_protocol_decides_not_the_class():
    nominal = nominal_params()
    lq = [lq_controller(nominal, PAPER_QD), lq_controller(nominal, (0.5, 0.5))]
    assert isinstance(batch_of(lq), LawBatch)  # the closed-form laws stack into one law

    class Changed(LinearLawController):  # a subclass with its own law is not the law
        def control(self, t, q1, q2, w1, w2):
            return super().control(t, q1, q2, w1, w2)

    changed = Changed(nominal, ((16.0, 8.0, 16.0),) * 2, PAPER_QD)
    assert not has_batch(changed) and batch_of([changed]) is None

    class ScalarOnly:
        def reset(self, t0, q, qdot):
            pass

        def control(self, t, q1, q2, w1, w2):
            return (0.0, 0.0)

    with pytest.raises(ConfigError, match="ScalarOnly has no batch protocol"):
        simulate_batch([build_plant()], [ScalarOnly()], INITIAL, duration=0.1)


def test_a_wrong_batch_shape_is_refused_naming_the_class():
    class Wrong:
        q_target = PAPER_QD

        def reset_batch(self, t0, q, qdot):
            pass

        def control_batch(self, t, q, qdot):
            return np.zeros((q.shape[0], 3))

    with pytest.raises(ConfigError, match=r"Wrong.control_batch returned shape \(2, 3\)"):
        simulate_batch([build_plant()] * 2, [Wrong()] * 2, INITIAL, duration=0.1)


SCALAR_ONLY = textwrap.dedent(
    """
    import importlib.util

    _spec = importlib.util.spec_from_file_location("smc_for_wrapper", {example!r})
    _smc = importlib.util.module_from_spec(_spec)
    _spec.loader.exec_module(_smc)


    class ScalarOnly:
        def __init__(self, inner):
            self.inner = inner

        def reset(self, t0, q, qdot):
            self.inner.reset(t0, q, qdot)

        def control(self, t, q1, q2, w1, w2):
            return self.inner.control(t, q1, q2, w1, w2)


    def make(model, target, limits, run, **params):
        return ScalarOnly(_smc.sliding_mode(model, target, limits, run, **params))
    """
)


def test_in_a_sweep_its_batched_rows_equal_its_scalar_rows(tmp_path):
    wrapper = tmp_path / "scalar_only.py"
    wrapper.write_text(SCALAR_ONLY.format(example=str(EXAMPLE)))
    out = tmp_path / "sweep"
    args = [
        "sweep", "--vary", "mass2=0.01,1,1.5", "--vary", "payload=0,0.3", "--vary", "delay=0,1",
        "--controllers", f"vec={EXAMPLE}:sliding_mode,sca={wrapper}:make",
        "--plant", "mass1=0.01", "--control-every", "10", "--limits", "80,none",
        "--duration", "1", "--executor", "processes", "--workers", "2", "--worst", "0",
        "--no-plots", "--quiet", "--out", str(out),
    ]  # fmt: skip
    assert main(args) == 0
    rows = pq.read_table(out / "results.parquet").to_pylist()
    by = {(r["controller"], r["limit"], r["sample"]): r for r in rows}
    assert len(rows) == 2 * 2 * 12
    metrics = [k for k in rows[0] if k not in ("controller", "sample", "limit", "wall_s")]
    statuses = set()
    for (name, limit, sample), row in by.items():
        if name != "vec":
            continue
        other = by[("sca", limit, sample)]
        for key in metrics:
            a, b = row[key], other[key]
            assert a == b or (a != a and b != b), (key, limit, sample, a, b)
        statuses.add(row["status"])
    assert statuses == {"complete", "diverged"}
