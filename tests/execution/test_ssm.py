"""ISO/TS 15066 speed and separation monitoring: each term, the ISO 13855 speed rule, edges."""

from __future__ import annotations

import numpy as np
import pytest

from hrc_ompl.errors import InputError
from hrc_ompl.execution.ssm import (
    SsmConfig,
    capsule_endpoint_velocities,
    iso13855_intrusion_distance,
    max_safe_robot_speed,
    protective_separation,
    robot_speed_toward,
)

#: A configuration with round numbers so every term can be checked by hand.
CFG = SsmConfig(
    reaction_time_s=0.1,
    stopping_time_s=0.4,
    intrusion_distance_m=0.02,
    human_uncertainty_m=0.05,
    robot_uncertainty_m=0.01,
)


def test_every_term_far_from_the_person():
    r = protective_separation(2.0, 1.0, config=CFG)
    # far: K = 1.6 m/s; T_r + T_s = 0.5 s
    assert r.human_speed_mps == pytest.approx(1.6)
    assert r.s_h_m == pytest.approx(1.6 * 0.5)
    assert r.s_r_m == pytest.approx(1.0 * 0.1)
    assert r.s_s_m == pytest.approx(0.5 * 1.0 * 0.4)
    assert (r.c_m, r.z_d_m, r.z_r_m) == (0.02, 0.05, 0.01)
    total = 0.8 + 0.1 + 0.2 + 0.02 + 0.05 + 0.01
    assert r.protective_m == pytest.approx(total)
    assert r.margin_m == pytest.approx(2.0 - total)
    assert not r.violated


def test_terms_sum_to_protective_distance(rng):
    sep = rng.uniform(-0.1, 3.0, 50)
    v_r = rng.uniform(0.0, 2.0, 50)
    r = protective_separation(sep, v_r, config=CFG)
    total = r.s_h_m + r.s_r_m + r.s_s_m + r.c_m + r.z_d_m + r.z_r_m
    np.testing.assert_allclose(total, r.protective_m)
    np.testing.assert_allclose(r.margin_m, sep - r.protective_m)
    np.testing.assert_array_equal(r.violated, r.margin_m < 0)


def test_iso13855_near_speed_applies_within_half_a_metre():
    cfg = SsmConfig(
        reaction_time_s=0.05,
        stopping_time_s=0.1,
        human_uncertainty_m=0.0,
        robot_uncertainty_m=0.0,
    )
    # standing robot: S_p = 2.0 * 0.15 = 0.30 m <= 0.5 m -> near speed kept
    r = protective_separation(1.0, 0.0, config=cfg)
    assert r.human_speed_mps == 2.0
    assert r.protective_m == pytest.approx(0.30)
    # fast robot: with 2.0 m/s S_p > 0.5 m -> 1.6 m/s, not below 0.5 m
    r = protective_separation(1.0, 2.5, config=cfg)
    near = 2.0 * 0.15 + 2.5 * 0.05 + 0.5 * 2.5 * 0.1
    far = 1.6 * 0.15 + 2.5 * 0.05 + 0.5 * 2.5 * 0.1
    assert near > 0.5
    assert far < 0.5
    assert r.human_speed_mps == 1.6
    assert r.protective_m == pytest.approx(0.5)  # the 500 mm floor


def test_measured_and_fixed_human_speed():
    cfg = SsmConfig(human_speed_source="measured", min_measured_human_speed_mps=0.3)
    r = protective_separation(1.0, 0.0, config=cfg, human_speed_mps=1.0)
    assert r.human_speed_mps == 1.0
    assert r.s_h_m == pytest.approx(1.0 * (cfg.reaction_time_s + cfg.stopping_time_s))
    slow = protective_separation(1.0, 0.0, config=cfg, human_speed_mps=0.0)
    assert slow.human_speed_mps == 0.3  # floor on measured speed
    with pytest.raises(InputError, match="human_speed_mps is required"):
        protective_separation(1.0, 0.0, config=cfg)
    fixed = protective_separation(0.2, 0.0, config=SsmConfig(human_speed_source="fixed"))
    assert fixed.human_speed_mps == 1.6


