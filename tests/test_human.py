"""The skeleton tree, the capsule model and the missing-joint policy."""

from __future__ import annotations

import numpy as np
import pytest

from hrc_ompl.errors import InputError
from hrc_ompl.human import (
    BONES,
    CAPSULE_NAMES,
    HEAD_CAPSULE,
    JOINT_INDEX,
    MAX_BONE_LENGTHS_M,
    N_CAPSULES,
    ROOT,
    HumanModel,
    bone_lengths,
    bone_vectors,
    fill_missing,
    neutral_pose,
    positions_from_bones,
)
from hrc_ompl.risk._geom import point_segment_distance

WRIST = JOINT_INDEX["RWPS"]
ELBOW = JOINT_INDEX["RAEL"]
FOREARM = 7  # bone RAEL-RWPS


def _inside(point, seg, radius, tol=1e-9):
    return point_segment_distance(point, seg[0], seg[1]) <= radius + tol


def test_bones_round_trip(rng):
    p = neutral_pose() + rng.normal(0, 0.02, (15, 3))
    again = positions_from_bones(p[ROOT], bone_vectors(p))
    np.testing.assert_allclose(again, p, atol=1e-12)
    assert bone_lengths(p).shape == (14,)


def test_model_defaults_and_validation():
    m = HumanModel()
    assert m.radii.shape == (N_CAPSULES,) == (15,)
    assert len(CAPSULE_NAMES) == 15
    assert CAPSULE_NAMES[HEAD_CAPSULE] == "head"
    assert np.all(m.radii > 0.03)
    assert np.all(m.radii < 0.2)
    np.testing.assert_allclose(HumanModel(scale=1.2).radii, 1.2 * m.radii)
    with pytest.raises(InputError, match="forearm_radius_m"):
        HumanModel(forearm_radius_m=-0.01)
    with pytest.raises(ValueError, match="scale"):
        HumanModel(scale=0.0)


def test_capsules_shapes_and_batching():
    m = HumanModel()
    seq = np.stack([neutral_pose((0.1 * i, 0.0)) for i in range(4)])
    seg, rad = m.capsules(seq)
    assert seg.shape == (4, 15, 2, 3)
    assert rad.shape == (4, 15)
    one_seg, one_rad = m.capsules(seq[2])
    np.testing.assert_allclose(one_seg, seg[2])
    np.testing.assert_allclose(one_rad, rad[2])
    np.testing.assert_allclose(seg[:, :14, 0], seq[:, BONES[:, 0]])
    with pytest.raises(InputError, match="skeleton"):
        m.capsules(np.zeros((14, 3)))


def test_head_sits_above_c7_and_covers_the_top_of_the_head():
    m = HumanModel()
    p = neutral_pose()
    seg, rad = m.capsules(p)
    c7 = p[JOINT_INDEX["C7"]]
    head = seg[HEAD_CAPSULE]
    assert np.all(head[:, 2] > c7[2])
    spine = (c7 - p[ROOT]) / np.linalg.norm(c7 - p[ROOT])
    top = c7 + 0.24 * spine  # 1.75 m adult: vertex ~0.25 m above C7
    assert _inside(top, head, rad[HEAD_CAPSULE])
    assert not _inside(c7 + 0.40 * spine, head, rad[HEAD_CAPSULE])
    # a tilted spine tilts the head with it
    bent = p.copy()
    bent[JOINT_INDEX["C7"]] += [0.3, 0.0, -0.1]
    seg_b, _ = m.capsules(bent)
    assert seg_b[HEAD_CAPSULE, 1, 0] > seg[HEAD_CAPSULE, 1, 0] + 0.3


def test_forearm_capsule_covers_the_hand():
    m = HumanModel()
    p = neutral_pose()
    seg, rad = m.capsules(p)
    d = p[WRIST] - p[ELBOW]
    fingertip_ish = p[WRIST] + 0.09 * d / np.linalg.norm(d)
    assert _inside(fingertip_ish, seg[FOREARM], rad[FOREARM])


def test_spread_inflates_by_k_sigma_of_the_worse_endpoint():
    m = HumanModel(hand_length_m=0.0)
    p = neutral_pose()
    sp = np.zeros(15)
    sp[WRIST] = 0.05
    _, base = m.capsules(p)
    _, rad = m.capsules(p, sp, k_sigma=2.0)
    assert rad[FOREARM] == pytest.approx(base[FOREARM] + 0.10)
    untouched = [k for k in range(14) if WRIST not in BONES[k]]
    np.testing.assert_allclose(rad[untouched], base[untouched])
    with pytest.raises(InputError, match="spread"):
        m.capsules(p, -sp)
    with pytest.raises(InputError, match="spread"):
        m.capsules(p, np.zeros(14))


