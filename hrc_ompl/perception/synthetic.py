"""A synthetic RGB-D camera: render a known skeleton, detect, lift it back.

:class:`SyntheticRGBDCamera` plays the part of a depth camera with a 2-D
pose detector and an IMU over the workcell:

1. the person's capsules (:meth:`hrc_ompl.human.HumanModel.capsules`), the
   occluders (:class:`BoxOccluder`, :class:`CapsuleOccluder` -- e.g. the
   robot's link capsules) and optionally the floor are ray-cast into a
   planar depth image (:mod:`hrc_ompl.perception.render`);
2. :class:`DepthNoise` adds sensor faults (noise growing with depth,
   quantisation, dropouts, holes, flying pixels at silhouettes);
3. a simulated detector reports each landmark's pixel (with
   ``pixel_sigma_px`` noise) and a visibility: low where an occluder is in
   front of the landmark's surface (a z-test on the noise-free render, as
   a learned detector would judge it), lower where another body part hides
   it, zero outside the image. ``report_occlusion=False`` makes an
   adversarial detector that calls every landmark visible, which the
   lifter's depth checks must then catch;
4. an accelerometer reports gravity in the camera's (tilted) axes;
5. the frame goes through :class:`~hrc_ompl.perception.pipeline.PerceptionPipeline`,
   the same code a real camera uses.

Joints hidden by an occluder come out masked, not as points on the occluder.
"""

from __future__ import annotations

from collections.abc import Callable, Iterator, Sequence
from dataclasses import dataclass, field

import numpy as np
from numpy.typing import ArrayLike, NDArray

from hrc_ompl._checks import as_float_array, require_positive
from hrc_ompl.errors import InputError
from hrc_ompl.human import HumanModel, check_skeleton
from hrc_ompl.perception.camera import CameraIntrinsics, camera_to_pixel
from hrc_ompl.perception.imu import CameraMount, rot_z, simulate_accelerometer
from hrc_ompl.perception.landmarks import MEDIAPIPE_LANDMARKS, check_layout, synthesize_landmarks
from hrc_ompl.perception.lifting import OWN_CAPSULES, body_capsules
from hrc_ompl.perception.pipeline import (
    PerceptionConfig,
    PerceptionPipeline,
    RGBDFrame,
    SkeletonObservation,
)
from hrc_ompl.perception.render import (
    DepthNoise,
    apply_depth_noise,
    rays_capsules_min_depth,
    render_depth,
)

__all__ = [
    "random_pose",
    "BoxOccluder",
    "CapsuleOccluder",
    "DetectorNoise",
    "SyntheticCameraConfig",
    "SyntheticPoseSource",
    "SyntheticRGBDCamera",
    "SyntheticRender",
]

#: Label of person pixels in :attr:`SyntheticRender.label` (capsule index 0..14).
PERSON_LABELS = range(0, 100)


def _own_capsules() -> dict[str, NDArray[np.bool_]]:
    """Per layout, ``(L, 15)``: the capsules that form each landmark's own body part."""
    from hrc_ompl.perception.landmarks import JOINT_LANDMARK

    own15 = OWN_CAPSULES
    own33 = np.zeros((len(MEDIAPIPE_LANDMARKS), 15), dtype=bool)
    for j, lm in enumerate(JOINT_LANDMARK["mediapipe33"]):
        if lm >= 0:
            own33[lm] = own15[j]
    for i, name in enumerate(MEDIAPIPE_LANDMARKS):
        if i <= 10:  # face
            own33[i, 14] = True
        elif any(k in name for k in ("pinky", "index", "thumb")):
            own33[i, 6 if name.startswith("left") else 7] = True
        elif any(k in name for k in ("ankle", "foot")):
            own33[i, 12 if name.startswith("left") else 13] = True
    return {"joints15": own15, "mediapipe33": own33}


_OWN_CAPSULES = _own_capsules()


