"""Lift 2-D landmarks + a depth image to a world-frame 15-joint skeleton.

One frame goes through these steps (all vectorised over frames and
landmarks except the per-frame plausibility graph):

1. **Gate** landmarks outside the image or below ``visibility_threshold``.
2. **Read depth** robustly under each landmark (:func:`read_depth`).
3. **Surface -> joint centre.** A depth camera sees skin and clothes; a
   joint centre lies behind them by about the limb radius. A joint landmark
   first gets the offset of the widest capsule at that joint
   (:class:`~hrc_ompl.human.HumanModel` radii, along the pixel ray). With
   ``surface_correction="model"`` the offset is then refined: place the
   body capsules on the current estimate, ray-cast each joint's pixel
   against them, and set ``offset = joint depth - predicted surface depth``
   (``refine_iterations`` fixed-point steps; the offset hardly depends on
   where the body is along the ray, so one or two steps converge). This is
   what makes the noise-free round trip exact to sub-centimetre, and it
   follows self-occlusion by other body parts.
4. **Camera -> world** through the mount (``R_z(yaw) R_y(beta) R_x(alpha)``, plus
   the mounting translation).
5. **Plausibility.** Bone lengths (and the shoulder and hip widths) must lie
   within ``bone_length_tolerance`` (relative) plus ``bone_length_slack_m``
   of an adult of ``person_height_m`` (:func:`reference_skeleton`); across
   a missing joint only the sum of the two bones bounds the distance. The
   joints joined by plausible bones form components; only the largest is
   kept (ties: the one with more trunk joints). So a wrist read on an
   occluder 40 cm in front of the arm, a foot on a flying pixel or a leg
   behind a box becomes *masked*, never a wrong point.
6. **33 -> 15** (MediaPipe): CLAV, C7 and L3 are derived from the accepted
   shoulders and hips (:mod:`hrc_ompl.perception.landmarks`).
"""

from __future__ import annotations

import functools
from dataclasses import dataclass, field
from enum import IntEnum

import numpy as np
from numpy.typing import ArrayLike, NDArray

from hrc_ompl._checks import as_float_array, require_positive
from hrc_ompl.errors import InputError
from hrc_ompl.human import BONES, JOINT_INDEX, N_JOINTS, HumanModel
from hrc_ompl.perception._kernels import (
    derive_trunk_batch,
    derive_trunk_kernel,
    plausible_kernel,
    refine_kernel,
)
from hrc_ompl.perception.camera import CameraIntrinsics
from hrc_ompl.perception.depth import DepthReadoutConfig, check_depth_image, read_depth
from hrc_ompl.perception.imu import CameraMount
from hrc_ompl.perception.landmarks import (
    JOINT_LANDMARK,
    MappingConfig,
    check_layout,
    n_landmarks,
    reference_skeleton,
)

__all__ = ["JointStatus", "LiftConfig", "LiftResult", "body_capsules", "lift_landmarks"]

_J = JOINT_INDEX
_TRUNK = frozenset(_J[n] for n in ("CLAV", "C7", "L3", "LSHO", "RSHO", "LHIP", "RHIP"))
_TRUNK_MASK = np.zeros(N_JOINTS, dtype=bool)
_TRUNK_MASK[list(_TRUNK)] = True
_DERIVED_33 = (_J["CLAV"], _J["C7"], _J["L3"])
_ZUP = np.array([0.0, 0.0, 1.0])
#: Finite-difference step of the observability slope (m of planar depth).
_FD_STEP_M = 0.01


class JointStatus(IntEnum):
    """Why a joint is (not) reported."""

    OK = 0
    OUTSIDE_IMAGE = 1
    LOW_VISIBILITY = 2
    NO_DEPTH = 3
    IMPLAUSIBLE = 4
    MISSING_SOURCE = 5  # a derived joint (CLAV, C7, L3) lacks a landmark it needs
    HIDDEN_BY_BODY = 6  # the pixel sees another body part; the joint's depth is unknown
    DEPTH_FROM_PRIOR = 7  # reported: trunk joint on its pixel ray, depth from the shoulders/hips


