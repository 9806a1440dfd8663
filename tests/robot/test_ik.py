"""Analytic UR IK: FK(IK(T)) == T on 1 000 random poses; unreachable poses give no solutions."""

from __future__ import annotations

import numpy as np
import pytest

from hrc_ompl.errors import InputError
from hrc_ompl.robot import UR16e, wrap_angle


@pytest.fixture(scope="module")
def robot():
    return UR16e()


def test_round_trip_1000_random_poses(robot, rng):
    q = rng.uniform(-2 * np.pi, 2 * np.pi, size=(1000, 6))
    T = robot.tool_pose(q)
    counts = []
    found_original = 0
    for qq, TT in zip(q, T, strict=True):
        sol = robot.ik(TT)
        assert sol.ndim == 2
        assert sol.shape[1] == 6
        assert 1 <= len(sol) <= 8
        assert np.all((sol >= -np.pi) & (sol < np.pi))
        back = robot.tool_pose(sol)
        np.testing.assert_allclose(back, np.broadcast_to(TT, back.shape), atol=1e-9)
        counts.append(len(sol))
        found_original += bool(np.any(np.abs(wrap_angle(sol - qq)).max(axis=1) < 1e-6))
    # generic poses have all 8 branches; the drawn configuration is one of them
    assert np.median(counts) == 8
    assert found_original >= 995


def test_solutions_are_distinct(robot):
    T = robot.tool_pose(np.array([0.3, -1.2, 1.4, -0.5, 1.1, 0.2]))[0]
    sol = robot.ik(T)
    assert len(sol) == 8
    gaps = np.abs(wrap_angle(sol[:, None] - sol[None])).max(axis=-1) + np.eye(8)
    assert gaps.min() > 1e-6


def test_near_sorts_closest_first(robot):
    q = np.array([0.3, -1.2, 1.4, -0.5, 1.1, 0.2])
    T = robot.tool_pose(q)[0]
    sol = robot.ik(T, near=q + 0.01)
    np.testing.assert_allclose(sol[0], q, atol=1e-9)
    gaps = np.linalg.norm(wrap_angle(sol - q), axis=1)
    assert np.all(np.diff(gaps) >= 0)
    with pytest.raises(InputError, match="near"):
        robot.ik(T, near=np.zeros(5))


def test_wrist_singularity_still_reaches_the_pose(robot):
    q = np.array([0.4, -1.0, 1.2, -0.3, 0.0, 0.7])  # sin(theta5) = 0: theta4, theta6 coupled
    T = robot.tool_pose(q)[0]
    sol = robot.ik(T)
    assert len(sol) >= 1
    np.testing.assert_allclose(
        robot.tool_pose(sol), np.broadcast_to(T, (len(sol), 4, 4)), atol=1e-9
    )


@pytest.mark.parametrize(
    "where",
    [
        (2.0, 0.0, 0.5),  # beyond the 0.9 m reach
        (0.0, 0.0, 1.5),  # straight above, too high
        (0.05, 0.02, 0.4),  # inside the cylinder |p_xy| < d4 around the base axis
    ],
)
def test_unreachable_pose_returns_empty(robot, where):
    T = np.eye(4)
    T[:3, 3] = where
    sol = robot.ik(T)
    assert sol.shape == (0, 6)


def test_pick_pose_above_table(robot):
    """A top-down grasp 20 cm above the task object: IK gives collision-free goals."""
    from hrc_ompl.robot import CollisionChecker, Workcell

    wc = Workcell()
    T = np.eye(4)
    T[:3, :3] = np.diag([1.0, -1.0, -1.0])  # tool z pointing down
    T[:3, 3] = np.array(wc.task_object.center) + (0.0, 0.0, 0.25)
    sol = robot.ik(T)
    assert len(sol) >= 2
    free = ~CollisionChecker(robot, wc).in_collision(sol)
    assert free.any()


def test_bad_pose_raises(robot):
    with pytest.raises(InputError, match=r"T must have shape \(4, 4\), got \(3, 4\)"):
        robot.ik(np.eye(4)[:3])
    bad = np.eye(4)
    bad[0, 3] = np.nan
    with pytest.raises(InputError, match="NaN/inf"):
        robot.ik(bad)
    bad = np.eye(4)
    bad[3, 0] = 1.0
    with pytest.raises(InputError, match="last row"):
        robot.ik(bad)
