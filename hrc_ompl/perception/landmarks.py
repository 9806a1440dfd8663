"""Landmark layouts and the MediaPipe Pose 33 -> 15-joint mapping.

Two landmark layouts reach the lifter:

- ``"mediapipe33"``: the 33 MediaPipe Pose landmarks (:data:`MEDIAPIPE_LANDMARKS`;
  "left" is the *person's* left).
- ``"joints15"``: the 15 skeleton joints themselves, in
  :data:`hrc_ompl.human.JOINTS` order (a detector trained on this skeleton,
  or the synthetic camera).

From MediaPipe, 12 joints are landmarks (shoulders, elbows, wrists, hips,
knees, heels) and three are derived in 3-D from the lifted points:

- **CLAV** = midpoint of the two shoulders.
- **C7** (the vertebra at the base of the neck) is not a MediaPipe landmark.
  Estimate: ``C7 = CLAV + w (c_up * up - c_back * forward)`` where ``w`` is the
  shoulder width, ``lateral`` = unit(LSHO - RSHO) (person's left),
  ``up`` = the trunk axis pelvis-midpoint -> CLAV made orthogonal to
  ``lateral`` (world +Z when the hips are missing), ``forward = lateral x up``.
  The coefficients (``c_up`` = 0.13, ``c_back`` = 0.16: C7 about 5 cm above
  and 6 cm behind the shoulder-joint midpoint of a 1.75 m adult with 0.38 m
  between shoulder joint centres) come from adult anthropometry (cervicale
  height minus acromion height; C7 lies behind the glenohumeral joints);
  scaling by ``w`` makes them size-free. They are an estimate, good to a
  few centimetres; the face landmarks are not used (they vanish when the
  person turns away, and MediaPipe's shoulders are more stable).
- **L3** = ``pelvis_mid + l3_fraction * (C7 - pelvis_mid)`` (``l3_fraction`` =
  0.22: the third lumbar vertebra sits about 12 cm above the hip-joint line
  on a 55 cm pelvis-to-C7 trunk).

:func:`reference_skeleton` is the anthropometric 1.75 m adult these numbers
describe (and the nominal bone lengths of the plausibility check).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray

from hrc_ompl._checks import as_float_array, require_positive
from hrc_ompl.errors import InputError
from hrc_ompl.human import JOINT_INDEX, JOINTS, N_JOINTS, HumanModel, check_skeleton

__all__ = [
    "JOINT_LANDMARK",
    "LAYOUTS",
    "MEDIAPIPE_LANDMARKS",
    "MappingConfig",
    "check_layout",
    "landmarks_to_joints",
    "n_landmarks",
    "reference_skeleton",
    "synthesize_landmarks",
]

#: The 33 MediaPipe Pose landmarks, in MediaPipe's index order.
MEDIAPIPE_LANDMARKS: tuple[str, ...] = (
    "nose", "left_eye_inner", "left_eye", "left_eye_outer",
    "right_eye_inner", "right_eye", "right_eye_outer", "left_ear", "right_ear",
    "mouth_left", "mouth_right", "left_shoulder", "right_shoulder",
    "left_elbow", "right_elbow", "left_wrist", "right_wrist",
    "left_pinky", "right_pinky", "left_index", "right_index",
    "left_thumb", "right_thumb", "left_hip", "right_hip",
    "left_knee", "right_knee", "left_ankle", "right_ankle",
    "left_heel", "right_heel", "left_foot_index", "right_foot_index",
)  # fmt: skip
_MP = {name: i for i, name in enumerate(MEDIAPIPE_LANDMARKS)}

#: Supported landmark layouts and their landmark counts.
LAYOUTS: dict[str, int] = {"mediapipe33": len(MEDIAPIPE_LANDMARKS), "joints15": N_JOINTS}

_MP_JOINT = {
    "LSHO": "left_shoulder", "RSHO": "right_shoulder",
    "LAEL": "left_elbow", "RAEL": "right_elbow",
    "LWPS": "left_wrist", "RWPS": "right_wrist",
    "LHIP": "left_hip", "RHIP": "right_hip",
    "LKNE": "left_knee", "RKNE": "right_knee",
    "LHEE": "left_heel", "RHEE": "right_heel",
}  # fmt: skip

#: Per layout, ``(15,)`` int: the landmark that *is* each joint, -1 for derived joints.
JOINT_LANDMARK: dict[str, NDArray[np.int64]] = {
    "joints15": np.arange(N_JOINTS),
    "mediapipe33": np.array([_MP[_MP_JOINT[j]] if j in _MP_JOINT else -1 for j in JOINTS]),
}

_J = JOINT_INDEX
_ZUP = np.array([0.0, 0.0, 1.0])


def check_layout(layout: str) -> str:
    """Return ``layout`` if known, else raise :class:`InputError`."""
    if layout not in LAYOUTS:
        raise InputError(f"layout must be one of {sorted(LAYOUTS)}, got {layout!r}")
    return layout


def n_landmarks(layout: str) -> int:
    """Number of landmarks of a layout (33 or 15)."""
    return LAYOUTS[check_layout(layout)]


@dataclass(frozen=True)
class MappingConfig:
    """Coefficients of the derived joints (see the module docstring).

    Attributes
    ----------
    c7_up_per_shoulder_width, c7_back_per_shoulder_width : float
        C7 offset from CLAV along the trunk's up and backward directions, in
        shoulder widths (>= 0).
    l3_fraction : float
        L3's position from the pelvis midpoint (0) to C7 (1), in [0, 1].
    """

    c7_up_per_shoulder_width: float = 0.13
    c7_back_per_shoulder_width: float = 0.16
    l3_fraction: float = 0.22

    def __post_init__(self) -> None:
        require_positive(self.c7_up_per_shoulder_width, "c7_up_per_shoulder_width", allow_zero=True)
        require_positive(
            self.c7_back_per_shoulder_width, "c7_back_per_shoulder_width", allow_zero=True
        )
        if not 0.0 <= float(self.l3_fraction) <= 1.0:
            raise InputError(f"l3_fraction must be in [0, 1], got {self.l3_fraction!r}")


def _unit(v: NDArray, fallback: NDArray | None = None) -> tuple[NDArray, NDArray]:
    n = np.linalg.norm(v, axis=-1)
    ok = np.isfinite(n) & (n > 1e-9)
    u = v / np.where(ok, n, 1.0)[..., None]
    if fallback is not None:
        u = np.where(ok[..., None], u, fallback)
    return u, ok


def _trunk_frame(
    lsho: NDArray, rsho: NDArray, pelvis_mid: NDArray | None
) -> tuple[NDArray, NDArray, NDArray, NDArray]:
    """(lateral, up, forward, shoulder width) from shoulders and the pelvis midpoint."""
    lateral_v = lsho - rsho
    width = np.linalg.norm(lateral_v, axis=-1)
    lateral, _ = _unit(lateral_v)
    clav = 0.5 * (lsho + rsho)
    if pelvis_mid is None:
        up_raw = np.broadcast_to(_ZUP, clav.shape)
    else:
        trunk, ok = _unit(clav - pelvis_mid)
        up_raw = np.where(ok[..., None], trunk, _ZUP)
    up_raw = up_raw - np.sum(up_raw * lateral, axis=-1, keepdims=True) * lateral
    up, ok = _unit(up_raw)
    # Trunk axis parallel to the shoulders (degenerate): fall back to world up.
    zfix = _ZUP - np.sum(_ZUP * lateral, axis=-1, keepdims=True) * lateral
    up = np.where(ok[..., None], up, _unit(zfix, _ZUP)[0])
    forward = np.cross(lateral, up)
    return lateral, up, forward, width


def landmarks_to_joints(
    points: ArrayLike,
    mask: ArrayLike,
    layout: str = "mediapipe33",
    config: MappingConfig | None = None,
) -> tuple[NDArray[np.float64], NDArray[np.bool_]]:
    """Map lifted landmark points to the 15 joints.

    Parameters
    ----------
    points : (..., L, 3) array
        Landmark positions (m, world frame, Z up), ``L`` = 33 or 15.
    mask : (..., L) bool array
        True where the landmark is trusted.
    layout : str
        ``"mediapipe33"`` or ``"joints15"``.
    config : MappingConfig, optional

    Returns
    -------
    joints : (..., 15, 3) array
        NaN where the joint (or a landmark it needs) is missing.
    joint_mask : (..., 15) bool array
        CLAV needs both shoulders; C7 needs both shoulders (the hips only
        refine its up direction); L3 needs C7 and both hips.
    """
    cfg = config or MappingConfig()
    n = n_landmarks(layout)
    p = as_float_array(points, "points", shape_tail=(n, 3), finite=False)
    m = np.asarray(mask, dtype=bool)
    if m.shape != p.shape[:-1]:
        raise InputError(f"mask must have shape {p.shape[:-1]}, got {m.shape}")
    m = m & np.isfinite(p).all(axis=-1)
    lead = p.shape[:-2]
    if layout == "joints15":
        out = np.where(m[..., None], p, np.nan)
        return out, m.copy()
    idx = JOINT_LANDMARK[layout]
    joints = np.full((*lead, N_JOINTS, 3), np.nan)
    jm = np.zeros((*lead, N_JOINTS), dtype=bool)
    direct = idx >= 0
    joints[..., direct, :] = p[..., idx[direct], :]
    jm[..., direct] = m[..., idx[direct]]
    joints[~jm] = np.nan
    _derive_trunk(joints, jm, cfg)
    return joints, jm


def _derive_trunk(joints: NDArray, jm: NDArray, cfg: MappingConfig) -> None:
    """Fill CLAV, C7 and L3 in place from shoulders and hips (see module docstring)."""
    lsho, rsho = joints[..., _J["LSHO"], :], joints[..., _J["RSHO"], :]
    lhip, rhip = joints[..., _J["LHIP"], :], joints[..., _J["RHIP"], :]
    sho = jm[..., _J["LSHO"]] & jm[..., _J["RSHO"]]
    hip = jm[..., _J["LHIP"]] & jm[..., _J["RHIP"]]
    pelvis = 0.5 * (lhip + rhip)
    pelvis_ok = np.where(hip[..., None], pelvis, np.nan)
    _, up, forward, width = _trunk_frame(lsho, rsho, pelvis_ok)
    clav = 0.5 * (lsho + rsho)
    c7 = clav + width[..., None] * (
        cfg.c7_up_per_shoulder_width * up - cfg.c7_back_per_shoulder_width * forward
    )
    l3 = pelvis + cfg.l3_fraction * (c7 - pelvis)
    sho = sho & np.isfinite(c7).all(axis=-1)
    for name, val, ok in (("CLAV", clav, sho), ("C7", c7, sho), ("L3", l3, sho & hip)):
        j = _J[name]
        jm[..., j] = ok
        joints[..., j, :] = np.where(ok[..., None], val, np.nan)


def reference_skeleton(
    height_m: float = 1.75,
    position_m: ArrayLike = (0.0, 0.0),
    facing_rad: float = 0.0,
    *,
    config: MappingConfig | None = None,
) -> NDArray[np.float64]:
    """An anthropometric adult standing upright, arms down, feet on the floor.

    Parameters
    ----------
    height_m : float
        Stature (m); every length scales with ``height_m / 1.75``.
    position_m : (2,) or (3,) array
        Floor point under the pelvis (x, y[, z]) in the world frame.
    facing_rad : float
        Heading of the person's forward direction about world +Z (0 = +X).
    config : MappingConfig, optional
        C7 and L3 are placed with these coefficients, so the skeleton is a
        fixed point of :func:`landmarks_to_joints`.

    Returns
    -------
    (15, 3) array in the world frame (m).
    """
    cfg = config or MappingConfig()
    s = require_positive(height_m, "height_m") / 1.75
    # Body frame: x forward, y the person's left, z up (metres, 1.75 m adult).
    local = np.zeros((N_JOINTS, 3))
    pts = {
        "LSHO": (0.0, 0.19, 1.43), "RSHO": (0.0, -0.19, 1.43),
        "LAEL": (0.0, 0.21, 1.13), "RAEL": (0.0, -0.21, 1.13),
        "LWPS": (0.05, 0.22, 0.866), "RWPS": (0.05, -0.22, 0.866),
        "LHIP": (0.0, 0.09, 0.93), "RHIP": (0.0, -0.09, 0.93),
        "LKNE": (0.01, 0.10, 0.50), "RKNE": (0.01, -0.10, 0.50),
        "LHEE": (-0.03, 0.10, 0.07), "RHEE": (-0.03, -0.10, 0.07),
    }  # fmt: skip
    for name, xyz in pts.items():
        local[_J[name]] = xyz
    mask = np.zeros(N_JOINTS, dtype=bool)
    mask[[_J[k] for k in pts]] = True
    _derive_trunk(local, mask, cfg)
    c, sn = math.cos(facing_rad), math.sin(facing_rad)
    rot = np.array([[c, -sn, 0.0], [sn, c, 0.0], [0.0, 0.0, 1.0]])
    pos = as_float_array(position_m, "position_m").reshape(-1)
    if pos.shape not in ((2,), (3,)):
        raise InputError(f"position_m must have shape (2,) or (3,), got {pos.shape}")
    origin = np.zeros(3)
    origin[: pos.shape[0]] = pos
    return (s * local) @ rot.T + origin


def synthesize_landmarks(
    skeleton: ArrayLike, human: HumanModel | None = None
) -> NDArray[np.float64]:
    """Plausible 33 MediaPipe landmark positions for a 15-joint skeleton.

    The 12 joint landmarks are the joints; the face points lie on the front
    of the :class:`~hrc_ompl.human.HumanModel` head capsule, the ears on its
    sides, hand points beyond the wrist along the forearm, ankles and toes
    around the heels. Used by the synthetic camera's ``"mediapipe33"``
    detector.

    skeleton: ``(..., 15, 3)`` -> ``(..., 33, 3)`` (m, same frame).
    """
    p = check_skeleton(skeleton)
    hm = human or HumanModel()
    s = hm.scale
    lead = p.shape[:-2]
    out = np.full((*lead, len(MEDIAPIPE_LANDMARKS), 3), np.nan)
    for j, name in _MP_JOINT.items():
        out[..., _MP[name], :] = p[..., _J[j], :]
    l3, c7 = p[..., _J["L3"], :], p[..., _J["C7"], :]
    lateral, up, forward, _ = _trunk_frame(
        p[..., _J["LSHO"], :],
        p[..., _J["RSHO"], :],
        0.5 * (p[..., _J["LHIP"], :] + p[..., _J["RHIP"], :]),
    )
    spine, _ = _unit(c7 - l3, _ZUP)
    r = s * hm.head_radius_m
    centre = c7 + (s * (hm.head_offset_m + 0.5 * hm.head_length_m)) * spine

    def head(f: float, lat: float, u: float) -> NDArray:
        d = f * forward + lat * lateral + u * up
        d = d / np.linalg.norm(d, axis=-1, keepdims=True)
        return centre + r * d

    out[..., _MP["nose"], :] = head(1.0, 0.0, 0.0)
    for side, sgn in (("left", 1.0), ("right", -1.0)):
        out[..., _MP[f"{side}_eye_inner"], :] = head(0.95, sgn * 0.15, 0.25)
        out[..., _MP[f"{side}_eye"], :] = head(0.9, sgn * 0.3, 0.25)
        out[..., _MP[f"{side}_eye_outer"], :] = head(0.8, sgn * 0.45, 0.25)
        out[..., _MP[f"{side}_ear"], :] = head(0.0, sgn * 1.0, 0.1)
        out[..., _MP[f"mouth_{side}"], :] = head(0.9, sgn * 0.2, -0.35)
        L = "L" if sgn > 0 else "R"
        wrist, elbow = p[..., _J[f"{L}WPS"], :], p[..., _J[f"{L}AEL"], :]
        fa, _ = _unit(wrist - elbow, -up)
        hand = s * 0.08
        out[..., _MP[f"{side}_pinky"], :] = wrist + hand * fa - sgn * 0.02 * s * forward
        out[..., _MP[f"{side}_index"], :] = wrist + hand * fa + sgn * 0.02 * s * forward
        out[..., _MP[f"{side}_thumb"], :] = wrist + 0.5 * hand * fa + 0.03 * s * forward
        heel = p[..., _J[f"{L}HEE"], :]
        out[..., _MP[f"{side}_ankle"], :] = heel + s * (0.04 * up + 0.03 * forward)
        out[..., _MP[f"{side}_foot_index"], :] = heel + s * (0.19 * forward - 0.03 * up)
    return out
