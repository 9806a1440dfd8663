"""Workcell collision: known colliding/free configurations, self-collision, numba vs python-fcl."""

from __future__ import annotations

import numpy as np
import pytest

from hrc_ompl.errors import InputError
from hrc_ompl.robot import Box, CollisionChecker, UR16e, Workcell
from hrc_ompl.robot import _collision_kernels as ck

fcl = pytest.importorskip("fcl")

#: The arm bent down over the table, wrist pushed into its top (+X side).
Q_INTO_TABLE = np.array([2.792, -0.8, 1.9, -1.1, -np.pi / 2, 0.0])
#: Pan towards -X (no table there), shoulder lifted down: upper arm into the floor.
Q_INTO_FLOOR = np.array([0.0, 0.6, 0.0, 0.0, 0.0, 0.0])
#: Elbow folded back so the wrist lands on the upper arm.
Q_SELF = np.array([0.0, -1.2, 2.7, 0.0, 0.0, 0.0])


@pytest.fixture(scope="module")
def robot():
    return UR16e()


@pytest.fixture(scope="module")
def checker(robot):
    return CollisionChecker(robot)


@pytest.fixture(scope="module")
def fcl_checker(robot):
    return CollisionChecker(robot, backend="fcl")


def _colliding_pairs(chk, q):
    d = chk.pair_distances(q)[0]
    return {names for names, x in zip(chk.pair_names, d, strict=True) if x <= 0.0}


def test_default_cell_layout():
    wc = Workcell()
    names = [b.name for b in wc.obstacles()]
    assert names == ["floor", "table", "task_object"]
    floor, table, obj = wc.obstacles()
    assert floor.top_z == pytest.approx(0.0)
    assert 0.0 < table.top_z < 0.1807, "the table top is below the shoulder"
    assert table.center[0] - table.size[0] / 2 > 0.2, "the table is in front (+X)"
    assert obj.center[2] - obj.size[2] / 2 == pytest.approx(table.top_z), "the object stands on it"
    assert len(Workcell.fenced().walls) == 3


def test_fcl_has_the_urdf_capsules(robot, fcl_checker):
    scene = fcl_checker.fcl_objects(robot.upright)
    caps, geoms = scene.capsules, scene.capsule_geometries
    assert len(caps) == 7
    assert all(isinstance(g, fcl.Capsule) for g in geoms)
    np.testing.assert_allclose([g.radius for g in geoms], robot.capsule_radii)
    length = np.linalg.norm(robot.capsule_local[:, 1] - robot.capsule_local[:, 0], axis=1)
    np.testing.assert_allclose([g.lz for g in geoms], length)
    # FCL places them where our FK does: the capsule axis ends are our segment ends
    seg = robot.capsules(robot.upright)[0]
    for c, g, s in zip(caps, geoms, seg, strict=True):
        z = c.getRotation()[:, 2]
        t = c.getTranslation()
        L = g.lz
        ends = np.array([t - z * L / 2, t + z * L / 2])
        if np.linalg.norm(ends[0] - s[0]) > 1e-9:
            ends = ends[::-1]
        np.testing.assert_allclose(ends, s, atol=1e-12)
    assert [type(g) for g in scene.obstacle_geometries] == [fcl.Box] * 3
    np.testing.assert_allclose(
        [g.side for g in scene.obstacle_geometries], [b.size for b in fcl_checker.obstacles]
    )


def test_excluded_pairs(checker):
    why = {(p.a, p.b): p.reason for p in checker.excluded}
    assert why[("base_link", "floor")] == "touch everywhere"  # the robot stands on the floor
    adjacent = [k for k, v in why.items() if v == "adjacent links"]
    assert len(adjacent) == 6
    assert len(checker.self_pairs) == 21 - 6
    assert ("wrist_1_link", "wrist_3_link") in checker.pair_names


@pytest.mark.parametrize("chk_name", ["checker", "fcl_checker"])
def test_known_configurations(request, robot, chk_name):
    chk = request.getfixturevalue(chk_name)
    q = np.stack([robot.upright, robot.home, Q_INTO_TABLE, Q_INTO_FLOOR])
    np.testing.assert_array_equal(chk.in_collision(q), [False, False, True, True])
    d = chk.distance(q)
    assert np.all(d[:2] > 0.0)
    assert np.all(d[2:] < 0.0)


def test_which_obstacle_is_hit(checker, fcl_checker):
    for chk in (checker, fcl_checker):
        hit = _colliding_pairs(chk, Q_INTO_TABLE)
        assert {b for _, b in hit} == {"table"}, hit
        hit = _colliding_pairs(chk, Q_INTO_FLOOR)
        assert {b for _, b in hit} == {"floor"}, hit


