"""The 15-joint human skeleton: joint order, bone tree, bone vectors.

Joint order (DESIGN.md): CLAV, C7, LSHO, RSHO, LAEL, RAEL, LWPS, RWPS, L3,
LHIP, RHIP, LKNE, RKNE, LHEE, RHEE. The bone tree is rooted at L3 (the
lumbar spine): L3-C7, C7-CLAV, CLAV-shoulders, upper arms, forearms,
L3-hips, thighs, shins. ``BONES`` lists ``(parent, child)`` pairs in
topological order, so rebuilding positions from the root in list order
always finds the parent already placed.

Positions are metres in the world frame (Z up). A skeleton is ``(15, 3)``;
sequences add leading axes ``(..., 15, 3)``.

The body model for the risk field is :class:`HumanModel`: 15 capsules (the 14
bones plus a head above C7) with anthropometric radii, inflated by forecast
spread (``k * sigma``) and by the missing-joint policy of
:func:`fill_missing` (worst-case speed x time since last seen, or the bone
chain to an observed joint, whichever is tighter; nothing known -> the risk
field returns +inf and the robot holds).
"""

from __future__ import annotations

from dataclasses import dataclass, fields

import numpy as np
from numpy.typing import NDArray

from hrc_ompl._checks import require_positive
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


# ---------------------------------------------------------------------------
# Capsule model
# ---------------------------------------------------------------------------
#
# The body is 15 capsules: one per bone (14, in ``BONES`` order) plus the head
# (index ``HEAD_CAPSULE`` = 14). The 15 joints have no head point, so the head
# axis is placed above C7 along the spine direction L3 -> C7.

#: Number of human capsules: 14 bones + the head.
N_CAPSULES = N_BONES + 1
#: Index of the head capsule in :meth:`HumanModel.capsules` output.
HEAD_CAPSULE = N_BONES
#: Capsule names: ``"L3-C7"``, ... in ``BONES`` order, then ``"head"``.
CAPSULE_NAMES: tuple[str, ...] = (*(f"{a}-{b}" for a, b in _BONE_NAMES), "head")

#: Which :class:`HumanModel` radius field each bone uses.
_BONE_LIMB: tuple[str, ...] = (
    "torso", "torso",            # spine, C7-CLAV (upper chest)
    "shoulder", "shoulder",      # CLAV-shoulders (shoulder girdle / deltoid)
    "upper_arm", "upper_arm",
    "forearm", "forearm",
    "pelvis", "pelvis",
    "thigh", "thigh",
    "shin", "shin",
)  # fmt: skip

#: Generous upper bounds on each bone's length (m) for a person of ``scale``
#: 1 (about the 99th percentile of adult men, rounded up; CLAV-SHO and
#: L3-hip are the skeleton's shoulder and pelvis "bones"). Used only by the
#: missing-joint policy: a joint can never be farther from an observed
#: neighbour than the bones between them.
MAX_BONE_LENGTHS_M: NDArray[np.float64] = np.array(
    [0.60, 0.20, 0.25, 0.25, 0.38, 0.38, 0.32, 0.32, 0.25, 0.25, 0.52, 0.52, 0.52, 0.52]
)

#: Worst-case body-part speed (m/s) for the missing-joint policy: ISO 13855's
#: approach speed of hand/arm, K = 2000 mm/s.
ISO13855_SPEED_MPS = 2.0

_C7 = JOINT_INDEX["C7"]
_FOREARMS = (6, 7)  # bone indices LAEL-LWPS, RAEL-RWPS
_ZUP = np.array([0.0, 0.0, 1.0])


