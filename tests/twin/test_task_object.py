"""The task object in the twin: grasped onto the flange, carried rigidly, released to physics,
and part of the robot for the ground truth while carried."""

from __future__ import annotations

import numpy as np
import pytest

from hrc_ompl.execution.trial import REFERENCE_Q, solve_goal
from hrc_ompl.geometry import capsule_distance_matrix
from hrc_ompl.human import JOINT_INDEX, HumanModel, neutral_pose
from hrc_ompl.timing import time_parameterize
from hrc_ompl.twin import DigitalTwin, HumanMotion, TwinConfig

pytest.importorskip("sapien")

GRASP_M = 0.15  # flange to object centre


@pytest.fixture(scope="module")
def grasped():
    """A twin whose arm holds the default object (at rest on the table) from above."""

    def make():
        twin = DigitalTwin(TwinConfig())
        center = twin.workcell.task_object.pose[:3, 3]
        q = solve_goal(twin.robot, None, center + (0, 0, GRASP_M), REFERENCE_Q)
        twin.set_joint_state(q)
        twin.run_until(0.1)
        return twin, q, center

    return make


def _ik(twin, p, ref):
    return solve_goal(twin.robot, None, np.asarray(p, float), ref)


def test_carried_object_keeps_its_grasp_offset_and_rests_after_release(grasped):
    twin, q_pick, center = grasped()
    offset = twin.attach_object()
    np.testing.assert_allclose(offset[:3, 3], [0, 0, GRASP_M], atol=2e-3)  # tool z points down
    assert twin.object_attached
    assert twin._object_body.kinematic
    # lift 7 cm, swing 45 cm across the table at full speed, hold over the place spot
    q_up = _ik(twin, center + (0, 0, GRASP_M + 0.07), q_pick)
    place = center + (0.0, -0.45, 0.0)
    q_over = _ik(twin, place + (0, 0, GRASP_M + 0.07), q_up)
    traj = time_parameterize(np.stack([q_pick, q_up, q_over]))
    twin.follow(traj)
    n = int(np.ceil((traj.duration_s + 0.2) / twin.config.timestep_s))
    worst, tool_path = 0.0, []
    for _ in range(n):
        twin.step()
        rel = np.linalg.inv(twin.tool_pose()) @ twin.object_pose()
        worst = max(worst, float(np.abs(rel - offset).max()))
        tool_path.append(twin.tool_pose()[:3, 3])
    moved = np.linalg.norm(np.diff(tool_path, axis=0), axis=1).sum()
    assert moved > 0.4, moved
    assert worst < 1e-3, worst  # rigid on the flange at every step (m, and rotation entries)
    assert not twin.truth.env_contact_pairs, twin.truth.env_contact_pairs
    # let go 7 cm above the table: it falls back under physics and stays on the table
    above = twin.object_pose()[:3, 3]
    twin.release_object()
    assert not twin.object_attached
    assert not twin._object_body.kinematic
    twin.run_until(twin.time_s + 0.8)
    end = twin.object_pose()
    rest_z = twin.workcell.table.top_z + twin.workcell.task_object.size[2] / 2
    assert end[2, 3] == pytest.approx(rest_z, abs=2e-3)  # on the table, not through it
    assert np.linalg.norm(end[:2, 3] - above[:2]) < 5e-3  # did not fly off
    assert np.linalg.norm(end[:2, 3] - place[:2]) < 0.01
    assert end[2, 2] > 0.999  # still upright
    assert np.linalg.norm(twin._object_body.linear_velocity) < 1e-2


def test_person_touching_the_carried_object_is_a_contact(grasped):
    twin, q_pick, center = grasped()
    twin.attach_object()
    # carry it up in front of the table edge (kinematic: teleport the arm)
    q_up = _ik(twin, center + (0.1, -0.2, GRASP_M + 0.25), q_pick)
    twin.set_joint_state(q_up)
    twin.step()
    obj = twin.object_pose()[:3, 3]
    assert obj[2] > 0.3
    # a person beyond the table pokes the object with the right forearm
    pose = neutral_pose((1.35, obj[1] + 0.2), yaw=np.pi)
    pose[JOINT_INDEX["RWPS"]] = obj
    pose[JOINT_INDEX["RAEL"]] = obj + (0.28, 0.05, 0.1)
    twin.add_person(HumanMotion(np.repeat(pose[None], 3, axis=0), 10.0))
    gt = twin.step()
    # the arm itself stays clear of the person: only the carried object touches
    segs, radii = HumanModel().capsules(pose)
    arm = capsule_distance_matrix(twin.robot_capsules(), twin.robot.capsule_radii, segs, radii)
    assert arm.min() > 0.02, arm.min()
    assert gt.clearance_m < 0.0
    assert gt.closest_robot_link == "task_object"
    assert gt.closest_capsule == "RAEL-RWPS"
    assert gt.in_contact
    hits = {(c.robot_link, c.other) for c in gt.contacts}
    assert ("task_object", "0/RAEL-RWPS") in hits, hits
    assert all(c.robot_link == "task_object" for c in gt.contacts)
    assert twin.truth.contact_links == ("task_object",)
    # released, the object is no part of the robot any more
    twin.release_object()
    gt = twin.step()
    assert gt.closest_robot_link != "task_object"
    assert not any(c.robot_link == "task_object" for c in gt.contacts)
