"""APF-gated validity, the geometric edge resolution, lazy segment checks, dense verification."""

from __future__ import annotations

import math

import numpy as np
import pytest
from ompl import base as ob
from ompl import geometric as og

from hrc_ompl.human import neutral_pose
from hrc_ompl.risk import RiskField
from hrc_ompl.robot import CollisionChecker, UR16e, Workcell
from hrc_ompl.spaces import array_to_states, joint_difference, make_ur16e_space
from hrc_ompl.validity import (
    ApfValidityChecker,
    BatchedMotionValidator,
    EdgeResolution,
    StateEvaluator,
    admissible_prefix,
    check_segments,
    densify_path,
    is_admissible_path,
    segment_points,
    verify_path,
)

# pick/place-like configurations (closed-form IK of poses over the table)
Q_A = np.array([-3.095, -1.307, 1.818, -2.082, -1.571, -1.524])
Q_B = np.array([2.361, -1.226, 1.7, -2.045, -1.571, -2.352])
Q_SAFE = Q_B - 0.05  # further from the person than Q_B (U ~ 12 vs 16)


@pytest.fixture(scope="module")
def world():
    robot = UR16e()
    checker = CollisionChecker(robot, Workcell())
    # a person close to the arm's sweep: start unsafe, goal safe
    field = RiskField(robot, np.repeat(neutral_pose((0.9, 0.3), yaw=math.pi)[None], 11, 0))
    res = EdgeResolution.for_robot(robot)
    return robot, checker, field, res


def test_admissible_prefix_rules():
    ones = np.ones(4, bool)
    tau = 20.0
    assert admissible_prefix(ones, np.array([25, 22, 19, 5.0]), 30, tau) == 4  # escape ramp
    assert admissible_prefix(ones, np.array([25, 26, 19, 5.0]), 30, tau) == 1  # riskier: stop
    assert admissible_prefix(ones, np.array([25, 22, 19, 5.0]), 30, tau, escape=False) == 0
    assert admissible_prefix(ones, np.array([5, 6, 21, 22.0]), 3, tau) == 2  # back above τ
    assert admissible_prefix(ones, np.array([5, 6, 21, 22.0]), 3, tau, rise=True) == 4
    assert admissible_prefix(ones, np.array([5, 6, 21, 20.5]), 3, tau, rise=True) == 3
    assert admissible_prefix(np.array([1, 1, 0, 1], bool), np.ones(4), 0, tau) == 2  # collision
    assert is_admissible_path(np.array([30, 25, 10, 12, 21, 23.0]), tau)
    assert not is_admissible_path(np.array([30, 25, 10, 21, 12, 23.0]), tau)


def test_resolution_bounds_surface_motion(world, rng):
    """No capsule end point moves more than step_m between consecutive checked points."""
    robot, _, _, res = world
    assert res.step_m == pytest.approx(0.5 * robot.capsule_radii.min())
    a = rng.uniform(-math.pi, math.pi, (40, 6))
    b = a + rng.uniform(-0.8, 0.8, (40, 6))
    pts, off, m = segment_points(a, b, res, np.ones(6, bool))
    for e in range(len(a)):
        seq = np.vstack([a[e], pts[off[e] : off[e + 1]]])
        caps = robot.capsules(seq)
        # finer samples in between: the motion of every end point per step
        mid = robot.capsules(seq[:-1] + 0.5 * joint_difference(seq[:-1], seq[1:]))
        step = np.maximum(
            np.linalg.norm(mid - caps[:-1], axis=-1).max(axis=(1, 2)),
            np.linalg.norm(caps[1:] - mid, axis=-1).max(axis=(1, 2)),
        )
        assert step.max() <= res.step_m, f"segment {e}: {step.max():.4f} m > {res.step_m}"
    # far finer than OMPL's default of 1 % of the space extent on the shoulder
    assert res.joint_steps_rad[1] < 0.05


def test_lazy_segment_check_equals_full_check(world, rng):
    _, checker, field, res = world
    ev = StateEvaluator(checker, field)
    a = Q_B + rng.normal(0, 0.3, (12, 6))
    b = Q_B + rng.normal(0, 0.9, (12, 6))
    lazy = check_segments(ev, a, b, res, u0=ev.evaluate(a)[1])
    pts, off, _ = segment_points(a, b, res, ev.periodic)
    free, risk = ev.evaluate(pts)
    u0 = ev.evaluate(a)[1]
    for e in range(len(a)):
        sl = slice(off[e], off[e + 1])
        want = admissible_prefix(free[sl], risk[sl], u0[e], ev.tau)
        assert lazy.prefix[e] == want, f"segment {e}"
        k = lazy.prefix[e]
        np.testing.assert_allclose(lazy.risk[sl][:k], risk[sl][:k])