@dataclass(frozen=True)
class BoxOccluder:
    """An oriented box in the world frame.

    Attributes
    ----------
    center_m : (3,) tuple
        Box centre (m).
    size_m : (3,) tuple
        Full side lengths along the box axes (m), > 0.
    yaw_rad : float
        Rotation of the box axes about world +Z (rad).
    """

    center_m: tuple[float, float, float]
    size_m: tuple[float, float, float]
    yaw_rad: float = 0.0

    def __post_init__(self) -> None:
        c = as_float_array(self.center_m, "center_m")
        s = as_float_array(self.size_m, "size_m")
        if c.shape != (3,) or s.shape != (3,):
            raise InputError(f"center_m and size_m must have shape (3,), got {c.shape}, {s.shape}")
        if np.any(s <= 0):
            raise InputError(f"size_m must be > 0 (m), got {tuple(s)}")
        object.__setattr__(self, "center_m", tuple(map(float, c)))
        object.__setattr__(self, "size_m", tuple(map(float, s)))
        object.__setattr__(self, "yaw_rad", float(self.yaw_rad))


@dataclass(frozen=True)
class CapsuleOccluder:
    """Capsules in the world frame (e.g. ``robot.capsules(q)[0]``, ``robot.capsule_radii``).

    Attributes
    ----------
    segments : (M, 2, 3) array
        Axis endpoints (m).
    radii : (M,) array
        Radii (m), > 0.
    """

    segments: NDArray[np.float64]
    radii: NDArray[np.float64]

    def __post_init__(self) -> None:
        s = as_float_array(self.segments, "segments", shape_tail=(2, 3)).reshape(-1, 2, 3)
        r = as_float_array(self.radii, "radii").reshape(-1)
        if r.shape != (s.shape[0],):
            raise InputError(f"radii must have shape ({s.shape[0]},), got {r.shape}")
        if np.any(r <= 0):
            raise InputError("capsule occluder radii must be > 0 (m)")
        object.__setattr__(self, "segments", s)
        object.__setattr__(self, "radii", r)


Occluder = BoxOccluder | CapsuleOccluder


@dataclass(frozen=True)
class DetectorNoise:
    """The simulated 2-D landmark detector.

    Attributes
    ----------
    pixel_sigma_px : float
        Gaussian landmark position noise (pixels).
    visible : float
        Visibility reported for an unoccluded landmark.
    occluded : float
        Visibility of a landmark behind an occluder.
    self_occluded : float
        Visibility of a landmark whose own body part (the capsules at that
        joint; the head for face points, the forearm for hand points, the
        shin for foot points) is hidden by another body part more than
        ``self_occlusion_margin_m`` in front of it.
    occlusion_margin_m : float
        An occluder must be this much in front of the person's surface (m).
    self_occlusion_margin_m : float
        See ``self_occluded`` (m).
    miss_probability : float
        Chance that a landmark is not detected at all (visibility 0), in [0, 1).
    report_occlusion : bool
        False: an adversarial detector that reports ``visible`` everywhere
        in the image.
    """

    pixel_sigma_px: float = 0.0
    visible: float = 0.95
    occluded: float = 0.05
    self_occluded: float = 0.3
    occlusion_margin_m: float = 0.03
    self_occlusion_margin_m: float = 0.05
    miss_probability: float = 0.0
    report_occlusion: bool = True

    def __post_init__(self) -> None:
        require_positive(self.pixel_sigma_px, "pixel_sigma_px", allow_zero=True)
        for name in ("visible", "occluded", "self_occluded"):
            if not 0.0 <= float(getattr(self, name)) <= 1.0:
                raise InputError(f"{name} must be in [0, 1], got {getattr(self, name)!r}")
        require_positive(self.occlusion_margin_m, "occlusion_margin_m", allow_zero=True)
        require_positive(self.self_occlusion_margin_m, "self_occlusion_margin_m", allow_zero=True)
        if not 0.0 <= float(self.miss_probability) < 1.0:
            raise InputError(f"miss_probability must be in [0, 1), got {self.miss_probability!r}")

    @classmethod
    def realistic(cls) -> DetectorNoise:
        """About 0.7 px landmark noise at 320x240 and 1 % missed detections."""
        return cls(pixel_sigma_px=0.7, miss_probability=0.01)


