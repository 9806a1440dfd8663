"""The closed loop with the real parts: UR16e, capsule APF, A-RRT*, TOPP-RA (kinematic plant).

The person stands at the table with an arm reaching into the arc the tool
sweeps from home to the pick pose: the no-rescoring baseline passes within
a few centimetres of the hand; the monitor must replan before that.
"""

from __future__ import annotations

import numpy as np
import pytest

from hrc_ompl.execution import Cause, MonitorConfig, MonitorState
from hrc_ompl.execution.trial import TaskSpec, TrialConfig, run_trial
from hrc_ompl.forecast.motion import MotionClip
from hrc_ompl.forecast.procedural import reach
from hrc_ompl.human import JOINT_INDEX
from hrc_ompl.robot import CollisionChecker, UR16e, Workcell

TARGET = np.array([0.62, 0.0, 0.38])
TASK = TaskSpec(pick_m=(0.3, 0.6, 0.35), place_m=(0.3, -0.6, 0.35), approach_m=0.0)


@pytest.fixture(scope="module")
def parts():
    robot = UR16e()
    return robot, CollisionChecker(robot, Workcell())


@pytest.fixture(scope="module")
def reaching_person():
    clip = reach(target=TARGET, start=(1.1, 0.0), seed=0)
    wrist = clip.positions[:, JOINT_INDEX["RWPS"]]
    i = int(np.argmin(np.linalg.norm(wrist - TARGET, axis=1)))
    return MotionClip(np.repeat(clip.positions[i : i + 1], 10, axis=0), 10.0, name="reach_still")


def run(parts, person, monitor, t_max_s=4.0):
    robot, checker = parts
    cfg = TrialConfig(person=person, task=TASK, monitor=monitor, plant="kinematic", t_max_s=t_max_s)
    return run_trial(cfg, seed=0, robot=robot, checker=checker)


def test_person_in_the_path_triggers_a_replan_before_contact(parts, reaching_person):
    blind = run(parts, reaching_person, MonitorConfig(rescore=False, replan=False))
    assert blind.min_clearance_m < 0.05  # the nominal path runs into the hand
    res = run(parts, reaching_person, MonitorConfig(predictor="constant_velocity"))
    assert not res.contact
    assert res.min_clearance_m > 0.2
    first = next(tr for tr in res.transitions if tr["cause"] == Cause.RISK.value)
    assert first["dst"] == MonitorState.HOLD.value
    assert first["t_s"] < 0.2  # the 1 s preview sees it right away
    assert res.replans_committed >= 1
    assert res.nodes_explored_mean > 0
    assert res.plan_latency_max_s < 1.5
    i_min = int(np.argmin(res.log.clearance_m))
    assert res.log.t_s[i_min] > first["t_s"]


def test_static_person_baseline_plans_once_around_the_initial_pose(parts, reaching_person):
    from hrc_ompl.execution.methods import method_config

    res = run(parts, reaching_person, method_config("static_person"), t_max_s=8.0)
    assert res.replans == 0
    assert res.holds == 0
    # the person does not move, so planning around where they were suffices here
    assert not res.contact
