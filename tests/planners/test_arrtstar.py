"""A-RRT*: plain entry point, OMPL planner, statuses, determinism, escape, sampler, Benchmark."""

from __future__ import annotations

import math

import numpy as np
import pytest
from ompl import base as ob
from ompl import tools as ot

from hrc_ompl.errors import InputError
from hrc_ompl.human import JOINT_INDEX, neutral_pose
from hrc_ompl.planners import (
    ARRTstar,
    ARRTstarConfig,
    GaussianGoalSampler,
    PlanStatus,
    make_simple_setup,
    plan_joint_path,
    solution_path,
)
from hrc_ompl.planners.core import kernel_threads
from hrc_ompl.risk import RiskField
from hrc_ompl.robot import CollisionChecker, UR16e, Workcell
from hrc_ompl.validity import check_segments, verify_path

# pick (0.55, 0.2, 0.35) and place (0.55, -0.3, 0.35), tool down (closed-form IK)
PICK = np.array([-3.095, -1.307, 1.818, -2.082, -1.571, -1.524])
PLACE = np.array([2.361, -1.226, 1.7, -2.045, -1.571, -2.352])


def _reaching_person(x=1.2, hand=(0.6, 0.0, 0.7)):
    """Standing across the table, right arm stretched over it: blocks the direct motion."""
    p = neutral_pose((x, 0.0), yaw=math.pi)
    sh = p[JOINT_INDEX["RSHO"]]
    d = np.asarray(hand) - sh
    d /= np.linalg.norm(d)
    p[JOINT_INDEX["RAEL"]] = sh + 0.30 * d
    p[JOINT_INDEX["RWPS"]] = sh + 0.58 * d
    return np.repeat(p[None], 11, axis=0)


@pytest.fixture(scope="module")
def world():
    robot = UR16e()
    checker = CollisionChecker(robot, Workcell())
    blocked = RiskField(robot, _reaching_person())
    # close to the arm: the pick configuration is already unsafe (U >= τ)
    close = RiskField(robot, np.repeat(neutral_pose((0.9, 0.3), yaw=math.pi)[None], 11, 0))
    far = RiskField(robot, np.repeat(neutral_pose((2.5, 0.0), yaw=math.pi)[None], 11, 0))
    return robot, checker, blocked, close, far


def _dense_ok(path, world, field, **kw):
    robot, checker = world[0], world[1]
    return verify_path(path, checker, field, lower=robot.lower, upper=robot.upper, **kw)


def test_problem_is_blocked(world):
    from hrc_ompl.planners import resolution_for
    from hrc_ompl.validity import StateEvaluator

    robot, checker, blocked, _, _ = world
    ev = StateEvaluator(checker, blocked)
    u = blocked.total(np.vstack([PICK, PLACE]))
    assert (u < 0.95 * blocked.tau).all(), "start and goal are safe"
    chk = check_segments(ev, PICK[None], PLACE[None], resolution_for(robot))
    assert not chk.complete(0), "the person blocks the straight motion"


def test_plans_around_the_person(world):
    _, _, blocked, _, _ = world
    res = plan_joint_path(PICK, PLACE, blocked, world[1], time_limit_s=1.0, seed=3)
    assert res.ok, res.reason
    np.testing.assert_array_equal(res.path[0], PICK)
    assert np.allclose(np.mod(res.path[-1] - PLACE + math.pi, 2 * math.pi) - math.pi, 0, atol=1e-9)
    assert res.within_limits
    assert len(res.path) >= 3, "a detour has corners"
    check = _dense_ok(res.path, world, blocked)
    assert check.ok, check.reason
    assert check.min_clearance_m > 0.2
    assert res.nodes_explored >= res.nodes_used >= 3
    assert res.cost >= res.length_rad > 0
    assert res.planning_time_s < 1.0
    # the trees, as parent -> child joint-space edges (for the Rerun log)
    e = res.tree_edges
    assert e is not None
    assert e.shape[1:] == (2, 6)
    assert len(e) >= res.nodes_used - 2, "every tree node but the roots has one edge"
    assert np.all(np.abs(e) <= math.pi + 1e-9), "wrapped joint values"
    ends = {tuple(np.round(x, 9)) for x in e.reshape(-1, 6)}
    roots = {tuple(np.round(x, 9)) for x in (PICK, PLACE)}
    assert roots & ends, "a tree grows from the start or the goal"


def test_fixed_seed_is_deterministic(world):
    _, checker, blocked, _, _ = world
    a = plan_joint_path(PICK, PLACE, blocked, checker, time_limit_s=2.0, seed=11)
    b = plan_joint_path(PICK, PLACE, blocked, checker, time_limit_s=2.0, seed=11)
    assert a.ok
    assert b.ok
    np.testing.assert_array_equal(a.path, b.path)
    assert a.nodes_explored == b.nodes_explored