@dataclass(frozen=True)
class SyntheticCameraConfig:
    """Settings of :class:`SyntheticRGBDCamera`.

    Attributes
    ----------
    layout : str
        Landmarks the detector reports: ``"joints15"`` or ``"mediapipe33"``.
    depth_noise : DepthNoise
    detector : DetectorNoise
    floor : bool
        Render the world floor plane ``z = 0``.
    accel_samples_per_frame : int
        Accelerometer samples per frame (0 = no IMU).
    accel_noise_mps2 : float
        Per-sample accelerometer noise (m/s^2).
    accel_bias_mps2 : (3,) tuple
        Constant accelerometer bias in IMU axes (m/s^2).
    """

    layout: str = "joints15"
    depth_noise: DepthNoise = field(default_factory=DepthNoise)
    detector: DetectorNoise = field(default_factory=DetectorNoise)
    floor: bool = True
    accel_samples_per_frame: int = 10
    accel_noise_mps2: float = 0.05
    accel_bias_mps2: tuple[float, float, float] = (0.0, 0.0, 0.0)

    def __post_init__(self) -> None:
        check_layout(self.layout)
        n = self.accel_samples_per_frame
        if int(n) != n or n < 0:
            raise InputError(f"accel_samples_per_frame must be an integer >= 0, got {n!r}")
        require_positive(self.accel_noise_mps2, "accel_noise_mps2", allow_zero=True)
        b = as_float_array(self.accel_bias_mps2, "accel_bias_mps2")
        if b.shape != (3,):
            raise InputError(f"accel_bias_mps2 must have shape (3,), got {b.shape}")
        object.__setattr__(self, "accel_bias_mps2", tuple(map(float, b)))

    @classmethod
    def realistic(cls, layout: str = "joints15") -> SyntheticCameraConfig:
        """Realistic depth noise and detector noise."""
        return cls(
            layout=layout, depth_noise=DepthNoise.realistic(), detector=DetectorNoise.realistic()
        )


@dataclass(frozen=True)
class SyntheticRender:
    """Noise-free render of a scene (camera frame).

    Attributes
    ----------
    depth : (H, W) array
        Planar depth of the nearest surface (m), inf where nothing.
    person_depth : (H, W) array
        Depth of the person alone (m), inf off the person.
    label : (H, W) int32 array
        Nearest primitive: 0..14 person capsules, 100+ capsule occluders,
        1000+ boxes, 2000 floor, -1 nothing.
    """

    depth: NDArray[np.float64]
    person_depth: NDArray[np.float64]
    label: NDArray[np.int32]


