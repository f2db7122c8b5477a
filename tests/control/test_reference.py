"""References: derivatives against finite differences, IK against FK, refusals of bad paths."""

from __future__ import annotations

import math

import numpy as np
import pytest

from twolink_mj.control.reference import (
    QuinticReference,
    SineReference,
    StepReference,
    TipCircle,
    TipLine,
    WaypointReference,
    reference_from_dict,
    start_state,
)
from twolink_mj.errors import ConfigError
from twolink_mj.plant import kinematics
from twolink_mj.plant.dynamics import forward_kinematics

LENGTHS = (1.0, 1.0)


def _references() -> dict[str, object]:
    return {
        "step": StepReference((0.3, -0.2)),
        "quintic": QuinticReference((0.3, 0.2), (1.2, -0.8), 1.5, start=0.2),
        "sine_classic": SineReference.classic(),
        "sine": SineReference((0.1, -0.2), (0.4, 0.3), (0.7, 1.3), (0.5, -1.0)),
        "waypoints": WaypointReference(
            (0.0, 0.5, 1.2, 2.0), ((0.0, 0.0), (0.5, -0.3), (0.2, 0.4), (0.8, 0.1))
        ),
        "line": TipLine((0.4, 1.4), (1.2, 0.6), 1.5, lengths=LENGTHS),
        "line_negative": TipLine((0.4, 1.4), (1.2, 0.6), 1.5, lengths=LENGTHS, elbow="negative"),
        "circle": TipCircle((0.8, 1.0), 0.3, 2.0, lengths=LENGTHS),
        "circle_negative": TipCircle(
            (-0.5, -1.0), 0.4, 1.5, phase=0.3, clockwise=True, lengths=(1.0, 0.7),
            elbow="negative",
        ),
    }  # fmt: skip


REFS = _references()


@pytest.mark.parametrize("name", sorted(REFS))
def test_derivatives_match_finite_differences(name, rng):
    ref = REFS[name]
    t = rng.uniform(0.05, 1.9, 40)
    h = 1e-5
    q_p, w_p, _ = ref.sample(t + h)
    q_m, w_m, _ = ref.sample(t - h)
    _, w, a = ref.sample(t)
    scale = 1.0 + np.abs(a).max()
    np.testing.assert_allclose((q_p - q_m) / (2 * h), w, rtol=0, atol=1e-8 * scale)
    np.testing.assert_allclose((w_p - w_m) / (2 * h), a, rtol=0, atol=1e-6 * scale)


@pytest.mark.parametrize("name", sorted(REFS))
def test_at_is_sample_and_the_dict_round_trips(name, rng):
    ref = REFS[name]
    t = rng.uniform(0.0, 2.5, 7)
    q, w, a = ref.sample(t)
    for k, tk in enumerate(t):
        np.testing.assert_allclose(ref.at(float(tk)), [*q[k], *w[k], *a[k]], rtol=0, atol=1e-15)
    again = reference_from_dict(ref.as_dict())
    np.testing.assert_array_equal(again.sample(t)[0], q)


def test_classic_sine_is_the_adaptive_control_example():
    t = np.linspace(0, 3, 301)
    q, _, _ = SineReference.classic().sample(t)
    c = 1 - np.cos(2 * math.pi * t)
    np.testing.assert_allclose(q[:, 0], math.pi / 6 * c, atol=1e-15)
    np.testing.assert_allclose(q[:, 1], math.pi / 4 * c, atol=1e-15)


def test_quintic_starts_and_ends_at_rest_with_the_textbook_peak():
    ref = QuinticReference((0.0, 1.0), (2.0, -1.0), 0.8)
    q, w, a = ref.sample(np.array([0.0, 0.8, 1.5]))
    np.testing.assert_allclose(q, [[0, 1], [2, -1], [2, -1]], atol=1e-15)
    np.testing.assert_allclose(w, 0, atol=1e-15)
    np.testing.assert_allclose(a, 0, atol=1e-12)
    tau = (3 - math.sqrt(3)) / 6  # the acceleration's peak, 10/√3 Δ / T²
    _, _, a_peak = ref.sample(np.array([tau * 0.8]))
    assert a_peak[0, 0] == pytest.approx(10 / math.sqrt(3) * 2 / 0.64, rel=1e-12)


def test_waypoints_pass_through_the_rows_at_rest_at_the_ends(tmp_path):
    path = tmp_path / "w.csv"
    path.write_text("t,q1,q2\n0,0,0\n# a comment\n0.5,0.5,-0.3\n1.2,0.2,0.4\n2.0,0.8,0.1\n")
    ref = WaypointReference.from_csv(path)
    q, w, _ = ref.sample(np.array([0.0, 0.5, 1.2, 2.0, 3.0]))
    np.testing.assert_allclose(q[:4], [[0, 0], [0.5, -0.3], [0.2, 0.4], [0.8, 0.1]], atol=1e-14)
    np.testing.assert_allclose(q[4], [0.8, 0.1], atol=1e-14)  # held after the last
    np.testing.assert_allclose(w[[0, 3, 4]], 0, atol=1e-14)


