"""The commit rule, the goal-unsafe wait and the fail-safe hold, on the stand-ins.

The trigger and the commit use one measure: each sample of the motion
against the forecast step at its own time, for risk (``U``) and for
predicted clearance against ``min_clearance_m + stopping distance``. A plan
is committed only inside the release band of that measure.
"""

from __future__ import annotations

import importlib.util
import sys
from pathlib import Path

import numpy as np
import pytest

from hrc_ompl.execution import Cause, MonitorConfig, MonitorState, PersonTrack
from hrc_ompl.execution.monitor import ExecutionMonitor, time_scaled
from hrc_ompl.human import neutral_pose
from hrc_ompl.timing import time_parameterize

# The stand-ins live in this folder's conftest; load it by path, because
# ``from conftest import`` picks whichever conftest pytest imported first.
_spec = importlib.util.spec_from_file_location(
    "execution_standins", Path(__file__).with_name("conftest.py")
)
_standins = importlib.util.module_from_spec(_spec)
sys.modules[_spec.name] = _standins  # dataclasses look their module up here
_spec.loader.exec_module(_standins)
FakeField, FakeResult = _standins.FakeField, _standins.FakeResult

TRIGGERS = (Cause.RISK, Cause.CLEARANCE)


class StraightPlanner:
    """Returns the straight line to the goal: through the person standing on it."""

    calls = 0

    def __call__(self, start, goal, field, *, time_limit_s, seed):
        self.calls += 1
        path = np.zeros((2, 6))
        path[0], path[1] = start, goal
        return FakeResult("exact", "ok", path, 0.001, 2, 2)


class FailingPlanner:
    calls = 0

    def __call__(self, start, goal, field, *, time_limit_s, seed):
        self.calls += 1
        return FakeResult("timeout", "stand-in failure", None, time_limit_s, 10, 0)


def committed_detours(monitor):
    return [tr for tr in monitor.transitions if tr.cause is Cause.PLAN_COMMITTED]


def test_plan_above_the_release_risk_is_not_committed(world):
    planner = StraightPlanner()
    cfg = MonitorConfig(predictor="constant_velocity", retreat=False)
    monitor, log, res, _ = world.run(person_xy=(0.0, 0.0), planner=planner, config=cfg, t_max_s=4.0)
    assert planner.calls >= 2  # it was asked, and asked again after each refusal
    assert monitor.replans
    assert not any(r.committed for r in monitor.replans)
    assert all("risk U=" in r.reason and "release" in r.reason for r in monitor.replans)
    assert not committed_detours(monitor)
    assert monitor.state is MonitorState.HOLD
    assert not res.contact
    assert res.min_clearance_m > 0.25


def test_a_refusal_says_which_tick_failed_and_what_holding_would_score(world):
    # The person stands on the straight line to the goal: the refusal must name the
    # failing tick, where the arm is at that tick, and the risk of just holding.
    planner = StraightPlanner()
    cfg = MonitorConfig(predictor="constant_velocity", retreat=False)
    monitor, _, _, _ = world.run(person_xy=(0.0, 0.0), planner=planner, config=cfg, t_max_s=2.0)
    refused = [r for r in monitor.replans if not r.committed]
    assert refused
    for r in refused:
        assert "at the tick +" in r.reason, r.reason
        assert "ticks fail, worst U=" in r.reason, r.reason
        assert "holding instead: U=" in r.reason, r.reason
        assert ("candidate not started" in r.reason) or ("into the candidate" in r.reason)


def test_plan_below_the_clearance_floor_is_not_committed(world, detour_planner):
    # The stand-in detour passes 0.45 m from the person with zero risk: committed under the
    # default 0.25 m floor, refused (hold) under a 0.5 m floor whatever the speed.
    base = MonitorConfig(predictor="constant_velocity", retreat=False)
    ok_monitor, _, ok_res, _ = world.run(
        person_xy=(0.0, 0.0), planner=detour_planner(), config=base, t_max_s=4.0
    )
    assert committed_detours(ok_monitor)
    strict = MonitorConfig(predictor="constant_velocity", retreat=False, min_clearance_m=0.5)
    monitor, log, res, _ = world.run(
        person_xy=(0.0, 0.0), planner=detour_planner(), config=strict, t_max_s=4.0
    )
    rejected = [r for r in monitor.replans if r.status == "exact"]
    assert rejected
    assert not any(r.committed for r in rejected)
    assert any("predicted clearance" in r.reason for r in rejected)
    assert not committed_detours(monitor)
    # The trigger used the floor too: it held before the clearance got near 0.5 m.
    assert Cause.CLEARANCE in [tr.cause for tr in monitor.transitions]
    assert res.min_clearance_m > 0.5


def test_a_committed_plan_is_not_refused_by_the_next_ticks(world, detour_planner):
    # Static person, exact perception: the forecast does not change between ticks, so a plan
    # that passed the commit rule must not trigger a hold a tick or two later.
    cfg = MonitorConfig(predictor="constant_velocity", retreat=False)
    monitor, log, res, _ = world.run(
        person_xy=(0.0, 0.0), planner=detour_planner(), config=cfg, noise_m=0.001
    )
    commits = [tr.t_s for tr in committed_detours(monitor)]
    assert commits
    for t_commit in commits:
        again = [
            tr.t_s
            for tr in monitor.transitions
            if tr.cause in TRIGGERS and t_commit < tr.t_s < t_commit + 1.0
        ]
        assert not again, (t_commit, again)
    assert res.completed
    assert not res.contact


