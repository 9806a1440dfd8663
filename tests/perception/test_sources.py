"""Pose sources: observation type, synthetic stream, recordings, the MediaPipe extra."""

from __future__ import annotations

import sys
import types
from pathlib import Path

import numpy as np
import pytest

from hrc_ompl.errors import InputError, ModelFileError, OptionalDependencyError
from hrc_ompl.human import N_JOINTS
from hrc_ompl.perception import (
    BoxOccluder,
    MediaPipeSource,
    PerceptionConfig,
    PoseSource,
    RecordedSource,
    RGBDImage,
    SkeletonObservation,
    SyntheticCameraConfig,
    SyntheticPoseSource,
    SyntheticRGBDCamera,
    read_recording,
    synthesize_landmarks,
    write_recording,
)
from hrc_ompl.perception.camera import camera_to_pixel


def test_observation_validates_and_is_read_only():
    j = np.zeros((N_JOINTS, 3))
    m = np.ones(N_JOINTS, bool)
    m[3] = False
    obs = SkeletonObservation(1.5, j, m)
    assert np.isnan(obs.joints[3]).all()
    assert obs.n_observed == 14
    with pytest.raises(ValueError, match="read-only"):
        obs.joints[0, 0] = 1.0
    bad = j.copy()
    bad[0] = np.nan
    with pytest.raises(InputError, match="not finite"):
        SkeletonObservation(0.0, bad, np.ones(N_JOINTS, bool))
    with pytest.raises(InputError, match="shape"):
        SkeletonObservation(0.0, np.zeros((14, 3)), np.ones(14, bool))


def test_synthetic_source_streams_and_estimator(intrinsics, front_mount, standing):
    motion = np.stack([standing + [0.0, 0.05 * k, 0.0] for k in range(6)])
    cam = SyntheticRGBDCamera(intrinsics, front_mount, seed=0)
    src = SyntheticPoseSource(cam, motion, 10.0, occluders=lambda t: [])
    assert isinstance(src, PoseSource)
    assert len(src) == 6
    obs = list(src)
    assert [round(o.t, 3) for o in obs] == [0.0, 0.1, 0.2, 0.3, 0.4, 0.5]
    assert all(o.mask.sum() >= 14 and o.spread is not None for o in obs)
    assert np.nanmax(np.linalg.norm(obs[-1].joints - motion[-1], axis=1)) < 0.02
    # The twin's estimator form: (t, true pose) -> (pose, mask).
    cam.reset()
    est = cam.pose_estimator(lambda t: [BoxOccluder((1.5, 0.25, 1.05), (0.1, 0.8, 0.3))])
    pose, mask = est(0.0, standing)
    assert pose.shape == (N_JOINTS, 3)
    assert mask.dtype == bool
    assert not mask.all()


@pytest.mark.parametrize("depth_format", ["float32", "uint16_mm"])
def test_recording_round_trip(tmp_path, intrinsics, front_mount, standing, depth_format):
    cam = SyntheticRGBDCamera(
        intrinsics, front_mount, config=SyntheticCameraConfig.realistic(), seed=2
    )
    frames = [cam.capture(0.1 * k, standing + [0.0, 0.03 * k, 0.0]) for k in range(4)]
    gt = np.stack([standing + [0.0, 0.03 * k, 0.0] for k in range(4)])
    path = write_recording(
        tmp_path / "rec.npz", frames, intrinsics, cam.pipeline.mount,
        ground_truth=gt, depth_format=depth_format,
    )  # fmt: skip
    rec = read_recording(path)
    assert len(rec) == 4
    assert rec.layout == "joints15"
    assert rec.intrinsics == intrinsics
    np.testing.assert_allclose(rec.ground_truth, gt)
    replay = list(RecordedSource(path))
    cam.pipeline.reset()
    direct = [cam.pipeline.process(f) for f in frames]
    for a, b in zip(replay, direct, strict=True):
        assert a.t == b.t
        assert np.array_equal(a.mask, b.mask)
        tol = 1e-6 if depth_format == "float32" else 3e-3
        np.testing.assert_allclose(a.joints, b.joints, atol=tol)


