"""Our FK and capsules equal SAPIEN's own kinematics of urdf/ur16e.urdf (physics-only scene)."""

from __future__ import annotations

import numpy as np
import pytest

from hrc_ompl.robot import UR16e
from hrc_ompl.robot.urdf import physics_only_urdf_text

sapien = pytest.importorskip("sapien")


def _rot_angle(Ra, Rb):
    """Angle (rad) of Ra^T Rb, accurate near zero."""
    return 2.0 * np.arcsin(min(1.0, np.linalg.norm(Ra - Rb) / (2.0 * np.sqrt(2.0))))


@pytest.fixture(scope="module")
def robot():
    return UR16e()


@pytest.fixture(scope="module")
def articulation(robot, tmp_path_factory):
    # SAPIEN builds a render material for every <visual>, which needs a GPU:
    # load the same file without visuals (same folder semantics, no meshes here).
    path = tmp_path_factory.mktemp("urdf") / "ur16e_physics.urdf"
    path.write_text(physics_only_urdf_text(robot.urdf_path))
    scene = sapien.Scene([sapien.physx.PhysxCpuSystem()])
    loader = scene.create_urdf_loader()
    loader.fix_root_link = True
    art = loader.load(str(path))
    return scene, art


def test_same_links_and_joints(robot, articulation):
    _, art = articulation
    assert [link.name for link in art.get_links()] == list(robot.link_names)
    assert [j.name for j in art.get_active_joints()] == list(robot.joint_names)
    for j, lo, hi in zip(art.get_active_joints(), robot.lower, robot.upper, strict=True):
        np.testing.assert_allclose(j.get_limits()[0], [lo, hi], rtol=1e-6)


def test_link_poses_equal_sapien(robot, articulation, rng):
    _, art = articulation
    links = art.get_links()
    # SAPIEN holds joint positions in float32: evaluate ours at exactly the
    # configuration SAPIEN stores, so the test measures kinematics, not rounding.
    q = rng.uniform(-2 * np.pi, 2 * np.pi, size=(100, 6)).astype(np.float32)
    worst_p = worst_r = 0.0
    for qq in q:
        art.set_qpos(qq)
        held = np.asarray(art.get_qpos(), dtype=np.float64)
        np.testing.assert_array_equal(held, qq.astype(np.float64))
        for link, T in zip(links, robot.link_poses(held)[0], strict=True):
            S = link.entity_pose.to_transformation_matrix()
            worst_p = max(worst_p, float(np.linalg.norm(S[:3, 3] - T[:3, 3])))
            worst_r = max(worst_r, _rot_angle(S[:3, :3], T[:3, :3]))
    # SAPIEN computes and stores poses in float32: ~1e-7 is its resolution here
    assert worst_p < 1e-6, f"position error {worst_p:.3g} m"
    assert worst_r < 1e-6, f"rotation error {worst_r:.3g} rad"


def test_sapien_loaded_the_capsules(robot, articulation, rng):
    """SAPIEN really took the <capsule> shapes: count, radii, lengths and placement."""
    _, art = articulation
    links = {link.name: link for link in art.get_links()}
    shapes = []
    for name in robot.capsule_links:
        got = links[name].get_collision_shapes()
        assert len(got) == 1, f"{name}: {len(got)} collision shapes"
        assert type(got[0]).__name__ == "PhysxCollisionShapeCapsule"
        shapes.append(got[0])
    assert sum(len(lk.get_collision_shapes()) for lk in links.values()) == 7
    np.testing.assert_allclose([s.radius for s in shapes], robot.capsule_radii, rtol=1e-6)
    half = 0.5 * np.linalg.norm(robot.capsule_local[:, 1] - robot.capsule_local[:, 0], axis=1)
    np.testing.assert_allclose([s.half_length for s in shapes], half, rtol=1e-6)
    # SAPIEN/PhysX capsules lie along their local x axis: the end points must match ours
    q = rng.uniform(-np.pi, np.pi, size=6)
    art.set_qpos(q.astype(np.float32))
    caps = robot.capsules(q)[0]
    for c, (name, s) in enumerate(zip(robot.capsule_links, shapes, strict=True)):
        T = (
            links[name].entity_pose.to_transformation_matrix()
            @ s.local_pose.to_transformation_matrix()
        )
        ends = T[:3, 3] + np.outer([-s.half_length, s.half_length], T[:3, 0])
        if np.linalg.norm(ends[0] - caps[c, 0]) > np.linalg.norm(ends[1] - caps[c, 0]):
            ends = ends[::-1]
        np.testing.assert_allclose(ends, caps[c], atol=1e-6)
