"""Procedural motion source: seeded, rigid, plausible, noise and dropped joints."""

from __future__ import annotations

import numpy as np
import pytest

from hrc_ompl.errors import InputError
from hrc_ompl.forecast.data import make_windows, mirror_clip, split_clips, windows
from hrc_ompl.forecast.procedural import (
    Body,
    MotionBuilder,
    add_sensor_noise,
    procedural_dataset,
    random_workcell_clip,
    reach,
    stand,
    walk_by,
)
from hrc_ompl.human import JOINT_INDEX as J
from hrc_ompl.human import bone_lengths


def test_seeded_and_rigid():
    a = random_workcell_clip(15.0, seed=7)
    b = random_workcell_clip(15.0, seed=7)
    np.testing.assert_array_equal(a.positions, b.positions)
    assert not np.allclose(a.positions[:50], random_workcell_clip(15.0, seed=8).positions[:50])
    assert bone_lengths(a.positions).std(axis=0).max() < 1e-9
    assert a.duration_s >= 15.0 - 0.1
    assert np.all(np.isfinite(a.positions))


def test_walk_by_speed_direction_and_floor():
    clip = walk_by((0.0, -3.0), (0.0, 3.0), speed_mps=1.4, height_m=1.8, pause_s=0.5, seed=0)
    root = clip.positions[:, J["L3"]]
    np.testing.assert_allclose(root[0, :2], [0, -3], atol=0.05)
    np.testing.assert_allclose(root[-1, :2], [0, 3], atol=0.05)
    v = np.linalg.norm(np.diff(root[:, :2], axis=0), axis=1) * clip.rate_hz
    assert 1.3 < v.max() < 1.5
    heels = clip.positions[:, [J["LHEE"], J["RHEE"]], 2]
    np.testing.assert_allclose(heels.min(axis=1), 0.0, atol=1e-9)  # one foot on the floor
    assert 0.02 < np.ptp(root[10:-10, 2]) < 0.08  # gait bob, a few cm
    assert 0.57 * 1.8 < np.median(root[:, 2]) < 0.65 * 1.8


def test_reach_gets_the_hand_to_the_target():
    tgt = np.array([0.7, 0.2, 1.0])
    clip = reach(tgt, start=(1.3, 0.0), hand="right", seed=0)
    d = np.linalg.norm(clip.positions[:, J["RWPS"]] - tgt, axis=-1)
    assert d.min() < 0.05
    assert d[0] > 0.3
    assert d[-1] > 0.3


def test_builder_chains_activities():
    mb = MotionBuilder(Body(height_m=1.6), start=(2, 0), heading_rad=np.pi, seed=3)
    clip = (mb.stand(1.0).walk_to((0.5, 0.0), speed_mps=0.8).reach((0.0, 0.0, 0.9))
            .bend(depth_rad=1.0).turn(np.pi).build())  # fmt: skip
    assert [k for k, _ in clip.meta["activities"]] == ["stand", "walk", "reach", "bend", "turn"]
    step = np.linalg.norm(np.diff(clip.positions, axis=0), axis=-1).max()
    assert step * clip.rate_hz < 4.0  # no joint faster than 4 m/s: blends are smooth
    with pytest.raises(InputError, match="hand"):
        mb.reach((0, 0, 1), hand="third")


def test_noise_and_drops():
    clip = stand(10.0, seed=0)
    noisy = add_sensor_noise(clip, noise_m=0.01, drop_rate=0.2, seed=1)
    miss = ~noisy.mask
    assert 0.1 < miss.mean() < 0.3
    assert np.all(np.isnan(noisy.positions[miss]))
    assert np.all(np.isfinite(noisy.positions[~miss]))
    err = (noisy.positions - clip.positions)[~miss]
    assert 0.007 < err.std() < 0.013


def test_windows_and_clip_splits():
    clips = procedural_dataset(5, duration_s=6.0, seed=0)
    h, f, m = windows(clips[0])
    assert h.shape[1:] == (30, 15, 3)
    assert f.shape[1:] == (10, 15, 3)
    np.testing.assert_array_equal(h[1, :-1], h[0, 1:])
    np.testing.assert_array_equal(f[0, 0], clips[0].positions[30])
    tr, va, te = split_clips(clips, (0.6, 0.2, 0.2), seed=0)
    names = [{c.name for c in s} for s in (tr, va, te)]
    assert names[0].isdisjoint(names[1])
    assert names[0].isdisjoint(names[2])
    assert sum(len(s) for s in names) == 5
    ws = make_windows(te)
    assert set(ws.clip_names) == names[2]
    mir = mirror_clip(clips[0])
    np.testing.assert_allclose(bone_lengths(mir.positions), bone_lengths(clips[0].positions))
    assert np.allclose(mir.positions[:, J["LWPS"], 0], -clips[0].positions[:, J["RWPS"], 0])
