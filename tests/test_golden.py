"""Golden results: exact where the arithmetic is ours, toleranced where a solver's is not.

``tests/golden/trajectories.json`` holds sha256 hashes, taken before the redesign (commit
a27e96b), of four ``twolink simulate`` runs and of one ``twolink compare --quick`` run per
controller. Three changes are by design and checked otherwise:

* elbow and tip now come from MuJoCo's kinematics of the plant (sensors), not from the
  nominal parameters: equal to the old closed form to 1e-12 m, not to the bit;
* a controller without a synthetic control (the NMPC) no longer records an all-NaN ``v``,
  and the compare runs no longer carry the all-NaN ``q_linear``/``qdot_linear``;
* under ``--hold synthetic`` the recorded ``tau_applied`` is the force of the step's first
  RK4 stage (an ``actuatorfrc`` sensor), where it used to be the last stage's, evaluated at
  RK4's predicted end state; it is now exactly M v + C + G at the row's own state, which is
  what is checked (a torque-held step applies one force at every stage: unchanged there).

Exact or toleranced, case by case (``TOLERANCED`` says why for each):

* **Exact (sha256):** the ``simulate`` runs and the closed-form laws (``one_step``, ``lq``,
  ``ct_pd``) are the project's own floats and MuJoCo's; they hashed the same on every CPU
  tried (Intel with AVX-512, AMD EPYC with AVX2 only).
* **Toleranced:** the QP MPCs (OSQP, with problem matrices from BLAS products) and the NMPCs
  (CasADi with IPOPT / FATROP / qrqp) go through third-party arithmetic whose rounding depends
  on the CPU: their last bits differ between machines (issue 18). Their state and torque arrays
  are compared with ``tests/golden/solver_runs.json`` (every ``STRIDE``-th row of this project's
  runs on an AMD EPYC, equal to the bit to the arrays in ``../shared/golden-other-machine``
  where it holds the case)
  within ``REL_TOL`` of each array's largest magnitude. Measured here: rounding the solvers'
  outputs (or the NMPC's parameters) by ±4 ulp at every call moves no array by more than
  2e-12 of its scale, so the tolerance leaves a margin of about 500; a real change (a weight
  moved by 1 %) moves them by 1e-4 or more, and ``test_the_check_catches_a_real_change`` shows
  that it fails. Time and target (our own arithmetic) stay exact in these cases too. The
  reference was taken with OSQP; the QP MPCs now solve with DAQP by default (exact on its
  active set, equal to OSQP's polished solution to 1e-9 per call), which moves their torques
  by at most 1.7e-9 N m, within the tolerance; ``test_osqp_still_gives_the_reference`` runs
  them with ``qp_solver="osqp"`` as well. The ``nmpc`` cases pin the solver they were taken
  with (IPOPT); ``nmpc_fatrop`` (the same controller on FATROP, which came after the hashes) is
  a case of the toleranced reference alone (moving the angles it is given by 2 ulp at every
  call moves no array of it by more than 1.2e-14 of its scale, measured here).

Bit-for-bit replay on one machine is checked elsewhere (``tests/cli/test_config_file.py``).
Regenerate the toleranced reference (only after a deliberate change of results) with
``python tests/test_golden.py --write-solver-reference [CASE ...]`` (named cases: only those are
rewritten, the others kept as they are).
"""

from __future__ import annotations

import dataclasses
import hashlib
import json
import sys
from collections.abc import Collection, Mapping
from pathlib import Path

import numpy as np
import pytest

from twolink_mj.cli.main import main
from twolink_mj.control.nmpc import NMPCSolver
from twolink_mj.experiments.catalog.choices import parse_limits
from twolink_mj.experiments.catalog.controllers import CONTROLLERS, DEFAULT_MPC, CompareSettings
from twolink_mj.experiments.catalog.maneuvers import MANEUVERS
from twolink_mj.experiments.compare.runner import run_one
from twolink_mj.plant import dynamics
from twolink_mj.plant.mjcf import load_model
from twolink_mj.plant.params import ArmParams
from twolink_mj.plant.torque_box import limit_label