class SyntheticRGBDCamera:
    """A depth camera + 2-D pose detector + IMU simulated over a known scene.

    Parameters
    ----------
    intrinsics : CameraIntrinsics
        E.g. ``CameraIntrinsics.from_fov(320, 240, 70)``.
    mount : CameraMount
        The camera's *true* pose (tilt included).
    config : SyntheticCameraConfig, optional
    human : HumanModel, optional
        The person's capsule radii (rendering and the lifter's surface correction).
    perception : PerceptionConfig, optional
        Settings of the lifting pipeline.
    known_mount : CameraMount, optional
        What the lifter is told about the mount (position and yaw; tilt
        comes from the IMU). Defaults to the true mount with zero tilt when
        the camera has an IMU, else the true mount.
    seed : int or numpy.random.Generator
        Randomness of the noise models.
    """

    def __init__(
        self,
        intrinsics: CameraIntrinsics,
        mount: CameraMount,
        *,
        config: SyntheticCameraConfig | None = None,
        human: HumanModel | None = None,
        perception: PerceptionConfig | None = None,
        known_mount: CameraMount | None = None,
        seed: int | np.random.Generator = 0,
    ) -> None:
        self.intrinsics = intrinsics
        self.mount = mount
        self.config = config or SyntheticCameraConfig()
        self.human = human or HumanModel()
        self.rng = seed if isinstance(seed, np.random.Generator) else np.random.default_rng(seed)
        if known_mount is None:
            known_mount = (
                mount.with_tilt(0.0, 0.0) if self.config.accel_samples_per_frame else mount
            )
        self.pipeline = PerceptionPipeline(
            intrinsics, known_mount, config=perception, human=self.human
        )
        self._last_t: float | None = None

    def reset(self) -> None:
        """Reset the pipeline (filter tracks, tilt estimate)."""
        self.pipeline.reset()
        self._last_t = None

    # -- scene ---------------------------------------------------------------
    def render(
        self, skeleton: ArrayLike | None, occluders: Sequence[Occluder] = ()
    ) -> SyntheticRender:
        """Noise-free depth of the person (``(15, 3)`` world, or None) and occluders."""
        m = self.mount
        rot, trans = m.rotation, m.translation
        if skeleton is not None:
            seg, rad = self.human.capsules(check_skeleton(skeleton))
            person_d, person_l = render_depth(self.intrinsics, capsules=((seg - trans) @ rot, rad))
        else:
            person_d = np.full(self.intrinsics.shape, np.inf)
            person_l = np.full(self.intrinsics.shape, -1, dtype=np.int32)
        cs, cr, cl, bc, br, be = [], [], [], [], [], []
        for k, occ in enumerate(occluders):
            if isinstance(occ, CapsuleOccluder):
                cs.append((occ.segments - trans) @ rot)
                cr.append(occ.radii)
                cl.append(np.full(occ.radii.shape, 100 + k, dtype=np.int32))
            elif isinstance(occ, BoxOccluder):
                rb = rot_z(occ.yaw_rad)
                bc.append((np.asarray(occ.center_m) - trans) @ rot)
                br.append(rot.T @ rb)
                be.append(0.5 * np.asarray(occ.size_m))
            else:
                raise InputError(
                    f"occluders must be BoxOccluder or CapsuleOccluder, got {type(occ).__name__}"
                )
        planes = None
        if self.config.floor:
            n_c = rot.T @ np.array([0.0, 0.0, 1.0])
            planes = (n_c[None], np.array([-float(trans[2])]))
        caps = (np.concatenate(cs), np.concatenate(cr)) if cs else None
        boxes = (np.array(bc), np.array(br), np.array(be)) if bc else None
        env_d, env_l = render_depth(
            self.intrinsics,
            capsules=caps,
            capsule_labels=np.concatenate(cl) if cl else None,
            boxes=boxes,
            planes=planes,
        )
        near = person_d <= env_d
        depth = np.where(near, person_d, env_d)
        label = np.where(near & np.isfinite(person_d), person_l, env_l).astype(np.int32)
        return SyntheticRender(depth=depth, person_depth=person_d, label=label)

    def _own_surface_depth(self, sk: NDArray, uv: NDArray, lms: NDArray) -> NDArray:
        """Depth where each landmark's pixel ray meets the landmark's own body part."""
        seg, rad = body_capsules(sk[None], self.human)
        own = _OWN_CAPSULES[self.config.layout][lms]  # (n, 15) bool
        rad_n = np.where(own, rad[0][None], -1.0)
        seg_c = np.broadcast_to(
            (seg[0] - self.mount.translation) @ self.mount.rotation, (lms.size, 15, 2, 3)
        )
        rays = np.empty((lms.size, 1, 3))
        rays[:, 0, 0] = (uv[:, 0] - self.intrinsics.cx) / self.intrinsics.fx
        rays[:, 0, 1] = 1.0
        rays[:, 0, 2] = (self.intrinsics.cy - uv[:, 1]) / self.intrinsics.fy
        return rays_capsules_min_depth(rays, np.ascontiguousarray(seg_c), rad_n)[:, 0]

    # -- sensor --------------------------------------------------------------
    def capture(
        self, t: float, skeleton: ArrayLike, occluders: Sequence[Occluder] = ()
    ) -> RGBDFrame:
        """One sensor frame of a world skeleton ``(15, 3)`` at time ``t`` (s)."""
        sk = check_skeleton(skeleton)
        if sk.shape != (15, 3):
            raise InputError(f"skeleton must have shape (15, 3), got {sk.shape}")
        cfg, det = self.config, self.config.detector
        scene = self.render(sk, occluders)
        depth = apply_depth_noise(scene.depth, cfg.depth_noise, self.rng)
        pts = sk if cfg.layout == "joints15" else synthesize_landmarks(sk, self.human)
        uv, ldepth = camera_to_pixel(self.mount.world_to_camera(pts), self.intrinsics)
        inside = self.intrinsics.in_image(uv)
        vis = np.zeros(uv.shape[0])
        vis[inside] = det.visible
        if det.report_occlusion and np.any(inside):
            ui = np.rint(uv[inside, 0]).astype(int)
            vi = np.rint(uv[inside, 1]).astype(int)
            pd = scene.person_depth[vi, ui]
            env = np.where(scene.label[vi, ui] >= 100, scene.depth[vi, ui], np.inf)
            own = self._own_surface_depth(sk, uv[inside], np.nonzero(inside)[0])
            # An occluder in front of the landmark's own body part (or of
            # whatever part of the person is there).
            occl = env < np.minimum(np.minimum(pd, own), ldepth[inside]) - det.occlusion_margin_m
            # Another body part in front of the landmark's own part.
            selfo = pd < np.minimum(own, ldepth[inside]) - det.self_occlusion_margin_m
            v = np.full(ui.shape, det.visible)
            v[selfo] = det.self_occluded
            v[occl] = det.occluded
            vis[inside] = v
        if det.miss_probability > 0:
            vis[self.rng.random(vis.shape) < det.miss_probability] = 0.0
        if det.pixel_sigma_px > 0:
            uv = uv + det.pixel_sigma_px * self.rng.standard_normal(uv.shape)
        accel = accel_t = None
        n = cfg.accel_samples_per_frame
        if n:
            a_c = simulate_accelerometer(
                self.mount.roll_rad,
                self.mount.pitch_rad,
                n=n,
                noise_std_mps2=cfg.accel_noise_mps2,
                rng=self.rng,
            )
            r_ic = (
                np.eye(3)
                if self.mount.imu_to_camera is None
                else np.asarray(self.mount.imu_to_camera)
            )
            accel = a_c @ r_ic + np.asarray(cfg.accel_bias_mps2)  # camera -> IMU axes: R^T a
            prev = self._last_t if self._last_t is not None else t - 0.1
            accel_t = np.linspace(prev, t, n + 1)[1:]
        self._last_t = float(t)
        return RGBDFrame(
            t=t, landmarks_px=uv, visibility=vis, depth=depth, layout=cfg.layout,
            accel=accel, accel_t=accel_t,
        )  # fmt: skip

    def observe(
        self, t: float, skeleton: ArrayLike, occluders: Sequence[Occluder] = ()
    ) -> SkeletonObservation:
        """Capture a frame and run it through the perception pipeline."""
        return self.pipeline.process(self.capture(t, skeleton, occluders))

    def pose_estimator(
        self, occluders: Sequence[Occluder] | Callable[[float], Sequence[Occluder]] = ()
    ) -> Callable[[float, NDArray], tuple[NDArray[np.float64], NDArray[np.bool_]]]:
        """A ``(t_s, true_pose (15, 3)) -> (pose (15, 3), mask (15,))`` callable.

        The form the twin's perception stream takes
        (:class:`hrc_ompl.execution.sensing.PerceptionStream`'s ``estimator``).
        ``occluders`` is static or a function of the capture time (e.g. the
        robot's link capsules at ``t``). Call :meth:`reset` between trials.
        """

        def estimate(t: float, pose: NDArray) -> tuple[NDArray[np.float64], NDArray[np.bool_]]:
            occ = occluders(t) if callable(occluders) else occluders
            obs = self.observe(t, pose, occ)
            return np.array(obs.joints), np.array(obs.mask)

        return estimate


