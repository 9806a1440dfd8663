"""Pinhole model: validation, the paper's pixel -> camera formula, inverse projection."""

from __future__ import annotations

import math

import numpy as np
import pytest

from hrc_ompl.errors import InputError
from hrc_ompl.perception import CameraIntrinsics, camera_to_pixel, pixel_rays, pixel_to_camera


@pytest.mark.parametrize(
    "kwargs",
    [
        {"fx": float("nan")},
        {"fy": float("nan")},
        {"fx": 0.0},
        {"fy": 0.0},
        {"fx": -100.0},
        {"cx": float("inf")},
        {"width": 0},
        {"height": 10.5},
        {"fx": "abc"},
    ],
)
def test_bad_intrinsics_raise(kwargs):
    base = {"fx": 200.0, "fy": 200.0, "cx": 160.0, "cy": 120.0, "width": 320, "height": 240}
    base.update(kwargs)
    with pytest.raises(InputError, match=next(iter(kwargs))):
        CameraIntrinsics(**base)


def test_paper_formula_and_axes():
    k = CameraIntrinsics(200.0, 250.0, 160.0, 120.0, 320, 240)
    # Right of centre -> +X, above centre (smaller v) -> +Z, depth -> +Y.
    p = pixel_to_camera([[260.0, 20.0], [160.0, 120.0]], [2.0, 3.0], k)
    np.testing.assert_allclose(p[0], [(260 - 160) * 2 / 200, 2.0, (120 - 20) * 2 / 250])
    np.testing.assert_allclose(p[1], [0.0, 3.0, 0.0])


def test_round_trip_vectorised_over_frames_and_landmarks(rng):
    k = CameraIntrinsics.from_fov(320, 240, 70.0)
    uv = rng.uniform([0, 0], [319, 239], size=(7, 33, 2))
    d = rng.uniform(0.5, 6.0, size=(7, 33))
    pts = pixel_to_camera(uv, d, k)
    assert pts.shape == (7, 33, 3)
    uv2, d2 = camera_to_pixel(pts, k)
    np.testing.assert_allclose(uv2, uv, atol=1e-9)
    np.testing.assert_allclose(d2, d, atol=1e-12)


def test_missing_depth_and_points_behind_give_nan():
    k = CameraIntrinsics(200.0, 200.0, 160.0, 120.0, 320, 240)
    p = pixel_to_camera([[10.0, 10.0]] * 3, [0.0, np.nan, -1.0], k)
    assert np.isnan(p).all()
    uv, d = camera_to_pixel([[0.0, -1.0, 0.0], [0.0, 0.0, 0.0]], k)
    assert np.isnan(uv).all()
    assert np.isnan(d).all()


def test_from_fov_and_rays():
    k = CameraIntrinsics.from_fov(320, 240, 90.0)
    assert math.isclose(k.fx, 160.0)
    assert k.shape == (240, 320)
    rays = pixel_rays(k)
    assert rays.shape == (240, 320, 3)
    np.testing.assert_allclose(rays[..., 1], 1.0)
    # The ray of a pixel at depth D is that pixel's lifted point.
    np.testing.assert_allclose(2.5 * rays[17, 33], pixel_to_camera([33.0, 17.0], 2.5, k))
    with pytest.raises(InputError, match="hfov_deg"):
        CameraIntrinsics.from_fov(320, 240, 180.0)


def test_in_image_and_array_form():
    k = CameraIntrinsics(200.0, 200.0, 160.0, 120.0, 320, 240)
    inside = k.in_image([[-0.6, 5], [-0.4, 5], [319.4, 239.4], [319.6, 5], [np.nan, 3]])
    assert inside.tolist() == [False, True, True, False, False]
    assert CameraIntrinsics.from_array(k.as_array()) == k
    with pytest.raises(InputError):
        CameraIntrinsics.from_array([1.0, 2.0, 3.0])
