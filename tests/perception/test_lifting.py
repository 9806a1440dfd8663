"""Round trips through the synthetic camera: accuracy, tilt, occlusion, holes, bad input."""

from __future__ import annotations

import math

import numpy as np
import pytest

from hrc_ompl.errors import InputError
from hrc_ompl.human import JOINT_INDEX, N_JOINTS
from hrc_ompl.perception import (
    BoxOccluder,
    CameraMount,
    CapsuleOccluder,
    DetectorNoise,
    JointStatus,
    LiftConfig,
    PerceptionConfig,
    SyntheticCameraConfig,
    SyntheticPoseSource,
    SyntheticRGBDCamera,
    lift_landmarks,
    reference_skeleton,
)
from hrc_ompl.perception.synthetic import _rodrigues

J = JOINT_INDEX
RAW = PerceptionConfig(filter=None)


def _camera(intrinsics, mount, layout="joints15", **cfg):
    config = SyntheticCameraConfig(layout=layout, **cfg)
    return SyntheticRGBDCamera(intrinsics, mount, config=config, perception=RAW, seed=1)


def _errors(obs, truth):
    return np.linalg.norm(obs.joints - truth, axis=-1)


@pytest.mark.parametrize("layout", ["joints15", "mediapipe33"])
@pytest.mark.parametrize(
    ("position", "target", "pitch_deg"),
    [
        ((3.0, 0.4, 1.6), (0.0, 0.0, 1.0), 0.0),  # in front, slightly above
        ((2.2, -1.8, 2.6), (0.0, 0.0, 0.9), 0.0),  # high corner, looking down ~30 deg
        ((-3.0, 0.3, 1.7), (0.0, 0.0, 1.1), 25.0),  # from behind, image turned 25 deg
    ],
)
def test_round_trip_noise_free_within_1cm(intrinsics, layout, position, target, pitch_deg):
    sk = reference_skeleton(1.8, (0.0, 0.0), facing_rad=math.atan2(position[1], position[0]))
    if position[0] < 0:
        sk = reference_skeleton(1.8, (0.0, 0.0), facing_rad=0.0)  # seen from behind
    mount = CameraMount.looking_at(position, target, pitch_rad=math.radians(pitch_deg))
    # No floor here: on a floor the heel's read-out window also sees the floor
    # continuing under it (about 1 cm of bias, checked separately below).
    cam = _camera(intrinsics, mount, layout, accel_noise_mps2=0.0, floor=False)
    obs = cam.observe(0.0, sk)
    err = _errors(obs, sk)
    assert obs.mask.sum() >= 12, cam.pipeline.last_lift.status  # from behind: 12
    assert np.nanmax(err) < 0.01, np.round(err * 100, 2)
    cam = _camera(intrinsics, mount, layout, accel_noise_mps2=0.0, floor=True)
    err = _errors(cam.observe(0.0, sk), sk)
    assert np.nanmax(err) < 0.02, np.round(err * 100, 2)
    # The lifter knew only position and yaw; the tilt came from the accelerometer.
    assert cam.pipeline.current_mount.roll_rad == pytest.approx(mount.roll_rad, abs=1e-9)


@pytest.mark.parametrize(("height_m", "pitch_deg"), [(2.85, 0.0), (1.0, 30.0), (2.6, -30.0)])
def test_tilted_camera_recovered_from_accelerometer(intrinsics, standing, height_m, pitch_deg):
    # Heights give roll (optical axis elevation) from about -30 to +0 deg; pitch up to 30 deg.
    mount = CameraMount.looking_at(
        (3.2, 0.0, height_m), (0.0, 0.0, 1.0), pitch_rad=math.radians(pitch_deg)
    )
    assert max(abs(mount.roll_rad), abs(mount.pitch_rad)) > math.radians(25)
    cam = SyntheticRGBDCamera(
        intrinsics, mount, config=SyntheticCameraConfig(floor=False), perception=RAW
    )
    # The lifter is told position and yaw only; roll/pitch start at zero.
    assert cam.pipeline.mount.roll_rad == 0.0
    assert cam.pipeline.mount.pitch_rad == 0.0
    for k in range(5):  # a few frames of noisy IMU samples
        obs = cam.observe(0.1 * k, standing)
    est = cam.pipeline.current_mount
    assert est.roll_rad == pytest.approx(mount.roll_rad, abs=math.radians(0.2))
    assert est.pitch_rad == pytest.approx(mount.pitch_rad, abs=math.radians(0.2))
    # As good as lifting with the true tilt (a steep view hides some joints).
    known = SyntheticRGBDCamera(
        intrinsics,
        mount,
        config=SyntheticCameraConfig(floor=False, accel_samples_per_frame=0),
        perception=RAW,
    )
    ref = known.observe(0.0, standing)
    err, err_ref = _errors(obs, standing), _errors(ref, standing)
    assert obs.mask.sum() >= 13
    assert np.array_equal(obs.mask, ref.mask)
    assert np.nanmax(err - err_ref) < 0.005
    assert np.nanmax(err) < 0.025


