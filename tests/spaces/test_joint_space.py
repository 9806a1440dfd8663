"""The UR16e joint space: SO2 semantics in OMPL and numpy agree, conversions, unwrapping."""

from __future__ import annotations

import math

import numpy as np
import pytest
from ompl import base as ob

from hrc_ompl.errors import InputError
from hrc_ompl.robot import UR16e
from hrc_ompl.spaces import (
    JointStateSpace,
    array_to_states,
    joint_difference,
    joint_distance,
    joint_interpolate,
    make_joint_space,
    make_ur16e_space,
    path_length,
    states_to_array,
    unwrap_path,
    wrap_to_pi,
)


@pytest.fixture(scope="module")
def robot():
    return UR16e()


def _si(space):
    si = ob.SpaceInformation(space)
    si.setStateValidityChecker(lambda s: True)
    si.setup()
    return si


def test_ur16e_space_is_periodic_with_urdf_bounds(robot):
    space = make_ur16e_space(robot)
    assert isinstance(space, JointStateSpace)
    assert space.joint_names == robot.joint_names
    assert space.periodic.all(), "UR16e joints span ±2π: every one is SO2"
    np.testing.assert_allclose(space.lower, robot.lower)
    assert space.getDimension() == 6
    flat = make_ur16e_space(robot, continuous=False)
    assert not flat.periodic.any()
    np.testing.assert_allclose(flat.bounds_high, robot.upper)


def test_state_array_round_trip(robot, rng):
    space = make_ur16e_space(robot)
    si = _si(space)
    q = rng.uniform(-2 * math.pi, 2 * math.pi, (5, 6))
    states = array_to_states(q, si)
    back = states_to_array(states, si)
    np.testing.assert_allclose(back, wrap_to_pi(q), atol=1e-12)
    assert np.all(back >= -math.pi)
    assert np.all(back < math.pi)


def test_numpy_interpolation_matches_ompl_so2(robot, rng):
    space = make_ur16e_space(robot)
    si = _si(space)
    a_q = rng.uniform(-math.pi, math.pi, (20, 6))
    b_q = rng.uniform(-math.pi, math.pi, (20, 6))
    out = si.allocState()
    for a, b in zip(a_q, b_q, strict=True):
        sa, sb = array_to_states(np.vstack([a, b]), si)
        for t in (0.25, 0.5, 0.9):
            space.interpolate(sa, sb, t, out)
            ours = joint_interpolate(a, b, np.array([t]))[0]
            d = joint_difference(ours, space.state_to_array(out))
            assert np.max(np.abs(d)) < 1e-9, f"t={t}: numpy {ours} vs OMPL"
        # OMPL's compound distance is the sum of the per-joint SO2 distances
        l1 = np.abs(joint_difference(a, b)).sum()
        assert space.distance(sa, sb) == pytest.approx(l1, abs=1e-9)


def test_difference_takes_the_short_way():
    d = joint_difference(np.array([3.0]), np.array([-3.0]), True)
    assert d[0] == pytest.approx(2 * math.pi - 6.0)
    assert joint_distance([0.0, 0.0], [0.5, -6.0], periodic=[False, True]) == pytest.approx(
        math.hypot(0.5, 2 * math.pi - 6.0)
    )
    # a bounded joint does not wrap
    assert joint_difference([3.0], [-3.0], periodic=False)[0] == pytest.approx(-6.0)


def test_mixed_space_has_real_line_for_bounded_joints():
    space = make_joint_space(["a", "b"], [-1.0, -7.0], [1.0, 7.0])
    assert list(space.periodic) == [False, True]
    si = _si(space)
    st = array_to_states(np.array([0.5, 4.0]), si)[0]
    np.testing.assert_allclose(space.state_to_array(st), [0.5, 4.0 - 2 * math.pi])
    assert not space.in_bounds(np.array([[1.5, 0.0]]))[0]
    with pytest.raises(InputError, match="upper must be > lower"):
        make_joint_space(["a"], [1.0], [1.0])


def test_unwrap_path_starts_at_real_start_and_checks_limits():
    path = np.array([[3.0, 0.0], [-3.0, 0.1], [-2.5, 0.2]])
    out, ok = unwrap_path(path, True, start=[3.0 - 2 * math.pi, 0.0], lower=[-7, -7], upper=[7, 7])
    assert ok
    np.testing.assert_allclose(out[0], [3.0 - 2 * math.pi, 0.0])
    np.testing.assert_allclose(out[1, 0], 3.0 - 2 * math.pi + (2 * math.pi - 6.0))
    assert path_length(out) == pytest.approx(path_length(path))
    _, ok = unwrap_path(path, True, lower=[-7, -7], upper=[3.2, 7])
    assert not ok, "3.0 -> 3.28 leaves an upper limit of 3.2"
    with pytest.raises(InputError, match="modulo 2π"):
        unwrap_path(path, True, start=[1.0, 0.0])