def _occluded_wrist(age_frames, n=6):
    seq = np.stack([neutral_pose((0.05 * i, 0.0)) for i in range(n)])
    mask = np.ones((n, 15), bool)
    mask[n - age_frames :, WRIST] = False
    seq[~mask] = np.nan
    return seq, mask


def test_occluded_wrist_time_bound_fills_from_last_seen():
    seq, mask = _occluded_wrist(age_frames=1)
    out = fill_missing(seq, mask, times_s=0.1 * np.arange(6))
    assert out.known.all()
    np.testing.assert_allclose(out.positions[-1, WRIST], seq[-2, WRIST])
    assert out.extra_m[-1, WRIST] == pytest.approx(2.0 * 0.1)  # ISO 13855 speed x age
    assert np.all(out.extra_m[-1, np.arange(15) != WRIST] == 0)
    assert np.all(np.isfinite(out.positions))


def test_occluded_wrist_tree_bound_when_tighter():
    seq, mask = _occluded_wrist(age_frames=4)
    out = fill_missing(seq, mask, times_s=0.1 * np.arange(6))
    # 2 m/s x 0.4 s = 0.8 m exceeds the forearm bound: fill from the elbow.
    assert out.extra_m[-1, WRIST] == pytest.approx(MAX_BONE_LENGTHS_M[FOREARM])
    np.testing.assert_allclose(out.positions[-1, WRIST], seq[-1, ELBOW])


@pytest.mark.parametrize("age_frames", [1, 2, 4])
def test_occluded_wrist_inflates_its_capsule_to_contain_the_truth(age_frames):
    truth = np.stack([neutral_pose((0.05 * i, 0.0)) for i in range(6)])
    seq, mask = _occluded_wrist(age_frames)
    out = fill_missing(seq, mask, times_s=0.1 * np.arange(6))
    m = HumanModel()
    _, nominal = m.capsules(out.positions[-1])
    seg, inflated = m.capsules(out.positions[-1], extra_m=out.extra_m[-1])
    assert inflated[FOREARM] >= nominal[FOREARM] + 0.19
    assert inflated[0] == nominal[0]
    true_seg, true_rad = m.capsules(truth[-1])
    for s in np.linspace(0.0, 1.0, 11):  # the true forearm + hand axis lies inside
        point = true_seg[FOREARM, 0] + s * (true_seg[FOREARM, 1] - true_seg[FOREARM, 0])
        assert _inside(point, seg[FOREARM], inflated[FOREARM] - true_rad[FOREARM])


def test_all_missing_is_unknown_and_nan_with_mask_true_is_not_trusted():
    seq = np.full((3, 15, 3), np.nan)
    out = fill_missing(seq, np.zeros((3, 15), bool))
    assert not out.known.any()
    assert np.all(np.isinf(out.extra_m))
    p = neutral_pose()[None].repeat(2, 0)
    p[1, WRIST] = np.nan
    out = fill_missing(p, np.ones((2, 15), bool))  # mask claims observed
    assert not out.observed[1, WRIST]
    assert out.extra_m[1, WRIST] == pytest.approx(0.2)


def test_policy_is_sound_for_speed_bounded_motion(rng):
    """Random motion no faster than 2 m/s: the truth is always within the bound."""
    n = 20
    # body translation <= 0.1 m per 0.1 s frame plus joint jitter <= 0.02 m:
    # every joint moves <= 1.4 m/s, and bones stay within their bounds.
    walk = np.cumsum(rng.uniform(-0.057, 0.057, (n, 1, 3)), axis=0)
    jitter = rng.uniform(-0.0115, 0.0115, (n, 15, 3))
    true = neutral_pose()[None] + walk + jitter
    assert np.all(np.linalg.norm(np.diff(true, axis=0), axis=-1) <= 0.2)
    assert np.all(bone_lengths(true) <= MAX_BONE_LENGTHS_M)
    for direction in ("past", "nearest"):
        mask = rng.random((n, 15)) > 0.6
        mask[0] = True
        seen = np.where(mask[..., None], true, np.nan)
        out = fill_missing(seen, mask, times_s=0.1 * np.arange(n), direction=direction)
        err = np.linalg.norm(out.positions - true, axis=-1)
        assert np.all(err <= out.extra_m + 1e-9), direction


def test_fill_missing_bad_input():
    p = neutral_pose()[None].repeat(3, 0)
    with pytest.raises(InputError, match="mask"):
        fill_missing(p, np.ones((2, 15), bool))
    with pytest.raises(InputError, match="times_s"):
        fill_missing(p, None, times_s=[0.0, 0.2, 0.1])
    with pytest.raises(InputError, match="direction"):
        fill_missing(p, None, direction="future")
    with pytest.raises(InputError, match="at least one frame"):
        fill_missing(np.zeros((0, 15, 3)))