def _walk(n=30, rate=10.0):
    """A 1.75 m adult walking past the camera at 0.6 m/s, arms swinging."""
    out = []
    axis = np.array([-math.sin(0.5), math.cos(0.5), 0.0])
    for k in range(n):
        t = k / rate
        sk = reference_skeleton(1.75, (0.0, -1.0 + 0.6 * t), facing_rad=0.5)
        for side, sgn in (("L", 1.0), ("R", -1.0)):
            ang = sgn * 0.4 * math.sin(2 * math.pi * 0.8 * t)
            sho = sk[J[f"{side}SHO"]]
            for name in (f"{side}AEL", f"{side}WPS"):
                sk[J[name]] = sho + _rodrigues(sk[J[name]] - sho, axis, ang)
        out.append(sk)
    return np.array(out)


@pytest.mark.parametrize("layout", ["joints15", "mediapipe33"])
def test_round_trip_realistic_noise_within_3cm(intrinsics, layout):
    motion = _walk()
    mount = CameraMount.looking_at((3.0, 0.0, 2.2), (0.0, 0.0, 1.0))
    cam = SyntheticRGBDCamera(
        intrinsics, mount, config=SyntheticCameraConfig.realistic(layout), seed=3
    )
    obs = list(SyntheticPoseSource(cam, motion, 10.0))
    assert [o.t for o in obs] == pytest.approx(np.arange(30) / 10.0)
    err = np.stack([_errors(o, m) for o, m in zip(obs, motion, strict=True)])[3:]
    seen = np.isfinite(err)
    assert seen.mean() > 0.7
    e = err[seen]
    q = np.percentile(e, [50, 90, 100])
    assert q[0] < 0.02, q
    assert q[1] < 0.03, q
    assert e.max() < 0.15  # no gross error ever
    spread = np.stack([o.spread for o in obs])
    assert np.all(spread[np.stack([o.mask for o in obs])] < 0.03)


def test_joints_behind_an_occluder_are_masked(intrinsics, standing, front_mount):
    lower = BoxOccluder((0.9, 0.1, 0.4), (0.2, 1.2, 0.8))  # hides knees and heels
    for report in (True, False):  # honest detector, then one that calls all visible
        cam = _camera(intrinsics, front_mount, detector=DetectorNoise(report_occlusion=report))
        obs = cam.observe(0.0, standing, [lower])
        hidden = [J[n] for n in ("LKNE", "RKNE", "LHEE", "RHEE")]
        assert not obs.mask[hidden].any()
        assert np.isnan(obs.joints[hidden]).all()
        assert obs.mask.sum() == N_JOINTS - 4
        assert np.nanmax(_errors(obs, standing)) < 0.01
        status = cam.pipeline.last_lift.status[hidden]
        want = JointStatus.LOW_VISIBILITY if report else JointStatus.IMPLAUSIBLE
        assert (status == want).all()


def test_hand_read_on_an_occluder_is_masked_not_wrong(intrinsics, standing, front_mount):
    # A box 0.6 m in front of the left hand; the detector still calls it visible.
    hand = standing[J["LWPS"]]
    toward = np.asarray(front_mount.position_m) - hand
    box = BoxOccluder(tuple(hand + 0.3 * toward / np.linalg.norm(toward)), (0.12, 0.12, 0.12))
    cam = _camera(intrinsics, front_mount, detector=DetectorNoise(report_occlusion=False))
    obs = cam.observe(0.0, standing, [box])
    assert not obs.mask[J["LWPS"]]
    assert np.nanmax(_errors(obs, standing)) < 0.01


def test_robot_link_occluder(intrinsics, standing, front_mount):
    # A robot link (capsule) in front of the person's elbows, 0.7 m in front.
    elbows = standing[[J["LAEL"], J["RAEL"]]]
    cam_pos = np.asarray(front_mount.position_m)
    ends = elbows + 0.25 * (cam_pos - elbows)
    link = CapsuleOccluder(ends[None], np.array([0.07]))
    cam = _camera(intrinsics, front_mount)
    obs = cam.observe(0.0, standing, [link])
    assert not obs.mask[[J["LAEL"], J["RAEL"]]].any()
    assert obs.mask[[J["LSHO"], J["RSHO"], J["LKNE"]]].all()
    assert np.nanmax(_errors(obs, standing)) < 0.01


