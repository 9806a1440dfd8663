"""The compiled segment-check bookkeeping against its numpy reference."""

from __future__ import annotations

import math

import numpy as np
import pytest

from hrc_ompl.human import neutral_pose
from hrc_ompl.risk import RiskField
from hrc_ompl.robot import CollisionChecker, UR16e, Workcell
from hrc_ompl.validity import (
    EdgeResolution,
    StateEvaluator,
    admissible_prefix,
    check_segments,
    check_segments_reference,
    segment_points,
    segment_points_reference,
)
from hrc_ompl.validity import _segment_kernels as sk

Q_B = np.array([2.361, -1.226, 1.7, -2.045, -1.571, -2.352])
TAU = 20.0


@pytest.fixture(scope="module")
def world():
    robot = UR16e()
    checker = CollisionChecker(robot, Workcell())
    field = RiskField(robot, np.repeat(neutral_pose((0.9, 0.3), yaw=math.pi)[None], 11, 0))
    return robot, checker, field, EdgeResolution.for_robot(robot)


def _random_sequence(rng, n):
    """Risks around τ with ties, NaNs and monotone runs (the ramp rule's hard cases)."""
    kind = rng.integers(4)
    if kind == 0:
        u = rng.uniform(0, 2 * TAU, n)
    elif kind == 1:
        u = np.sort(rng.uniform(0, 2 * TAU, n))[:: rng.choice([-1, 1])].copy()
    elif kind == 2:
        u = rng.choice([TAU - 1, TAU, TAU + 1, 5.0], n)
    else:
        u = np.concatenate([np.linspace(30, 10, n // 2), np.linspace(10, 30, n - n // 2)])
    u[rng.random(n) < 0.05] = np.nan
    free = rng.random(n) > 0.05
    return free, u


def test_prefix_kernel_equals_admissible_prefix(rng):
    for _ in range(3000):
        n = int(rng.integers(0, 12))
        free, u = _random_sequence(rng, n) if n else (np.ones(0, bool), np.zeros(0))
        u0 = float(rng.choice([0.0, TAU - 0.5, TAU, TAU + 3, 40.0, np.nan]))
        esc, rise = bool(rng.integers(2)), bool(rng.integers(2))
        want = admissible_prefix(free, u, u0, TAU, escape=esc, rise=rise)
        got = sk.prefix_one(free, u, 0, n, u0, TAU, esc, rise)
        assert got == want, (free, u, u0, esc, rise)


def test_segment_points_equal_reference(world, rng):
    _, _, _, res = world
    per = np.array([True, True, True, True, True, False])
    a = rng.uniform(-math.pi, math.pi, (30, 6))
    b = a + rng.uniform(-2.5, 2.5, (30, 6))
    b[3] = a[3]  # a zero-length segment
    for max_points in (None, 7, rng.integers(1, 40, 30)):
        got = segment_points(a, b, res, per, max_points=max_points)
        want = segment_points_reference(a, b, res, per, max_points=max_points)
        for g, w in zip(got, want, strict=True):
            np.testing.assert_array_equal(g, w)


class _Staged(StateEvaluator):
    """The same evaluator without the single compiled call: the Python stage driver."""

    def fused_context(self, margins):  # noqa: D102
        return None


class _NoSharedFk(_Staged):
    """Nor capsule sharing: the reference's call pattern."""

    def point_capsules(self, q):  # noqa: D102
        return None


@pytest.mark.parametrize("fine", [True, False])
def test_check_segments_equals_reference(world, rng, fine):
    """Same prefixes, collision flags and evaluated risks as the numpy reference."""
    _, checker, field, res = world
    ev = StateEvaluator(checker, field, collision_margin_m=res.step_m)
    staged = _Staged(checker, field, collision_margin_m=res.step_m)
    plain = _NoSharedFk(checker, field, collision_margin_m=res.step_m)
    assert ev.fused_context(np.zeros(2)) is not None, "the compiled path is under test"
    for trial in range(6):
        n_e = int(rng.integers(1, 10))
        a = Q_B + rng.normal(0, 0.4, (n_e, 6))
        b = Q_B + rng.normal(0, 1.0, (n_e, 6))
        kw = dict(
            u0=ev.evaluate(a, risk_where_colliding=True)[1],
            tau=TAU,
            margin=rng.choice([0.0, res.step_m], n_e),
            rise=rng.random(n_e) < 0.3,
            escape=rng.random(n_e) < 0.8,
            complete_only=rng.random(n_e) < 0.5,
            max_points=np.where(rng.random(n_e) < 0.3, 20, 1 << 40),
            stride=int(rng.integers(1, 5)),
            fine=fine,
        )
        want = check_segments_reference(plain, a, b, res, **kw)
        for evaluator in (ev, staged, plain):
            got = check_segments(evaluator, a, b, res, **kw)
            np.testing.assert_array_equal(got.prefix, want.prefix, err_msg=f"trial {trial}")
            np.testing.assert_array_equal(got.offsets, want.offsets)
            np.testing.assert_array_equal(got.points, want.points)
            np.testing.assert_array_equal(got.free, want.free)
            np.testing.assert_array_equal(np.isnan(got.risk), np.isnan(want.risk))
            np.testing.assert_allclose(got.risk, want.risk, rtol=1e-12, atol=1e-12)


def test_shared_fk_only_for_matching_robot(world):
    robot, checker, field, _ = world
    assert StateEvaluator(checker, field).point_capsules(Q_B[None]) is not None
    fcl = CollisionChecker(robot, Workcell(), backend="fcl")
    assert StateEvaluator(fcl, field).point_capsules(Q_B[None]) is None
    assert StateEvaluator(fcl, field).fused_context(np.zeros(1)) is None
    # two different positive margins: no single grown workcell, the staged driver runs
    assert StateEvaluator(checker, field).fused_context(np.array([0.01, 0.02])) is None


@pytest.mark.parametrize("case", ["no_person", "unknown_person"])
def test_compiled_check_without_a_known_person(world, rng, case):
    """No field: risk 0 everywhere checked; an unknown person: +inf, nothing admissible."""
    robot, checker, _, res = world
    field = None
    if case == "unknown_person":
        pose = np.repeat(neutral_pose((0.9, 0.3), yaw=math.pi)[None], 11, 0)
        pose[:] = np.nan
        field = RiskField(robot, pose)
        assert field.unknown
    ev = StateEvaluator(checker, field, tau=TAU)
    staged = _Staged(checker, field, tau=TAU)
    a = Q_B + rng.normal(0, 0.3, (4, 6))
    b = Q_B + rng.normal(0, 0.6, (4, 6))
    got = check_segments(ev, a, b, res)
    want = check_segments(staged, a, b, res)
    np.testing.assert_array_equal(got.prefix, want.prefix)
    np.testing.assert_array_equal(got.risk, want.risk)
    known = got.risk[~np.isnan(got.risk)]
    if case == "no_person":
        assert (known == 0.0).all()
        assert got.prefix.sum() > 0
    else:
        assert np.isinf(known).all()
        assert (got.prefix == 0).all()


def test_compiled_check_with_a_payload_capsule(world, rng):
    """A field built on the robot plus a payload capsule (gripper + carried object) shares the
    FK with the plain-robot collision checker, and the result equals the reference's."""
    robot, checker, _, res = world
    payload = robot.with_payload([[0.0, 0.0, 0.0], [0.0, 0.0, 0.2]], 0.045)
    field = RiskField(payload, np.repeat(neutral_pose((0.9, 0.3), yaw=math.pi)[None], 11, 0))
    ev = StateEvaluator(checker, field, collision_margin_m=res.step_m)
    plain = _NoSharedFk(checker, field, collision_margin_m=res.step_m)
    assert ev.fk_robot is payload
    assert ev.fused_context(np.zeros(3)) is not None
    a = Q_B + rng.normal(0, 0.4, (8, 6))
    b = Q_B + rng.normal(0, 1.0, (8, 6))
    u0 = ev.evaluate(a, risk_where_colliding=True)[1]
    got = check_segments(ev, a, b, res, u0=u0, tau=TAU)
    want = check_segments_reference(plain, a, b, res, u0=u0, tau=TAU)
    np.testing.assert_array_equal(got.prefix, want.prefix)
    np.testing.assert_array_equal(got.free, want.free)
    np.testing.assert_allclose(got.risk, want.risk, rtol=1e-12, atol=1e-12)
    # the payload matters: the same segments scored without it differ
    bare = RiskField(robot, np.repeat(neutral_pose((0.9, 0.3), yaw=math.pi)[None], 11, 0))
    assert (field.total(b) >= bare.total(b)).all()
    assert (field.total(b) > bare.total(b)).any()


def test_threaded_risk_batches_give_the_same_check(world, rng):
    """With two numba threads the compiled check spreads risk batches over them: same result."""
    import numba

    from hrc_ompl.planners.core import kernel_threads

    if numba.config.NUMBA_NUM_THREADS < 2:
        pytest.skip("numba has one thread on this machine")
    _, checker, field, res = world
    ev = StateEvaluator(checker, field, collision_margin_m=res.step_m)
    a = Q_B + rng.normal(0, 0.3, (6, 6))
    b = Q_B + rng.normal(0, 1.2, (6, 6))
    with kernel_threads(1):
        one = check_segments(ev, a, b, res, stride=1)
    with kernel_threads(2):
        two = check_segments(ev, a, b, res, stride=1)
    assert np.count_nonzero(~np.isnan(one.risk)) >= 8, "batches big enough to be threaded"
    np.testing.assert_array_equal(one.prefix, two.prefix)
    np.testing.assert_array_equal(one.risk, two.risk)
