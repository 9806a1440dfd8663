"""Recorded RGB-D + IMU sessions: a documented ``.npz`` format, writer, reader, source.

Format ``hrc_ompl.perception.recording/1`` (one ``numpy.savez_compressed``
file; ``T`` frames, ``L`` landmarks, ``N`` IMU samples):

==================  ==============  ==================================================
key                 shape / dtype   meaning
==================  ==============  ==================================================
``format``          str             ``"hrc_ompl.perception.recording/1"``
``t``               (T,) float64    frame capture times (s), strictly increasing
``layout``          str             ``"mediapipe33"`` or ``"joints15"``
``landmarks``       (T, L, 3)       per landmark ``(u px, v px, visibility in [0, 1])``;
                                    ``u, v`` NaN = not detected
``depth``           (T, H, W)       depth registered to the landmark image: float32
                                    metres, or uint16 with ``depth_scale_m``; 0 = none
``depth_scale_m``   () float64      metres per raw unit (only for integer depth)
``intrinsics``      (6,) float64    ``[fx, fy, cx, cy, width, height]`` (pixels)
``mount_position``  (3,) float64    camera centre in the world frame (m)
``mount_yaw``       () float64      camera yaw about world +Z (rad)
``mount_tilt``      (2,) float64    roll, pitch (rad) used when there is no IMU
``imu_to_camera``   (3, 3) float64  optional: IMU axes -> camera axes rotation
``accel``           (N, 3) float64  optional: accelerometer samples, IMU axes (m/s^2)
``accel_t``         (N,) float64    their times (s), required with ``accel``
``ground_truth``    (T, 15, 3)      optional: true world joints (m) for evaluation
==================  ==============  ==================================================

Camera axes are the package's (X right, Y forward, Z up; see
:mod:`hrc_ompl.perception.camera`); the accelerometer reads +g upwards at
rest (:mod:`hrc_ompl.perception.imu`). A recording from a real camera needs
its landmarks from a 2-D detector run on the colour image registered to the
depth image.
"""

from __future__ import annotations

import os
from collections.abc import Iterator, Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from numpy.typing import ArrayLike, NDArray

from hrc_ompl.errors import InputError, ModelFileError
from hrc_ompl.human import N_JOINTS, HumanModel
from hrc_ompl.perception.camera import CameraIntrinsics
from hrc_ompl.perception.imu import CameraMount
from hrc_ompl.perception.landmarks import LAYOUTS
from hrc_ompl.perception.pipeline import (
    PerceptionConfig,
    PerceptionPipeline,
    RGBDFrame,
    SkeletonObservation,
)

__all__ = ["FORMAT", "RecordedSource", "Recording", "read_recording", "write_recording"]

#: Format tag written into every recording.
FORMAT = "hrc_ompl.perception.recording/1"
_REQUIRED = ("format", "t", "layout", "landmarks", "depth", "intrinsics", "mount_position")


@dataclass(frozen=True)
class Recording:
    """A recording in memory (see the module docstring for the fields)."""

    t: NDArray[np.float64]
    layout: str
    landmarks: NDArray[np.float64]
    depth: NDArray
    intrinsics: CameraIntrinsics
    mount: CameraMount
    depth_scale_m: float | None = None
    accel: NDArray[np.float64] | None = None
    accel_t: NDArray[np.float64] | None = None
    ground_truth: NDArray[np.float64] | None = None

    def __len__(self) -> int:
        return int(self.t.shape[0])

    def frames(self) -> Iterator[RGBDFrame]:
        """The frames, each with the IMU samples since the previous frame."""
        prev = -np.inf
        for k in range(len(self)):
            acc = acc_t = None
            if self.accel is not None and self.accel_t is not None:
                sel = (self.accel_t > prev) & (self.accel_t <= self.t[k])
                if sel.any():
                    acc, acc_t = self.accel[sel], self.accel_t[sel]
            d = self.depth[k].astype(np.float64)
            if self.depth_scale_m:
                d = d * self.depth_scale_m
            yield RGBDFrame(
                t=float(self.t[k]),
                landmarks_px=self.landmarks[k, :, :2],
                visibility=self.landmarks[k, :, 2],
                depth=d,
                layout=self.layout,
                accel=acc,
                accel_t=acc_t,
            )
            prev = self.t[k]