HERE = Path(__file__).parent / "golden"
GOLDEN = json.loads((HERE / "trajectories.json").read_text())["cases"]
SOLVER_REFERENCE = HERE / "solver_runs.json"
OTHER_MACHINE = Path(__file__).resolve().parents[2] / "shared" / "golden-other-machine"
FROM_MUJOCO = ("elbow", "tip")
FIRST_STAGE = {"synthetic": ("tau_applied",)}
SIMULATE = {
    "default": [],
    "synthetic": ["--hold", "synthetic"],
    "asymmetric_every5_noise": [
        "--q0", "0.3,0.2", "--qd=1.2,-0.8", "--control-every", "5", "--q-noise", "1e-3",
    ],
}  # fmt: skip
LIMITS = ("50", "none")

# Controllers whose runs depend on a third-party solver's CPU-dependent rounding, and why.
TOLERANCED = {
    "mpc_n1": "OSQP's ADMM iterates and polish, and BLAS products in the QP's matrices",
    "mpc": "OSQP's ADMM iterates and polish, and BLAS products in the QP's matrices",
    "mpc_pred": "OSQP's ADMM iterates and polish, and BLAS products in the QP's matrices",
    "nmpc": "IPOPT's interior-point iterates (MUMPS, BLAS) through CasADi",
    "nmpc_fatrop": "FATROP's interior-point iterates (BLASFEO) through CasADi",
    "nmpc_sqp": "CasADi's SQP method with its qrqp active-set QP solver",
}
# The arrays that the solver's rounding reaches; t and q_target stay exact.
SOLVER_ARRAYS = ("q", "qdot", "tau", "tau_applied", "v")
STRIDE = 20  # every 20th row (20 ms) is stored: a real change moves every row after it
REL_TOL = 1e-9  # of the array's largest magnitude (rad, rad/s, N m, rad/s²)
# The NLP solver each NMPC case runs with (pinned: the default may change), and the cases that
# only the toleranced reference holds: case name -> the controller it runs.
NMPC_SOLVERS: dict[str, NMPCSolver] = {"nmpc": "ipopt", "nmpc_fatrop": "fatrop"}
REFERENCE_ONLY = {"nmpc_fatrop": "nmpc"}


def sha(a: np.ndarray) -> str:
    a = np.ascontiguousarray(np.asarray(a))
    return hashlib.sha256(str(a.dtype).encode() + str(a.shape).encode() + a.tobytes()).hexdigest()


def _case(limit: str, name: str) -> str:
    return f"compare_quick/paper/tau_{limit}/{name}"


def _reference() -> dict[str, dict[str, np.ndarray]]:
    cases = json.loads(SOLVER_REFERENCE.read_text())["cases"]
    return {c: {k: np.asarray(v, dtype=float) for k, v in a.items()} for c, a in cases.items()}


