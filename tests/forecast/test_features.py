"""Feature round trip (positions -> bone directions + displacements -> positions)."""

from __future__ import annotations

import numpy as np

from hrc_ompl.forecast.features import (
    N_FEATURES,
    bone_directions,
    decode,
    encode,
    from_heading_frame,
    heading_yaw,
    to_heading_frame,
)
from hrc_ompl.forecast.procedural import walk_by
from hrc_ompl.human import ROOT, bone_lengths


def test_round_trip_is_exact_on_a_rigid_person():
    p = walk_by(seed=3).positions[:40]
    f = encode(p)
    assert f.shape == (40, N_FEATURES)
    back = decode(f, p[0, ROOT], bone_lengths(p[0]))
    np.testing.assert_allclose(back, p, atol=1e-12)


def test_round_trip_with_per_frame_lengths_on_random_points(rng):
    p = rng.normal(size=(3, 20, 15, 3))
    back = decode(encode(p), p[:, 0, ROOT], bone_lengths(p))
    np.testing.assert_allclose(back, p, atol=1e-12)


def test_bone_directions_are_unit_and_displacement_starts_at_zero(rng):
    p = rng.normal(size=(10, 15, 3))
    d, n = bone_directions(p)
    np.testing.assert_allclose(np.linalg.norm(d, axis=-1), 1.0)
    assert np.all(encode(p)[0, 42:] == 0.0)


def test_heading_frame_faces_plus_x_and_inverts(rng):
    clip = walk_by(start=(0, 0), end=(-3, 3), seed=1)  # walking toward (-1, 1)
    h = clip.positions[None, 20:50]
    assert abs(heading_yaw(h[0, -1]) - 3 * np.pi / 4) < 0.35
    canon, origin, R = to_heading_frame(h)
    assert abs(heading_yaw(canon[0, -1])) < 1e-9
    np.testing.assert_allclose(canon[0, -1, ROOT], 0.0, atol=1e-12)
    np.testing.assert_allclose(from_heading_frame(canon, origin, R), h, atol=1e-12)


def test_torch_features_match_numpy(rng):
    import torch

    from hrc_ompl.forecast.model import torch_features, torch_positions_from_bones
    from hrc_ompl.human import BONES

    p = rng.normal(size=(2, 30, 15, 3))
    x, dirs, lengths, _ = torch_features(torch.as_tensor(p), disp_scale_m=1.0)
    np.testing.assert_allclose(x.numpy(), encode(p), atol=1e-12)
    bones = torch.as_tensor(p[..., BONES[:, 1], :] - p[..., BONES[:, 0], :])
    rebuilt = torch_positions_from_bones(torch.as_tensor(p[..., ROOT, :]), bones)
    np.testing.assert_allclose(rebuilt.numpy(), p, atol=1e-12)