@dataclass(frozen=True)
class LiftConfig:
    """Settings of :func:`lift_landmarks`.

    Attributes
    ----------
    visibility_threshold : float
        Landmarks with visibility below this are missing, in [0, 1].
    readout : DepthReadoutConfig
        Depth read-out under each landmark.
    surface_correction : str
        ``"model"`` (capsule ray-cast, default), ``"radius"`` (widest capsule
        radius at the joint) or ``"none"`` (joint on the visible surface).
    refine_iterations : int
        Fixed-point steps of the ``"model"`` correction (>= 1).
    max_surface_offset_m : float
        Largest accepted surface-to-centre offset (m); a larger prediction
        (e.g. the ray meets another body part far in front) keeps the radius
        offset.
    min_observability : float
        With ``"model"``: how much the predicted surface depth must move per
        metre the joint moves along its ray (the secant slope). Below it the
        pixel sees a surface that another joint places (C7 behind the chest
        seen from the front, a far arm behind the torso): a trunk joint then
        takes its depth from the shoulders/hips prior
        (:attr:`JointStatus.DEPTH_FROM_PRIOR`), a limb joint is masked
        (:attr:`JointStatus.HIDDEN_BY_BODY`).
    max_surface_residual_m : float
        A joint whose predicted surface still misses the measured depth by
        more than this after the refinement is treated the same way (m).
    direct_margin_m, rigid_slope : float
        A joint counts as *directly observed* when the surface on its ray lies
        within its widest capsule radius + ``direct_margin_m`` (m) of it, or
        moves with it at slope >= ``rigid_slope``; otherwise it is treated as
        unobservable too.
    plausibility : bool
        Run the bone-length plausibility check.
    person_height_m : float
        Stature the nominal bone lengths are scaled to (m).
    bone_length_tolerance : float
        Relative tolerance on nominal bone lengths (covers people from
        about 1.4 to 2.1 m at the defaults).
    bone_length_slack_m : float
        Absolute tolerance added to it (m): lifting noise, capsule offsets.
    min_joints : int
        Fewer plausible joints than this in a frame masks the whole person.
    min_evidence_m : float
        The accepted body part must contain at least this much verified bone
        length (sum of nominal lengths of its plausible bones, m); less
        carries no evidence of scale (e.g. a forearm alone, or three trunk
        joints read on a box near the camera) and masks the whole person.
    mapping : MappingConfig
        Coefficients of the derived MediaPipe joints.
    """

    visibility_threshold: float = 0.5
    readout: DepthReadoutConfig = field(default_factory=DepthReadoutConfig)
    surface_correction: str = "model"
    refine_iterations: int = 3
    max_surface_offset_m: float = 0.3
    min_observability: float = 0.3
    max_surface_residual_m: float = 0.03
    direct_margin_m: float = 0.05
    rigid_slope: float = 0.7
    plausibility: bool = True
    person_height_m: float = 1.75
    bone_length_tolerance: float = 0.2
    bone_length_slack_m: float = 0.03
    min_joints: int = 2
    min_evidence_m: float = 0.5
    mapping: MappingConfig = field(default_factory=MappingConfig)

    def __post_init__(self) -> None:
        if not 0.0 <= float(self.visibility_threshold) <= 1.0:
            raise InputError(
                f"visibility_threshold must be in [0, 1], got {self.visibility_threshold!r}"
            )
        if self.surface_correction not in ("model", "radius", "none"):
            raise InputError(
                "surface_correction must be 'model', 'radius' or 'none', "
                f"got {self.surface_correction!r}"
            )
        for name in ("refine_iterations", "min_joints"):
            v = getattr(self, name)
            if int(v) != v or v < 1:
                raise InputError(f"{name} must be an integer >= 1, got {v!r}")
        require_positive(self.max_surface_offset_m, "max_surface_offset_m")
        require_positive(self.min_observability, "min_observability", allow_zero=True)
        require_positive(self.max_surface_residual_m, "max_surface_residual_m")
        require_positive(self.direct_margin_m, "direct_margin_m", allow_zero=True)
        require_positive(self.rigid_slope, "rigid_slope", allow_zero=True)
        require_positive(self.person_height_m, "person_height_m")
        require_positive(self.bone_length_tolerance, "bone_length_tolerance", allow_zero=True)
        require_positive(self.bone_length_slack_m, "bone_length_slack_m", allow_zero=True)
        require_positive(self.min_evidence_m, "min_evidence_m", allow_zero=True)


@dataclass(frozen=True)
class LiftResult:
    """Output of :func:`lift_landmarks` (leading axes as the input's).

    Attributes
    ----------
    joints : (..., 15, 3) array
        World-frame joints (m), NaN where ``mask`` is False.
    mask : (..., 15) bool array
    status : (..., 15) int8 array
        :class:`JointStatus` per joint.
    landmarks_world : (..., L, 3) array
        Every lifted landmark (joint landmarks at the joint centre, the
        others on the visible surface), NaN where missing.
    landmark_depth : (..., L) array
        Robust surface depth read under each landmark (m), NaN where none.
    """

    joints: NDArray[np.float64]
    mask: NDArray[np.bool_]
    status: NDArray[np.int8]
    landmarks_world: NDArray[np.float64]
    landmark_depth: NDArray[np.float64]


