"""Robust depth read-out: holes, silhouettes, flying pixels, occluder edges, bad input."""

from __future__ import annotations

import numpy as np
import pytest

from hrc_ompl.errors import InputError
from hrc_ompl.perception import CameraIntrinsics, DepthReadoutConfig, check_depth_image, read_depth

K = CameraIntrinsics(200.0, 200.0, 31.5, 23.5, 64, 48)


def _wall(d=2.0):
    return np.full(K.shape, d)


def test_plane_is_read_exactly_and_batches():
    img = np.stack([_wall(2.0), _wall(3.5)])
    uv = np.array([[[10.0, 10.0], [40.0, 30.0]], [[5.0, 5.0], [60.0, 40.0]]])
    np.testing.assert_allclose(read_depth(img, uv, K), [[2.0, 2.0], [3.5, 3.5]])


def test_hole_at_joint_falls_back_to_neighbourhood_or_nan():
    img = _wall(2.0)
    yy, xx = np.mgrid[0:48, 0:64]
    img[(yy - 20) ** 2 + (xx - 30) ** 2 <= 3**2] = 0.0  # covers the 5x5 window
    assert read_depth(img, [[30.0, 20.0]], K)[0] == pytest.approx(2.0)
    img[(yy - 20) ** 2 + (xx - 30) ** 2 <= 8**2] = 0.0  # covers the 9x9 fallback too
    assert np.isnan(read_depth(img, [[30.0, 20.0]], K)[0])


def test_silhouette_picks_the_person_not_the_background():
    img = _wall(5.0)
    img[:, :31] = 2.0  # person on the left, landmark on its edge
    # Flying pixels along the edge column.
    img[::2, 31] = 3.7
    d = read_depth(img, [[31.0, 24.0]], K)[0]
    assert d == pytest.approx(2.0)


def test_centre_cluster_wins_over_a_near_occluder_edge():
    img = _wall(3.0)
    img[:, 33:] = 1.5  # an occluder covers the right part of the window only
    assert read_depth(img, [[31.0, 24.0]], K)[0] == pytest.approx(3.0)
    # ... but when it covers the landmark pixel it is what the sensor sees.
    assert read_depth(img, [[34.0, 24.0]], K)[0] == pytest.approx(1.5)


def test_noise_is_averaged_and_speckles_ignored(rng):
    img = 2.5 + 0.01 * rng.standard_normal(K.shape)
    img[rng.random(K.shape) < 0.1] = 0.8  # speckles in front
    d = read_depth(img, rng.uniform([5, 5], [58, 42], size=(30, 2)), K)
    assert np.all(np.abs(d - 2.5) < 0.02)


def test_outside_image_inactive_and_nan_landmarks_are_nan():
    img = _wall(2.0)
    d = read_depth(img, [[-3.0, 5.0], [70.0, 5.0], [np.nan, 3.0], [10.0, 10.0]], K)
    assert np.isnan(d[:3]).all()
    assert d[3] == 2.0
    d = read_depth(img, [[10.0, 10.0], [12.0, 12.0]], K, active=[True, False])
    assert d[0] == 2.0
    assert np.isnan(d[1])


def test_bad_depth_input_raises():
    with pytest.raises(InputError, match=r"\(\.\.\., 48, 64\)"):
        read_depth(np.zeros((64, 48)), [[1.0, 1.0]], K)
    with pytest.raises(InputError, match="numeric"):
        check_depth_image(np.full(K.shape, "a"), K)
    with pytest.raises(InputError, match="same F"):
        read_depth(np.zeros((2, 48, 64)), np.zeros((3, 4, 2)), K)
    mm = np.full(K.shape, 2500, dtype=np.uint16)
    np.testing.assert_allclose(check_depth_image(mm, K, depth_scale_m=0.001), 2.5)


@pytest.mark.parametrize(
    "kwargs",
    [
        {"window_px": 4},
        {"fallback_window_px": 3},
        {"min_cluster_fraction": 0.0},
        {"max_depth_m": 0.05},
    ],
)
def test_config_validation(kwargs):
    with pytest.raises(InputError):
        DepthReadoutConfig(**kwargs)