@pytest.mark.parametrize(
    "text, needle",
    [("0,0,0\n", "at least 2"), ("0,0,0\n1,a,0\n", "row 2"), ("0,0,0\n0,1,1\n", "increase")],
)
def test_bad_waypoints_are_refused(tmp_path, text, needle):
    path = tmp_path / "w.csv"
    path.write_text(text)
    with pytest.raises(ConfigError, match=needle):
        WaypointReference.from_csv(path)


@pytest.mark.parametrize("elbow", ["positive", "negative"])
@pytest.mark.parametrize("lengths", [(1.0, 1.0), (1.0, 0.6)])
def test_inverse_kinematics_then_fk_returns_the_path(elbow, lengths, rng):
    l1, l2 = lengths
    r = rng.uniform(abs(l1 - l2) + 1e-3, l1 + l2 - 1e-3, 500)
    phi = rng.uniform(-math.pi, math.pi, 500)
    p = np.stack([r * np.cos(phi), r * np.sin(phi)], -1)
    q = kinematics.inverse(lengths, p, elbow)
    assert np.all(q[:, 1] >= 0) if elbow == "positive" else np.all(q[:, 1] <= 0)
    np.testing.assert_allclose(kinematics.tip(lengths, q), p, rtol=0, atol=1e-12)
    # and the plant's own FK (dynamics.forward_kinematics, eq. 1) agrees
    from twolink_mj.plant.params import ArmParams

    _, tip = forward_kinematics(ArmParams(1.0, 1.0, l1, l2, 9.81), q)
    np.testing.assert_allclose(tip, p, rtol=0, atol=1e-12)


@pytest.mark.parametrize("name", ["line", "line_negative", "circle", "circle_negative"])
def test_tip_path_through_ik_is_the_path(name):
    ref = REFS[name]
    t = np.linspace(0.0, 2.0, 2001)
    q, _, _ = ref.sample(t)
    np.testing.assert_allclose(kinematics.tip(ref.lengths, q), ref.tip_at(t), rtol=0, atol=1e-12)
    assert np.max(np.abs(np.diff(q, axis=0))) < 0.05  # no 2π jump of the shoulder


def test_jacobian_matches_finite_differences(rng):
    q = rng.uniform(-3, 3, (50, 2))
    h = 1e-6
    jac = kinematics.jacobian((1.0, 0.7), q)
    for j in range(2):
        dq = np.zeros(2)
        dq[j] = h
        fd = (kinematics.tip((1.0, 0.7), q + dq) - kinematics.tip((1.0, 0.7), q - dq)) / (2 * h)
        np.testing.assert_allclose(jac[:, :, j], fd, atol=1e-9)


def test_a_circle_leaving_the_workspace_is_refused_at_its_first_point_out():
    with pytest.raises(ConfigError) as exc:
        TipCircle((0.0, 1.8), 0.4, 2.0, lengths=LENGTHS)
    msg = str(exc.value)
    # |p|² = R² + |c|² + 2 R |c| sin φ = 4 first at φ = asin(0.6 / 1.44), t = φ T / (2π)
    t_out = math.asin((4 - 0.16 - 3.24) / (2 * 0.4 * 1.8)) * 2.0 / (2 * math.pi)
    t_msg = float(msg.split("first at t = ")[1].split(" s")[0])
    assert "leaves the workspace" in msg and 0 <= t_msg - t_out <= 5.1e-4, (msg, t_out)
    assert "|p| = 2.0" in msg and "l1 + l2 = 2 m" in msg


def test_a_path_through_the_base_is_refused_too_close():
    with pytest.raises(ConfigError, match="too close to the base"):
        TipLine((0.2, 0.0), (0.6, 0.5), 1.0, lengths=(1.0, 0.6))


def test_a_fast_path_near_a_singularity_is_refused_with_the_period_that_works():
    with pytest.raises(ConfigError) as exc:
        TipCircle((0.0, 1.5), 0.49, 0.5, lengths=LENGTHS)
    msg = str(exc.value)
    # The library names the parameter (the command line writes it as --period).
    assert "near a singularity" in msg and "slow it down: period >=" in msg
    assert exc.value.param == "period"
    slower = float(msg.split("period >= ")[1].split(" s")[0])
    TipCircle((0.0, 1.5), 0.49, slower * 1.001, lengths=LENGTHS)  # the suggested period works


def test_a_circle_around_the_shoulder_is_refused():
    with pytest.raises(ConfigError, match="encloses the shoulder"):
        TipCircle((0.0, 0.2), 0.5, 2.0, lengths=LENGTHS)


def test_start_state_is_the_reference_at_zero():
    q, w = start_state(REFS["circle"])
    ref_q, ref_w, _ = REFS["circle"].sample(np.array([0.0]))
    assert q == tuple(ref_q[0]) and w == tuple(ref_w[0])