@dataclass(frozen=True)
class HumanModel:
    """Capsule radii of a person, with anthropometric defaults (metres).

    Defaults are for an adult of about 1.75 m in everyday clothing (half the
    typical limb circumference / 2π, rounded up by 1-2 cm); ``scale``
    multiplies every radius, the head placement, the hand length and the
    bone-length bounds, so ``scale=0.9`` is a smaller person. The skeleton
    itself sets the bone lengths.

    Attributes
    ----------
    torso_radius_m : float
        Spine (L3-C7) and upper-chest (C7-CLAV) capsules. Chest half-depth is
        ~0.11 m and half-width ~0.17 m; 0.15 m covers most of the trunk.
    shoulder_radius_m : float
        CLAV-LSHO / CLAV-RSHO capsules.
    upper_arm_radius_m, forearm_radius_m, pelvis_radius_m, thigh_radius_m, shin_radius_m : float
        Limb capsules.
    hand_length_m : float
        The forearm capsule is extended beyond the wrist by this much along
        elbow -> wrist, so the hand (which has no joint) is covered.
    head_radius_m : float
        Head capsule radius.
    head_offset_m, head_length_m : float
        The head axis runs from ``C7 + head_offset_m * u`` to
        ``C7 + (head_offset_m + head_length_m) * u`` with ``u`` the unit
        spine direction L3 -> C7 (world +Z when the spine is degenerate).
        Defaults put the top of the head 0.25 m above C7 (stature minus
        cervicale height for a 1.75 m adult).
    scale : float
        Person scale factor (> 0).
    speed_mps : float
        Worst-case speed of a body part used by the missing-joint policy
        (default 2.0 m/s, ISO 13855).
    """

    torso_radius_m: float = 0.15
    shoulder_radius_m: float = 0.07
    upper_arm_radius_m: float = 0.06
    forearm_radius_m: float = 0.05
    pelvis_radius_m: float = 0.11
    thigh_radius_m: float = 0.08
    shin_radius_m: float = 0.06
    hand_length_m: float = 0.10
    head_radius_m: float = 0.11
    head_offset_m: float = 0.08
    head_length_m: float = 0.06
    scale: float = 1.0
    speed_mps: float = ISO13855_SPEED_MPS

    def __post_init__(self) -> None:
        for f in fields(self):
            allow_zero = f.name in ("hand_length_m", "head_offset_m", "head_length_m")
            require_positive(getattr(self, f.name), f.name, allow_zero=allow_zero)

    @property
    def bone_radii(self) -> NDArray[np.float64]:
        """``(14,)`` scaled capsule radius of every bone (m), ``BONES`` order."""
        return self.scale * np.array([getattr(self, f"{limb}_radius_m") for limb in _BONE_LIMB])

    @property
    def radii(self) -> NDArray[np.float64]:
        """``(15,)`` scaled nominal radii of all capsules (bones, then head)."""
        return np.append(self.bone_radii, self.scale * self.head_radius_m)

    @property
    def max_bone_lengths_m(self) -> NDArray[np.float64]:
        """``(14,)`` scaled upper bounds on bone lengths (missing-joint policy)."""
        return self.scale * MAX_BONE_LENGTHS_M

    def capsules(
        self,
        skeleton: NDArray,
        spread: NDArray | None = None,
        k_sigma: float = 2.0,
        *,
        extra_m: NDArray | None = None,
    ) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        """Place the 15 body capsules on a skeleton.

        Parameters
        ----------
        skeleton : (..., 15, 3) array
            Joint positions (m, world frame). NaN propagates to the output.
        spread : (..., 15) array, optional
            Per-joint standard deviation (m) of an uncertain forecast.
        k_sigma : float
            Robust inflation factor: a joint's uncertainty radius is
            ``k_sigma * spread``.
        extra_m : (..., 15) array, optional
            Additional per-joint uncertainty radius (m), e.g. from
            :func:`fill_missing`.

        Returns
        -------
        segments : (..., 15, 2, 3) array
            Capsule axis endpoints, bones in ``BONES`` order then the head.
        radii : (..., 15) array
            Capsule radii (m): nominal radius plus the inflation. A bone is
            inflated by the larger uncertainty radius of its two joints (which
            bounds every point of the segment); the forearm adds the effect of
            the elbow/wrist uncertainty on the hand direction, and the head the
            effect of the L3/C7 uncertainty on the spine direction (lever arm
            ``s * min(2, 2 (u_a + u_b) / ℓ)`` for a point ``s`` along a bone of
            length ``ℓ``).
        """
        p = check_skeleton(skeleton)
        lead = p.shape[:-2]
        u = np.zeros((*lead, N_JOINTS))
        if spread is not None:
            sp = np.asarray(spread, dtype=np.float64)
            if sp.shape[-1:] != (N_JOINTS,):
                raise InputError(f"spread must have shape (..., {N_JOINTS}), got {sp.shape}")
            if np.any(sp < 0):
                raise InputError(f"spread must be >= 0 (m), got min {np.nanmin(sp)!r}")
            u = u + require_positive(k_sigma, "k_sigma", allow_zero=True) * sp
        if extra_m is not None:
            ex = np.asarray(extra_m, dtype=np.float64)
            if ex.shape[-1:] != (N_JOINTS,):
                raise InputError(f"extra_m must have shape (..., {N_JOINTS}), got {ex.shape}")
            if np.any(ex < 0):
                raise InputError(f"extra_m must be >= 0 (m), got min {np.nanmin(ex)!r}")
            u = u + ex
        lead = np.broadcast_shapes(lead, u.shape[:-1])
        p = np.broadcast_to(p, (*lead, N_JOINTS, 3))
        u = np.broadcast_to(u, (*lead, N_JOINTS))

        seg = np.empty((*lead, N_CAPSULES, 2, 3))
        seg[..., :N_BONES, 0, :] = p[..., BONES[:, 0], :]
        seg[..., :N_BONES, 1, :] = p[..., BONES[:, 1], :]
        u_par, u_chi = u[..., BONES[:, 0]], u[..., BONES[:, 1]]
        infl = np.empty((*lead, N_CAPSULES))
        infl[..., :N_BONES] = np.maximum(u_par, u_chi)

        s = self.scale
        # Forearms: extend beyond the wrist to cover the hand.
        hand = s * self.hand_length_m
        if hand > 0:
            for bone in _FOREARMS:
                a, b = seg[..., bone, 0, :], seg[..., bone, 1, :]
                v = b - a
                ell = np.linalg.norm(v, axis=-1)
                ok = ell > 1e-9
                d = np.where(ok[..., None], v / np.where(ok, ell, 1.0)[..., None], 0.0)
                seg[..., bone, 1, :] = b + hand * d
                ua, ub = u_par[..., bone], u_chi[..., bone]
                lever = np.where(ok, np.minimum(2.0, 2.0 * (ua + ub) / np.where(ok, ell, 1.0)), 2.0)
                # The hand tip moves with the wrist plus the direction error;
                # a degenerate forearm leaves the hand direction unknown.
                infl[..., bone] = np.maximum(ua, ub + hand * lever)

        # Head above C7 along the spine direction.
        l3, c7 = p[..., ROOT, :], p[..., _C7, :]
        v = c7 - l3
        ell = np.linalg.norm(v, axis=-1)
        ok = ell > 1e-9
        d = np.where(ok[..., None], v / np.where(ok, ell, 1.0)[..., None], _ZUP)
        h0 = s * self.head_offset_m
        h1 = s * (self.head_offset_m + self.head_length_m)
        seg[..., HEAD_CAPSULE, 0, :] = c7 + h0 * d
        seg[..., HEAD_CAPSULE, 1, :] = c7 + h1 * d
        u_l3, u_c7 = u[..., ROOT], u[..., _C7]
        lever = np.where(ok, np.minimum(2.0, 2.0 * (u_l3 + u_c7) / np.where(ok, ell, 1.0)), 2.0)
        infl[..., HEAD_CAPSULE] = u_c7 + h1 * lever
        if not np.all(ok):
            # Degenerate spine: the head direction is a guess, so cover every
            # direction (a sphere of radius h1 around C7).
            infl[..., HEAD_CAPSULE] = np.where(ok, infl[..., HEAD_CAPSULE], u_c7 + h1)

        radii = self.radii + infl
        return seg, radii


