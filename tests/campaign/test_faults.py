"""The campaign's fault sets: each injector does what it says, anchored where it hurts."""

from __future__ import annotations

import math

import numpy as np
import pytest

from hrc_ompl.campaign.faults import (
    FAULT_SETS,
    Phantom,
    PhantomInjector,
    fault_windows,
    make_faults,
    parse_fault_sets,
)
from hrc_ompl.campaign.scenarios import builtin_scenarios
from hrc_ompl.errors import InputError
from hrc_ompl.execution.sensing import (
    CorruptJoints,
    Dropout,
    FrozenStream,
    JointJump,
    LatencySpike,
    OutOfOrder,
    PerceptionConfig,
    PerceptionStream,
    PersonTrack,
    PlannerTimeout,
    TimeoutPlanner,
)
from hrc_ompl.human import ROOT, neutral_pose

LATENCY = 0.03


@pytest.fixture(scope="module")
def walk():
    return builtin_scenarios()["S2"].instance(0)


def _stream(inst, faults, estimator=None):
    """Every frame as (arrival time, observation), polling at 5 ms."""
    track = PersonTrack.from_clip(inst.clip, t_offset_s=inst.person_start_s)
    cfg = PerceptionConfig(noise_m=0.0, latency_s=LATENCY, preroll_s=0.5)
    stream = PerceptionStream(track, cfg, faults=faults, estimator=estimator, seed=0)
    out = []
    for t in np.arange(0.0, 9.0, 0.005):
        out.extend((float(t), o) for o in stream.poll(float(t)))
    return track, out


def _one(name, inst, seed=0):
    faults = make_faults(name, inst, seed)
    assert len(faults) == 1
    return faults[0]


def _in(f, t):
    return f.t_start_s <= t < f.t_start_s + f.duration_s


def test_parse_and_unknown_sets():
    assert parse_fault_sets("all") == list(FAULT_SETS)
    assert parse_fault_sets("nan,dropout") == ["dropout", "nan"]
    with pytest.raises(InputError, match="unknown fault set"):
        parse_fault_sets("gremlins")
    with pytest.raises(InputError, match="fault set must be"):
        make_faults("gremlins", None, 0)


def test_faults_are_seeded_and_anchored_on_the_closest_approach(walk):
    t_c = walk.closest_approach_s()
    for name in FAULT_SETS:
        a, b = make_faults(name, walk, 3), make_faults(name, walk, 3)
        assert a == b, name
        for f in a:
            assert f.t_start_s <= t_c + 1e-9, (name, f)
            assert f.t_start_s >= t_c - 2.0 - 1e-9, (name, f)
    assert make_faults("dropout", walk, 1) != make_faults("dropout", walk, 2)
    kinds = {type(f) for f in make_faults("combined", walk, 0)}
    assert kinds == {
        Dropout,
        FrozenStream,
        CorruptJoints,
        JointJump,
        Phantom,
        LatencySpike,
        OutOfOrder,
        PlannerTimeout,
    }
    for name, lo, hi in (("dropout", 0.1, 1.0), ("latency", 0.3, 1.0), ("frozen", 0.5, 1.5)):
        for seed in range(5):
            assert lo <= _one(name, walk, seed).duration_s <= hi


def test_dropout_removes_the_frames_of_its_window(walk):
    f = _one("dropout", walk)
    _, frames = _stream(walk, [f])
    stamps = np.array([o.stamp_s for _, o in frames])
    assert not np.any([_in(f, s) for s in stamps])
    assert np.any(stamps < f.t_start_s)
    assert np.any(stamps >= f.t_start_s + f.duration_s)


def test_frozen_stream_repeats_one_skeleton_with_fresh_stamps(walk):
    f = _one("frozen", walk)
    track, frames = _stream(walk, [f])
    inside = [o for _, o in frames if _in(f, o.stamp_s)]
    assert len(inside) >= 4
    assert all(np.array_equal(o.pose, inside[0].pose) for o in inside)
    assert len({o.stamp_s for o in inside}) == len(inside)
    moved = track.pose_at(inside[-1].stamp_s)[ROOT] - track.pose_at(inside[0].stamp_s)[ROOT]
    assert np.linalg.norm(moved) > 0.1  # the person walked on meanwhile


