"""The batch engine against the scalar loop, sample by sample, on perturbed plants."""

from __future__ import annotations

import numpy as np
import pytest

from twolink_mj.control.baselines import computed_torque_pd, lq_controller, one_step_clipped
from twolink_mj.control.paper_mpc import FeedbackLinearizedMPC
from twolink_mj.control.vector_law import VectorLaw
from twolink_mj.errors import ConfigError, SimulationDiverged
from twolink_mj.plant.builder import build_plant, nominal_params
from twolink_mj.plant.dynamics import CoriolisVariant
from twolink_mj.plant.perturbation import PlantPerturbation
from twolink_mj.plant.torque_box import TorqueLimits
from twolink_mj.runs.config import PAPER_Q0, PAPER_QD, paper_joints
from twolink_mj.sim.batch import DIVERGENCE_RATE, simulate_batch
from twolink_mj.sim.closed_loop import simulate
from twolink_mj.sim.disturbance import Disturbances, TorqueDisturbance, quantize
from twolink_mj.sim.trajectory import InitialState, Trajectory

LIMITS = TorqueLimits((60.0, 40.0))  # binds on the paper's maneuver (its peak is about 120 N m)
PERTURBATIONS = [
    {},
    {"mass2": 1.5},
    {"length1": 1.2, "gain2": 0.2},
    {"friction1": 0.5, "damping2": 0.3},
    {"gravity": 11.0},
    {"payload": 0.3, "armature1": 0.05, "length2": 0.8},
]
INITIAL = InitialState(PAPER_Q0)
DURATION = 1.0


@pytest.fixture(scope="module")
def plants():
    """The perturbed plants, with the torque box in their actuators."""
    return [build_plant(perturbation=PlantPerturbation.of(p), limits=LIMITS) for p in PERTURBATIONS]


def _controller(name: str):
    nominal = nominal_params()
    if name == "one_step":
        return one_step_clipped(nominal, paper_joints(), PAPER_QD, tau_max=LIMITS)
    if name == "lq":
        return lq_controller(nominal, PAPER_QD, tau_max=LIMITS)
    if name == "ct_pd":
        return computed_torque_pd(nominal, PAPER_QD, tau_max=LIMITS)
    coriolis: CoriolisVariant = "printed" if name == "mpc_printed" else "lagrangian"
    return FeedbackLinearizedMPC(nominal, paper_joints(), PAPER_QD, coriolis=coriolis)


def assert_same(batch: Trajectory, scalar: Trajectory) -> None:
    """Every array of the batch's run equal to the scalar loop's, and the same flags."""
    assert (batch.n, batch.complete, batch.control_every) == (
        scalar.n,
        scalar.complete,
        scalar.control_every,
    )
    for name in Trajectory.ARRAYS:
        np.testing.assert_array_equal(getattr(batch, name), getattr(scalar, name), err_msg=name)


@pytest.mark.parametrize("name", ["one_step", "lq", "ct_pd", "mpc_lagrangian", "mpc_printed"])
def test_each_sample_is_the_scalar_run(plants, name):
    controllers = [_controller(name) for _ in plants]
    result = simulate_batch(plants, controllers, INITIAL, duration=DURATION)
    assert not result.diverged.any()
    for plant, ctrl, traj in zip(plants, controllers, result.trajectories, strict=True):
        assert_same(traj, simulate(plant, ctrl, INITIAL, duration=DURATION, target=PAPER_QD))
    if name != "mpc_lagrangian" and name != "mpc_printed":
        # the box binds: the clip and the realized v are exercised
        assert np.abs(result[0].tau[:, 0]).max() == LIMITS.tau_max[0]


def test_mixed_controllers_initial_states_and_control_period(plants):
    controllers = [_controller(n) for n in ("one_step", "lq", "ct_pd", "mpc_lagrangian")] * 2
    controllers = controllers[: len(plants)]
    inits = [InitialState((0.1 * i, -0.2), (0.5, -0.1 * i)) for i in range(len(plants))]
    result = simulate_batch(plants, controllers, inits, duration=DURATION, control_every=7)
    for plant, ctrl, init, traj in zip(plants, controllers, inits, result, strict=True):
        scalar = simulate(plant, ctrl, init, duration=DURATION, target=PAPER_QD, control_every=7)
        assert_same(traj, scalar)


