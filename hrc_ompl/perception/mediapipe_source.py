"""MediaPipe Pose as the 2-D detector of a real RGB-D camera (optional extra).

``pip install 'hrc-ompl[mediapipe]'`` installs the ``mediapipe`` wheel, which
ships **no pose model**: download a Pose Landmarker model bundle
(``pose_landmarker_lite.task``, ``_full`` or ``_heavy``) from the MediaPipe
Pose Landmarker page
(https://ai.google.dev/edge/mediapipe/solutions/vision/pose_landmarker) and
pass its path. Without either, :class:`MediaPipeSource` raises a one-line
:class:`~hrc_ompl.errors.OptionalDependencyError` or
:class:`~hrc_ompl.errors.ModelFileError` saying what to do.

The colour image must be registered to the depth image (same size and
intrinsics, as RealSense/Azure Kinect SDKs produce with "align to colour"
or "align to depth").
"""

from __future__ import annotations

import os
from collections.abc import Iterable, Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from hrc_ompl.errors import InputError, ModelFileError, OptionalDependencyError
from hrc_ompl.human import HumanModel
from hrc_ompl.perception.camera import CameraIntrinsics
from hrc_ompl.perception.imu import CameraMount
from hrc_ompl.perception.landmarks import MEDIAPIPE_LANDMARKS
from hrc_ompl.perception.pipeline import (
    PerceptionConfig,
    PerceptionPipeline,
    RGBDFrame,
    SkeletonObservation,
)

__all__ = ["MediaPipeSource", "RGBDImage", "import_mediapipe"]

_INSTALL = (
    "MediaPipeSource needs the optional 'mediapipe' package: "
    "pip install 'hrc-ompl[mediapipe]' (or: pip install mediapipe)"
)
_MODEL_HELP = (
    "download a Pose Landmarker model bundle (pose_landmarker_lite.task, _full or _heavy) from "
    "https://ai.google.dev/edge/mediapipe/solutions/vision/pose_landmarker and pass its path "
    "as model_path"
)


def import_mediapipe() -> Any:
    """Import ``mediapipe`` or raise :class:`OptionalDependencyError` (no traceback chain)."""
    try:
        import mediapipe as mp  # noqa: PLC0415 - optional extra, imported on use
    except ImportError:
        raise OptionalDependencyError(_INSTALL) from None
    return mp


@dataclass(frozen=True)
class RGBDImage:
    """One registered colour + depth capture.

    Attributes
    ----------
    t : float
        Capture time (s).
    rgb : (H, W, 3) uint8 array
        Colour image, RGB order.
    depth : (H, W) array
        Depth registered to ``rgb`` (metres, or raw units with the source's
        ``depth_scale_m``), 0 = no return.
    accel : (N, 3) array or None
        Accelerometer samples since the previous image (IMU axes, m/s^2).
    accel_t : (N,) array or None
        Their times (s).
    """

    t: float
    rgb: NDArray[np.uint8]
    depth: NDArray
    accel: NDArray[np.float64] | None = None
    accel_t: NDArray[np.float64] | None = None


class MediaPipeSource:
    """A :class:`~hrc_ompl.perception.pipeline.PoseSource` running MediaPipe Pose on RGB-D images.

    Parameters
    ----------
    images : iterable of RGBDImage
        The camera stream (any driver; increasing times).
    model_path : path-like
        The Pose Landmarker ``.task`` bundle.
    intrinsics : CameraIntrinsics
        Of the registered images.
    mount : CameraMount
    perception : PerceptionConfig, optional
    human : HumanModel, optional
    depth_scale_m : float, optional
        Metres per raw depth unit (e.g. 0.001 for uint16 millimetres).
    min_detection_confidence, min_presence_confidence, min_tracking_confidence : float
        MediaPipe thresholds.

    Raises
    ------
    OptionalDependencyError
        ``mediapipe`` is not installed (raised at construction).
    ModelFileError
        ``model_path`` does not exist or MediaPipe cannot load it.
    """

    def __init__(
        self,
        images: Iterable[RGBDImage],
        model_path: str | os.PathLike,
        intrinsics: CameraIntrinsics,
        mount: CameraMount,
        *,
        perception: PerceptionConfig | None = None,
        human: HumanModel | None = None,
        depth_scale_m: float | None = None,
        min_detection_confidence: float = 0.5,
        min_presence_confidence: float = 0.5,
        min_tracking_confidence: float = 0.5,
    ) -> None:
        self._mp = import_mediapipe()
        path = Path(model_path)
        if not path.is_file():
            raise ModelFileError(f"MediaPipe pose model {path} not found: {_MODEL_HELP}")
        self.model_path = path
        self.images = images
        self.intrinsics = intrinsics
        self.depth_scale_m = depth_scale_m
        self.pipeline = PerceptionPipeline(intrinsics, mount, config=perception, human=human)
        self._options = {
            "min_pose_detection_confidence": float(min_detection_confidence),
            "min_pose_presence_confidence": float(min_presence_confidence),
            "min_tracking_confidence": float(min_tracking_confidence),
        }

    def _landmarker(self) -> Any:
        mp = self._mp
        vision = mp.tasks.vision
        opts = vision.PoseLandmarkerOptions(
            base_options=mp.tasks.BaseOptions(model_asset_path=str(self.model_path)),
            running_mode=vision.RunningMode.VIDEO,
            num_poses=1,
            **self._options,
        )
        try:
            return vision.PoseLandmarker.create_from_options(opts)
        except (RuntimeError, ValueError, OSError) as exc:
            raise ModelFileError(
                f"MediaPipe could not load pose model {self.model_path}: {exc}; {_MODEL_HELP}"
            ) from None

    def detect(self, landmarker: Any, image: RGBDImage) -> RGBDFrame:
        """Run the detector on one image and build the sensor frame."""
        rgb = np.asarray(image.rgb)
        h, w = self.intrinsics.shape
        if rgb.shape != (h, w, 3) or rgb.dtype != np.uint8:
            raise InputError(
                f"rgb must be a ({h}, {w}, 3) uint8 image registered to the depth, "
                f"got {rgb.dtype} {rgb.shape}"
            )
        depth = np.asarray(image.depth, dtype=np.float64)
        if self.depth_scale_m is not None:
            depth = depth * float(self.depth_scale_m)
        mp = self._mp
        mp_image = mp.Image(image_format=mp.ImageFormat.SRGB, data=np.ascontiguousarray(rgb))
        result = landmarker.detect_for_video(mp_image, int(round(float(image.t) * 1000.0)))
        n = len(MEDIAPIPE_LANDMARKS)
        uv = np.full((n, 2), np.nan)
        vis = np.zeros(n)
        poses = getattr(result, "pose_landmarks", None) or []
        if poses:
            for i, lm in enumerate(poses[0][:n]):
                uv[i] = (lm.x * w, lm.y * h)
                v = getattr(lm, "visibility", None)
                pr = getattr(lm, "presence", None)
                vals = [x for x in (v, pr) if x is not None]
                vis[i] = min(vals) if vals else 1.0
        return RGBDFrame(
            t=float(image.t), landmarks_px=uv, visibility=vis, depth=depth,
            layout="mediapipe33", accel=image.accel, accel_t=image.accel_t,
        )  # fmt: skip

    def __iter__(self) -> Iterator[SkeletonObservation]:
        self.pipeline.reset()
        landmarker = self._landmarker()
        try:
            for image in self.images:
                yield self.pipeline.process(self.detect(landmarker, image))
        finally:
            close = getattr(landmarker, "close", None)
            if close is not None:
                close()
