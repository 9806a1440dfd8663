"""HumanMotion: a skeleton clip placed in time and space (numpy only, no SAPIEN)."""

from __future__ import annotations

import numpy as np
import pytest

from hrc_ompl.errors import InputError
from hrc_ompl.human import N_JOINTS, neutral_pose
from hrc_ompl.twin import HumanMotion


def walking_clip(n=11, rate=10.0, speed=1.0):
    base = neutral_pose((0.0, 0.0))
    t = np.arange(n) / rate
    return base + np.stack([speed * t, np.zeros(n), np.zeros(n)], axis=1)[:, None, :]


def test_interpolates_between_frames_with_time_offset():
    clip = walking_clip()
    m = HumanMotion(clip, 10.0, start_time_s=2.0)
    np.testing.assert_allclose(m.pose(2.0), clip[0])
    np.testing.assert_allclose(m.pose(2.35), 0.5 * (clip[3] + clip[4]), atol=1e-12)
    assert m.pose(np.array([2.0, 2.5, 3.0])).shape == (3, N_JOINTS, 3)
    np.testing.assert_allclose(m.pose(np.array([2.35]))[0], m.pose(2.35))
    assert m.duration_s == pytest.approx(1.0)
    assert m.end_time_s == pytest.approx(3.0)


def test_holds_before_start_and_after_end_or_loops():
    clip = walking_clip()
    m = HumanMotion(clip, 10.0, start_time_s=1.0)
    np.testing.assert_allclose(m.pose(0.0), clip[0])
    np.testing.assert_allclose(m.pose(10.0), clip[-1])
    np.testing.assert_allclose(m.velocity(0.5), 0.0)
    np.testing.assert_allclose(m.velocity(10.0), 0.0)
    looped = HumanMotion(clip, 10.0, start_time_s=1.0, loop=True)
    np.testing.assert_allclose(looped.pose(1.0 + 1.0 + 0.25), looped.pose(1.25), atol=1e-12)


def test_velocity_is_the_interpolation_slope():
    m = HumanMotion(walking_clip(speed=1.3), 10.0)
    v = m.velocity(0.42)
    np.testing.assert_allclose(v[:, 0], 1.3, atol=1e-9)
    np.testing.assert_allclose(v[:, 1:], 0.0, atol=1e-9)


def test_yaw_then_offset_places_the_clip_in_the_world():
    clip = walking_clip()
    m = HumanMotion(clip, 10.0, yaw_rad=np.pi / 2, offset_m=[1.0, 2.0, 0.0])
    # +x in the clip becomes +y in the world, then shifted
    expected = clip[5] @ np.array([[0, -1, 0], [1, 0, 0], [0, 0, 1.0]]).T + [1.0, 2.0, 0.0]
    np.testing.assert_allclose(m.pose(0.5), expected, atol=1e-12)
    np.testing.assert_allclose(m.velocity(0.5)[:, 1], 1.0, atol=1e-9)


def test_interpolate_any_per_frame_array():
    m = HumanMotion(walking_clip(), 10.0)
    values = np.arange(11.0)[:, None] * np.ones((11, 4))
    np.testing.assert_allclose(m.interpolate(values, 0.25), 2.5)
    assert m.interpolate(values, np.zeros((2, 3))).shape == (2, 3, 4)
    with pytest.raises(InputError, match="11 frames"):
        m.interpolate(values[:5], 0.1)


def test_single_frame_clip_is_static():
    pose = neutral_pose((1.0, 0.0))
    m = HumanMotion(pose[None], 30.0)
    np.testing.assert_allclose(m.pose(5.0), pose)
    np.testing.assert_allclose(m.velocity(5.0), 0.0)


def test_from_clip_duck_typing():
    class Clip:
        positions = walking_clip()
        rate_hz = 10.0
        name = "walker"

    m = HumanMotion.from_clip(Clip(), start_time_s=0.5)
    assert m.name == "walker"
    assert m.start_time_s == 0.5


@pytest.mark.parametrize(
    ("kwargs", "match"),
    [
        ({"positions": np.zeros((3, 14, 3))}, r"\(\.\.\., 15, 3\)"),
        ({"rate_hz": 0.0}, "rate_hz"),
        ({"offset_m": [1.0, 2.0]}, "offset_m"),
        ({"start_time_s": np.nan}, "start_time_s"),
    ],
)
def test_bad_arguments(kwargs, match):
    args = {"positions": walking_clip(), "rate_hz": 10.0} | kwargs
    with pytest.raises(InputError, match=match):
        HumanMotion(**args)


def test_missing_joints_are_refused():
    clip = walking_clip()
    clip[4, 6] = np.nan
    with pytest.raises(InputError, match="NaN/inf joints in 1 frame"):
        HumanMotion(clip, 10.0)