def test_a_diverging_sample_leaves_the_others_alone():
    nominal = nominal_params()
    perturbed = [{}, {"mass1": 0.01, "mass2": 0.01}, {"mass2": 1.5}, {}]
    plants = [build_plant(perturbation=PlantPerturbation.of(p)) for p in perturbed]
    targets = [PAPER_QD] * 3 + [(1e11, 0.0)]  # an absurd target: MuJoCo flags the torque
    controllers = [FeedbackLinearizedMPC(nominal, paper_joints(), qd) for qd in targets]
    result = simulate_batch(plants, controllers, INITIAL, duration=DURATION, control_every=10)
    assert result.diverged.tolist() == [False, True, False, True]
    assert "rad/s" in result.messages[1] and "MuJoCo" in result.messages[3]
    for i, (plant, ctrl) in enumerate(zip(plants, controllers, strict=True)):
        kwargs = {"duration": DURATION, "target": targets[i], "control_every": 10}
        if result.diverged[
            i
        ]:  # the tiny masses blow up at the 10 ms period, in the scalar loop too
            with pytest.raises(SimulationDiverged) as caught:
                simulate(plant, ctrl, INITIAL, **kwargs)
            scalar = caught.value.trajectory
            assert scalar.n < 1001
        else:
            scalar = simulate(plant, ctrl, INITIAL, **kwargs)
        assert_same(result[i], scalar)


def test_a_rate_above_the_divergence_rate_stops_that_sample_only(plants):
    controllers = [_controller("mpc_lagrangian") for _ in plants[:3]]
    inits = [INITIAL, InitialState(PAPER_Q0, (2 * DIVERGENCE_RATE, 0.0)), INITIAL]
    result = simulate_batch(plants[:3], controllers, inits, duration=0.2)
    assert result.diverged.tolist() == [False, True, False]
    assert result[1].n == 0 and not result[1].complete
    assert "rad/s" in result.messages[1]
    for i in (0, 2):
        scalar = simulate(plants[i], controllers[i], INITIAL, duration=0.2, target=PAPER_QD)
        assert_same(result[i], scalar)


class _Measured:
    """The documented measurement and delay semantics around a scalar controller.

    An independent scalar reading of :mod:`twolink_mj.sim.disturbance` (quantization, rate
    noise, delay) for the scalar loop, whose ``q_noise_std`` adds the angle noise before.
    """

    def __init__(self, inner, d: Disturbances, seed: int, n_steps: int, every: int) -> None:
        rng = np.random.default_rng(seed)
        if d.q_noise > 0:
            rng.normal(0.0, d.q_noise, (n_steps + 1, 2))  # the draw the loop itself makes
        self.w_noise = rng.normal(0.0, d.qdot_noise, (n_steps + 1, 2)).tolist()
        self.inner, self.d, self.every = inner, d, every
        self.outputs: list[tuple[float, ...]] = []

    def reset(self, t0, q, qdot) -> None:
        self.inner.reset(t0, q, qdot)

    def control(self, t, q1, q2, w1, w2):
        k = len(self.outputs)
        n1, n2 = self.w_noise[k * self.every]
        step = self.d.quantization
        out = self.inner.control(t, quantize(q1, step), quantize(q2, step), w1 + n1, w2 + n2)
        self.outputs.append(out)
        return self.outputs[max(k - self.d.delay, 0)]


def test_noise_quantization_and_delay_as_documented(plants):
    cases = [
        Disturbances(q_noise=0.01),
        Disturbances(q_noise=0.005, qdot_noise=0.05, quantization=0.002),
        Disturbances(quantization=0.01, delay=2),
        Disturbances(qdot_noise=0.02, delay=1),
        Disturbances(),
        Disturbances(q_noise=0.003, delay=3),
    ]
    seeds = list(range(10, 10 + len(plants)))
    controllers = [_controller("one_step") for _ in plants]
    result = simulate_batch(
        plants, controllers, INITIAL, duration=0.5, control_every=2, disturbances=cases, seeds=seeds
    )
    for plant, ctrl, d, seed, traj in zip(plants, controllers, cases, seeds, result, strict=True):
        measured = _Measured(ctrl, d, seed, 500, 2)
        scalar = simulate(
            plant,
            measured,
            INITIAL,
            duration=0.5,
            target=PAPER_QD,
            control_every=2,
            q_noise_std=d.q_noise,
            seed=seed,
        )
        assert_same(traj, scalar)