#: Bone neighbours of each joint.
_NEIGHBOURS: tuple[tuple[int, ...], ...] = tuple(
    tuple(int(b) if a == j else int(a) for a, b in BONES if j in (a, b)) for j in range(N_JOINTS)
)
#: A bone shorter than this fraction of its nominal length in the image is "end-on".
_FORESHORTENED = 0.5


def _own_capsules15() -> NDArray[np.bool_]:
    """``(15, 15)``: the capsules that form each joint's own body part.

    The bones at the joint; the trunk joints (CLAV, C7, L3) share one torso
    surface (spine, upper chest, shoulder girdle, pelvis); C7 also owns the
    neck under the head capsule.
    """
    own = np.zeros((N_JOINTS, 15), dtype=bool)
    for k, (a, b) in enumerate(BONES):
        own[a, k] = own[b, k] = True
    for name in ("CLAV", "C7", "L3"):
        own[_J[name], [0, 1, 2, 3, 8, 9]] = True
    own[_J["C7"], 14] = True
    return own


#: ``(15, 15)`` own capsules of each joint (also the synthetic detector's rule).
OWN_CAPSULES = _own_capsules15()


def _ref_bone_lengths() -> dict[tuple[int, int], float]:
    ref = reference_skeleton()
    return {
        (min(int(a), int(b)), max(int(a), int(b))): float(np.linalg.norm(ref[a] - ref[b]))
        for a, b in BONES
    }


#: Nominal bone lengths (m) of the 1.75 m reference adult, keyed by sorted joint pair.
_REF_BONE = _ref_bone_lengths()
#: The same as a (15, 15) matrix (0 where no bone).
_REF_BONE_MATRIX = np.zeros((N_JOINTS, N_JOINTS))
for (_a, _b), _len in _REF_BONE.items():
    _REF_BONE_MATRIX[_a, _b] = _REF_BONE_MATRIX[_b, _a] = _len


@functools.lru_cache(maxsize=4)
def _column_of(layout: str) -> NDArray[np.int64]:
    """(15,) column of each joint among the layout's direct joints, -1 for derived ones."""
    jdirect = np.nonzero(JOINT_LANDMARK[layout] >= 0)[0]
    col = np.full(N_JOINTS, -1, dtype=np.int64)
    col[jdirect] = np.arange(jdirect.size)
    return col


def _mapping_args(cfg: LiftConfig) -> tuple[float, float, float]:
    m = cfg.mapping
    return m.c7_up_per_shoulder_width, m.c7_back_per_shoulder_width, m.l3_fraction


@functools.lru_cache(maxsize=32)
def _joint_radii(human: HumanModel) -> NDArray[np.float64]:
    """``(15,)`` widest bone-capsule radius at each joint (m) (cached; do not modify)."""
    r = np.zeros(N_JOINTS)
    br = human.bone_radii
    for k, (a, b) in enumerate(BONES):
        r[a] = max(r[a], br[k])
        r[b] = max(r[b], br[k])
    return r


_FOREARMS = (6, 7)  # bone indices of LAEL-LWPS, RAEL-RWPS (HumanModel extends them)
_BONE_A, _BONE_B = BONES[:, 0], BONES[:, 1]


def body_capsules(joints: NDArray, human: HumanModel) -> tuple[NDArray, NDArray]:
    """:meth:`HumanModel.capsules` without uncertainty inflation, fast.

    The same geometry (bones, forearms extended by the hand, head above C7
    along L3 -> C7) with none of the spread bookkeeping: about 20x faster,
    which the per-frame refinement needs. ``(F, 15, 3)`` ->
    (``(F, 15, 2, 3)``, ``(F, 15)``); NaN joints give NaN capsules.
    """
    nf = joints.shape[0]
    seg = np.empty((nf, 15, 2, 3))
    seg[:, :14, 0] = joints[:, _BONE_A]
    seg[:, :14, 1] = joints[:, _BONE_B]
    s = human.scale
    hand = s * human.hand_length_m
    if hand > 0:
        for bone in _FOREARMS:
            v = seg[:, bone, 1] - seg[:, bone, 0]
            n = np.linalg.norm(v, axis=-1, keepdims=True)
            with np.errstate(invalid="ignore", divide="ignore"):
                d = np.where(n > 1e-9, v / n, 0.0)
            seg[:, bone, 1] = seg[:, bone, 1] + hand * d
    l3, c7 = joints[:, _J["L3"]], joints[:, _J["C7"]]
    v = c7 - l3
    n = np.linalg.norm(v, axis=-1, keepdims=True)
    with np.errstate(invalid="ignore", divide="ignore"):
        d = np.where(n > 1e-9, v / n, np.array([0.0, 0.0, 1.0]))
    d = np.where(np.isnan(n), np.nan, d)
    seg[:, 14, 0] = c7 + s * human.head_offset_m * d
    seg[:, 14, 1] = c7 + s * (human.head_offset_m + human.head_length_m) * d
    return seg, np.broadcast_to(human.radii, (nf, 15))