def test_stopping_time_and_distance_overrides():
    r = protective_separation(1.0, 2.0, config=CFG, stopping_time_s=0.2)
    assert r.stopping_time_s == 0.2
    assert r.s_s_m == pytest.approx(0.5 * 2.0 * 0.2)
    r = protective_separation(1.0, 2.0, config=CFG, stopping_distance_m=0.33)
    assert r.s_s_m == 0.33


def test_faster_robot_or_closer_person_lowers_margin():
    slow = protective_separation(1.0, 0.2, config=CFG)
    fast = protective_separation(1.0, 1.2, config=CFG)
    assert fast.margin_m < slow.margin_m
    close = protective_separation(0.3, 0.2, config=CFG)
    assert close.margin_m < slow.margin_m


def test_overlap_and_standing_robot_edge_cases():
    r = protective_separation(-0.05, 0.0, config=CFG)
    assert r.violated
    assert r.s_r_m == 0.0
    assert r.s_s_m == 0.0
    # a standing robot still needs room for the person's own approach
    assert r.protective_m > CFG.human_uncertainty_m


@pytest.mark.parametrize(
    ("kwargs", "match"),
    [
        ({"robot_speed_mps": -1.0}, "robot_speed_mps must be >= 0"),
        ({"separation_m": np.nan}, "NaN"),
        ({"stopping_time_s": -0.1}, "stopping_time_s must be >= 0"),
    ],
)
def test_bad_arguments(kwargs, match):
    args = {"separation_m": 1.0, "robot_speed_mps": 0.5} | kwargs
    with pytest.raises(InputError, match=match):
        protective_separation(**args)


def test_config_validation():
    with pytest.raises(InputError, match="human_speed_source"):
        SsmConfig(human_speed_source="psychic")
    with pytest.raises(InputError, match="reaction_time_s"):
        SsmConfig(reaction_time_s=-0.1)


def test_max_safe_speed_inverts_protective_separation(rng):
    sep = rng.uniform(1.0, 3.0, 20)  # beyond 0.5 m: far speed on both sides
    v = max_safe_robot_speed(sep, config=CFG)
    assert np.all(v > 0)
    r = protective_separation(sep, v, config=CFG)
    np.testing.assert_allclose(r.margin_m, 0.0, atol=1e-12)
    assert max_safe_robot_speed(0.1, config=CFG) == 0.0


def test_intrusion_distance_iso13855():
    assert iso13855_intrusion_distance(14) == 0.0
    assert iso13855_intrusion_distance(40) == pytest.approx(0.208)
    assert iso13855_intrusion_distance(10) == 0.0
    assert iso13855_intrusion_distance(50) == 0.85


def test_robot_speed_toward_is_directed_and_conservative():
    points = np.array([[0.0, 0.0, 0.0], [1.0, 0.0, 0.0]])
    target = np.array([0.0, 2.0, 0.0])
    # first point moves straight at the target, second moves away
    vel = np.array([[0.0, 0.5, 0.0], [0.0, -3.0, 0.0]])
    assert robot_speed_toward(points, vel, target) == pytest.approx(0.5)
    # moving sideways has no component toward the person
    assert robot_speed_toward(points[:1], np.array([[1.0, 0, 0]]), target) == pytest.approx(0.0)
    # batched: (B, P, 3)
    out = robot_speed_toward(np.stack([points, points]), np.stack([vel, -vel]), target)
    assert out.shape == (2,)
    assert out[1] > out[0]
    with pytest.raises(InputError, match="must match"):
        robot_speed_toward(points, vel[:1], target)


def test_capsule_endpoint_velocities_of_a_spinning_base():
    from hrc_ompl.robot import UR16e

    robot = UR16e()
    q = np.array([0.0, -np.pi / 2, 0.0, -np.pi / 2, 0.0, 0.0])
    qd = np.array([1.0, 0.0, 0.0, 0.0, 0.0, 0.0])  # 1 rad/s about world z
    points, vel = capsule_endpoint_velocities(robot, q, qd)
    assert points.shape == vel.shape == (2 * len(robot.capsule_links), 3)
    expected = np.cross([0.0, 0.0, 1.0], points)  # omega x r
    np.testing.assert_allclose(vel, expected, atol=1e-6)
    # the speed toward a person standing where the arm is heading
    target = points[-1] + 0.5 * expected[-1] / np.linalg.norm(expected[-1])
    assert robot_speed_toward(points, vel, target) == pytest.approx(
        np.linalg.norm(expected[-1]), rel=1e-3
    )