class SyntheticPoseSource:
    """A :class:`~hrc_ompl.perception.pipeline.PoseSource` over a skeleton sequence.

    Parameters
    ----------
    camera : SyntheticRGBDCamera
    motion : (T, 15, 3) array
        World-frame skeletons at ``rate_hz``.
    rate_hz : float
        Frame rate of ``motion`` and of the observations (10 Hz in the paper).
    occluders : sequence of occluders, or a callable ``t -> sequence``
        Static occluders, or the occluders at frame time ``t`` (a moving arm).
    t0_s : float
        Time of the first frame (s).
    """

    def __init__(
        self,
        camera: SyntheticRGBDCamera,
        motion: ArrayLike,
        rate_hz: float = 10.0,
        *,
        occluders: Sequence[Occluder] | Callable[[float], Sequence[Occluder]] = (),
        t0_s: float = 0.0,
    ) -> None:
        m = check_skeleton(motion, "motion")
        if m.ndim != 3:
            raise InputError(f"motion must have shape (T, 15, 3), got {m.shape}")
        self.camera = camera
        self.motion = m
        self.rate_hz = require_positive(rate_hz, "rate_hz")
        self.occluders = occluders
        self.t0_s = float(t0_s)

    def __len__(self) -> int:
        return self.motion.shape[0]

    def __iter__(self) -> Iterator[SkeletonObservation]:
        self.camera.reset()
        for k in range(self.motion.shape[0]):
            t = self.t0_s + k / self.rate_hz
            occ = self.occluders(t) if callable(self.occluders) else self.occluders
            yield self.camera.observe(t, self.motion[k], occ)


