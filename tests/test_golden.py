"""The layer redesign kept every result bit for bit: sha256 of every trajectory array.

``tests/golden/trajectories.json`` holds the hashes taken before the redesign (commit
a27e96b) of four ``twolink simulate`` runs and of one ``twolink compare --quick`` run per
controller. Two changes are by design and checked otherwise:

* elbow and tip now come from MuJoCo's kinematics of the plant (sensors), not from the
  nominal parameters: equal to the old closed form to 1e-12 m, not to the bit;
* a controller without a synthetic control (the NMPC) no longer records an all-NaN ``v``,
  and the compare runs no longer carry the all-NaN ``q_linear``/``qdot_linear``;
* under ``--hold synthetic`` the recorded ``tau_applied`` is the force of the step's first
  RK4 stage (an ``actuatorfrc`` sensor), where it used to be the last stage's, evaluated at
  RK4's predicted end state; it is now exactly M v + C + G at the row's own state, which is
  what is checked (a torque-held step applies one force at every stage: unchanged there).
"""

from __future__ import annotations

import hashlib
import json
from pathlib import Path

import numpy as np
import pytest

from twolink_mj.cli.main import main
from twolink_mj.experiments.compare.maneuvers import MANEUVERS
from twolink_mj.experiments.compare.registry import CONTROLLERS, CompareSettings
from twolink_mj.experiments.compare.runner import parse_limits, run_one
from twolink_mj.plant import dynamics
from twolink_mj.plant.mjcf import load_model
from twolink_mj.plant.params import ArmParams
from twolink_mj.plant.torque_box import limit_label

GOLDEN = json.loads((Path(__file__).parent / "golden" / "trajectories.json").read_text())["cases"]
FROM_MUJOCO = ("elbow", "tip")
FIRST_STAGE = {"synthetic": ("tau_applied",)}
SIMULATE = {
    "default": [],
    "synthetic": ["--hold", "synthetic"],
    "asymmetric_every5_noise": [
        "--q0", "0.3,0.2", "--qd=1.2,-0.8", "--control-every", "5", "--q-noise", "1e-3",
    ],
}  # fmt: skip


def sha(a: np.ndarray) -> str:
    a = np.ascontiguousarray(np.asarray(a))
    return hashlib.sha256(str(a.dtype).encode() + str(a.shape).encode() + a.tobytes()).hexdigest()


def _check(case: str, arrays: dict[str, np.ndarray], params: ArmParams) -> None:
    golden = GOLDEN[case]
    for name, value in arrays.items():
        if name in FROM_MUJOCO or name in FIRST_STAGE.get(case, ()) or name not in golden:
            continue
        assert sha(value) == golden[name], f"{case}: {name} changed"
    missing = set(golden) - set(arrays)
    for name in missing:  # only arrays that held no result (all NaN) may have gone
        assert name in ("v", "q_linear", "qdot_linear"), f"{case}: {name} is gone"
    elbow, tip = dynamics.forward_kinematics(params, arrays["q"])
    np.testing.assert_allclose(arrays["elbow"], elbow, rtol=0, atol=1e-12)
    np.testing.assert_allclose(arrays["tip"], tip, rtol=0, atol=1e-12)


@pytest.mark.parametrize("case", sorted(SIMULATE))
def test_simulate_runs_are_unchanged(case, tmp_path, params, capsys):
    out = tmp_path / case
    assert main(["simulate", "--out", str(out), *SIMULATE[case]]) == 0
    with np.load(out / "trajectory.npz") as z:
        arrays = {k: z[k] for k in z.files}
    assert set(arrays) == set(GOLDEN[case])
    _check(case, arrays, params)
    if case in FIRST_STAGE:
        # The model is perfect and the torque unlimited, so the force MuJoCo applied at the
        # first stage of step k is the controller's τ = M v + C + G at row k, to the bit.
        np.testing.assert_array_equal(arrays["tau_applied"], arrays["tau"])


def test_compare_quick_runs_are_unchanged(params):
    assert sum(k.startswith("compare_quick/") for k in GOLDEN) == 16  # 8 controllers x 2 limits
    base = load_model()
    settings = CompareSettings(duration=2.0)
    for lim in parse_limits(["50", "none"]):
        for name in CONTROLLERS:
            case = f"compare_quick/paper/tau_{limit_label(lim)}/{name}"
            if case not in GOLDEN:  # a controller added after the redesign has no hash
                continue
            run = run_one(base, MANEUVERS["paper"], lim, name, settings)
            _check(case, run.trajectory.arrays(), params)
