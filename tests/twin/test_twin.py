"""The SAPIEN twin: geometry matches the models, tracking, human posing, contacts, clearance."""

from __future__ import annotations

import numpy as np
import pytest

from hrc_ompl.geometry import capsule_distance_matrix
from hrc_ompl.human import CAPSULE_NAMES, JOINT_INDEX, neutral_pose
from hrc_ompl.timing import time_parameterize
from hrc_ompl.twin import DigitalTwin, HumanMotion, TwinConfig

pytest.importorskip("sapien")

UPRIGHT = np.array([0.0, -np.pi / 2, 0.0, -np.pi / 2, 0.0, 0.0])
#: A pose with the arm reaching forward over the table.
REACH = np.array([0.0, -1.2, 1.4, -1.8, -np.pi / 2, 0.0])


def _world_capsule(shape, entity_pose):
    """World endpoints of a SAPIEN capsule shape (its axis is the local x axis)."""
    T = entity_pose.to_transformation_matrix() @ shape.get_local_pose().to_transformation_matrix()
    c, x = T[:3, 3], T[:3, 0]
    return np.stack([c - shape.half_length * x, c + shape.half_length * x])


@pytest.fixture(scope="module")
def twin_factory():
    def make(**kwargs):
        return DigitalTwin(TwinConfig(), **kwargs)

    return make


def test_sapien_capsules_match_urdf_model(twin_factory, rng):
    """SAPIEN's x-axis capsules are the URDF's z-axis ones, and FK agrees with the physics."""
    twin = twin_factory(q0=UPRIGHT)
    links = {link.name: link for link in twin.articulation.get_links()}
    for q in rng.uniform(-np.pi, np.pi, (3, 6)):
        twin.set_joint_state(q)
        model = twin.robot.capsules(q)[0]
        for k, name in enumerate(twin.robot.capsule_links):
            (shape,) = links[name].get_collision_shapes()
            seg = _world_capsule(shape, links[name].entity_pose)
            # same axis, either orientation (float32 in SAPIEN)
            err = min(np.abs(seg - model[k]).max(), np.abs(seg[::-1] - model[k]).max())
            assert err < 1e-5, (name, seg, model[k])
            assert shape.radius == pytest.approx(twin.robot.capsule_radii[k], abs=1e-6)


def test_follows_toppra_trajectory_within_one_degree(twin_factory):
    twin = twin_factory(q0=UPRIGHT)
    path = np.array([UPRIGHT, REACH, UPRIGHT + [1.2, 0.3, -0.5, 0.8, 0.9, 1.5], UPRIGHT])
    traj = time_parameterize(path)
    twin.follow(traj)
    twin.run_until(traj.duration_s + 0.2)
    assert traj.duration_s > 2.0
    err_deg = np.rad2deg(twin.truth.max_tracking_error_rad)
    assert np.all(err_deg < 1.0), err_deg
    np.testing.assert_allclose(twin.q, UPRIGHT, atol=np.deg2rad(0.2))
    assert not twin.truth.env_contact_pairs  # no self/workcell contact on this motion
    assert twin.real_time_factor > 0


def _person_actor_segments(twin, index=0):
    person = twin.people[index]
    out = []
    for entity, comp in zip(person.actors, person.components, strict=True):
        (shape,) = comp.get_collision_shapes()
        out.append(_world_capsule(shape, entity.get_pose()))
    return np.array(out)


def test_human_capsules_posed_every_step(twin_factory):
    clip = neutral_pose((1.4, -1.0))[None] + np.linspace(0, 1, 21)[:, None, None] * [0, 2.0, 0]
    twin = twin_factory(q0=UPRIGHT)
    twin.add_person(HumanMotion(clip, 10.0, start_time_s=0.2))
    for t_end in (0.1, 0.9, 2.6):
        twin.run_until(t_end)
        segs, radii = twin.human_capsules()
        actors = _person_actor_segments(twin)
        person = twin.people[0]
        np.testing.assert_allclose(
            actors.mean(axis=1), segs[0].mean(axis=1), atol=2e-5, err_msg=f"t={t_end}"
        )
        for k in range(len(CAPSULE_NAMES)):
            d_model = segs[0, k, 1] - segs[0, k, 0]
            d_actor = actors[k, 1] - actors[k, 0]
            # PhysX lengths are the clip's median bone lengths (constant here)
            assert np.linalg.norm(d_actor) == pytest.approx(person.physx_lengths[k], abs=1e-4)
            cos = d_model @ d_actor / (np.linalg.norm(d_model) * np.linalg.norm(d_actor))
            assert cos > 1 - 1e-6, CAPSULE_NAMES[k]
        # bones sit exactly on the interpolated skeleton
        skel = twin.human_poses()[0]
        np.testing.assert_allclose(segs[0, 4, 1], skel[JOINT_INDEX["LAEL"]], atol=1e-12)
        np.testing.assert_allclose(radii[0], twin.config.human_model.radii, atol=1e-12)
    # walking +y at 1 m/s (2 m in 2 s) between 0.2 s and 2.2 s, standing after
    assert twin.human_velocities(1.0)[0, :, 1] == pytest.approx(1.0)
    np.testing.assert_allclose(twin.human_velocities()[0], 0.0)