@dataclass(frozen=True)
class _Graph:
    """Plausibility graph: nodes are joints, edges carry [lo, hi] distance bounds."""

    nodes: tuple[int, ...]
    edges: NDArray[np.int64]  # (E, 2)
    lo: NDArray[np.float64]
    hi: NDArray[np.float64]
    skip: NDArray[np.int64]  # (S, 3): a, middle, c
    skip_hi: NDArray[np.float64]
    skip_bounds: NDArray[np.float64]  # (S, 4): lo, hi of a-middle, lo, hi of middle-c
    node_mask: NDArray[np.bool_]  # (15,) joints in the graph


_GRAPHS: dict[tuple, _Graph] = {}


def _graph(layout: str, cfg: LiftConfig) -> _Graph:
    key = (layout, cfg.person_height_m, cfg.bone_length_tolerance, cfg.bone_length_slack_m)
    if key in _GRAPHS:
        return _GRAPHS[key]
    ref = reference_skeleton(cfg.person_height_m, config=cfg.mapping)
    pairs = [("LSHO", "RSHO"), ("LHIP", "RHIP")]
    if layout == "joints15":
        edges = [tuple(e) for e in BONES.tolist()]
        nodes = tuple(range(N_JOINTS))
    else:
        pairs += [("LSHO", "LHIP"), ("RSHO", "RHIP")]
        edges = [(a, b) for a, b in BONES.tolist() if a not in _DERIVED_33 and b not in _DERIVED_33]
        nodes = tuple(j for j in range(N_JOINTS) if j not in _DERIVED_33)
    edges += [(_J[a], _J[b]) for a, b in pairs]
    e = np.array(edges, dtype=np.int64)
    nominal = np.linalg.norm(ref[e[:, 0]] - ref[e[:, 1]], axis=1)
    tol, slack = cfg.bone_length_tolerance, cfg.bone_length_slack_m
    lo = np.maximum(0.0, nominal * (1 - tol) - slack)
    hi = nominal * (1 + tol) + slack
    nbrs: dict[int, list[tuple[int, int]]] = {n: [] for n in nodes}
    for k, (a, b) in enumerate(edges):
        nbrs[a].append((b, k))
        nbrs[b].append((a, k))
    skip, skip_hi, bounds = [], [], []
    for m_, lst in nbrs.items():
        for i in range(len(lst)):
            for k in range(i + 1, len(lst)):
                (a, ka), (c, kc) = lst[i], lst[k]
                skip.append((a, m_, c))
                skip_hi.append((nominal[ka] + nominal[kc]) * (1 + tol) + slack)
                bounds.append((lo[ka], hi[ka], lo[kc], hi[kc]))
    g = _Graph(
        nodes,
        e,
        lo,
        hi,
        np.array(skip, dtype=np.int64).reshape(-1, 3),
        np.array(skip_hi),
        np.array(bounds).reshape(-1, 4),
        np.isin(np.arange(N_JOINTS), nodes),
    )
    _GRAPHS[key] = g
    return g


def _find(parent: list[int], x: int) -> int:
    """Union-find root with path halving."""
    while parent[x] != x:
        parent[x] = parent[parent[x]]
        x = parent[x]
    return x


def _ray_bridge(
    pa: NDArray, pc: NDArray, origin: NDArray, ray: NDArray, b1: NDArray, b2: NDArray
) -> bool:
    """Is there a depth of the middle joint on its ray ``origin + D ray`` within both bones?

    ``b1 = (lo, hi)`` bounds the distance to ``pa``, ``b2`` the distance to ``pc`` (m).
    """
    d = _BRIDGE_DEPTHS[:, None] * ray + origin
    ra = np.linalg.norm(d - pa, axis=1)
    rc = np.linalg.norm(d - pc, axis=1)
    return bool(np.any((ra >= b1[0]) & (ra <= b1[1]) & (rc >= b2[0]) & (rc <= b2[1])))