def test_goal_unsafe_waits_without_calling_the_planner(world, detour_planner):
    # The person stands 0.55 m beyond the goal: U(goal) is above the planner's threshold,
    # while the arm, held further back, is safe where it stops.
    planner = detour_planner()
    cfg = MonitorConfig(predictor="constant_velocity", goal_unsafe_retry_s=0.5)
    monitor, log, res, _ = world.run(
        person_xy=(0.0, 2.05), start=(0.0, 0.0, 0.5), planner=planner, config=cfg, t_max_s=5.0
    )
    waits = [tr for tr in monitor.transitions if tr.cause is Cause.GOAL_UNSAFE]
    assert len(waits) >= 3
    assert planner.calls == 0
    assert monitor.replans == []
    gaps = np.diff([tr.t_s for tr in waits])
    assert np.all(gaps >= 0.5 - 1e-9), gaps
    assert "U(goal)=" in waits[0].detail
    assert res.goal_unsafe_waits == len(waits)
    assert monitor.state is MonitorState.HOLD
    assert not res.contact


def approaching_person():
    """Stands at y = 0.8 in the arm's lane, then walks down the lane at 0.24 m/s."""
    ys = np.concatenate([np.full(25, 0.8), np.linspace(0.8, -0.4, 50), np.full(40, -0.4)])
    return PersonTrack(np.stack([neutral_pose((0.0, y), yaw=-np.pi / 2) for y in ys]), 10.0)


def test_the_held_arm_retreats_from_a_person_walking_into_it(world):
    runs = {}
    for retreat in (True, False):
        cfg = MonitorConfig(predictor="constant_velocity", retreat=retreat)
        runs[retreat] = world.run(
            track=approaching_person(),
            planner=FailingPlanner(),
            goal=(0.0, 2.5, 0.5),
            config=cfg,
            t_max_s=7.5,
            noise_m=0.002,
        )
    mon, log, res, _ = runs[True]
    _, _, held, _ = runs[False]
    assert held.contact  # holding still, the person walks into the arm
    assert res.retreats >= 1
    assert Cause.RETREAT in [tr.cause for tr in mon.transitions]
    assert not res.contact
    assert res.min_clearance_m > held.min_clearance_m + 0.2
    # It backed away along its own path (toward the start), staying in HOLD.
    assert log.q[-1, 1] < log.q[int(np.searchsorted(log.t_s, 3.0)), 1] - 0.3
    assert all(tr.dst is MonitorState.HOLD for tr in mon.transitions if tr.cause is Cause.RETREAT)


def test_window_risk_matches_the_ticks_prefix_risk():
    cfg = MonitorConfig(predictor="constant_velocity")
    mon = ExecutionMonitor(cfg, predictor=object(), risk_factory=lambda *a: None,
                           planner=StraightPlanner(), timing=lambda p: p)  # fmt: skip
    poses = np.stack([neutral_pose((0.3 - 0.05 * i, 0.1 * i)) for i in range(11)])
    field_ = FakeField(poses)
    field_.weights = np.linspace(0.2, 0.02, 11)  # the prefix reweighting path
    ts = 0.1 * np.arange(25)
    qs = np.zeros((25, 6))
    qs[:, 1] = np.linspace(-1.0, 1.0, 25)
    win = mon._window_risk(field_, 0.0, ts, qs, 11)
    assert win.shape == (15,)
    # Inside the horizon: exactly what the tick computes ...
    assert win[0] == pytest.approx(mon._prefix_risk(field_, 0.0, ts[:11], qs[:11]))
    # ... past it, at least that (the current pose counts there too).
    for j in (4, 14):
        prefix = mon._prefix_risk(field_, 0.0, ts[j : j + 11], qs[j : j + 11])
        assert win[j] >= prefix - 1e-12


def test_time_scaled_trajectory_is_the_same_path_slower():
    path = np.zeros((3, 6))
    path[1, 0], path[2, :2] = 0.5, (0.5, 0.4)
    traj = time_parameterize(path, velocity_limits=np.full(6, 1.0), acceleration_limits=2.0)
    slow = time_scaled(traj, 0.5)
    assert slow.duration_s == pytest.approx(2 * traj.duration_s)
    t = np.linspace(0.0, traj.duration_s, 17)
    q, qd, qdd = traj.sample(t)
    q2, qd2, qdd2 = slow.sample(2 * t)
    np.testing.assert_allclose(q2, q, atol=1e-9)
    np.testing.assert_allclose(qd2, 0.5 * qd, atol=1e-9)
    np.testing.assert_allclose(qdd2, 0.25 * qdd, atol=1e-9)


def test_new_settings_are_validated():
    from hrc_ompl.errors import InputError

    with pytest.raises(InputError, match="min_clearance_m"):
        MonitorConfig(min_clearance_m=-0.1)
    with pytest.raises(InputError, match="slow_speed_scales"):
        MonitorConfig(slow_speed_scales=(1.5,))
    with pytest.raises(InputError, match="commit_lookahead_ticks"):
        MonitorConfig(commit_lookahead_ticks=-1)
    with pytest.raises(InputError, match="goal_unsafe_retry_s"):
        MonitorConfig(goal_unsafe_retry_s=0.0)