def test_self_collision(robot):
    for backend in ("numba", "fcl"):
        empty = CollisionChecker(robot, Workcell.empty(), backend=backend)
        assert empty.in_collision(Q_SELF)[0]
        assert empty.distance(Q_SELF)[0] < -0.02
        hit = _colliding_pairs(empty, Q_SELF)
        assert ("upper_arm_link", "wrist_3_link") in hit
        no_self = CollisionChecker(robot, Workcell.empty(), backend=backend, self_collision=False)
        assert not no_self.in_collision(Q_SELF)[0]
        assert np.isinf(no_self.distance(Q_SELF)[0])


def test_numba_agrees_with_fcl(robot, checker, fcl_checker, rng):
    q = rng.uniform(-np.pi, np.pi, size=(300, 6))
    d_fast = checker.pair_distances(q)
    d_ref = fcl_checker.pair_distances(q)
    # python-fcl's GJK (libccd) answers distances to about a millimetre; ours are exact
    clear = np.abs(d_fast) > 3e-3
    np.testing.assert_array_equal((d_fast <= 0)[clear], (d_ref <= 0)[clear])
    apart = (d_fast > 0) & (d_ref > 0)
    np.testing.assert_allclose(d_fast[apart], d_ref[apart], atol=3e-3)
    dist = checker.distance(q)
    keep = np.abs(dist) > 3e-3
    np.testing.assert_array_equal(checker.in_collision(q)[keep], fcl_checker.in_collision(q)[keep])
    np.testing.assert_allclose(dist, d_fast.min(axis=1), atol=1e-12)
    assert 0.1 < np.mean(dist <= 0) < 0.95, "a mix of colliding and free samples"


def test_kernels_against_brute_force(rng):
    t = np.linspace(0.0, 1.0, 801)
    for _ in range(30):
        p0, p1, q0, q1 = rng.normal(size=(4, 3)) * 0.3
        if rng.random() < 0.3:
            q1 = q0 + (p1 - p0) * rng.uniform(-1, 1)  # parallel
        if rng.random() < 0.2:
            p1 = p0.copy()  # degenerate
        P = p0 + t[:, None] * (p1 - p0)
        Q = q0 + t[:, None] * (q1 - q0)
        brute = np.sqrt(((P[:, None] - Q[None]) ** 2).sum(-1)).min()
        assert ck.segseg_dist(p0, p1, q0, q1) <= brute + 1e-12
        assert ck.segseg_dist(p0, p1, q0, q1) == pytest.approx(brute, abs=2e-3)
        # capsule vs rotated box: gap = min over segment points of the point-box distance
        box = Box(
            "b",
            tuple(rng.normal(size=3) * 0.2),
            tuple(rng.uniform(0.05, 0.4, 3)),
            tuple(rng.uniform(-np.pi, np.pi, 3)),
        )
        h = np.array(box.size) / 2
        local = (P - box.center) @ box.rotation
        out = np.sqrt((np.maximum(np.abs(local) - h, 0.0) ** 2).sum(-1))
        ins = np.minimum(np.max(np.abs(local) - h, axis=1), 0.0)
        sd = ck.capsule_box_sd(p0, p1, 0.05, box.rotation, np.array(box.center), h)
        assert sd == pytest.approx((out + ins).min() - 0.05, abs=1e-3)


def test_walls_are_checked(robot):
    wall = Box("wall", (0.0, -0.6, 0.5), (2.0, 0.05, 1.0))  # a fence 0.6 m to the robot's -Y side
    toward = np.array([np.pi / 2, -0.3, 0.0, 0.0, 0.0, 0.0])  # arm stretched along -Y
    away = np.array([-np.pi / 2, -0.3, 0.0, 0.0, 0.0, 0.0])  # ... along +Y
    for backend in ("numba", "fcl"):
        chk = CollisionChecker(robot, Workcell(walls=(wall,)), backend=backend)
        np.testing.assert_array_equal(chk.in_collision(np.stack([toward, away])), [True, False])
        assert {b for _, b in _colliding_pairs(chk, toward)} == {"wall"}


def test_bad_arguments(robot, checker):
    with pytest.raises(InputError, match="backend"):
        CollisionChecker(robot, backend="bullet")
    with pytest.raises(InputError, match=r"q must have shape \(6,\) or \(B, 6\), got \(2, 5\)"):
        checker.in_collision(np.zeros((2, 5)))
    with pytest.raises(InputError, match="NaN/inf"):
        checker.distance(np.full(6, np.nan))
    with pytest.raises(InputError, match="size must be > 0"):
        Box("x", (0, 0, 0), (0.1, 0.0, 0.1))
    with pytest.raises(InputError, match="unique"):
        Workcell(walls=(Box("table", (2, 0, 0), (0.1, 0.1, 0.1)),))