def _rodrigues(v: NDArray, axis: NDArray, angle: float) -> NDArray:
    """Rotate vectors ``v (..., 3)`` about the unit ``axis`` by ``angle`` rad."""
    c, s = np.cos(angle), np.sin(angle)
    return v * c + np.cross(axis, v) * s + np.outer(v @ axis, axis).reshape(v.shape) * (1 - c)


def random_pose(
    rng: np.random.Generator,
    *,
    height_range_m: tuple[float, float] = (1.55, 1.95),
    center_m: ArrayLike = (0.0, 0.0),
    radius_m: float = 0.5,
    lean_max_rad: float = 0.5,
) -> NDArray[np.float64]:
    """A random, kinematically valid standing/reaching pose ``(15, 3)`` (world, m).

    Starts from :func:`~hrc_ompl.perception.landmarks.reference_skeleton` and
    rotates the limbs (shoulder flexion/abduction, elbow flexion, hip and
    knee flexion) and the trunk (forward lean about the hips), with a random
    stature, heading and floor position within ``radius_m`` of ``center_m``.
    Bone lengths are preserved. For tests and benchmarks of perception.
    """
    from hrc_ompl.human import JOINT_INDEX as J
    from hrc_ompl.perception.landmarks import reference_skeleton

    h = rng.uniform(*height_range_m)
    p = reference_skeleton(h)  # body frame: x forward, y left, z up
    fwd, left = np.eye(3)[0], np.eye(3)[1]
    for side, sgn in (("L", 1.0), ("R", -1.0)):
        sho, elb, wri = J[f"{side}SHO"], J[f"{side}AEL"], J[f"{side}WPS"]
        ua, fa = p[elb] - p[sho], p[wri] - p[elb]
        flex, abd, ef = rng.uniform(-0.5, 2.4), rng.uniform(0.0, 1.4), rng.uniform(0.0, 2.3)
        ua2 = _rodrigues(_rodrigues(ua, fwd, -sgn * abd), left, -flex)
        fa2 = _rodrigues(_rodrigues(fa, fwd, -sgn * abd), left, -flex)
        n = np.cross(ua2, _rodrigues(fwd, left, -flex))
        n = n / np.linalg.norm(n) if np.linalg.norm(n) > 1e-9 else left
        fa2 = _rodrigues(fa2, n, ef)
        p[elb] = p[sho] + ua2
        p[wri] = p[elb] + fa2
        hip, kne, hee = J[f"{side}HIP"], J[f"{side}KNE"], J[f"{side}HEE"]
        th, sh = p[kne] - p[hip], p[hee] - p[kne]
        hf, kf = rng.uniform(-0.3, 0.9), rng.uniform(0.0, 1.4)
        th2 = _rodrigues(th, left, -hf)
        sh2 = _rodrigues(_rodrigues(sh, left, -hf), left, kf)
        p[kne] = p[hip] + th2
        p[hee] = p[kne] + sh2
    # Trunk lean about the hip line: everything above the pelvis.
    pelvis = 0.5 * (p[J["LHIP"]] + p[J["RHIP"]])
    upper = [J[n] for n in ("CLAV", "C7", "LSHO", "RSHO", "LAEL", "RAEL", "LWPS", "RWPS", "L3")]
    lean = rng.uniform(0.0, lean_max_rad)
    p[upper] = pelvis + _rodrigues(p[upper] - pelvis, left, lean)
    # Feet back on the floor, random heading and position.
    p[:, 2] -= min(0.0, p[:, 2].min() - 0.05)
    yaw = rng.uniform(-np.pi, np.pi)
    c, s = np.cos(yaw), np.sin(yaw)
    rot = np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])
    r, a = radius_m * np.sqrt(rng.uniform()), rng.uniform(0, 2 * np.pi)
    ctr = as_float_array(center_m, "center_m").reshape(-1)[:2]
    off = np.array([ctr[0] + r * np.cos(a), ctr[1] + r * np.sin(a), 0.0])
    return p @ rot.T + off
