"""The examples in examples/: they run as scripts, and what they print is checked independently."""

from __future__ import annotations

import importlib.util
import math
import os
import re
import subprocess
import sys
from pathlib import Path
from types import ModuleType

import mujoco
import numpy as np
import pytest
from scipy.optimize import fsolve

from twolink_mj.plant.dynamics import gravity, mass_matrix
from twolink_mj.plant.params import ArmParams
from twolink_mj.runs.config import PAPER_Q0, PAPER_QD, paper_joints

ROOT = Path(__file__).resolve().parents[1]
EXAMPLES = ROOT / "examples"
NUMBER = r"[-+]?(?:\d+\.?\d*|\.\d+)(?:[eE][-+]?\d+)?"


def run_script(name: str) -> str:
    env = {**os.environ, "RERUN_ANALYTICS": "0"}
    done = subprocess.run(
        [sys.executable, str(EXAMPLES / name)],
        cwd=ROOT,
        env=env,
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert done.returncode == 0, done.stderr
    return done.stdout


def load_example(name: str) -> ModuleType:
    path = EXAMPLES / f"{name}.py"
    spec = importlib.util.spec_from_file_location(f"example_{name}", path)
    assert spec is not None and spec.loader is not None
    module = importlib.util.module_from_spec(spec)
    sys.modules[spec.name] = module
    spec.loader.exec_module(module)
    return module


@pytest.fixture(scope="module")
def own_controller() -> ModuleType:
    return load_example("own_controller")


@pytest.fixture(scope="module")
def plant_mismatch() -> ModuleType:
    return load_example("plant_mismatch")


@pytest.fixture(scope="module")
def mismatch_run(plant_mismatch: ModuleType) -> tuple:
    """The example's 20 s run: (plant, controller, trajectory, metrics)."""
    return plant_mismatch.run()


# --- own_controller.py ---------------------------------------------------------------------


def test_own_controller_script_prints_settled_metrics() -> None:
    out = run_script("own_controller.py")
    pattern = re.compile(
        rf"joint (\d): settling time \[s\] = ({NUMBER}|never)\s+overshoot \[%\] = ({NUMBER})"
        rf"\s+final error \[rad\] = ({NUMBER})"
    )
    found = {int(m.group(1)): m.groups()[1:] for m in pattern.finditer(out)}
    assert sorted(found) == [1, 2], out
    for settling, overshoot, final in found.values():
        assert settling != "never"
        assert math.isfinite(float(settling)) and 0 < float(settling) < 4.0
        assert math.isfinite(float(overshoot)) and float(overshoot) >= 0
        assert abs(float(final)) < 1e-3


def test_own_controller_sees_reset_and_time_and_its_torque_is_applied(
    own_controller: ModuleType,
) -> None:
    controller, traj, metrics = own_controller.run()
    assert controller.resets == [(0.0, tuple(PAPER_Q0), (0.0, 0.0))]
    # One control call per row, at t_k = k dt exactly.
    assert len(controller.times) == traj.n
    np.testing.assert_array_equal(np.asarray(controller.times), traj.t)
    np.testing.assert_array_equal(traj.t, np.arange(traj.n) * traj.timestep)
    # Without torque limits MuJoCo applies exactly what the controller returned.
    np.testing.assert_array_equal(traj.tau_applied, traj.tau)
    assert traj.v is None
    # The recorded command is the law on the recorded state.
    g = gravity(controller.params, traj.q)
    expected = controller.kp * (np.asarray(PAPER_QD) - traj.q) - controller.kd * traj.qdot + g
    np.testing.assert_allclose(traj.tau, expected, rtol=0, atol=1e-12)
    for j in metrics.joints:
        assert math.isfinite(j.settling_time)
        assert abs(j.final_error) < 1e-3


# --- plant_mismatch.py ---------------------------------------------------------------------


def test_plant_mismatch_script_prints_offsets() -> None:
    out = run_script("plant_mismatch.py")
    errors = {
        int(m.group(1)): float(m.group(2))
        for m in re.finditer(rf"joint (\d): final error \[rad\] = ({NUMBER})", out)
    }
    assert sorted(errors) == [1, 2], out
    assert errors[1] == pytest.approx(0.153, abs=2e-3)
    assert errors[2] == pytest.approx(-0.126, abs=2e-3)
    gap = re.search(rf"max difference = ({NUMBER})", out)
    assert gap is not None and float(gap.group(1)) <= 1e-12


def plant_gravity(model: mujoco.MjModel, q: np.ndarray) -> np.ndarray:
    """G(q) of the plant by MuJoCo (the bias force at rest), not by the analytic model."""
    data = mujoco.MjData(model)
    data.qpos[:] = q
    data.qvel[:] = 0.0
    mujoco.mj_forward(model, data)
    return data.qfrc_bias.copy()


def test_plant_mismatch_settles_at_the_closed_form_equilibrium(mismatch_run: tuple) -> None:
    plant, controller, traj, _ = mismatch_run
    assert traj.t[-1] == pytest.approx(20.0)
    assert ArmParams.from_model(plant).m2 == 1.5
    nominal = controller.params
    assert nominal.m2 == 1.0
    design = paper_joints()[0]
    assert design.k3 == design.k1
    k1 = design.k1
    qd = np.asarray(PAPER_QD)

    # At rest, tau = M_hat(q) v + G_hat(q) balances the plant's G(q), with v = k1 (qd - q).
    def residual(q: np.ndarray) -> np.ndarray:
        m_hat = mass_matrix(nominal, q)
        rhs = np.linalg.solve(m_hat, plant_gravity(plant, q) - gravity(nominal, q))
        return k1 * (qd - q) - rhs

    q_eq, _, ier, msg = fsolve(residual, qd, xtol=1e-14, full_output=True)
    assert ier == 1, msg
    assert np.max(np.abs(residual(q_eq))) < 1e-12
    np.testing.assert_allclose(traj.q[-1], q_eq, rtol=0, atol=1e-6)
    np.testing.assert_allclose(qd - q_eq, [0.153, -0.126], atol=2e-3)
    assert np.max(np.abs(traj.qdot[-1])) < 1e-6


def test_plant_mismatch_tip_is_mujocos_tip_of_the_plant(mismatch_run: tuple) -> None:
    plant, _, traj, _ = mismatch_run
    data = mujoco.MjData(plant)
    b2 = plant.body("link2").id
    for k in (0, 1, 137, 1500, traj.n // 2, traj.n - 2, traj.n - 1):
        data.qpos[:] = traj.q[k]
        mujoco.mj_kinematics(plant, data)
        np.testing.assert_allclose(traj.tip[k], data.xipos[b2, [0, 2]], rtol=0, atol=1e-12)


def test_sliding_mode_example_runs_and_its_law_is_the_stated_one(params):
    out = run_script("sliding_mode.py")
    assert "batch run equals the scalar run bit for bit: True" in out
    module = load_example("sliding_mode")
    from twolink_mj.control.factory import RunSettings
    from twolink_mj.plant.dynamics import inverse_dynamics

    lam, k, phi = 4.0, 10.0, 1.0
    ctrl = module.sliding_mode(params, PAPER_QD, None, RunSettings(0.001, 0.001))
    rng = np.random.default_rng(7)
    for _ in range(20):
        q = np.asarray(PAPER_QD) + rng.uniform(-0.05, 0.05, 2)
        w = rng.uniform(-0.1, 0.1, 2)
        # inside the boundary layer |s| < phi: a PD with kp = k lam / phi, kd = lam + k / phi
        v = -(k * lam / phi) * (q - PAPER_QD) - (lam + k / phi) * w
        tau = inverse_dynamics(params, q, w, v)
        out = ctrl.control(0.0, *q, *w)
        np.testing.assert_allclose(out[2:], v, rtol=1e-12, atol=1e-12)
        np.testing.assert_allclose(out[:2], tau, rtol=1e-10, atol=1e-9)
    # outside it, v = -lam w - k sign(s): the reaching rate is bounded by k
    out = ctrl.control(0.0, 0.0, 0.0, 5.0, -5.0)
    np.testing.assert_allclose(out[2:], (-lam * 5.0 - k, lam * 5.0 + k), rtol=1e-14)
    batch = ctrl.control_batch(
        0.0, np.array([[0.1, 0.2], [0.0, 0.0]]), np.array([[0, 0], [5.0, -5.0]])
    )
    assert batch[1].tolist() == list(out) and batch[0].tolist() == list(
        ctrl.control(0.0, 0.1, 0.2, 0.0, 0.0)
    )
