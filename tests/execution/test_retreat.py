"""The fail-safe retreat is safe against the person *as perceived now*, not only the forecast.

The stand-ins (this folder's conftest): a point "arm" at ``q[:3]`` and a
field whose step 0 is the perceived person and whose later steps are the
forecast. Each scene gives a forecast under which retreating is clearly
better than holding (the person is predicted to come to the held arm), while
the perceived person stands beside the retreat's path: the forecast is
wrong, as when a reaching hand keeps coming.
"""

from __future__ import annotations

import importlib.util
import sys
from pathlib import Path

import numpy as np
import pytest

from hrc_ompl.execution import Cause, LatencyModel, MonitorConfig, MonitorState
from hrc_ompl.execution.monitor import ExecutionMonitor, Motion, _Assessment
from hrc_ompl.human import neutral_pose

_spec = importlib.util.spec_from_file_location(
    "execution_standins_retreat", Path(__file__).with_name("conftest.py")
)
_standins = importlib.util.module_from_spec(_spec)
sys.modules[_spec.name] = _standins
_spec.loader.exec_module(_standins)
FakeField, PointRobot, timing, ALIM = (
    _standins.FakeField,
    _standins.PointRobot,
    _standins.timing,
    _standins.ALIM,
)

HOLD_XY = (0.0, 0.0)
#: the forecast: the person comes down the lane onto the held arm (steps 1..10)
FORECAST_Y = np.linspace(0.3, 0.0, 10)


def q_at(x, y):
    q = np.zeros(6)
    q[:3] = (x, y, 0.5)
    return q


def field_for(now_xy):
    """Step 0: the person perceived at ``now_xy``; steps 1..10: the forecast."""
    poses = [neutral_pose(now_xy)] + [neutral_pose((0.0, y)) for y in FORECAST_Y]
    return FakeField(np.stack(poses))


def held_monitor(trail_xy, *, guard_m=0.5):
    """A monitor holding at rest at :data:`HOLD_XY`, having come along ``trail_xy``."""
    cfg = MonitorConfig(
        predictor="constant_velocity",
        latency=LatencyModel(mode="fixed"),
        retreat_guard_m=guard_m,
    )
    mon = ExecutionMonitor(
        cfg,
        predictor=object(),
        risk_factory=lambda *a: None,
        planner=lambda *a, **k: None,
        timing=timing,
        robot=PointRobot(),
        acceleration_limits=ALIM,
    )
    pts = np.asarray([q_at(*xy) for xy in trail_xy])
    arrive = timing(pts)
    mon.start(0.0, [_standins.World().segments((0, -1, 0.5), (0, 1, 0.5))[0]])
    t = arrive.duration_s + 0.2
    # the arm came along the trail and is at rest at its end (the stop has ended)
    mon._chain = [Motion(arrive, 0.0, "stop", 0)]
    ts, qs = arrive.sample_uniform(0.1)
    mon._trail = [(float(ti), qi) for ti, qi in zip(ts, qs, strict=True)]
    mon.state = MonitorState.HOLD
    return mon, t


def assessment(mon, t, field_):
    return _Assessment(t, mon._version, {}, True, field_, t, t)


def committed_retreat(mon):
    last = mon._chain[-1]
    return last if last.kind == "retreat" else None


def now_clearance(field_, traj, n=400):
    q, _, _ = traj.sample(np.linspace(0.0, traj.duration_s, n))
    return field_.clearance(q, np.zeros(len(q), dtype=np.int64))


def straight_trail():
    return [(0.0, y) for y in np.linspace(-1.0, 0.0, 11)]


def test_a_retreat_toward_the_perceived_person_is_refused_at_commit():
    # Backing down the lane to y = -1 passes the person standing beside it at y = -0.5.
    beside = (0.5, -0.5)
    runs = {}
    for guard in (0.5, 0.0):  # 0: the guard watches no capsule (the forecast alone decides)
        mon, t = held_monitor(straight_trail(), guard_m=guard)
        f = field_for(beside)
        runs[guard] = (mon, mon._start_retreat(t, assessment(mon, t, f)), f)
    mon, ok, f = runs[0.0]
    assert ok  # the forecast alone would take it ...
    assert mon.retreats == 1
    cl = now_clearance(f, committed_retreat(mon).traj)
    assert cl.min() < cl[0] - 0.1  # ... and it would swing the arm 10+ cm toward them
    mon, ok, _ = runs[0.5]
    assert not ok
    assert mon.retreats == 0
    assert committed_retreat(mon) is None
    assert mon._chain[-1].kind == "stop"  # the arm keeps holding