def problems(case: str, arrays: Mapping[str, np.ndarray], params: ArmParams) -> list[str]:
    """Every way ``arrays`` differ from the golden result of ``case`` (empty: unchanged)."""
    found = []
    golden = GOLDEN.get(case, {})
    name = case.rsplit("/", 1)[-1]
    toleranced = case.startswith("compare_quick/") and name in TOLERANCED
    reference = _reference()[case] if toleranced else {}
    for key, value in arrays.items():
        if key in FROM_MUJOCO or key in FIRST_STAGE.get(case, ()):
            continue
        if key not in golden and key not in reference:
            continue
        if key in reference:
            ref = reference[key]
            got = np.asarray(value)[::STRIDE]
            if got.shape != ref.shape:
                found.append(f"{case}: {key} has shape {got.shape}, expected {ref.shape}")
                continue
            scale = max(1.0, float(np.nanmax(np.abs(ref))))
            err = float(np.nanmax(np.abs(got - ref))) if np.isfinite(ref).any() else 0.0
            if not np.array_equal(np.isnan(got), np.isnan(ref)) or err > REL_TOL * scale:
                found.append(f"{case}: {key} moved by {err:.3g} (> {REL_TOL:g} x {scale:.3g})")
        elif sha(value) != golden[key]:
            found.append(f"{case}: {key} changed")
    for key in set(reference) - set(arrays) - set(golden):
        found.append(f"{case}: {key} is gone")
    for key in set(golden) - set(arrays):  # only arrays that held no result (all NaN) may go
        if key not in ("v", "q_linear", "qdot_linear"):
            found.append(f"{case}: {key} is gone")
    elbow, tip = dynamics.forward_kinematics(params, np.asarray(arrays["q"]))
    for key, closed_form in (("elbow", elbow), ("tip", tip)):
        if np.max(np.abs(np.asarray(arrays[key]) - closed_form)) > 1e-12:
            found.append(f"{case}: {key} is not the kinematics of q to 1e-12 m")
    return found


def _settings(name: str) -> CompareSettings:
    """The compare --quick settings of case ``name``, its NMPC's solver pinned."""
    settings = CompareSettings(duration=2.0)
    if name in NMPC_SOLVERS:
        nmpc = dataclasses.replace(settings.nmpc, solver=NMPC_SOLVERS[name])
        settings = dataclasses.replace(settings, nmpc=nmpc)
    return settings


def _compare_quick_runs(names: Collection[str] | None = None) -> dict[str, dict[str, np.ndarray]]:
    """The compare --quick runs of the golden cases (or of the cases ``names``) by case key."""
    base = load_model()
    runs = {}
    for lim in parse_limits(list(LIMITS)):
        for name in [*CONTROLLERS, *REFERENCE_ONLY]:
            case = _case(limit_label(lim), name)
            # A controller added after the redesign has no hash, nor a reference case.
            if (case in GOLDEN or name in REFERENCE_ONLY) and (names is None or name in names):
                controller = REFERENCE_ONLY.get(name, name)
                run = run_one(base, MANEUVERS["paper"], lim, controller, _settings(name))
                runs[case] = run.trajectory.arrays()
    return runs


@pytest.fixture(scope="module")
def compare_quick_runs():
    """Slow by nature: the 16 hashed runs (8 controllers x 2 limits, 2 s each, the NMPC's
    among them), once for the module."""
    return _compare_quick_runs()


@pytest.mark.parametrize("case", sorted(SIMULATE))
def test_simulate_runs_are_unchanged(case, tmp_path, params, capsys):
    out = tmp_path / case
    assert main(["simulate", "--out", str(out), *SIMULATE[case]]) == 0
    with np.load(out / "trajectory.npz") as z:
        arrays = {k: z[k] for k in z.files}
    assert set(arrays) == set(GOLDEN[case])
    assert problems(case, arrays, params) == []
    if case in FIRST_STAGE:
        # The model is perfect and the torque unlimited, so the force MuJoCo applied at the
        # first stage of step k is the controller's τ = M v + C + G at row k, to the bit.
        np.testing.assert_array_equal(arrays["tau_applied"], arrays["tau"])


def test_compare_quick_runs_are_unchanged(compare_quick_runs, params):
    assert sum(k.startswith("compare_quick/") for k in GOLDEN) == 16  # 8 controllers x 2 limits
    assert len(compare_quick_runs) == 16 + len(LIMITS) * len(REFERENCE_ONLY)
    assert set(_reference()) == {_case(lim, n) for lim in LIMITS for n in TOLERANCED}
    for case, arrays in compare_quick_runs.items():
        assert problems(case, arrays, params) == [], case


@pytest.mark.parametrize("name", ["mpc_n1", "mpc", "mpc_pred"])
def test_osqp_still_gives_the_reference(name, params):
    lim = parse_limits(["50"])[0]
    settings = CompareSettings(duration=2.0, qp_solver="osqp")
    run = run_one(load_model(), MANEUVERS["paper"], lim, name, settings)
    assert problems(_case("50", name), run.trajectory.arrays(), params) == []