def test_invalid_start_and_goal(world):
    robot, checker, blocked, close, _ = world
    rng = np.random.default_rng(0)
    cand = rng.uniform(-math.pi, math.pi, (400, 6))
    hit = cand[checker.in_collision(cand)][0]
    r = plan_joint_path(hit, PLACE, blocked, checker, time_limit_s=0.5, seed=0)
    assert r.status is PlanStatus.INVALID_START
    assert "collision" in r.reason
    assert r.path is None
    r = plan_joint_path(PLACE, hit, blocked, checker, time_limit_s=0.5, seed=0)
    assert r.status is PlanStatus.INVALID_GOAL
    assert "collision" in r.reason
    r = plan_joint_path(PLACE, PICK, close, checker, time_limit_s=0.5, seed=0)
    assert r.status is PlanStatus.INVALID_GOAL
    assert "unsafe" in r.reason
    r = plan_joint_path(PICK + [9.5, 0, 0, 0, 0, 0], PLACE, blocked, checker, time_limit_s=0.5)
    assert r.status is PlanStatus.INVALID_START
    assert "limits" in r.reason
    poses = _reaching_person()
    poses[3, 5] = np.nan  # a NaN joint without a mask: the person is unknown
    unknown = RiskField(robot, poses)
    r = plan_joint_path(PICK, PLACE, unknown, checker, time_limit_s=0.5)
    assert r.status is PlanStatus.INVALID_START
    assert "unknown" in r.reason


def test_timeout_and_budget(world):
    _, checker, blocked, _, _ = world
    r = plan_joint_path(PICK, PLACE, blocked, checker, time_limit_s=1e-4, seed=0)
    assert r.status is PlanStatus.TIMEOUT
    assert "time limit" in r.reason
    assert not r.ok
    cfg = ARRTstarConfig(max_nodes=3, max_attempts=2, smoothing=False)
    r = plan_joint_path(PICK, PLACE, blocked, checker, cfg, time_limit_s=5.0, seed=0)
    assert r.status is PlanStatus.TIMEOUT
    assert "budget" in r.reason


def test_escape_from_an_unsafe_start(world):
    """U(start) >= τ: edges must lower U strictly until it is below τ (the escape rule)."""
    _, checker, _, close, _ = world
    u0 = close.total(PICK[None])[0]
    assert u0 >= close.tau
    assert not checker.in_collision(PICK[None])[0]
    res = plan_joint_path(PICK, PLACE, close.__class__(world[0], _far_goal_poses()), checker)
    assert res.ok  # sanity: the same query without the person nearby
    res = plan_joint_path(PICK, _safe_goal(world), close, checker, time_limit_s=1.0, seed=0)
    assert res.ok, res.reason
    check = _dense_ok(res.path, world, close)
    assert check.ok, check.reason
    assert check.escape_points > 0, "the path starts inside the unsafe region"
    off = plan_joint_path(PICK, _safe_goal(world), close, checker, ARRTstarConfig(escape=False))
    assert off.status is PlanStatus.INVALID_START
    assert "escape disabled" in off.reason


def _far_goal_poses():
    return np.repeat(neutral_pose((2.5, 0.0), yaw=math.pi)[None], 11, axis=0)


def _safe_goal(world):
    close = world[3]
    assert close.total(PLACE[None])[0] < 0.95 * close.tau
    return PLACE


def test_rrtconnect_through_the_same_checker(world):
    _, checker, _, _, far = world
    res = plan_joint_path(PICK, PLACE, far, checker, time_limit_s=1.0, seed=0, planner="rrtconnect")
    assert res.ok
    assert res.planner == "rrtconnect"
    assert res.tree_edges is None
    np.testing.assert_array_equal(res.path[0], PICK)


def test_arrtstar_in_simple_setup(world):
    _, checker, blocked, _, _ = world
    ss = make_simple_setup(PICK, PLACE, blocked, checker, config=ARRTstarConfig(seed=5))
    planner = ss.getPlanner()
    assert isinstance(planner, ARRTstar)
    status = ss.solve(1.0)
    assert status.getStatus() == ob.PlannerStatus.EXACT_SOLUTION
    path = solution_path(ss, PICK)
    check = _dense_ok(path, world, blocked)
    assert check.ok, check.reason
    assert planner.nodes_explored >= planner.nodes_used >= 2
    data = ob.PlannerData(ss.getSpaceInformation())
    planner.getPlannerData(data)
    trees = planner.last_result.trees
    assert data.numVertices() == sum(len(t.q) for t in trees) <= planner.nodes_explored
    assert data.numEdges() == sum(len(t.q) - 1 for t in trees)
    assert data.numStartVertices() == 1
    assert data.numGoalVertices() == 1
    tags = {data.getVertex(i).getTag() for i in range(data.numVertices())}
    assert tags == {1, 2}, "both trees"
    # OMPL-style settings
    planner.setRange(0.4)
    planner.setGoalBias(0.2)
    planner.setParameter("rewire", True)
    assert planner.getRange() == 0.4
    assert planner.parameters()["goal_bias"] == 0.2
    assert planner.config.rewire
    with pytest.raises(InputError, match="unknown ARRTstar parameter"):
        planner.setParameter("nope", 1)
    ss.clear()
    assert ss.solve(1.0).getStatus() == ob.PlannerStatus.EXACT_SOLUTION, "with rewiring"