def write_recording(
    path: str | os.PathLike,
    frames: Sequence[RGBDFrame],
    intrinsics: CameraIntrinsics,
    mount: CameraMount,
    *,
    ground_truth: ArrayLike | None = None,
    depth_format: str = "float32",
) -> Path:
    """Write frames (e.g. :meth:`SyntheticRGBDCamera.capture` output) to a recording.

    Parameters
    ----------
    path : path-like
        Output ``.npz`` file (parent folders are created).
    frames : sequence of RGBDFrame
        Same layout, increasing times, images of the intrinsics' size.
    intrinsics : CameraIntrinsics
    mount : CameraMount
        Position, yaw and (fallback) tilt of the camera.
    ground_truth : (T, 15, 3) array, optional
    depth_format : str
        ``"float32"`` metres or ``"uint16_mm"`` (millimetres, 0 = none).

    Returns
    -------
    pathlib.Path of the written file.
    """
    if not frames:
        raise InputError("frames must not be empty")
    layouts = {f.layout for f in frames}
    if len(layouts) != 1:
        raise InputError(f"all frames must have the same layout, got {sorted(layouts)}")
    t = np.array([f.t for f in frames])
    if np.any(np.diff(t) <= 0):
        raise InputError("frame times must be strictly increasing")
    depth = np.stack([np.asarray(f.depth, dtype=np.float64) for f in frames])
    if depth.shape[1:] != intrinsics.shape:
        raise InputError(
            f"depth images must be {intrinsics.shape} (intrinsics height x width), "
            f"got {depth.shape[1:]}"
        )
    lm = np.concatenate(
        [
            np.stack([f.landmarks_px for f in frames]),
            np.stack([f.visibility for f in frames])[..., None],
        ],
        axis=-1,
    )
    out: dict[str, NDArray] = {
        "format": np.array(FORMAT),
        "t": t,
        "layout": np.array(frames[0].layout),
        "landmarks": lm,
        "intrinsics": intrinsics.as_array(),
        "mount_position": np.array(mount.position_m),
        "mount_yaw": np.array(mount.yaw_rad),
        "mount_tilt": np.array([mount.roll_rad, mount.pitch_rad]),
    }
    if depth_format == "float32":
        out["depth"] = np.nan_to_num(depth, nan=0.0).astype(np.float32)
    elif depth_format == "uint16_mm":
        mm = np.rint(np.nan_to_num(depth, nan=0.0) * 1000.0)
        out["depth"] = np.clip(mm, 0, np.iinfo(np.uint16).max).astype(np.uint16)
        out["depth_scale_m"] = np.array(0.001)
    else:
        raise InputError(f"depth_format must be 'float32' or 'uint16_mm', got {depth_format!r}")
    if mount.imu_to_camera is not None:
        out["imu_to_camera"] = np.array(mount.imu_to_camera)
    acc = [f.accel for f in frames if f.accel is not None]
    if acc:
        if any(f.accel is not None and f.accel_t is None for f in frames):
            raise InputError("frames with accel samples need accel_t timestamps to be recorded")
        out["accel"] = np.concatenate(acc)
        out["accel_t"] = np.concatenate([f.accel_t for f in frames if f.accel is not None])
    if ground_truth is not None:
        gt = np.asarray(ground_truth, dtype=np.float64)
        if gt.shape != (len(frames), N_JOINTS, 3):
            raise InputError(
                f"ground_truth must have shape ({len(frames)}, {N_JOINTS}, 3), got {gt.shape}"
            )
        out["ground_truth"] = gt
    p = Path(path)
    p.parent.mkdir(parents=True, exist_ok=True)
    with open(p, "wb") as fh:
        np.savez_compressed(fh, **out)
    return p