def _other_machine() -> dict[str, dict[str, np.ndarray]]:
    path = OTHER_MACHINE / "compare_quick.npz"
    if not path.is_file():
        pytest.skip(f"{path} is not there (it is laid beside the clone as ../shared)")
    runs: dict[str, dict[str, np.ndarray]] = {}
    with np.load(path) as z:
        for key in z.files:
            case, array = key.rsplit("/", 1)
            runs.setdefault(f"compare_quick/{case}", {})[array] = z[key]
    return runs


def test_another_cpus_runs_are_accepted(params):
    """Another CPU's arrays pass: the exact cases to the bit, the solver cases within tolerance."""
    runs = _other_machine()
    assert set(runs) == {k for k in GOLDEN if k.startswith("compare_quick/")}
    for case, arrays in runs.items():
        assert problems(case, arrays, params) == [], case


def test_the_check_catches_a_real_change(compare_quick_runs, params):
    # One ulp in an exact case fails its hash.
    arrays = dict(compare_quick_runs[_case("50", "one_step")])
    q = arrays["q"].copy()
    q[1000, 0] = np.nextafter(q[1000, 0], np.inf)
    arrays["q"] = q
    assert problems(_case("50", "one_step"), arrays, params) == [
        f"{_case('50', 'one_step')}: q changed"
    ]
    # A toleranced case moved by ten times its tolerance in one stored row fails.
    case = _case("50", "mpc")
    arrays = dict(compare_quick_runs[case])
    tau = arrays["tau"].copy()
    tau[STRIDE * 30, 1] += 10 * REL_TOL * np.abs(tau).max()
    arrays["tau"] = tau
    assert [p.split(" moved")[0] for p in problems(case, arrays, params)] == [f"{case}: tau"]
    # A real change of the controller (its control weight up by 1 %) fails in every array.
    settings = CompareSettings(
        duration=2.0, mpc=dataclasses.replace(DEFAULT_MPC, r=DEFAULT_MPC.r * 1.01)
    )
    lim = parse_limits(["50"])[0]
    changed = run_one(load_model(), MANEUVERS["paper"], lim, "mpc", settings).trajectory.arrays()
    moved = {p.split(": ")[1].split(" ")[0] for p in problems(case, changed, params)}
    assert moved == {"q", "qdot", "tau", "tau_applied", "v"}


def _write_solver_reference(names: Collection[str] | None = None) -> None:
    """Write the toleranced reference: of every case, or of the cases ``names`` alone."""
    runs = _compare_quick_runs(names)
    cases = json.loads(SOLVER_REFERENCE.read_text())["cases"] if names else {}
    cases |= {
        case: {k: np.asarray(a)[::STRIDE].tolist() for k, a in arrays.items() if k in SOLVER_ARRAYS}
        for case, arrays in runs.items()
        if case.rsplit("/", 1)[-1] in TOLERANCED
    }
    about = (
        f"Every {STRIDE}th row of the state and torque arrays of the compare --quick cases whose"
        " controllers go through a third-party solver (tests/test_golden.py, TOLERANCED), from"
        " `python tests/test_golden.py --write-solver-reference` on an AMD EPYC (AVX2)."
    )
    text = json.dumps({"about": about, "stride": STRIDE, "cases": cases}, indent=0)
    SOLVER_REFERENCE.write_text(text + "\n")


if __name__ == "__main__":
    if sys.argv[1:2] != ["--write-solver-reference"] or set(sys.argv[2:]) - set(TOLERANCED):
        sys.exit(
            "usage: python tests/test_golden.py --write-solver-reference [CASE ...]"
            f" (cases: {', '.join(TOLERANCED)}; none: all)"
        )
    _write_solver_reference(sys.argv[2:] or None)