def test_a_retreat_is_cut_where_it_would_start_to_approach_the_perceived_person():
    # The trail bends: back down the lane (away from the person), then sideways toward them.
    trail = [(x, -0.6) for x in np.linspace(0.6, 0.0, 7)]
    trail += [(0.0, y) for y in np.linspace(-0.5, 0.0, 6)]
    person = (0.45, 0.1)
    ends = {}
    for guard in (0.5, 0.0):
        mon, t = held_monitor(trail, guard_m=guard)
        f = field_for(person)
        assert mon._start_retreat(t, assessment(mon, t, f))
        traj = committed_retreat(mon).traj
        ends[guard] = traj.end
        if guard:
            cl = now_clearance(f, traj)
            # never closer to the person (as perceived) than earlier along the retreat
            assert np.all(cl >= np.maximum.accumulate(cl) - 1e-3)
            detail = [tr.detail for tr in mon.transitions if tr.cause is Cause.RETREAT][-1]
            assert "cut where capsule 0 would approach" in detail
    assert ends[0.0][0] > 0.15  # uncut, it goes on sideways toward the person
    assert ends[0.5][0] == pytest.approx(0.0, abs=0.02)  # cut at the bend
    assert ends[0.5][1] == pytest.approx(-0.6, abs=0.02)


def retreat_under_way(guard_m):
    """A retreat down the lane committed with the person perceived ahead of the arm."""
    mon, t = held_monitor(straight_trail(), guard_m=guard_m)
    f = field_for((0.0, 0.7))
    assert mon._start_retreat(t, assessment(mon, t, f))
    m = committed_retreat(mon)
    return mon, m, m.t_start + 0.4


def test_a_retreat_stops_when_its_motion_approaches_the_perceived_person():
    # Meanwhile the person is perceived beside the rest of the retreat's path.
    beside = (0.45, -0.75)
    for guard in (0.5, 0.0):
        mon, m, t2 = retreat_under_way(guard)
        q, qd, _ = m.traj.sample(t2 - m.t_start)
        assert np.linalg.norm(qd) > 0.1  # backing away at speed
        a2 = assessment(mon, t2, field_for(beside))
        mon._score(a2, t2, q)
        mon._apply(t2, a2)
        if guard:
            assert a2.stop_retreat
            assert mon._chain[-1].kind == "stop"
            assert mon.state is MonitorState.HOLD
            last = mon.transitions[-1]
            assert last.cause is Cause.RETREAT
            assert last.detail.startswith("retreat stopped: its motion approaches the person")
        else:  # the forecast still favours going on: without the guard it would
            assert not a2.stop_retreat
            assert mon._chain[-1] is m


def test_a_retreat_goes_on_while_it_moves_away_from_the_perceived_person():
    mon, m, t2 = retreat_under_way(0.5)
    q, _, _ = m.traj.sample(t2 - m.t_start)
    a2 = assessment(mon, t2, field_for((0.0, 0.4)))  # the person followed, still ahead
    mon._score(a2, t2, q)
    mon._apply(t2, a2)
    assert not a2.stop_retreat
    assert mon._chain[-1] is m


def test_a_retreat_waits_until_the_hold_has_stopped():
    mon, t = held_monitor(straight_trail())
    stop = mon._chain[0]
    early = stop.t_end - 0.05  # the arm is still stopping
    f = field_for((0.0, 0.7))
    assert not mon._start_retreat(early, assessment(mon, early, f))
    assert mon.retreats == 0
    assert mon._start_retreat(t, assessment(mon, t, f))


def test_clearance_now_matches_the_risk_field_per_capsule():
    from hrc_ompl.risk import RiskField
    from hrc_ompl.robot import UR16e

    robot = UR16e()
    pose = neutral_pose((0.7, 0.2))
    field_ = RiskField(robot, np.repeat(pose[None], 11, axis=0))
    mon = ExecutionMonitor(
        MonitorConfig(predictor="constant_velocity", replan=False),
        predictor=object(),
        risk_factory=lambda *a: None,
        timing=timing,
        robot=robot,
    )
    rng = np.random.default_rng(3)
    qs = rng.uniform(-2.0, 2.0, size=(16, 6))
    cl = mon._clearance_now(field_, qs)
    assert cl.shape == (16, len(robot.capsule_radii))
    np.testing.assert_allclose(cl.min(axis=1), field_.clearance(qs, np.zeros(16, int)), atol=1e-6)


def test_retreat_guard_settings_are_validated():
    from hrc_ompl.errors import InputError

    with pytest.raises(InputError, match="retreat_guard_m"):
        MonitorConfig(retreat_guard_m=-0.1)
    with pytest.raises(InputError, match="retreat_approach_tol_m"):
        MonitorConfig(retreat_approach_tol_m=float("nan"))
