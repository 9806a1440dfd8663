"""Ray-cast depth rendering and the depth-sensor fault model."""

from __future__ import annotations

import numpy as np
import pytest

from hrc_ompl.errors import InputError
from hrc_ompl.perception import CameraIntrinsics, DepthNoise, apply_depth_noise, render_depth
from hrc_ompl.perception.camera import pixel_rays
from hrc_ompl.perception.render import ray_capsule_depth_reference, rays_capsules_min_depth

K = CameraIntrinsics.from_fov(96, 72, 70.0)


def test_numba_render_matches_numpy_reference(rng):
    seg = np.stack([rng.uniform([-1, 1.0, -1], [1, 4.0, 1], size=(6, 3)) for _ in range(2)], 1)
    seg[0, 1] = seg[0, 0]  # a sphere
    seg[1, 1] = seg[1, 0] + [0.0, 2.0, 0.0]  # along the optical axis
    rad = rng.uniform(0.05, 0.3, 6)
    depth, label = render_depth(K, capsules=(seg, rad))
    rays = pixel_rays(K)
    ref = np.full(K.shape, np.inf)
    lab = np.full(K.shape, -1)
    for k in range(6):
        dk = ray_capsule_depth_reference(rays, seg[k, 0], seg[k, 1], rad[k])
        lab = np.where(dk < ref, k, lab)
        ref = np.minimum(ref, dk)
    assert np.array_equal(np.isfinite(depth), np.isfinite(ref))
    fin = np.isfinite(ref)
    np.testing.assert_allclose(depth[fin], ref[fin], atol=1e-9)
    assert np.mean(label[fin] == lab[fin]) > 0.99
    flat = rays_capsules_min_depth(rays.reshape(1, -1, 3), seg[None], rad[None])[0]
    np.testing.assert_allclose(flat[fin.ravel()], ref[fin], atol=1e-9)


def test_box_and_plane_depth():
    d, lab = render_depth(
        K,
        boxes=(np.array([[0.0, 2.0, 0.0]]), np.eye(3)[None], np.array([[0.3, 0.1, 0.3]])),
        planes=(np.array([[0.0, 0.0, 1.0]]), np.array([-1.2])),
    )
    assert d[36, 48] == pytest.approx(1.9)
    assert lab[36, 48] == 1000
    dz = (K.cy - 71) / K.fy
    assert d[71, 0] == pytest.approx(-1.2 / dz)
    assert lab[71, 0] == 2000
    assert np.isinf(d[0, 0])
    assert lab[0, 0] == -1


def test_nan_capsules_are_skipped_and_bad_boxes_raise():
    d, _ = render_depth(K, capsules=(np.full((1, 2, 3), np.nan), np.array([0.1])))
    assert np.isinf(d).all()
    with pytest.raises(InputError, match="half extents"):
        render_depth(K, boxes=(np.zeros((1, 3)), np.eye(3)[None], np.zeros((1, 3))))


def test_noise_model(rng):
    clean = np.full(K.shape, 3.0)
    clean[:, :40] = np.inf  # no return on the left
    out = apply_depth_noise(clean, DepthNoise(sigma_m=0.01, sigma_per_m2=0.001), rng)
    assert (out[:, :40] == 0).all()
    assert np.std(out[:, 41:]) == pytest.approx(0.01 + 0.009, rel=0.15)
    holes = apply_depth_noise(np.full(K.shape, 2.0), DepthNoise(dropout_fraction=0.2), rng)
    assert 0.15 < np.mean(holes == 0) < 0.25
    fly = np.full(K.shape, 4.0)
    fly[:, :48] = 2.0
    out = apply_depth_noise(fly, DepthNoise(flying_pixel_fraction=1.0), rng)
    changed = out != fly
    assert changed[:, 47:49].all()
    assert not changed[:, :46].any()
    assert not changed[:, 50:].any()
    assert ((out[changed] > 2.0) & (out[changed] < 4.0)).all()
    with pytest.raises(InputError, match="rng"):
        apply_depth_noise(fly, DepthNoise(sigma_m=0.01))
    with pytest.raises(InputError):
        DepthNoise(dropout_fraction=1.0)