#: Joints a rejected reading may be bridged over (the stiff spine).
_SPINE_MIDDLE = np.zeros(N_JOINTS, dtype=bool)
_SPINE_MIDDLE[[_J["L3"], _J["C7"], _J["CLAV"]]] = True
#: Depths (m) searched along a rejected joint's ray by :func:`_ray_bridge`.
_BRIDGE_DEPTHS = np.arange(0.2, 10.0, 0.01)


def _plausible_reference(
    points: NDArray,
    valid: NDArray,
    g: _Graph,
    cfg: LiftConfig,
    rays: NDArray,
    origin: NDArray,
    no_reading: NDArray,
) -> NDArray[np.bool_]:
    """Per frame, the joints of the best-supported self-consistent body part.

    points ``(F, 15, 3)``, valid ``(F, 15)`` -> accepted ``(F, 15)``.

    1. Components of joints joined by plausible distances (union-find).
    2. The component with the most *verified bone length* (sum of nominal
       lengths of its plausible edges) wins; it needs ``min_evidence_m`` and
       ``min_joints``. A consistent but tiny group (three joints read on a
       near box) carries no scale evidence and loses.
    3. Violated edges inside the winner (the shoulder-hip loop has cycles)
       remove the joint(s) with the most violations (ties: all of them),
       then 1-2 repeat.
    4. Bridges across a joint ``m`` outside the winner join a neighbouring
       component when some depth on m's pixel ray ``rays[f, m]`` fits both
       bones (just the two-bone bound when m has no pixel). If m has no
       reading (``no_reading``: low visibility, a depth hole, off-image) any
       joint may be bridged (a lone wrist beyond a hidden elbow). If m was
       *measured wrong*, only across the stiff spine (L3, C7, CLAV) and only
       a part with its own evidence: a knee swung towards the camera would
       explain a foot read on the same occluder.
    """
    e, sk = g.edges, g.skip
    d_e = np.linalg.norm(points[:, e[:, 0]] - points[:, e[:, 1]], axis=-1)
    ok_e = valid[:, e[:, 0]] & valid[:, e[:, 1]] & (d_e >= g.lo) & (d_e <= g.hi)
    nominal = 0.5 * (g.lo + g.hi)
    out = np.zeros_like(valid)
    nodes = list(g.nodes)
    for f in range(points.shape[0]):
        vf = valid[f]
        if not vf.any():
            continue
        if ok_e[f].all() and vf[nodes].all():
            out[f] = vf
            continue
        alive = {j for j in nodes if vf[j]}
        best: set[int] = set()
        ev = 0.0
        okf = ok_e[f]
        for _ in range(N_JOINTS):
            comp = _components(alive, e, okf)
            best, ev = _best_component(comp, e, okf, nominal)
            inb = np.zeros(N_JOINTS, dtype=bool)
            inb[list(best)] = True
            inside = inb[e[:, 0]] & inb[e[:, 1]]
            bad = inside & ~okf
            if not bad.any():
                break
            count = np.bincount(e[bad].ravel(), minlength=N_JOINTS)
            deg = np.bincount(e[inside].ravel(), minlength=N_JOINTS)
            top = count.max()
            with np.errstate(invalid="ignore", divide="ignore"):
                ratio = np.where(count == top, count / np.maximum(deg, 1), -1.0)
            drop = np.nonzero(ratio >= ratio.max() - 1e-12)[0]
            alive -= {int(x) for x in drop}
        if not best:
            continue
        comp = _components(alive, e, ok_e[f])
        comp_of = {j: frozenset(c) for c in comp for j in c}
        grown = True
        while grown:
            grown = False
            for row in range(sk.shape[0]):
                a, m_, c = (int(x) for x in sk[row])
                for x, y, b1, b2 in (
                    (a, c, g.skip_bounds[row, :2], g.skip_bounds[row, 2:]),
                    (c, a, g.skip_bounds[row, 2:], g.skip_bounds[row, :2]),
                ):
                    if x not in best or y in best or y not in alive or m_ in best:
                        continue
                    ray = rays[f, m_]
                    has_ray = bool(np.isfinite(ray).all())
                    if no_reading[f, m_]:
                        # m was not measured: any joint may be bridged (a lone
                        # wrist beyond a hidden elbow), within both bones.
                        if has_ray:
                            ok = _ray_bridge(points[f, x], points[f, y], origin, ray, b1, b2)
                        else:
                            dist = float(np.linalg.norm(points[f, x] - points[f, y]))
                            ok = dist <= g.skip_hi[row]
                    elif _SPINE_MIDDLE[m_] and has_ray:
                        # m was measured wrong: only across the stiff spine, and
                        # only a body part with its own evidence.
                        ok = _ray_bridge(points[f, x], points[f, y], origin, ray, b1, b2) and (
                            _evidence(comp_of[y], e, ok_e[f], nominal) >= cfg.min_evidence_m
                        )
                    else:
                        ok = False
                    if ok:
                        best |= comp_of[y]
                        grown = True
        if ev >= cfg.min_evidence_m and len(best) >= cfg.min_joints:
            out[f, sorted(best)] = True
    return out


