"""TOPP-RA timing: limits hold when sampled densely, waypoints are hit, bad input is refused."""

from __future__ import annotations

import numpy as np
import pytest

from hrc_ompl.errors import InputError, TimingError
from hrc_ompl.timing import (
    DEFAULT_ACCELERATION_LIMITS,
    UR16E_DATASHEET_VELOCITY_LIMITS,
    TimingConfig,
    default_velocity_limits,
    hold_trajectory,
    stop_trajectory,
    time_parameterize,
)

VLIM = UR16E_DATASHEET_VELOCITY_LIMITS
ALIM = DEFAULT_ACCELERATION_LIMITS
#: Slack on the limits when sampling between TOPP-RA grid points.
LIMIT_TOL = 1e-6


def random_path(rng: np.random.Generator, n: int, step: float) -> np.ndarray:
    return np.cumsum(rng.uniform(-step, step, (n, 6)), axis=0)


def dense_times(traj, n: int = 20_000) -> np.ndarray:
    return np.linspace(0.0, traj.duration_s, n)


@pytest.mark.parametrize(("n", "step"), [(2, 1.0), (5, 0.5), (12, 0.2)])
def test_limits_hold_when_sampled_densely(rng, n, step):
    for _ in range(3):
        traj = time_parameterize(random_path(rng, n, step), velocity_limits=VLIM)
        _, qd, qdd = traj.sample(dense_times(traj))
        assert np.all(np.abs(qd) <= VLIM * (1 + LIMIT_TOL)), np.max(np.abs(qd) / VLIM)
        assert np.all(np.abs(qdd) <= ALIM * (1 + LIMIT_TOL)), np.max(np.abs(qdd) / ALIM)


def test_a_limit_is_active_time_optimality(rng):
    """Time-optimal: some joint reaches (nearly) its velocity or acceleration limit."""
    traj = time_parameterize(random_path(rng, 4, 0.8), velocity_limits=VLIM)
    _, qd, qdd = traj.sample(dense_times(traj))
    ratio = max(np.max(np.abs(qd) / VLIM), np.max(np.abs(qdd) / ALIM))
    assert ratio > 0.9


def test_passes_through_waypoints_and_rests_at_ends(rng):
    path = random_path(rng, 6, 0.4)
    traj = time_parameterize(path, velocity_limits=VLIM)
    assert traj.waypoint_times.shape == (6,)
    assert traj.waypoint_times[0] == 0.0
    assert traj.waypoint_times[-1] == pytest.approx(traj.duration_s)
    assert np.all(np.diff(traj.waypoint_times) > 0)
    q, qd, _ = traj.sample(traj.waypoint_times)
    np.testing.assert_allclose(q, path, atol=1e-9)
    np.testing.assert_allclose(qd[[0, -1]], 0.0, atol=1e-9)


def test_velocity_is_derivative_of_position(rng):
    traj = time_parameterize(random_path(rng, 5, 0.5), velocity_limits=VLIM)
    t = dense_times(traj, 40_001)
    q, qd, qdd = traj.sample(t)
    dt = t[1] - t[0]
    np.testing.assert_allclose(np.gradient(q, dt, axis=0)[1:-1], qd[1:-1], atol=1e-3)
    # qdd jumps at grid points, so compare its integral with qd
    from scipy.integrate import cumulative_trapezoid

    integral = cumulative_trapezoid(qdd, t, axis=0, initial=0.0)
    np.testing.assert_allclose(qd - qd[0], integral, atol=2e-3)


def test_sample_is_vectorised_and_clamped(rng):
    path = random_path(rng, 3, 0.5)
    traj = time_parameterize(path, velocity_limits=VLIM)
    q, qd, qdd = traj.sample(np.zeros((4, 2)))
    assert q.shape == qd.shape == qdd.shape == (4, 2, 6)
    q_scalar, _, _ = traj.sample(0.3)
    assert q_scalar.shape == (6,)
    q, qd, qdd = traj.sample([-5.0, traj.duration_s + 5.0])
    np.testing.assert_allclose(q, path[[0, -1]], atol=1e-12)
    np.testing.assert_allclose(qd, 0.0, atol=1e-12)
    np.testing.assert_allclose(qdd, 0.0, atol=1e-12)


def test_spline_stays_close_to_polyline(rng):
    traj = time_parameterize(random_path(rng, 5, 0.6), velocity_limits=VLIM)
    assert traj.max_deviation_rad() < 0.02
    loose = time_parameterize(
        traj.waypoints,
        velocity_limits=VLIM,
        config=TimingConfig(max_waypoint_spacing_rad=None),
    )
    assert loose.max_deviation_rad() > traj.max_deviation_rad()


def test_duplicate_waypoints_are_merged(rng):
    path = random_path(rng, 4, 0.5)
    dup = np.repeat(path, [1, 3, 1, 2], axis=0)
    traj = time_parameterize(dup, velocity_limits=VLIM)
    ref = time_parameterize(path, velocity_limits=VLIM)
    assert traj.duration_s == pytest.approx(ref.duration_s, rel=1e-9)
    assert traj.waypoint_times.shape == (7,)
    assert traj.waypoint_times[1] == traj.waypoint_times[2] == traj.waypoint_times[3]
    np.testing.assert_allclose(traj.sample(traj.waypoint_times)[0], dup, atol=1e-9)