def read_recording(path: str | os.PathLike) -> Recording:
    """Read and validate a recording.

    Raises
    ------
    ModelFileError
        Missing file, not an ``.npz``, wrong format tag, missing keys or
        inconsistent shapes; the message names the file and the key.
    """
    p = Path(path)
    if not p.is_file():
        raise ModelFileError(f"recording {p} does not exist")
    try:
        z = np.load(p, allow_pickle=False)
    except (OSError, ValueError) as exc:
        raise ModelFileError(f"recording {p} is not a readable .npz file: {exc}") from None
    with z:
        missing = [k for k in _REQUIRED if k not in z.files]
        if missing:
            raise ModelFileError(
                f"recording {p} lacks key(s) {missing}; a {FORMAT} file has {list(_REQUIRED)} "
                "(see hrc_ompl.perception.recording)"
            )
        fmt = str(z["format"])
        if fmt != FORMAT:
            raise ModelFileError(f"recording {p}: format is {fmt!r}, expected {FORMAT!r}")
        layout = str(z["layout"])
        if layout not in LAYOUTS:
            raise ModelFileError(
                f"recording {p}: layout {layout!r} is not one of {sorted(LAYOUTS)}"
            )
        n_l = LAYOUTS[layout]
        t = np.asarray(z["t"], dtype=np.float64)
        if t.ndim != 1 or t.size == 0 or np.any(~np.isfinite(t)) or np.any(np.diff(t) <= 0):
            raise ModelFileError(f"recording {p}: 't' must be (T,) finite, strictly increasing")
        n_t = t.shape[0]
        lm = np.asarray(z["landmarks"], dtype=np.float64)
        if lm.shape != (n_t, n_l, 3):
            raise ModelFileError(
                f"recording {p}: 'landmarks' must have shape ({n_t}, {n_l}, 3) for layout "
                f"{layout}, got {lm.shape}"
            )
        try:
            intr = CameraIntrinsics.from_array(z["intrinsics"])
        except InputError as exc:
            raise ModelFileError(f"recording {p}: 'intrinsics' is invalid: {exc}") from None
        depth = z["depth"]
        if depth.shape != (n_t, *intr.shape):
            raise ModelFileError(
                f"recording {p}: 'depth' must have shape ({n_t}, {intr.height}, {intr.width}), "
                f"got {depth.shape}"
            )
        scale = None
        if depth.dtype.kind in "iu":
            if "depth_scale_m" not in z.files:
                raise ModelFileError(f"recording {p}: integer 'depth' needs 'depth_scale_m'")
            scale = float(z["depth_scale_m"])
            if not np.isfinite(scale) or scale <= 0:
                raise ModelFileError(f"recording {p}: 'depth_scale_m' must be > 0, got {scale!r}")
        elif depth.dtype.kind != "f":
            raise ModelFileError(f"recording {p}: 'depth' has unsupported dtype {depth.dtype}")
        try:
            tilt = np.asarray(z["mount_tilt"]) if "mount_tilt" in z.files else np.zeros(2)
            mount = CameraMount(
                position_m=tuple(np.asarray(z["mount_position"], dtype=np.float64)),
                yaw_rad=float(z["mount_yaw"]) if "mount_yaw" in z.files else 0.0,
                roll_rad=float(tilt[0]),
                pitch_rad=float(tilt[1]),
                imu_to_camera=(
                    tuple(map(tuple, z["imu_to_camera"])) if "imu_to_camera" in z.files else None
                ),
            )
        except (InputError, IndexError, TypeError) as exc:
            raise ModelFileError(f"recording {p}: camera mount keys are invalid: {exc}") from None
        accel = accel_t = None
        if "accel" in z.files:
            accel = np.asarray(z["accel"], dtype=np.float64)
            if accel.ndim != 2 or accel.shape[1] != 3:
                raise ModelFileError(f"recording {p}: 'accel' must be (N, 3), got {accel.shape}")
            if "accel_t" not in z.files:
                raise ModelFileError(f"recording {p}: 'accel' needs 'accel_t' timestamps")
            accel_t = np.asarray(z["accel_t"], dtype=np.float64)
            if accel_t.shape != (accel.shape[0],):
                raise ModelFileError(
                    f"recording {p}: 'accel_t' must have shape ({accel.shape[0]},), "
                    f"got {accel_t.shape}"
                )
        gt = None
        if "ground_truth" in z.files:
            gt = np.asarray(z["ground_truth"], dtype=np.float64)
            if gt.shape != (n_t, N_JOINTS, 3):
                raise ModelFileError(
                    f"recording {p}: 'ground_truth' must have shape ({n_t}, {N_JOINTS}, 3), "
                    f"got {gt.shape}"
                )
        return Recording(
            t=t, layout=layout, landmarks=lm, depth=np.asarray(depth), intrinsics=intr,
            mount=mount, depth_scale_m=scale, accel=accel, accel_t=accel_t, ground_truth=gt,
        )  # fmt: skip


class RecordedSource:
    """A :class:`~hrc_ompl.perception.pipeline.PoseSource` replaying a recording.

    Parameters
    ----------
    recording : path-like or Recording
    perception : PerceptionConfig, optional
    human : HumanModel, optional
    mount : CameraMount, optional
        Overrides the recorded mount (e.g. a better calibrated yaw).
    """

    def __init__(
        self,
        recording: str | os.PathLike | Recording,
        *,
        perception: PerceptionConfig | None = None,
        human: HumanModel | None = None,
        mount: CameraMount | None = None,
    ) -> None:
        self.recording = (
            recording if isinstance(recording, Recording) else read_recording(recording)
        )
        self.pipeline = PerceptionPipeline(
            self.recording.intrinsics,
            mount or self.recording.mount,
            config=perception,
            human=human,
        )

    def __len__(self) -> int:
        return len(self.recording)

    def __iter__(self) -> Iterator[SkeletonObservation]:
        self.pipeline.reset()
        for frame in self.recording.frames():
            yield self.pipeline.process(frame)