def _plausible(
    points: NDArray,
    valid: NDArray,
    g: _Graph,
    cfg: LiftConfig,
    rays: NDArray,
    origin: NDArray,
    no_reading: NDArray,
) -> NDArray[np.bool_]:
    """Numba version of :func:`_plausible_reference` (same result, ~50x faster)."""
    out = np.zeros(valid.shape, dtype=bool)
    plausible_kernel(
        np.ascontiguousarray(points), np.ascontiguousarray(valid), np.ascontiguousarray(rays),
        np.ascontiguousarray(origin, dtype=np.float64), np.ascontiguousarray(no_reading),
        g.edges, g.lo, g.hi, 0.5 * (g.lo + g.hi), g.skip, g.skip_hi, g.skip_bounds,
        _SPINE_MIDDLE, _TRUNK_MASK, g.node_mask, float(cfg.min_evidence_m), int(cfg.min_joints),
        _BRIDGE_DEPTHS, out,
    )  # fmt: skip
    return out


def _components(alive: set[int], e: NDArray, ok: NDArray) -> list[set[int]]:
    parent = list(range(N_JOINTS))
    for a, b in e[ok].tolist():
        if a in alive and b in alive:
            parent[_find(parent, a)] = _find(parent, b)
    comps: dict[int, set[int]] = {}
    for j in alive:
        comps.setdefault(_find(parent, j), set()).add(j)
    return list(comps.values())


def _evidence(c: set[int] | frozenset[int], e: NDArray, ok: NDArray, nominal: NDArray) -> float:
    """Verified bone length (m) inside a component: nominal lengths of its plausible edges."""
    inc = np.zeros(N_JOINTS, dtype=bool)
    inc[list(c)] = True
    return float(nominal[ok & inc[e[:, 0]] & inc[e[:, 1]]].sum())


def _best_component(
    comps: list[set[int]], e: NDArray, ok: NDArray, nominal: NDArray
) -> tuple[set[int], float]:
    """The component with the largest verified bone length (then more trunk joints)."""
    best: set[int] = set()
    key = (-1.0, -1, 0)
    ev_best = 0.0
    for c in comps:
        ev = _evidence(c, e, ok, nominal)
        k2 = (round(ev, 9), len(_TRUNK.intersection(c)), -min(c))
        if k2 > key:
            key, best, ev_best = k2, c, ev
    return set(best), ev_best


