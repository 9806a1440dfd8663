"""The twin's numba kernels against the geometry package's capsule distances."""

from __future__ import annotations

import numpy as np
import pytest

from hrc_ompl.geometry import capsule_distance_matrix, segment_segment_closest
from hrc_ompl.twin._kernels import capsule_actor_poses, closest_capsule_pair


def _quat_to_matrix(q):
    w, x, y, z = q
    return np.array(
        [
            [1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)],
            [2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)],
            [2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)],
        ]
    )


def test_closest_pair_matches_capsule_distance_matrix(rng):
    for _ in range(20):
        A = rng.normal(size=(7, 2, 3))
        B = rng.normal(size=(15, 2, 3))
        ra = rng.uniform(0.02, 0.1, 7)
        rb = rng.uniform(0.02, 0.1, 15)
        d, i, j, s, t = closest_capsule_pair(A, ra, B, rb)
        ref = capsule_distance_matrix(A, ra, B, rb)
        assert d == np.min(ref) or abs(d - np.min(ref)) < 1e-12
        assert abs(ref[i, j] - d) < 1e-12
        ref_dist, _, _ = segment_segment_closest(A[i, 0], A[i, 1], B[j, 0], B[j, 1])
        pa = A[i, 0] + s * (A[i, 1] - A[i, 0])
        pb = B[j, 0] + t * (B[j, 1] - B[j, 0])
        assert abs(np.linalg.norm(pa - pb) - float(ref_dist)) < 1e-12


def test_closest_pair_degenerate_segments():
    # points (zero-length capsules = spheres) and parallel segments
    A = np.array([[[0.0, 0, 0], [0.0, 0, 0]], [[0, 0, 0], [1.0, 0, 0]]])
    B = np.array([[[0.0, 1, 0], [1.0, 1, 0]], [[3.0, 0, 0], [3.0, 0, 0]]])
    d, *_ = closest_capsule_pair(A, np.zeros(2), B, np.array([0.1, 0.0]))
    ref = capsule_distance_matrix(A, np.zeros(2), B, np.array([0.1, 0.0]))
    assert abs(d - ref.min()) < 1e-12
    assert abs(d - 0.9) < 1e-12


def test_actor_poses_map_local_x_onto_segments(rng):
    seg = rng.normal(size=(30, 2, 3))
    seg[0, 1] = seg[0, 0] + [-1.0, 0.0, 0.0]  # opposite to +x
    seg[1, 1] = seg[1, 0]  # zero length
    poses = capsule_actor_poses(seg)
    np.testing.assert_allclose(poses[:, :3], seg.mean(axis=1), atol=1e-12)
    for k in range(2, 30):
        R = _quat_to_matrix(poses[k, 3:])
        np.testing.assert_allclose(R @ R.T, np.eye(3), atol=1e-12)
        d = seg[k, 1] - seg[k, 0]
        np.testing.assert_allclose(R[:, 0], d / np.linalg.norm(d), atol=1e-12)
    np.testing.assert_allclose(_quat_to_matrix(poses[0, 3:])[:, 0], [-1.0, 0, 0], atol=1e-12)
    np.testing.assert_allclose(np.linalg.norm(poses[:, 3:], axis=1), 1.0, atol=1e-12)


def test_box_capsule_distances_match_dense_sampling(rng):
    from scipy.spatial.transform import Rotation

    from hrc_ompl.twin._kernels import box_capsule_distances, box_point_closest

    T = np.eye(4)
    T[:3, :3] = Rotation.random(random_state=3).as_matrix()
    T[:3, 3] = (0.1, 0.2, 0.3)
    h = np.array([0.03, 0.03, 0.05])
    B = rng.normal(size=(30, 2, 3)) * 0.15 + T[:3, 3]
    rb = rng.uniform(0.02, 0.06, 30)
    d, t = box_capsule_distances(T, h, B, rb)
    s = np.linspace(0.0, 1.0, 20001)
    for j in range(len(B)):
        pts = B[j, 0] + s[:, None] * (B[j, 1] - B[j, 0])
        loc = (pts - T[:3, 3]) @ T[:3, :3]
        q = np.abs(loc) - h
        sd = np.linalg.norm(np.maximum(q, 0.0), axis=1) + np.minimum(q.max(axis=1), 0.0)
        assert d[j] == pytest.approx(sd.min() - rb[j], abs=1e-6)
        p = B[j, 0] + t[j] * (B[j, 1] - B[j, 0])
        if d[j] + rb[j] > 1e-9:  # outside: the closest box point is at that distance
            gap = np.linalg.norm(box_point_closest(T, h, p) - p)
            assert gap == pytest.approx(d[j] + rb[j], abs=1e-6)
    assert (d < 0).any()
    assert (d > 0).any()
