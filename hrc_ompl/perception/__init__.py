"""Perception front end: RGB-D + IMU -> world-frame 15-joint skeletons.

The same pipeline serves a real camera recording, the twin's synthetic
camera and MediaPipe::

    2-D landmarks (33 MediaPipe or 15 joints) + registered depth + accelerometer
      -> robust depth read-out          (depth.read_depth)
      -> camera points                  (camera.pixel_to_camera: X=(u-cx)D/fx, Y=D, Z=(cy-v)D/fy)
      -> surface -> joint centre        (lifting: capsule-model ray-cast)
      -> world                          (imu: R_z(yaw) R_y(beta) R_x(alpha) P_c + t)
      -> plausibility, 33 -> 15         (lifting, landmarks)
      -> 10 Hz per-joint filter         (filtering: constant-velocity Kalman / One-Euro)
      -> SkeletonObservation(t, joints (15, 3), mask (15,), spread)

Sources (:class:`PoseSource`): :class:`SyntheticPoseSource` /
:class:`SyntheticRGBDCamera` (render a known skeleton with noise, holes,
flying pixels and occluders, then lift it back), :class:`RecordedSource`
(a documented ``.npz``), :class:`MediaPipeSource` (optional extra).

>>> import numpy as np
>>> from hrc_ompl.perception import CameraIntrinsics, pixel_to_camera
>>> K = CameraIntrinsics(200.0, 200.0, 160.0, 120.0, 320, 240)
>>> pixel_to_camera([260.0, 20.0], 2.0, K).round(3).tolist()
[1.0, 2.0, 1.0]
"""

from hrc_ompl.perception.camera import (
    CameraIntrinsics,
    camera_to_pixel,
    pixel_rays,
    pixel_to_camera,
)
from hrc_ompl.perception.depth import DepthReadoutConfig, check_depth_image, read_depth
from hrc_ompl.perception.filtering import (
    JointFilter,
    KalmanFilterConfig,
    KalmanJointFilter,
    LagResult,
    OneEuroFilterConfig,
    OneEuroJointFilter,
    measure_lag,
)
from hrc_ompl.perception.imu import (
    GRAVITY_MPS2,
    CameraMount,
    TiltEstimator,
    simulate_accelerometer,
    tilt_from_accelerometer,
    tilt_rotation,
)
from hrc_ompl.perception.landmarks import (
    MEDIAPIPE_LANDMARKS,
    MappingConfig,
    landmarks_to_joints,
    reference_skeleton,
    synthesize_landmarks,
)
from hrc_ompl.perception.lifting import JointStatus, LiftConfig, LiftResult, lift_landmarks
from hrc_ompl.perception.mediapipe_source import MediaPipeSource, RGBDImage
from hrc_ompl.perception.pipeline import (
    PerceptionConfig,
    PerceptionPipeline,
    PoseSource,
    RGBDFrame,
    SkeletonObservation,
)
from hrc_ompl.perception.recording import (
    RecordedSource,
    Recording,
    read_recording,
    write_recording,
)
from hrc_ompl.perception.render import DepthNoise, apply_depth_noise, render_depth
from hrc_ompl.perception.synthetic import (
    BoxOccluder,
    CapsuleOccluder,
    DetectorNoise,
    SyntheticCameraConfig,
    SyntheticPoseSource,
    SyntheticRGBDCamera,
    random_pose,
)

__all__ = [
    "GRAVITY_MPS2",
    "MEDIAPIPE_LANDMARKS",
    "BoxOccluder",
    "CameraIntrinsics",
    "CameraMount",
    "CapsuleOccluder",
    "DepthNoise",
    "DepthReadoutConfig",
    "DetectorNoise",
    "JointFilter",
    "JointStatus",
    "KalmanFilterConfig",
    "KalmanJointFilter",
    "LagResult",
    "LiftConfig",
    "LiftResult",
    "MappingConfig",
    "MediaPipeSource",
    "OneEuroFilterConfig",
    "OneEuroJointFilter",
    "PerceptionConfig",
    "PerceptionPipeline",
    "PoseSource",
    "RGBDFrame",
    "RGBDImage",
    "RecordedSource",
    "Recording",
    "SkeletonObservation",
    "SyntheticCameraConfig",
    "SyntheticPoseSource",
    "SyntheticRGBDCamera",
    "TiltEstimator",
    "apply_depth_noise",
    "camera_to_pixel",
    "check_depth_image",
    "landmarks_to_joints",
    "lift_landmarks",
    "measure_lag",
    "pixel_rays",
    "pixel_to_camera",
    "random_pose",
    "read_depth",
    "read_recording",
    "reference_skeleton",
    "render_depth",
    "simulate_accelerometer",
    "synthesize_landmarks",
    "tilt_from_accelerometer",
    "tilt_rotation",
    "write_recording",
]