def test_depth_hole_at_a_joint_falls_back_or_masks(intrinsics, standing, front_mount):
    cam = _camera(intrinsics, front_mount, accel_samples_per_frame=0)
    frame = cam.capture(0.0, standing)
    uv = frame.landmarks_px[J["LKNE"]]
    vv, uu = np.mgrid[0:240, 0:320]
    for radius, expect_mask in ((2.5, True), (12.0, False)):
        depth = frame.depth.copy()
        depth[(uu - uv[0]) ** 2 + (vv - uv[1]) ** 2 <= radius**2] = 0.0
        res = lift_landmarks(frame.landmarks_px, frame.visibility, depth, intrinsics, front_mount)
        assert bool(res.mask[J["LKNE"]]) == expect_mask
        if expect_mask:  # the 9x9 fallback window found the knee around the hole
            assert np.linalg.norm(res.joints[J["LKNE"]] - standing[J["LKNE"]]) < 0.02
        else:
            assert res.status[J["LKNE"]] == JointStatus.NO_DEPTH
        # Neighbours are unaffected; nothing is ever a wrong point.
        err = np.linalg.norm(res.joints - standing, axis=-1)
        assert np.nanmax(err) < 0.015


def test_landmarks_outside_the_image_are_masked(intrinsics, front_mount):
    # A person so close and low that feet leave the image.
    sk = reference_skeleton(1.75, (1.6, 0.3), facing_rad=0.0)
    cam = _camera(intrinsics, front_mount, accel_samples_per_frame=0)
    frame = cam.capture(0.0, sk)
    out = ~intrinsics.in_image(frame.landmarks_px)
    assert out.any()
    res = lift_landmarks(frame.landmarks_px, None, frame.depth, intrinsics, front_mount)
    assert (res.status[out] == JointStatus.OUTSIDE_IMAGE).all()
    assert not res.mask[out].any()
    uv = frame.landmarks_px.copy()
    uv[J["LSHO"]] = (-50.0, 10.0)
    uv[J["RSHO"]] = (np.nan, np.nan)
    res = lift_landmarks(uv, None, frame.depth, intrinsics, front_mount)
    assert not res.mask[[J["LSHO"], J["RSHO"]]].any()


def test_bad_input_raises(intrinsics, front_mount):
    uv = np.zeros((15, 2))
    good = np.ones((240, 320))
    with pytest.raises(InputError, match=r"depth must have shape \(\.\.\., 240, 320\)"):
        lift_landmarks(uv, None, np.ones((320, 240)), intrinsics, front_mount)
    with pytest.raises(InputError, match=r"uv must have shape \(\.\.\., 33, 2\)"):
        lift_landmarks(uv, None, good, intrinsics, front_mount, layout="mediapipe33")
    with pytest.raises(InputError, match="visibility"):
        lift_landmarks(uv, np.ones(14), good, intrinsics, front_mount)
    with pytest.raises(InputError, match="mount"):
        lift_landmarks(uv, None, good, intrinsics, (np.eye(2), np.zeros(3)))
    with pytest.raises(InputError, match="surface_correction"):
        LiftConfig(surface_correction="guess")
    with pytest.raises(InputError, match="visibility_threshold"):
        LiftConfig(visibility_threshold=1.5)


def test_batched_lift_matches_per_frame(intrinsics, front_mount, rng):
    cam = _camera(intrinsics, front_mount, accel_samples_per_frame=0)
    sks = [reference_skeleton(1.7, (0.0, y), facing_rad=0.3) for y in (-0.4, 0.0, 0.5)]
    frames = [cam.capture(0.1 * k, s) for k, s in enumerate(sks)]
    uv = np.stack([f.landmarks_px for f in frames])
    depth = np.stack([f.depth for f in frames])
    batch = lift_landmarks(uv, None, depth, intrinsics, front_mount)
    assert batch.joints.shape == (3, 15, 3)
    for k, f in enumerate(frames):
        one = lift_landmarks(f.landmarks_px, None, f.depth, intrinsics, front_mount)
        np.testing.assert_allclose(one.joints, batch.joints[k], atol=1e-12)


def test_numba_plausibility_matches_the_reference(intrinsics, rng, monkeypatch):
    import hrc_ompl.perception.lifting as lifting
    from hrc_ompl.perception import random_pose

    calls = []
    fast = lifting._plausible

    def both(*args):
        a = fast(*args)
        calls.append(bool(np.array_equal(a, lifting._plausible_reference(*args))))
        return a

    monkeypatch.setattr(lifting, "_plausible", both)
    for k in range(12):
        sk = random_pose(rng)
        ang = rng.uniform(-np.pi, np.pi)
        pos = (3.0 * np.cos(ang), 3.0 * np.sin(ang), rng.uniform(1.0, 2.4))
        box = BoxOccluder(tuple(0.5 * np.asarray(pos) + [0, 0, 0.2]), (0.3, 0.3, 0.5))
        cam = SyntheticRGBDCamera(
            intrinsics,
            CameraMount.looking_at(pos, (0.0, 0.0, 1.0)),
            config=SyntheticCameraConfig(
                layout=("joints15", "mediapipe33")[k % 2],
                detector=DetectorNoise(report_occlusion=bool(k % 3)),
            ),
            perception=RAW,
            seed=k,
        )
        cam.observe(0.0, sk, [box])
    assert len(calls) >= 12
    assert all(calls)
