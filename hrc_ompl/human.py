"""The 15-joint human skeleton: joint order, bone tree, bone vectors.

Joint order (DESIGN.md): CLAV, C7, LSHO, RSHO, LAEL, RAEL, LWPS, RWPS, L3,
LHIP, RHIP, LKNE, RKNE, LHEE, RHEE. The bone tree is rooted at L3 (the
lumbar spine): L3-C7, C7-CLAV, CLAV-shoulders, upper arms, forearms,
L3-hips, thighs, shins. ``BONES`` lists ``(parent, child)`` pairs in
topological order, so rebuilding positions from the root in list order
always finds the parent already placed.

Positions are metres in the world frame (Z up). A skeleton is ``(15, 3)``;
sequences add leading axes ``(..., 15, 3)``.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

from hrc_ompl.errors import InputError

JOINTS: tuple[str, ...] = (
    "CLAV", "C7", "LSHO", "RSHO", "LAEL", "RAEL", "LWPS", "RWPS",
    "L3", "LHIP", "RHIP", "LKNE", "RKNE", "LHEE", "RHEE",
)  # fmt: skip
N_JOINTS = len(JOINTS)
JOINT_INDEX: dict[str, int] = {name: i for i, name in enumerate(JOINTS)}
ROOT = JOINT_INDEX["L3"]

_BONE_NAMES: tuple[tuple[str, str], ...] = (
    ("L3", "C7"),      # spine
    ("C7", "CLAV"),    # neck base to clavicle notch
    ("CLAV", "LSHO"),  # shoulders
    ("CLAV", "RSHO"),
    ("LSHO", "LAEL"),  # upper arms
    ("RSHO", "RAEL"),
    ("LAEL", "LWPS"),  # forearms
    ("RAEL", "RWPS"),
    ("L3", "LHIP"),    # pelvis to hips
    ("L3", "RHIP"),
    ("LHIP", "LKNE"),  # thighs
    ("RHIP", "RKNE"),
    ("LKNE", "LHEE"),  # shins
    ("RKNE", "RHEE"),
)  # fmt: skip
BONE_NAMES: tuple[tuple[str, str], ...] = _BONE_NAMES
#: ``(14, 2)`` int array of (parent, child) joint indices, topologically ordered.
BONES: NDArray[np.int64] = np.array(
    [(JOINT_INDEX[a], JOINT_INDEX[b]) for a, b in _BONE_NAMES], dtype=np.int64
)
N_BONES = len(BONES)
#: Parent joint of each joint (``-1`` for the root L3).
PARENT: NDArray[np.int64] = np.full(N_JOINTS, -1, dtype=np.int64)
PARENT[BONES[:, 1]] = BONES[:, 0]


def check_skeleton(x: NDArray, name: str = "skeleton") -> NDArray[np.float64]:
    """Return ``x`` as float64 with shape ``(..., 15, 3)`` or raise :class:`InputError`.

    NaN is allowed (it marks a missing joint); the caller decides what to do.
    """
    arr = np.asarray(x, dtype=np.float64)
    if arr.ndim < 2 or arr.shape[-2:] != (N_JOINTS, 3):
        raise InputError(f"{name} must have shape (..., {N_JOINTS}, 3), got {arr.shape}")
    return arr


def bone_vectors(positions: NDArray) -> NDArray[np.float64]:
    """Child minus parent for every bone.

    positions: ``(..., 15, 3)`` -> ``(..., 14, 3)`` in metres.
    """
    p = check_skeleton(positions, "positions")
    return p[..., BONES[:, 1], :] - p[..., BONES[:, 0], :]


def bone_lengths(positions: NDArray) -> NDArray[np.float64]:
    """Length of every bone. positions ``(..., 15, 3)`` -> ``(..., 14)`` metres."""
    return np.linalg.norm(bone_vectors(positions), axis=-1)


def positions_from_bones(root: NDArray, bones: NDArray) -> NDArray[np.float64]:
    """Rebuild joint positions from the L3 root and bone vectors.

    root: ``(..., 3)``; bones: ``(..., 14, 3)`` child-minus-parent vectors in
    ``BONES`` order. Returns ``(..., 15, 3)``. Exact inverse of
    :func:`bone_vectors` given the root position.
    """
    root = np.asarray(root, dtype=np.float64)
    bones = np.asarray(bones, dtype=np.float64)
    if root.shape[-1:] != (3,) or bones.shape[-2:] != (N_BONES, 3):
        raise InputError(
            f"root must be (..., 3) and bones (..., {N_BONES}, 3), got {root.shape}, {bones.shape}"
        )
    lead = np.broadcast_shapes(root.shape[:-1], bones.shape[:-2])
    out = np.empty((*lead, N_JOINTS, 3))
    out[..., ROOT, :] = root
    for k, (parent, child) in enumerate(BONES):
        out[..., child, :] = out[..., parent, :] + bones[..., k, :]
    return out