def test_clearance_matches_capsule_distances(twin_factory):
    clip = neutral_pose((0.9, -0.9))[None] + np.linspace(0, 1, 11)[:, None, None] * [0, 1.5, 0]
    twin = twin_factory(q0=REACH)
    twin.add_person(HumanMotion(clip, 5.0))
    for t_end in (0.3, 1.0, 1.7):
        gt = twin.run_until(t_end)
        segs, radii = twin.human_capsules()
        ref = capsule_distance_matrix(
            twin.robot.capsules(twin.q)[0], twin.robot.capsule_radii, segs[0], radii[0]
        )
        assert gt.clearance_m == pytest.approx(ref.min(), abs=1e-9)
        assert gt.clearance_m > 0
        # closest surface points are clearance apart
        assert np.linalg.norm(gt.human_point - gt.robot_point) == pytest.approx(
            gt.clearance_m, abs=1e-9
        )
        assert gt.closest_person == 0
        assert gt.closest_robot_link in twin.robot.capsule_links
    assert twin.truth.min_clearance_m <= gt.clearance_m
    assert not twin.truth.contact


def test_contact_detected_when_a_person_is_placed_through_the_arm(twin_factory):
    twin = twin_factory(q0=REACH)
    rob = twin.robot.capsules(REACH)[0]
    k_forearm = twin.robot.capsule_links.index("forearm_link")
    target = rob[k_forearm].mean(axis=0)
    pose = neutral_pose((2.0, 2.0))
    wrist = pose[JOINT_INDEX["RWPS"]]
    elbow = pose[JOINT_INDEX["RAEL"]]
    offset = target - 0.5 * (wrist + elbow)  # the right forearm crosses the robot's forearm
    twin.add_person(HumanMotion(pose[None], 10.0, offset_m=offset))
    gt = twin.step(1)
    # the kinematic person then shoves the (force-limited) arm aside, so check the first step
    assert gt.clearance_m < 0
    assert twin.truth.min_clearance_m < 0
    assert gt.in_contact
    pairs = {(c.robot_link, c.capsule) for c in gt.contacts}
    assert ("forearm_link", "RAEL-RWPS") in pairs, pairs
    assert all(c.person == 0 and c.separation_m <= 1e-3 for c in gt.contacts)
    assert twin.truth.contact
    assert "forearm_link" in twin.truth.contact_links
    assert twin.truth.first_contact_time_s == pytest.approx(twin.config.timestep_s)


def test_task_object_follows_the_tool_when_attached(twin_factory):
    twin = twin_factory(q0=REACH)
    twin.run_until(0.2)  # let the object settle on the table
    z_rest = twin.task_object.get_pose().p[2]
    table_top = twin.workcell.table.top_z
    assert z_rest == pytest.approx(table_top + twin.workcell.task_object.size[2] / 2, abs=3e-3)
    twin.attach_object()
    rel0 = np.linalg.inv(twin.tool_pose()) @ twin.task_object.get_pose().to_transformation_matrix()
    traj = time_parameterize(np.array([REACH, REACH + [0.6, 0.3, -0.3, 0, 0, 0]]))
    twin.follow(traj)
    twin.run_until(twin.time_s + traj.duration_s + 0.1)
    rel1 = np.linalg.inv(twin.tool_pose()) @ twin.task_object.get_pose().to_transformation_matrix()
    np.testing.assert_allclose(rel1, rel0, atol=5e-3)
    twin.release_object()
    twin.run_until(twin.time_s + 0.2)
    assert twin.task_object.get_pose().p[2] < twin.tool_pose()[2, 3]
