"""The forecaster's features (numpy): bone unit vectors and frame-to-frame joint displacements.

Both are invariant to where the person stands. The network additionally sees
them in a *heading frame*: the world frame turned about Z so the person's
last observed facing direction is +X (:func:`heading_yaw`). That is a frame
choice, not a different feature: the features stay bone unit vectors and
displacements, Z stays up, and forecasts are turned back before they leave
the predictor.

Round trip (:func:`encode` -> :func:`decode`) is exact given the first root
position and the bone lengths.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

from hrc_ompl.errors import InputError
from hrc_ompl.human import (
    BONES,
    JOINT_INDEX,
    N_BONES,
    N_JOINTS,
    ROOT,
    check_skeleton,
    positions_from_bones,
)

#: features per frame: 14 bone unit vectors + 15 displacements
N_FEATURES = 3 * N_BONES + 3 * N_JOINTS
_EPS = 1e-9


def bone_directions(positions: NDArray) -> tuple[NDArray, NDArray]:
    """Unit bone vectors ``(..., 14, 3)`` and bone lengths ``(..., 14)`` of ``(..., 15, 3)``."""
    p = check_skeleton(positions, "positions")
    v = p[..., BONES[:, 1], :] - p[..., BONES[:, 0], :]
    n = np.linalg.norm(v, axis=-1)
    return v / np.maximum(n, _EPS)[..., None], n


def displacements(positions: NDArray) -> NDArray[np.float64]:
    """Frame-to-frame joint displacements ``(..., T, 15, 3)``; the first frame's is zero."""
    p = check_skeleton(positions, "positions")
    if p.ndim < 3:
        raise InputError(f"positions must have shape (..., T, 15, 3), got {p.shape}")
    d = np.zeros_like(p)
    d[..., 1:, :, :] = p[..., 1:, :, :] - p[..., :-1, :, :]
    return d


def encode(positions: NDArray) -> NDArray[np.float64]:
    """``(..., T, 15, 3)`` -> features ``(..., T, 87)``: 14x3 bone directions, 15x3 moves."""
    dirs, _ = bone_directions(positions)
    disp = displacements(positions)
    lead = dirs.shape[:-2]
    return np.concatenate([dirs.reshape(*lead, -1), disp.reshape(*lead, -1)], axis=-1)


def decode(features: NDArray, root0: NDArray, lengths: NDArray) -> NDArray[np.float64]:
    """Rebuild positions ``(..., T, 15, 3)`` from features ``(..., T, 87)``.

    root0: ``(..., 3)`` root (L3) position of the first frame; lengths:
    ``(..., 14)`` or ``(..., T, 14)`` bone lengths (metres). The root path is the
    running sum of the root displacements; every other joint hangs off the
    root along the bone directions.
    """
    f = np.asarray(features, dtype=np.float64)
    if f.shape[-1] != N_FEATURES:
        raise InputError(f"features must have last dimension {N_FEATURES}, got {f.shape}")
    lead = f.shape[:-1]
    dirs = f[..., : 3 * N_BONES].reshape(*lead, N_BONES, 3)
    disp = f[..., 3 * N_BONES :].reshape(*lead, N_JOINTS, 3)
    lengths = np.asarray(lengths, dtype=np.float64)
    if lengths.shape[-1] != N_BONES:
        raise InputError(f"lengths must have last dimension {N_BONES}, got {lengths.shape}")
    if lengths.ndim == dirs.ndim - 2:  # (..., 14): same for every frame
        lengths = lengths[..., None, :]
    root = np.asarray(root0, dtype=np.float64)[..., None, :] + np.cumsum(
        disp[..., ROOT, :], axis=-2
    )
    return positions_from_bones(root, dirs * lengths[..., None])


def heading_yaw(pose: NDArray) -> NDArray[np.float64]:
    """Facing direction about Z (rad) of skeletons ``(..., 15, 3)``: ``(...)``.

    Forward is perpendicular to the horizontal left-right line (mean of the
    shoulder and hip lines), with left = Z x forward.
    """
    p = check_skeleton(pose, "pose")
    J = JOINT_INDEX
    lat = (p[..., J["LSHO"], :] - p[..., J["RSHO"], :]) + (
        p[..., J["LHIP"], :] - p[..., J["RHIP"], :]
    )
    return np.arctan2(-lat[..., 0], lat[..., 1])


def rot_z(yaw: NDArray) -> NDArray[np.float64]:
    """Rotation matrices ``(..., 3, 3)`` about +Z by ``yaw`` (rad)."""
    yaw = np.asarray(yaw, dtype=np.float64)
    c, s = np.cos(yaw), np.sin(yaw)
    R = np.zeros((*yaw.shape, 3, 3))
    R[..., 0, 0], R[..., 0, 1], R[..., 1, 0], R[..., 1, 1], R[..., 2, 2] = c, -s, s, c, 1.0
    return R


def to_heading_frame(history: NDArray) -> tuple[NDArray, NDArray, NDArray]:
    """Express histories ``(N, T, 15, 3)`` in their heading frame, origin at the last root.

    Returns ``(canonical (N, T, 15, 3), origin (N, 3), R (N, 3, 3))`` with
    ``world = canonical @ R.T + origin``.
    """
    h = check_skeleton(history, "history")
    if h.ndim != 4:
        raise InputError(f"history must have shape (N, T, 15, 3), got {h.shape}")
    origin = h[:, -1, ROOT, :].copy()
    R = rot_z(heading_yaw(h[:, -1]))
    canon = np.einsum("ntjb,nba->ntja", h - origin[:, None, None, :], R)  # x @ R
    return canon, origin, R


def from_heading_frame(canon: NDArray, origin: NDArray, R: NDArray) -> NDArray[np.float64]:
    """Inverse of :func:`to_heading_frame` for ``(N, H, 15, 3)`` arrays."""
    return np.einsum("nhja,nba->nhjb", canon, R) + origin[:, None, None, :]
