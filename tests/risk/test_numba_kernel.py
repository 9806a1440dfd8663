"""The fused numba kernel's pair compaction: empty, full, partial runs of links, several people."""

from __future__ import annotations

import numpy as np
from risk_scenes import random_scene, walking

from hrc_ompl.human import JOINT_INDEX
from hrc_ompl.risk import RiskConfig, RiskField

Q_HOME = np.array([0.0, -1.2, 1.3, -1.6, -1.57, 0.0])


def _wrapped(robot, drift=(0.3, -0.2)):
    caps = robot.capsules(Q_HOME)[0]
    centre = 0.5 * (caps[:, 0] + caps[:, 1]).mean(axis=0)
    wrap = walking(centre[:2], drift, yaw=1.0)
    wrap[..., 2] += centre[2] - wrap[0, JOINT_INDEX["L3"], 2]
    return wrap


def _agree(robot, people, q, atol=1e-6, **kw):
    """numba (culling on and off, serial) against the numpy reference; returns numba's U."""
    ref = RiskField(robot, people, RiskConfig(backend="numpy", **kw))
    on = RiskField(robot, people, RiskConfig(parallel=False, **kw))
    off = RiskField(robot, people, RiskConfig(parallel=False, broad_phase=False, **kw))
    expect = ref.per_step(q)
    np.testing.assert_allclose(on.per_step(q), expect, rtol=1e-9, atol=atol)
    np.testing.assert_allclose(off.per_step(q), on.per_step(q), rtol=1e-12, atol=1e-12)
    np.testing.assert_allclose(on.total(q), expect.sum(axis=1), rtol=1e-9, atol=atol)
    steps = np.arange(q.shape[0]) % expect.shape[1]
    np.testing.assert_allclose(on.at_steps(q, steps), expect[np.arange(q.shape[0]), steps],
                               rtol=1e-9, atol=atol)  # fmt: skip
    return on.total(q)


def test_no_live_pair_gives_exact_zeros(robot, rng):
    far = walking((6.0, 6.0), (0.5, 0.0))
    q = rng.uniform(-np.pi, np.pi, (50, 6))
    f = RiskField(robot, far)
    assert np.all(f.per_step(q) == 0.0)
    assert np.all(f.total(q) == 0.0)
    assert np.all(f.at_steps(q, 3) == 0.0)
    assert not np.any(f.exceeds(q, threshold=1e-300))


def test_every_pair_live_matches_the_reference(robot, rng):
    # the person wraps the arm: (nearly) every link keeps every pair, one run of 7 links
    q = Q_HOME + rng.normal(0.0, 0.05, (30, 6))
    u = _agree(robot, _wrapped(robot), q)
    assert np.all(u > 100.0)


def test_runs_that_start_after_the_first_link(stand_in):
    # d_th 0.2 m: only the outer link (index 1) is within reach, so the live run starts at 1
    person = walking((1.1, 0.0), (0.0, 0.0), yaw=np.pi)
    q = np.array([[0.0, 0.0, 0, 0, 0, 0], [0.05, 0.02, 0, 0, 0, 0], [np.pi, 0.0, 0, 0, 0, 0]])

    class InnerLink:  # link 0 of the stand-in alone
        capsule_radii = stand_in.capsule_radii[:1]

        def capsules(self, q):
            return stand_in.capsules(q)[:, :1]

    assert RiskField(InnerLink(), person).clearance(q)[0] > 0.2  # link 0 is culled ...
    u = _agree(stand_in, person, q, d_th_m=0.2)
    assert u[0] > 0.0  # ... while link 1 contributes
    assert u[1] > 0.0
    assert u[2] == 0.0  # turned away


def test_several_people_and_partial_culling(robot, rng):
    people, _ = random_scene(rng, n_people=2)
    people.append(_wrapped(robot, drift=(-0.2, 0.1)))
    people.append(walking((5.0, -5.0), (0.0, 1.0)))  # never in reach
    near = Q_HOME + rng.normal(0.0, 0.3, (20, 6))
    q = np.concatenate([near, rng.uniform(-np.pi, np.pi, (20, 6))])
    u = _agree(robot, people, q, samples_per_capsule=10)
    assert np.all(u > 0.0)


def test_nan_forecast_never_gives_a_finite_value(robot, rng):
    pose = walking((0.8, 0.0), (0.0, 0.5))
    pose[4, JOINT_INDEX["LWPS"], 1] = np.nan
    q = rng.uniform(-np.pi, np.pi, (600, 6))  # large enough for the threaded kernel
    f = RiskField(robot, pose)
    assert np.all(np.isposinf(f.total(q)))
    assert np.all(np.isposinf(f.per_step(q)))
    assert np.all(f.exceeds(q))
    assert not np.any(f.is_safe(q))


def test_far_from_the_origin_keeps_precision(stand_in):
    # the expanded distance works relative to a field origin near the people: a scene
    # 100 m from the world origin scores like the same scene at the origin
    class Shifted:
        capsule_radii = stand_in.capsule_radii

        def capsules(self, q):
            return stand_in.capsules(q) + np.array([100.0, -50.0, 0.0])

    person = walking((0.8, 0.1), (0.0, 0.3))
    moved = person + np.array([100.0, -50.0, 0.0])
    q = np.array([[0.0, 0.0, 0, 0, 0, 0], [0.3, -0.1, 0, 0, 0, 0], [-0.2, 0.1, 0, 0, 0, 0]])
    here = RiskField(stand_in, person).per_step(q)
    there = RiskField(Shifted(), moved).per_step(q)
    assert here.sum() > 1.0
    np.testing.assert_allclose(there, here, rtol=1e-9, atol=1e-9)