def lift_landmarks(
    uv: ArrayLike,
    visibility: ArrayLike | None,
    depth: ArrayLike,
    intrinsics: CameraIntrinsics,
    mount: CameraMount | tuple[ArrayLike, ArrayLike],
    *,
    layout: str = "joints15",
    config: LiftConfig | None = None,
    human: HumanModel | None = None,
) -> LiftResult:
    """Lift landmark pixels with a depth image to world-frame joints.

    Parameters
    ----------
    uv : (L, 2) or (F, L, 2) array
        Landmark pixels ``(u, v)``; ``L`` = 33 (``"mediapipe33"``) or 15
        (``"joints15"``). NaN = not detected.
    visibility : (L,) or (F, L) array, optional
        Detector confidence in [0, 1] (None = all visible).
    depth : (H, W) or (F, H, W) array
        Registered depth image(s), metres, 0/NaN = no return.
    intrinsics : CameraIntrinsics
    mount : CameraMount or (rotation (3, 3), translation (3,))
        Camera -> world pose, tilt included (e.g. from
        :class:`~hrc_ompl.perception.imu.TiltEstimator`).
    layout : str
    config : LiftConfig, optional
    human : HumanModel, optional
        Capsule radii for the surface correction (default ``HumanModel()``).

    Returns
    -------
    LiftResult
    """
    cfg = config or LiftConfig()
    hm = human or HumanModel()
    n_l = n_landmarks(check_layout(layout))
    p = as_float_array(uv, "uv", shape_tail=(n_l, 2), finite=False)
    d = check_depth_image(depth, intrinsics)
    single = p.ndim == 2
    if single:
        if d.ndim != 2:
            raise InputError(f"one frame of uv (L, 2) needs one depth image (H, W), got {d.shape}")
        p, d = p[None], d[None]
    elif p.ndim != 3 or d.ndim != 3 or d.shape[0] != p.shape[0]:
        raise InputError(
            f"uv (F, {n_l}, 2) needs depth (F, H, W) with the same F, got {p.shape}, {d.shape}"
        )
    nf = p.shape[0]
    if visibility is None:
        vis = np.ones((nf, n_l))
    else:
        vis = as_float_array(visibility, "visibility", finite=False)
        if single:
            vis = vis[None]
        if vis.shape != (nf, n_l):
            want = (n_l,) if single else (nf, n_l)
            raise InputError(f"visibility must have shape {want}, got {vis.shape[single:]}")
        vis = np.nan_to_num(vis, nan=0.0)

    status_l = np.zeros((nf, n_l), dtype=np.int8)
    inside = intrinsics.in_image(p)
    status_l[~inside] = JointStatus.OUTSIDE_IMAGE
    seen = inside & (vis >= cfg.visibility_threshold)
    status_l[inside & ~seen] = JointStatus.LOW_VISIBILITY
    d_surf = read_depth(d, p, intrinsics, cfg.readout, active=seen)
    have = seen & np.isfinite(d_surf)
    status_l[seen & ~have] = JointStatus.NO_DEPTH

    jl = JOINT_LANDMARK[layout]
    jdirect = np.nonzero(jl >= 0)[0]
    lidx = jl[jdirect]
    # Pixel rays scaled to unit planar depth: camera point = D * ray.
    rays = np.empty((nf, n_l, 3))
    rays[..., 0] = (p[..., 0] - intrinsics.cx) / intrinsics.fx
    rays[..., 1] = 1.0
    rays[..., 2] = (intrinsics.cy - p[..., 1]) / intrinsics.fy
    offset = np.zeros((nf, n_l))
    if cfg.surface_correction != "none":
        ray_len = np.sqrt(np.sum(rays[:, lidx] ** 2, axis=-1))
        offset[:, lidx] = _joint_radii(hm)[jdirect] / ray_len
    if isinstance(mount, CameraMount):
        rot, trans = mount.pose()
    else:
        rot = as_float_array(mount[0], "mount rotation")
        trans = as_float_array(mount[1], "mount translation")
        if rot.shape != (3, 3) or trans.shape != (3,):
            raise InputError(
                f"mount must be CameraMount or (rotation (3, 3), translation (3,)), got "
                f"{rot.shape}, {trans.shape}"
            )
    rays_w = rays @ rot.T  # world direction per metre of planar depth

    def lift(off: NDArray) -> NDArray:
        dd = np.where(have, d_surf + off, np.nan)
        return dd[..., None] * rays_w + trans

    pts = lift(offset)
    joints = np.full((nf, N_JOINTS, 3), np.nan)
    joints[:, jdirect] = pts[:, lidx]
    jvalid = np.zeros((nf, N_JOINTS), dtype=bool)
    jvalid[:, jdirect] = have[:, lidx]
    accepted = jvalid
    jrays = np.full((nf, N_JOINTS, 3), np.nan)
    jrays[:, jdirect] = np.where(inside[:, lidx, None], rays_w[:, lidx], np.nan)
    no_reading = np.zeros((nf, N_JOINTS), dtype=bool)
    no_reading[:, jdirect] = ~have[:, lidx]
    if cfg.plausibility:
        graph = _graph(layout, cfg)
        accepted = _plausible(joints, jvalid, graph, cfg, jrays, trans, no_reading)

    hidden = np.zeros((nf, N_JOINTS), dtype=bool)
    from_prior = np.zeros((nf, N_JOINTS), dtype=bool)
    if cfg.surface_correction == "model" and accepted.any():
        # Solve S_j(D_j) = d_measured_j on every joint ray, where S_j is the
        # depth at which ray j meets the capsule body placed on the estimate
        # (Newton steps with the partial slope dS_j/dD_j, which is also the
        # joint's observability); see refine_kernel.
        d_meas = np.ascontiguousarray(d_surf[:, lidx])
        s = hm.scale
        d_new = np.empty_like(d_meas)
        flag = np.empty(d_meas.shape, dtype=np.int8)
        # Directly observed: the surface seen on the joint's ray is the joint's
        # own end cap (within its capsule radius + margin), or a surface that
        # moves almost rigidly with it (slope >= rigid_slope). Otherwise the
        # depth measures another part (a far hip behind the belly, a shoulder
        # behind its own upper arm) and an apparent fit is not proof. A joint
        # whose bone to a missing neighbour is end-on to the camera may be
        # seeing that neighbour's limb: ambiguous by up to a bone length.
        refine_kernel(
            np.zeros((nf, N_JOINTS, 3)), accepted, jdirect, np.ascontiguousarray(rays[:, lidx]),
            d_meas, np.ascontiguousarray(offset[:, lidx]), hm.radii, s * hm.hand_length_m,
            s * hm.head_offset_m, s * (hm.head_offset_m + hm.head_length_m),
            layout == "mediapipe33", rot.T @ _ZUP, cfg.mapping.c7_up_per_shoulder_width,
            cfg.mapping.c7_back_per_shoulder_width, cfg.mapping.l3_fraction,
            cfg.refine_iterations, _FD_STEP_M, cfg.min_observability, cfg.max_surface_offset_m,
            OWN_CAPSULES, _joint_radii(hm), cfg.direct_margin_m, cfg.rigid_slope,
            cfg.max_surface_residual_m, jvalid, _column_of(layout), _REF_BONE_MATRIX,
            _FORESHORTENED, d_new, flag,
        )  # fmt: skip
        offset[:, lidx] = np.where(np.isfinite(d_new), d_new - d_meas, offset[:, lidx])
        acc_d = accepted[:, jdirect]
        bad = flag == 1
        complete = flag != 2
        # Trunk joints (joints15) without a judgeable model also take the prior.
        untrusted = bad.copy()
        if layout == "joints15":
            untrusted[:, list(_DERIVED_33)] |= (acc_d & ~complete)[:, list(_DERIVED_33)]
        if untrusted.any():
            bad_j = np.zeros((nf, N_JOINTS), dtype=bool)
            bad_j[:, jdirect] = untrusted
            soft = np.zeros((nf, N_JOINTS), dtype=bool)
            soft[:, jdirect] = untrusted & ~bad
            if layout == "joints15":
                # Trunk joints: their pixel ray is trusted, the depth comes from
                # the shoulders/hips prior (the point of the ray nearest to it).
                pts_now = lift(offset)
                pmask = accepted & ~bad_j
                prior = np.where(pmask[..., None], pts_now, np.nan)
                for f in np.nonzero(bad_j[:, list(_DERIVED_33)].any(axis=1))[0]:
                    pf, mf = prior[f].copy(), pmask[f].copy()
                    derive_trunk_kernel(pf, mf, _ZUP, *_mapping_args(cfg))
                    for j in _DERIVED_33:
                        if bad_j[f, j] and mf[j]:
                            r = rays_w[f, j]
                            dd = float((pf[j] - trans) @ r) / float(r @ r)
                            offset[f, j] = dd - d_surf[f, j]
                            from_prior[f, j] = True
            hidden = bad_j & ~from_prior & ~soft
            accepted = accepted & ~hidden
        pts = lift(offset)
        if cfg.plausibility:
            # The refinement moved joints (up to max_surface_offset_m): check
            # again the frames where some accepted joint moved noticeably.
            refined = np.full((nf, N_JOINTS, 3), np.nan)
            refined[:, jdirect] = pts[:, lidx]
            with np.errstate(invalid="ignore"):
                moved = np.linalg.norm(refined - joints, axis=-1) > 0.5 * cfg.bone_length_slack_m
            again = np.nonzero((moved & accepted).any(axis=1) | hidden.any(axis=1))[0]
            if again.size:
                # A joint hidden by the body has a trusted pixel and no usable
                # depth: for bridging it counts as "no reading".
                accepted[again] = _plausible(
                    refined[again], accepted[again], graph, cfg, jrays[again], trans,
                    (no_reading | hidden)[again],
                )  # fmt: skip

    joints = np.full((nf, N_JOINTS, 3), np.nan)
    joints[:, jdirect] = pts[:, lidx]
    joints[~accepted] = np.nan
    jmask = accepted.copy()
    if layout == "mediapipe33":
        derive_trunk_batch(joints, jmask, _ZUP, *_mapping_args(cfg))

    status = np.zeros((nf, N_JOINTS), dtype=np.int8)
    status[:, jdirect] = status_l[:, lidx]
    status[jvalid & ~accepted & ~hidden] = JointStatus.IMPLAUSIBLE
    status[hidden] = JointStatus.HIDDEN_BY_BODY
    status[from_prior & jmask] = JointStatus.DEPTH_FROM_PRIOR
    if layout == "mediapipe33":
        for j in _DERIVED_33:
            status[:, j] = np.where(jmask[:, j], JointStatus.OK, JointStatus.MISSING_SOURCE)
    landmarks_world = np.where(have[..., None], pts, np.nan)
    if single:
        return LiftResult(joints[0], jmask[0], status[0], landmarks_world[0], d_surf[0])
    return LiftResult(joints, jmask, status, landmarks_world, d_surf)