# ---------------------------------------------------------------------------
# Missing-joint policy
# ---------------------------------------------------------------------------


@dataclass(frozen=True)
class FilledSkeleton:
    """Output of :func:`fill_missing`.

    Attributes
    ----------
    positions : (T, 15, 3) array
        Joint positions with every fillable missing joint filled (m).
    extra_m : (T, 15) array
        Uncertainty radius of each joint (m): 0 where observed, the bound of
        the policy where filled, ``inf`` where nothing is known.
    known : (T,) bool array
        False where a frame has no observed joint and nothing to fill from:
        the person could be anywhere, and the risk field returns ``+inf``.
    observed : (T, 15) bool array
        The mask that was applied (True = observed and finite).
    """

    positions: NDArray[np.float64]
    extra_m: NDArray[np.float64]
    known: NDArray[np.bool_]
    observed: NDArray[np.bool_]


def fill_missing(
    positions: NDArray,
    mask: NDArray | None = None,
    times_s: NDArray | None = None,
    *,
    model: HumanModel | None = None,
    direction: str = "past",
    dt_s: float = 0.1,
) -> FilledSkeleton:
    """Fill missing joints of a skeleton sequence, with a sound uncertainty radius.

    The policy, per frame ``t`` and missing joint ``j`` (the occlusion
    scenario depends on it):

    1. **Time bound** -- take the joint's position at the nearest frame
       ``t'`` where it was observed (earlier frames only for
       ``direction="past"``, the live case; either side for ``"nearest"``,
       e.g. a forecast horizon), with uncertainty radius
       ``model.speed_mps * |t - t'|`` (worst-case speed, default 2.0 m/s per
       ISO 13855).
    2. **Tree bound** -- a joint is never farther from a joint of known
       position than the bones between them, so the uncertainty of joint
       ``j`` is also bounded by ``u_i + Σ max_bone_length`` along the bone
       tree from any joint ``i`` (observed, or filled by the time bound with
       radius ``u_i``), taking ``i``'s position.

    The smaller of the bounds wins (both contain the true position while the
    person moves no faster than ``speed_mps``). A frame with no observed
    joint and nothing seen in the allowed time window is *unknown*
    (``known=False``, ``extra_m=inf``): the person could be anywhere, and
    :class:`hrc_ompl.risk.RiskField` then returns ``+inf`` (the robot holds).

    Parameters
    ----------
    positions : (T, 15, 3) or (15, 3) array
        Joint positions (m); missing joints may hold anything (NaN by
        convention).
    mask : (T, 15) bool array, optional
        True = observed. ``None`` means "observed where finite". Entries that
        are True but not finite are treated as missing (never trusted).
    times_s : (T,) array, optional
        Frame times (s), non-decreasing; default ``dt_s * arange(T)``.
    model : HumanModel, optional
        Supplies ``speed_mps`` and the bone-length bounds (default model).
    direction : {"past", "nearest"}
        Which observed frames the time bound may use.
    dt_s : float
        Frame period when ``times_s`` is not given.

    Returns
    -------
    FilledSkeleton
    """
    model = model or HumanModel()
    p = check_skeleton(positions, "positions")
    single = p.ndim == 2
    if single:
        p = p[None]
    if p.ndim != 3:
        raise InputError(f"positions must have shape (T, 15, 3) or (15, 3), got {p.shape}")
    n_t = p.shape[0]
    if n_t == 0:
        raise InputError("positions must have at least one frame, got T=0")
    finite = np.all(np.isfinite(p), axis=-1)
    if mask is None:
        obs = finite
    else:
        m = np.asarray(mask)
        if single and m.shape == (N_JOINTS,):
            m = m[None]
        if m.shape != (n_t, N_JOINTS):
            raise InputError(f"mask must have shape ({n_t}, {N_JOINTS}), got {m.shape}")
        obs = m.astype(bool) & finite
    if times_s is None:
        t = require_positive(dt_s, "dt_s") * np.arange(n_t, dtype=np.float64)
    else:
        t = np.asarray(times_s, dtype=np.float64).reshape(-1)
        if t.shape != (n_t,) or not np.all(np.isfinite(t)):
            raise InputError(f"times_s must be ({n_t},) finite seconds, got shape {t.shape}")
        if np.any(np.diff(t) < 0):
            raise InputError("times_s must be non-decreasing")
    if direction not in ("past", "nearest"):
        raise InputError(f"direction must be 'past' or 'nearest', got {direction!r}")

    speed = model.speed_mps
    out = np.where(obs[..., None], p, np.nan)
    extra = np.where(obs, 0.0, np.inf)

    # 1. Time bound: nearest allowed observed frame of the same joint.
    for j in range(N_JOINTS):
        seen = np.flatnonzero(obs[:, j])
        if seen.size == 0 or seen.size == n_t:
            continue
        miss = np.flatnonzero(~obs[:, j])
        pos = np.searchsorted(seen, miss)  # first seen frame after each miss
        prev = seen[np.clip(pos - 1, 0, seen.size - 1)]
        has_prev = pos > 0
        e_prev = np.where(has_prev, speed * (t[miss] - t[prev]), np.inf)
        src, e = prev, e_prev
        if direction == "nearest":
            nxt = seen[np.clip(pos, 0, seen.size - 1)]
            has_next = pos < seen.size
            e_next = np.where(has_next, speed * (t[nxt] - t[miss]), np.inf)
            use_next = e_next < e_prev
            src, e = np.where(use_next, nxt, prev), np.where(use_next, e_next, e_prev)
        ok = np.isfinite(e)
        extra[miss[ok], j] = e[ok]
        out[miss[ok], j] = p[src[ok], j]

    # 2. Tree bound: multi-source shortest path over the bone tree per frame
    # (15 nodes; Bellman-Ford sweeps converge within the tree's diameter).
    bound = model.max_bone_lengths_m
    for _ in range(N_JOINTS):
        changed = False
        for k, (a, b) in enumerate(BONES):
            for x, y in ((a, b), (b, a)):
                cand = extra[:, x] + bound[k]
                better = cand < extra[:, y]
                if np.any(better):
                    changed = True
                    extra[better, y] = cand[better]
                    out[better, y] = out[better, x]
        if not changed:
            break

    known = np.all(np.isfinite(extra), axis=-1)
    if single:
        return FilledSkeleton(out[0], extra[0], known[:1], obs[0])
    return FilledSkeleton(out, extra, known, obs)