def test_ompl_statuses(world):
    _, checker, blocked, close, _ = world
    ss = make_simple_setup(PLACE, PICK, close, checker)  # goal unsafe
    assert ss.solve(0.5).getStatus() == ob.PlannerStatus.INVALID_GOAL
    ss = make_simple_setup(PICK, PLACE, blocked, checker)
    assert ss.solve(1e-4).getStatus() == ob.PlannerStatus.TIMEOUT


@pytest.mark.parametrize("name", ["ARRTstar", "RRTConnect", "RRTstar", "BITstar"])
def test_every_planner_solves_an_easy_problem(world, name):
    _, checker, _, _, far = world
    ss = make_simple_setup(PICK, PLACE, far, checker, planner=name)
    status = ss.solve(0.3)
    assert status.getStatus() == ob.PlannerStatus.EXACT_SOLUTION, f"{name}: {status.asString()}"
    check = _dense_ok(solution_path(ss, PICK), world, far)
    assert check.ok, f"{name}: {check.reason}"


def test_runs_in_ompl_benchmark(world, tmp_path):
    _, checker, blocked, _, _ = world
    ss = make_simple_setup(PICK, PLACE, blocked, checker, planner=None)
    bench = ot.Benchmark(ss, "arrtstar_test")
    bench.addPlanner(ARRTstar(ss.getSpaceInformation(), ARRTstarConfig(seed=1)))
    seen = []
    bench.setPostRunEvent(lambda planner, run: seen.append((planner.nodes_explored, run.to_dict())))
    bench.benchmark(ot.Request(1.0, 4096.0, 2, 0.05, False, False, False))
    log = tmp_path / "bench.log"
    assert bench.saveResultsToFile(str(log))
    text = log.read_text()
    assert "ARRTstar" in text
    assert "solved BOOLEAN" in text
    assert len(seen) == 2
    assert all(props["status ENUM"] == "6" for _, props in seen)
    assert all(n >= 2 for n, _ in seen)
    bench.setPostRunEvent(lambda planner, run: None)


def test_gaussian_goal_sampler(world):
    _, checker, blocked, _, _ = world
    ss = make_simple_setup(PICK, PLACE, blocked, checker, config=ARRTstarConfig(seed=2))
    si = ss.getSpaceInformation()
    sampler = si.allocValidStateSampler()
    assert isinstance(sampler, GaussianGoalSampler)
    q = sampler.sample_batch(200)
    vc = ss.getStateValidityChecker()
    assert vc.is_valid_batch(q).all(), "APF pruning: no sample in collision or with U >= τ"
    exact = np.all(np.abs(q - PLACE) < 1e-12, axis=1).mean()
    assert 0.03 < exact < 0.2, f"about 10 % exact goal samples, got {exact:.2f}"
    near = np.linalg.norm(q - PLACE, axis=1) < 3 * 0.7 * math.sqrt(6)
    assert near.mean() > 0.5, "Gaussian samples cluster around the goal"
    st = si.allocState()
    assert sampler.sample(st)
    assert vc.isValid(st)


def test_config_validation_and_kernel_threads():
    with pytest.raises(InputError, match="goal_bias"):
        ARRTstarConfig(goal_bias=1.5)
    with pytest.raises(InputError, match="max_nodes"):
        ARRTstarConfig(max_nodes=1)
    with pytest.raises(InputError, match="risk_margin"):
        ARRTstarConfig(risk_margin=1.0)
    import numba

    before = numba.get_num_threads()
    with kernel_threads(1):
        assert numba.get_num_threads() == 1
    assert numba.get_num_threads() == before


def test_a_grazing_shortcut_is_resmoothed_not_replanned(world, monkeypatch):
    """When the final check finds a coarse-checked shortcut grazing U = τ between its checked
    points, the tree's own path is smoothed again with every accepted shortcut point
    evaluated — no second search — and the result is still densely admissible."""
    import hrc_ompl.planners.core as core

    _, checker, blocked, _, _ = world
    calls = {"gaps": 0, "complete": 0}
    real_gaps, real_complete = core._check_gaps, core._Planner._complete

    def failing_once(evaluator, dense, drisk, tau_p):
        calls["gaps"] += 1
        d, r, ok = real_gaps(evaluator, dense, drisk, tau_p)
        return d, r, ok and calls["gaps"] > 1  # the first smoothed path "grazes"

    def counting(self, chosen, drisk):
        calls["complete"] += 1
        return real_complete(self, chosen, drisk)

    monkeypatch.setattr(core, "_check_gaps", failing_once)
    monkeypatch.setattr(core._Planner, "_complete", counting)
    res = plan_joint_path(PICK, PLACE, blocked, checker, time_limit_s=2.0, seed=3)
    assert res.ok, res.reason
    assert calls["gaps"] == 3  # smoothed path, the raw tree path, the re-smoothed path
    assert calls["complete"] >= 1  # accepted shortcuts were completed
    assert _dense_ok(res.path, world, blocked).ok