def test_vector_law_is_the_scalar_law_at_random_states():
    rng = np.random.default_rng(3)
    controllers = [_controller(n) for n in ("one_step", "lq", "ct_pd", "mpc_lagrangian")]
    controllers.append(_controller("mpc_printed"))
    law = VectorLaw.of(controllers)
    assert law is not None
    for _ in range(20):
        q, w = rng.normal(0, 2, (5, 2)), rng.normal(0, 5, (5, 2))
        tau, v = law(q, w)
        for i, c in enumerate(controllers):
            out = c.control(0.0, q[i, 0], q[i, 1], w[i, 0], w[i, 1])
            np.testing.assert_allclose(np.r_[tau[i], v[i]], out, rtol=1e-14, atol=1e-12)


def test_bad_input_is_refused(plants):
    ctrl = _controller("lq")

    class Other:
        q_target = PAPER_QD

    assert VectorLaw.of([ctrl, Other()]) is None
    with pytest.raises(ConfigError, match="has no batch protocol"):
        simulate_batch(plants[:2], [ctrl, Other()], INITIAL, duration=0.1)
    with pytest.raises(ConfigError, match="1 controllers for 2 plants"):
        simulate_batch(plants[:2], [ctrl], INITIAL, duration=0.1)
    with pytest.raises(ConfigError, match="control_every"):
        simulate_batch(plants[:1], [ctrl], INITIAL, duration=0.1, control_every=0)
    with pytest.raises(ConfigError, match="seeds"):
        simulate_batch(plants[:2], [ctrl, ctrl], INITIAL, duration=0.1, seeds=[1, 2, 3])


def test_disturbances_equal_the_scalar_loops(plants):
    cases = [
        Disturbances(q_noise=0.01, qdot_noise=0.05),
        Disturbances(quantization=0.002, delay=2, torque=TorqueDisturbance((5.0, -3.0), 0.1)),
        None,
        Disturbances(torque=TorqueDisturbance((0.0, -20.0), 0.05, 0.1), delay=1),
        Disturbances(qdot_noise=0.02),
        Disturbances(q_noise=0.003, quantization=0.01, delay=3),
    ]
    seeds = [3, 4, 5, 6, 7, 8]
    controllers = [_controller(n) for n in ("one_step", "lq", "ct_pd", "mpc_lagrangian")] * 2
    controllers = controllers[: len(plants)]
    kwargs = {"duration": 0.5, "control_every": 3}
    result = simulate_batch(plants, controllers, INITIAL, disturbances=cases, seeds=seeds, **kwargs)
    for plant, ctrl, d, seed, traj in zip(plants, controllers, cases, seeds, result, strict=True):
        scalar = simulate(
            plant, ctrl, INITIAL, target=PAPER_QD, disturbances=d, seed=seed, **kwargs
        )
        assert_same(traj, scalar)


def test_a_later_batch_leaves_an_earlier_result_alone(plants):
    """The engine reuses its record memory only once no trajectory of the last run is alive."""
    controllers = [_controller("lq") for _ in plants]
    first = simulate_batch(plants, controllers, INITIAL, duration=0.2)
    kept = [traj.q.copy() for traj in first]
    again = simulate_batch(plants, controllers, InitialState((0.3, -0.4)), duration=0.2)
    for traj, q in zip(first, kept, strict=True):
        np.testing.assert_array_equal(traj.q, q)
    assert not np.array_equal(again[0].q, first[0].q)
    del first, traj
    third = simulate_batch(plants, controllers, INITIAL, duration=0.2)
    np.testing.assert_array_equal(third[0].q, kept[0])
