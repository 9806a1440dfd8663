"""Trials on the real robot model: task set-up, the kinematic plant and the SAPIEN twin."""

from __future__ import annotations

import numpy as np
import pytest

from hrc_ompl.errors import InputError
from hrc_ompl.execution import MonitorConfig
from hrc_ompl.execution.methods import METHODS, method_config
from hrc_ompl.execution.trial import (
    TaskSpec,
    TrialConfig,
    build_task,
    run_trial,
    task_workcell,
    walk_by_trial,
)
from hrc_ompl.robot import CollisionChecker, UR16e, Workcell
from hrc_ompl.timing import time_parameterize

CV = MonitorConfig(predictor="constant_velocity")


@pytest.fixture(scope="module")
def robot():
    return UR16e()


@pytest.fixture(scope="module")
def checker(robot):
    return CollisionChecker(robot, task_workcell(TaskSpec()))


def test_task_goals_reach_the_tool_poses(robot, checker):
    task = TaskSpec()
    q0, segs = build_task(task, robot, checker, time_parameterize)
    assert [s.name for s in segs] == ["pick", "place", "home"]
    for seg, (_, p) in zip(segs, task.tool_positions()[1:], strict=True):
        T = robot.tool_pose(seg.goal)[0]
        assert np.allclose(T[:3, 3], p, atol=1e-6)
        assert T[2, 2] == pytest.approx(-1.0, abs=1e-6)  # tool pointing down
        assert not checker.in_collision(seg.nominal.sample_uniform(0.02)[1]).any()
    assert np.allclose(segs[0].nominal.start, q0)
    # the object stands on the table exactly where the gripper holds it at the pick
    obj = task_workcell(task).task_object
    wc = Workcell()
    np.testing.assert_allclose(obj.center, task.object_center(task.pick_m), atol=1e-9)
    assert obj.center[2] - obj.size[2] / 2 == pytest.approx(wc.table.top_z)
    assert obj.size == wc.task_object.size
    # the loaded leg lifts it off the table and sets it down: its bottom stays above the top
    carry = robot.tool_pose(segs[1].nominal.sample_uniform(0.01)[1])[:, :3, 3]
    bottom = carry[:, 2] - task.grasp_offset_m - obj.size[2] / 2
    assert bottom.min() >= wc.table.top_z - 1e-6
    ends = [np.array(p[:2]) for p in (task.pick_m, task.place_m)]
    mid = np.all([np.linalg.norm(carry[:, :2] - e, axis=1) > 0.05 for e in ends], axis=0)
    assert mid.sum() > 10
    assert bottom[mid].min() > wc.table.top_z + 0.05, bottom[mid].min()


def test_kinematic_trial_without_person_is_nominal(robot, checker):
    res = run_trial(
        TrialConfig(monitor=CV, plant="kinematic"), seed=0, robot=robot, checker=checker
    )
    assert res.object_placed
    assert res.object_place_error_m < 1e-6
    assert res.completed
    assert res.replans == 0
    assert res.holds == 0
    assert res.task_time_s == pytest.approx(res.nominal_task_time_s, abs=0.01)
    assert not res.contact
    assert res.tick_misses <= 1


def test_twin_trial_without_person_completes_with_zero_replans(robot, checker):
    task = TaskSpec()
    res = run_trial(TrialConfig(monitor=CV, plant="twin"), seed=0, robot=robot, checker=checker)
    assert res.completed
    assert res.replans == 0
    assert res.holds == 0
    assert res.max_tracking_error_deg < 1.0
    assert res.task_time_s == pytest.approx(res.nominal_task_time_s, abs=0.01)
    assert not res.notes, res.notes  # no workcell contacts, grasp and place fine
    # the object went from the pick to the place target, gripped in the dwells
    assert res.object_placed
    assert res.object_place_error_m < 5e-3, res.object_place_error_m
    g = res.log.extra["gripper"]
    assert g["state"] == "released"
    assert g["grasp_error_m"] < 2e-3
    assert g["max_offset_change_m"] < 1e-3  # rigid on the flange all the way
    summary = res.summary()
    assert summary["object_placed"] is True
    assert summary["object_place_error_m"] == res.object_place_error_m
    # grasp halfway through the pick dwell, release halfway through the place dwell
    ends = g["segment_end_times"]
    assert g["grasp_time_s"] == pytest.approx(ends[0] + task.dwell_s / 2, abs=0.005)
    assert g["release_time_s"] == pytest.approx(ends[1] + task.dwell_s / 2, abs=0.005)


def test_object_rides_through_holds_and_retreats_and_is_placed(robot, checker):
    """Walk-by: the monitor holds (and may replan or back away) with the object in the gripper."""
    cfg = walk_by_trial(monitor=CV, plant="twin", t_max_s=20.0)
    res = run_trial(cfg, seed=0, robot=robot, checker=checker)
    g = res.log.extra["gripper"]
    holds = [
        tr["t_s"]
        for tr in res.transitions
        if tr["dst"] == "hold" and g["grasp_time_s"] < tr["t_s"] < g["release_time_s"]
    ]
    assert holds, res.transitions  # the monitor intervened while the object was carried
    assert res.hold_time_s > 0.1
    assert res.task_time_s > res.nominal_task_time_s + 0.1  # off the nominal timing
    assert not res.contact
    assert res.completed
    assert res.object_placed
    assert res.object_place_error_m < 0.01
    assert g["max_offset_change_m"] < 1e-3


def test_trial_that_ends_early_has_not_placed_the_object(robot, checker):
    res = run_trial(
        TrialConfig(monitor=CV, plant="kinematic", t_max_s=2.5),
        seed=0,
        robot=robot,
        checker=checker,
    )
    assert not res.completed
    assert res.log.extra["gripper"]["state"] == "carrying"
    assert not res.object_placed
    assert res.object_place_error_m > 0.1


def test_methods_are_configuration():
    assert set(METHODS) == {
        "ours",
        "ours_spread",
        "constant_velocity",
        "no_prediction",
        "static_person",
        "rrtconnect",
        "ssm",
        "ours_ssm",
    }
    both = method_config("ours_ssm")
    assert (both.rescore, both.replan, both.ssm_enforce) == (True, True, True)
    ssm = method_config("ssm", tau=30.0)
    assert (ssm.rescore, ssm.replan, ssm.ssm_enforce, ssm.tau) == (False, False, True, 30.0)
    assert method_config("rrtconnect").planner == "rrtconnect"
    assert not method_config("no_prediction").use_prediction
    with pytest.raises(InputError, match="method"):
        method_config("telepathy")


def test_trial_config_validation():
    with pytest.raises(InputError, match="plant"):
        TrialConfig(plant="gazebo")
    with pytest.raises(InputError, match="divide"):
        TrialConfig(timestep_s=0.03)
