"""MediaPipe 33 -> 15 mapping, derived trunk joints, the fast capsule placement."""

from __future__ import annotations

import numpy as np
import pytest

from hrc_ompl.errors import InputError
from hrc_ompl.human import JOINT_INDEX, JOINTS, HumanModel, bone_lengths
from hrc_ompl.perception import (
    MEDIAPIPE_LANDMARKS,
    landmarks_to_joints,
    reference_skeleton,
    synthesize_landmarks,
)
from hrc_ompl.perception._kernels import derive_trunk_kernel
from hrc_ompl.perception.landmarks import JOINT_LANDMARK
from hrc_ompl.perception.lifting import body_capsules
from hrc_ompl.perception.synthetic import random_pose

J = JOINT_INDEX


def test_mapping_indices_follow_mediapipe_names():
    idx = JOINT_LANDMARK["mediapipe33"]
    assert MEDIAPIPE_LANDMARKS[idx[J["LWPS"]]] == "left_wrist"
    assert MEDIAPIPE_LANDMARKS[idx[J["RHEE"]]] == "right_heel"
    assert MEDIAPIPE_LANDMARKS[idx[J["LSHO"]]] == "left_shoulder"
    assert all(idx[J[n]] == -1 for n in ("CLAV", "C7", "L3"))
    assert len(MEDIAPIPE_LANDMARKS) == 33


@pytest.mark.parametrize("facing", [0.0, 1.3, -2.5])
def test_reference_skeleton_is_a_fixed_point_of_the_mapping(facing):
    sk = reference_skeleton(1.8, (0.5, -1.0), facing)
    lm = synthesize_landmarks(sk)
    j, m = landmarks_to_joints(lm, np.ones(33, bool))
    assert m.all()
    np.testing.assert_allclose(j, sk, atol=1e-12)
    assert j[J["CLAV"]] == pytest.approx(0.5 * (sk[J["LSHO"]] + sk[J["RSHO"]]))


def test_derived_joints_need_their_sources():
    lm = synthesize_landmarks(reference_skeleton())
    mask = np.ones(33, bool)
    mask[MEDIAPIPE_LANDMARKS.index("right_shoulder")] = False
    j, m = landmarks_to_joints(lm, mask)
    assert not m[[J["CLAV"], J["C7"], J["L3"], J["RSHO"]]].any()
    assert np.isnan(j[J["C7"]]).all()
    assert m[J["LSHO"]]
    mask[:] = True
    mask[MEDIAPIPE_LANDMARKS.index("left_hip")] = False
    j, m = landmarks_to_joints(lm, mask)
    assert m[J["C7"]]
    assert not m[J["L3"]]


def test_layouts_and_shapes():
    sk = reference_skeleton()
    j, m = landmarks_to_joints(sk, np.ones(15, bool), layout="joints15")
    np.testing.assert_array_equal(j, sk)
    with pytest.raises(InputError, match="layout"):
        landmarks_to_joints(sk, np.ones(15, bool), layout="coco17")
    with pytest.raises(InputError, match="shape"):
        landmarks_to_joints(sk, np.ones(15, bool), layout="mediapipe33")


def test_numba_trunk_matches_numpy(rng):
    for _ in range(5):
        sk = random_pose(rng)
        lm = synthesize_landmarks(sk)
        a, ma = landmarks_to_joints(lm, np.ones(33, bool))
        b, mb = sk.copy(), np.ones(15, bool)
        derive_trunk_kernel(b, mb, np.array([0.0, 0.0, 1.0]), 0.13, 0.16, 0.22)
        np.testing.assert_allclose(b, a, atol=1e-12)
        np.testing.assert_array_equal(mb, ma)


def test_body_capsules_match_human_model(rng):
    hm = HumanModel(scale=1.1)
    sk = np.stack([random_pose(rng) for _ in range(3)])
    sk[1, J["LAEL"]] = np.nan
    seg_a, rad_a = hm.capsules(sk)
    seg_b, rad_b = body_capsules(sk, hm)
    np.testing.assert_allclose(seg_b, seg_a, atol=1e-12)
    placed = np.isfinite(seg_a).all(axis=(-1, -2))  # NaN capsules are never rendered
    assert placed.sum() < placed.size
    np.testing.assert_allclose(rad_b[placed], rad_a[placed])


def test_random_pose_keeps_bone_lengths(rng):
    ref = bone_lengths(reference_skeleton(1.75))
    for _ in range(10):
        p = random_pose(rng, height_range_m=(1.75, 1.75))
        np.testing.assert_allclose(bone_lengths(p), ref, atol=1e-9)
        assert p[:, 2].min() >= 0.05 - 1e-9
    assert len(JOINTS) == 15