def test_single_point_is_zero_length_hold():
    q = np.linspace(-1, 1, 6)
    for path in (q[None, :], np.stack([q, q, q])):
        traj = time_parameterize(path, velocity_limits=VLIM)
        assert traj.kind == "hold"
        assert traj.duration_s == 0.0
        qs, qd, _ = traj.sample([0.0, 1.0])
        np.testing.assert_allclose(qs, [q, q])
        np.testing.assert_allclose(qd, 0.0)


def test_slower_limits_give_longer_duration():
    path = np.zeros((2, 6))
    path[1, 0] = 2.0  # one long move of the base: velocity-limited
    fast = time_parameterize(path, velocity_limits=VLIM)
    slow = time_parameterize(path, velocity_limits=VLIM, config=TimingConfig(velocity_scale=0.25))
    # bang-coast-bang: T = L / v + v / a
    v, a = VLIM[0], ALIM[0]
    assert fast.duration_s == pytest.approx(2.0 / v + v / a, rel=0.05)
    assert slow.duration_s == pytest.approx(2.0 / (v / 4) + v / 4 / a, rel=0.05)
    _, qd, _ = slow.sample(dense_times(slow))
    assert np.all(np.abs(qd) <= 0.25 * VLIM * (1 + LIMIT_TOL))


@pytest.mark.parametrize(
    ("path", "kwargs", "match"),
    [
        (np.zeros((0, 6)), {}, "at least one waypoint"),
        (np.zeros((3, 5)), {}, r"shape \(N, 6\)"),
        (np.zeros(6), {}, r"shape \(N, 6\)"),
        (np.array([[0.0] * 6, [np.nan] + [0.0] * 5]), {}, r"NaN/inf at waypoint\(s\) \[1\]"),
        (np.eye(6)[:2], {"velocity_limits": np.zeros(6)}, "velocity_limits must be > 0"),
        (np.eye(6)[:2], {"acceleration_limits": -1.0}, "acceleration_limits must be > 0"),
        (np.eye(6)[:2], {"velocity_limits": np.ones(5)}, r"velocity_limits must have shape"),
        (np.eye(6)[:2], {"acceleration_limits": [np.inf] * 6}, "NaN/inf"),
    ],
)
def test_invalid_input_raises_input_error(path, kwargs, match):
    kwargs.setdefault("velocity_limits", VLIM)
    with pytest.raises(InputError, match=match):
        time_parameterize(path, **kwargs)


def test_config_validation():
    with pytest.raises(InputError, match="velocity_scale"):
        TimingConfig(velocity_scale=1.5)
    with pytest.raises(InputError, match="min_grid_points"):
        TimingConfig(min_grid_points=1)


def test_toppra_failure_raises_timing_error(rng, monkeypatch):
    import toppra.algorithm

    def broken(self, sd_start, sd_end, return_data=False):
        self.problem_data.return_code = toppra.algorithm.ParameterizationReturnCode.ErrUnknown

    monkeypatch.setattr(toppra.algorithm.TOPPRA, "compute_parameterization", broken)
    with pytest.raises(TimingError, match="could not parameterise"):
        time_parameterize(random_path(rng, 3, 0.5), velocity_limits=VLIM)


def test_default_velocity_limits_match_datasheet():
    np.testing.assert_allclose(default_velocity_limits(), VLIM, rtol=1e-3)


def test_hold_trajectory():
    q = np.arange(6.0) / 10
    traj = hold_trajectory(q, 2.0)
    assert traj.duration_s == 2.0
    qs, qd, qdd = traj.sample(np.linspace(-1, 3, 9))
    np.testing.assert_allclose(qs, np.broadcast_to(q, (9, 6)))
    np.testing.assert_allclose(qd, 0.0)
    np.testing.assert_allclose(qdd, 0.0)
    with pytest.raises(InputError, match="duration_s"):
        hold_trajectory(q, -1.0)


def test_stop_trajectory_decelerates_within_limits():
    q0 = np.zeros(6)
    v0 = np.array([1.0, -2.0, 0.5, 3.0, 0.0, -1.0])
    traj = stop_trajectory(q0, v0, ALIM)
    expected_time = np.max(np.abs(v0) / ALIM)
    assert traj.duration_s == pytest.approx(expected_time)
    t = np.linspace(0, traj.duration_s, 1001)
    q, qd, qdd = traj.sample(t)
    np.testing.assert_allclose(qd[0], v0, atol=1e-12)
    np.testing.assert_allclose(qd[-1], 0.0, atol=1e-9)
    assert np.all(np.abs(qdd) <= ALIM * (1 + 1e-9))
    # all joints stop together along the heading; distance is v0 * T / 2
    np.testing.assert_allclose(q[-1], v0 * expected_time / 2, atol=1e-9)
    # speed decreases monotonically
    assert np.all(np.diff(np.linalg.norm(qd, axis=1)) <= 1e-12)
    at_rest = stop_trajectory(q0, np.zeros(6))
    assert at_rest.duration_s == 0.0