def neutral_pose(
    root_xy: tuple[float, float] = (0.0, 0.0), yaw: float = 0.0, scale: float = 1.0
) -> NDArray[np.float64]:
    """A standing person, arms hanging, as a ``(15, 3)`` skeleton (m, world frame).

    ``root_xy`` places L3 on the floor plane, ``yaw`` (rad) turns the person
    about +Z (yaw 0 faces +X), ``scale`` scales a 1.75 m adult. Handy for
    tests, benchmarks and examples.
    """
    # x forward, y left, z up, for a person facing +X at the origin.
    local = np.array(
        [
            [0.07, 0.00, 1.44],  # CLAV
            [-0.04, 0.00, 1.50],  # C7
            [0.00, 0.19, 1.44],  # LSHO
            [0.00, -0.19, 1.44],  # RSHO
            [0.00, 0.21, 1.14],  # LAEL
            [0.00, -0.21, 1.14],  # RAEL
            [0.02, 0.22, 0.88],  # LWPS
            [0.02, -0.22, 0.88],  # RWPS
            [0.00, 0.00, 1.05],  # L3
            [0.00, 0.09, 0.95],  # LHIP
            [0.00, -0.09, 0.95],  # RHIP
            [0.02, 0.10, 0.52],  # LKNE
            [0.02, -0.10, 0.52],  # RKNE
            [-0.03, 0.10, 0.08],  # LHEE
            [-0.03, -0.10, 0.08],  # RHEE
        ]
    )
    c, s = np.cos(yaw), np.sin(yaw)
    rot = np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])
    out = scale * local @ rot.T
    out[:, 0] += root_xy[0]
    out[:, 1] += root_xy[1]
    return out