def test_recording_errors(tmp_path, intrinsics, front_mount, standing):
    with pytest.raises(ModelFileError, match="does not exist"):
        read_recording(tmp_path / "nope.npz")
    (tmp_path / "junk.npz").write_text("not a zip")
    with pytest.raises(ModelFileError, match="readable"):
        read_recording(tmp_path / "junk.npz")
    cam = SyntheticRGBDCamera(intrinsics, front_mount)
    frames = [cam.capture(0.0, standing), cam.capture(0.1, standing)]
    good = write_recording(tmp_path / "good.npz", frames, intrinsics, front_mount)
    data = dict(np.load(good))
    for key, mutate, msg in [
        ("depth", None, r"lacks key\(s\) \['depth'\]"),
        ("landmarks", lambda a: a[:, :10], "'landmarks' must have shape"),
        ("depth", lambda a: a[:, :100], "'depth' must have shape"),
        ("format", lambda a: np.array("other/9"), "format is 'other/9'"),
        ("t", lambda a: a[::-1], "strictly increasing"),
        ("intrinsics", lambda a: np.array([0.0, 1, 2, 3, 320, 240]), "intrinsics"),
    ]:
        d = dict(data)
        if mutate is None:
            d.pop(key)
        else:
            d[key] = mutate(d[key])
        bad = tmp_path / f"bad_{key}.npz"
        np.savez(bad, **d)
        with pytest.raises(ModelFileError, match=msg):
            read_recording(bad)
    with pytest.raises(InputError, match="empty"):
        write_recording(tmp_path / "x.npz", [], intrinsics, front_mount)


def test_mediapipe_missing_package_is_a_clear_error(monkeypatch, tmp_path, intrinsics, front_mount):
    monkeypatch.setitem(sys.modules, "mediapipe", None)  # import mediapipe -> ImportError
    with pytest.raises(OptionalDependencyError, match=r"pip install 'hrc-ompl\[mediapipe\]'") as ei:
        MediaPipeSource([], tmp_path / "pose.task", intrinsics, front_mount)
    assert ei.value.__cause__ is None
    assert ei.value.__suppress_context__


class _FakeLandmark:
    def __init__(self, x, y):
        self.x, self.y, self.visibility, self.presence = x, y, 0.9, 0.99


def _fake_mediapipe(landmarks_for):
    """A stand-in for the mediapipe Tasks API surface MediaPipeSource uses."""
    mp = types.SimpleNamespace()

    class Landmarker:
        @staticmethod
        def create_from_options(opts):
            assert Path(opts.base_options.model_asset_path).is_file()
            return Landmarker()

        def detect_for_video(self, image, t_ms):
            return types.SimpleNamespace(pose_landmarks=[landmarks_for(t_ms)])

        def close(self):
            pass

    vision = types.SimpleNamespace(
        PoseLandmarker=Landmarker,
        PoseLandmarkerOptions=lambda **kw: types.SimpleNamespace(**kw),
        RunningMode=types.SimpleNamespace(VIDEO="video"),
    )
    mp.tasks = types.SimpleNamespace(
        vision=vision, BaseOptions=lambda **kw: types.SimpleNamespace(**kw)
    )
    mp.Image = lambda image_format, data: data
    mp.ImageFormat = types.SimpleNamespace(SRGB="srgb")
    return mp


def test_mediapipe_source_with_a_stub_detector(
    monkeypatch, tmp_path, intrinsics, front_mount, standing
):
    cam = SyntheticRGBDCamera(
        intrinsics, front_mount, config=SyntheticCameraConfig(accel_samples_per_frame=0)
    )
    depth = cam.capture(0.0, standing).depth
    uv, _ = camera_to_pixel(front_mount.world_to_camera(synthesize_landmarks(standing)), intrinsics)
    norm = [_FakeLandmark(u / intrinsics.width, v / intrinsics.height) for u, v in uv]
    monkeypatch.setitem(sys.modules, "mediapipe", _fake_mediapipe(lambda t: norm))
    with pytest.raises(ModelFileError, match="not found: download a Pose Landmarker"):
        MediaPipeSource([], tmp_path / "missing.task", intrinsics, front_mount)
    model = tmp_path / "pose_landmarker_full.task"
    model.write_bytes(b"stub")
    rgb = np.zeros((*intrinsics.shape, 3), np.uint8)
    images = [RGBDImage(0.1 * k, rgb, depth) for k in range(3)]
    src = MediaPipeSource(
        images, model, intrinsics, front_mount, perception=PerceptionConfig(filter=None)
    )
    obs = list(src)
    assert len(obs) == 3
    err = np.linalg.norm(obs[-1].joints - standing, axis=1)
    assert obs[-1].mask.sum() >= 14
    assert np.nanmax(err) < 0.02
    with pytest.raises(InputError, match="uint8"):
        list(MediaPipeSource([RGBDImage(0.0, rgb[:10], depth)], model, intrinsics, front_mount))
