"""Trials on the real robot model: task set-up, the kinematic plant and the SAPIEN twin."""

from __future__ import annotations

import numpy as np
import pytest

from hrc_ompl.errors import InputError
from hrc_ompl.execution import MonitorConfig
from hrc_ompl.execution.methods import METHODS, method_config
from hrc_ompl.execution.trial import TaskSpec, TrialConfig, build_task, run_trial
from hrc_ompl.robot import CollisionChecker, UR16e, Workcell
from hrc_ompl.timing import time_parameterize

CV = MonitorConfig(predictor="constant_velocity")


@pytest.fixture(scope="module")
def robot():
    return UR16e()


@pytest.fixture(scope="module")
def checker(robot):
    return CollisionChecker(robot, Workcell())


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


def test_kinematic_trial_without_person_is_nominal(robot, checker):
    res = run_trial(
        TrialConfig(monitor=CV, plant="kinematic"), seed=0, robot=robot, checker=checker
    )
    assert res.completed
    assert res.replans == 0
    assert res.holds == 0
    assert res.task_time_s == pytest.approx(res.nominal_task_time_s, abs=0.01)
    assert not res.contact
    assert res.tick_misses <= 1


def test_twin_trial_without_person_completes_with_zero_replans(robot, checker):
    res = run_trial(TrialConfig(monitor=CV, plant="twin"), seed=0, robot=robot, checker=checker)
    assert res.completed
    assert res.replans == 0
    assert res.holds == 0
    assert res.max_tracking_error_deg < 1.0
    assert res.task_time_s == pytest.approx(res.nominal_task_time_s, abs=0.01)
    assert not res.notes, res.notes  # no workcell contacts


def test_methods_are_configuration():
    assert set(METHODS) == {
        "ours",
        "ours_spread",
        "constant_velocity",
        "no_prediction",
        "static_person",
        "rrtconnect",
        "ssm",
    }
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