def test_validity_checker_gates_on_risk_and_collision(world):
    robot, checker, field, _ = world
    space = make_ur16e_space(robot)
    ss = og.SimpleSetup(space)
    si = ss.getSpaceInformation()
    vc = ApfValidityChecker(si, checker, field)
    ss.setStateValidityChecker(vc)
    assert si.getStateValidityChecker() is vc
    q = np.vstack([Q_A, Q_B])
    free, risk = vc.evaluate_batch(q)
    assert free.all()
    assert risk[0] >= vc.tau > risk[1], "fixture: start unsafe, goal safe"
    np.testing.assert_array_equal(vc.is_valid_batch(q), [False, True])
    sa, sb = array_to_states(q, si)
    assert not vc.isValid(sa)
    assert vc.isValid(sb)
    assert vc.clearance(sb) == pytest.approx(field.clearance(Q_B)[0])
    with vc.relaxed():
        assert vc.isValid(sa), "relaxed: collision-free is enough (escape start)"
    # in collision: the arm folded into the table
    rng = np.random.default_rng(0)
    cand = rng.uniform(-math.pi, math.pi, (400, 6))
    hit = cand[checker.in_collision(cand)][0]
    assert not vc.is_valid_batch(hit[None])[0]
    vc.set_field(None)
    assert vc.is_valid_batch(q).all()
    assert np.isinf(vc.tau)


def test_motion_validator_batches_the_edge(world):
    robot, checker, field, res = world
    space = make_ur16e_space(robot)
    si = ob.SpaceInformation(space)
    vc = ApfValidityChecker(si, checker, field)
    si.setStateValidityChecker(vc)
    mv = BatchedMotionValidator(si, vc, res)
    si.setMotionValidator(mv)
    si.setup()
    q1 = np.vstack([Q_B, Q_B])
    q2 = np.vstack([Q_SAFE, Q_A])  # a small step away from the person; into the person
    np.testing.assert_array_equal(mv.check_motion_batch(q1, q2), [True, False])
    sa, sb = array_to_states(np.vstack([Q_B, Q_SAFE]), si)
    calls = vc.evaluator.n_calls
    assert si.checkMotion(sa, sb)
    assert vc.evaluator.n_calls - calls <= 4, "one edge = a few batched calls, not one per state"
    # the escape rule: out of the unsafe start only while the risk falls
    assert not mv.check_motion_batch(Q_A[None], Q_SAFE[None])[0], "strict: start is unsafe"
    pts, _, _ = segment_points(Q_A[None], Q_SAFE[None], res, np.ones(6, bool))
    u = field.total(np.vstack([Q_A, pts]))
    k = int(np.argmax(u < vc.tau))
    falling = bool(np.all(np.diff(u[: k + 1]) < 0) and np.all(u[k:] < vc.tau))
    assert mv.check_motion_batch(Q_A[None], Q_SAFE[None], escape=True)[0] == falling


def test_verify_path_finds_collisions_and_risk(world):
    robot, checker, field, _ = world
    q = densify_path(np.vstack([Q_B, Q_B + 0.3]), math.radians(1.0))
    assert np.max(np.abs(np.diff(q, axis=0))) <= math.radians(1.0) + 1e-12
    good = verify_path(np.vstack([Q_B, Q_SAFE]), checker, field)
    assert good.ok
    assert good.min_clearance_m > 0
    into = verify_path(np.vstack([Q_B, Q_A]), checker, field, allow_escape=False)
    assert not into.ok
    assert "U =" in into.reason
    rng = np.random.default_rng(0)
    cand = rng.uniform(-math.pi, math.pi, (400, 6))
    hit = cand[checker.in_collision(cand)][0]
    bad = verify_path(np.vstack([hit, hit]), checker, None)
    assert not bad.ok
    assert "collides" in bad.reason
    # escape: from the unsafe start toward safety is fine when risk never rises
    esc = verify_path(np.vstack([Q_A, Q_A]), checker, field)
    assert not esc.ok, "staying in the unsafe start is not an escape"
    limits = verify_path(np.vstack([Q_B, Q_B]), checker, None, upper=Q_B - 0.1)
    assert not limits.ok
    assert "limits" in limits.reason