@pytest.mark.parametrize("name", ["nan", "inf"])
def test_corrupt_joints_go_missing_in_the_window_only(walk, name):
    f = _one(name, walk)
    assert isinstance(f, CorruptJoints)
    assert f.joints
    assert math.isnan(f.value) if name == "nan" else math.isinf(f.value)
    _, frames = _stream(walk, [f])
    js = list(f.joints)
    for _, o in frames:
        if _in(f, o.stamp_s):
            assert not o.mask[js].any()
            assert np.all(np.isnan(o.pose[js]))
            others = np.setdiff1d(np.arange(15), js)
            assert o.mask[others].all()
        else:
            assert o.mask.all()


def test_id_swap_jumps_the_whole_skeleton(walk):
    f = _one("id_swap", walk)
    assert isinstance(f, JointJump)
    assert 1.0 <= np.linalg.norm(f.offset_m) <= 2.0
    track, frames = _stream(walk, [f])
    for _, o in frames:
        err = o.pose - track.pose_at(o.stamp_s)
        want = np.asarray(f.offset_m) if _in(f, o.stamp_s) else np.zeros(3)
        assert np.allclose(err, want, atol=1e-3)


def test_latency_spike_delays_arrival(walk):
    f = _one("latency", walk)
    assert 0.1 <= f.extra_s <= 0.5
    _, frames = _stream(walk, [f])
    for t_arr, o in frames:
        want = o.stamp_s + LATENCY + (f.extra_s if _in(f, o.stamp_s) else 0.0)
        if want < 0.0:
            continue  # pre-roll frames: delivered at the first poll
        assert want - 1e-9 <= t_arr <= want + 0.0051


def test_out_of_order_swaps_arrivals(walk):
    f = _one("out_of_order", walk)
    _, frames = _stream(walk, [f])
    stamps = [o.stamp_s for _, o in frames]
    inverted = [(a, b) for a, b in zip(stamps, stamps[1:], strict=False) if b < a]
    assert inverted
    assert all(_in(f, a) or _in(f, b) for a, b in inverted)


def test_phantom_flickers_in_on_alternate_frames(walk):
    f = _one("phantom", walk)
    assert isinstance(f, Phantom)
    assert f.alternate
    ghost = neutral_pose(f.position_m, yaw=f.heading_rad)
    inj = PhantomInjector(None, [f], noise_m=0.0)
    track, frames = _stream(walk, [f], estimator=inj)
    inside = [o for _, o in frames if _in(f, o.stamp_s)]
    is_ghost = [np.allclose(o.pose, ghost) for o in inside]
    assert any(is_ghost)
    assert not all(is_ghost)
    for o, g in zip(inside, is_ghost, strict=True):
        if not g:
            assert np.allclose(o.pose, track.pose_at(o.stamp_s), atol=1e-3)
    assert not any(np.allclose(o.pose, ghost) for _, o in frames if not _in(f, o.stamp_s))
    assert inj.injected == sum(is_ghost)


def test_phantom_wraps_another_estimator():
    f = Phantom(1.0, 1.0, position_m=(2.0, 0.0), alternate=False)
    base_calls = []

    def base(t, pose):
        base_calls.append(t)
        return pose + 0.5, np.ones(15, dtype=bool)

    inj = PhantomInjector(base, [f], noise_m=0.0)
    p = neutral_pose((0.0, 0.0))
    assert np.allclose(inj(0.5, p)[0], p + 0.5)
    assert np.allclose(inj(1.5, p)[0], neutral_pose((2.0, 0.0), yaw=f.heading_rad))
    assert base_calls == [0.5, 1.5]


def test_planner_timeout_window():
    f = make_faults("planner_timeout", builtin_scenarios()["S2"].instance(0), 0)[0]
    assert isinstance(f, PlannerTimeout)
    assert 1.0 <= f.duration_s <= 3.0
    calls = []

    def planner(start, goal, field, *, time_limit_s, seed):
        calls.append(seed)
        return "planned"

    wrapped = TimeoutPlanner(planner, [f])
    wrapped.now = f.t_start_s + 0.5 * f.duration_s
    res = wrapped(None, None, None, time_limit_s=0.7, seed=1)
    assert res.status == "timeout"
    assert res.simulated_time_s == 0.7
    assert not calls
    wrapped.now = f.t_start_s + f.duration_s + 0.01
    assert wrapped(None, None, None, time_limit_s=0.7, seed=2) == "planned"
    assert calls == [2]


def test_fault_windows_extend_late_frames():
    w = fault_windows([LatencySpike(1.0, 0.5, extra_s=0.3), Dropout(2.0, 0.2)])
    assert w == [("LatencySpike", 1.0, pytest.approx(1.8)), ("Dropout", 2.0, pytest.approx(2.2))]
