"""BVH motion-capture loader: parse, forward kinematics, map to the 15-joint skeleton.

Pipeline of :func:`load_bvh`:

1. :func:`parse_bvh` reads the HIERARCHY (joints, offsets, channels with any
   rotation order, End Sites) and the MOTION block. A malformed file raises
   :class:`~hrc_ompl.errors.ModelFileError` naming the file and the line.
2. :func:`forward_kinematics` computes world positions and rotations of the
   joints per frame. The BVH convention is used: a joint's local transform is
   ``T(offset + position channels) * R(c1) R(c2) R(c3)`` with the rotation
   channels applied in the order they are listed.
3. :func:`skeleton_mapping` finds the 15 joints of :mod:`hrc_ompl.human`
   from the joint names and the tree structure. Hands and feet are found by
   name in the common conventions (CMU/MotionBuilder ``LeftHand``,
   Reallusion ``CC_Base_L_Hand``, Mixamo ``mixamorig:LeftHand``, Unreal
   ``hand_l``, 3ds Max ``Bip01 L Hand``, generic ``l_wrist``); elbows,
   shoulders, knees and hips are their nearest non-helper ancestors (twist,
   roll and share bones are skipped). Joints with no counterpart are virtual
   markers rigidly attached to a BVH joint, defined on the clip's most
   upright frame (the zero-rotation rest pose of many rigs is not standing):

   - L3: on the spine chain (hip midpoint -> ... -> head) at 34 % of the
     height from the hip midpoint to the shoulders;
   - C7: on the same chain at 117 % of that height (base of the neck);
   - CLAV: at 107 % of that height and 15 % of it in front of the chain
     (C7 and CLAV ride on the chest, the common ancestor of the shoulders);
   - heels: the ankle joint centre (rigid with the shin, so the knee-heel
     bone keeps its length).

4. The up axis is the dominant axis of the median spine direction over the
   clip (Y in standard BVH); positions are rotated to Z up. The length unit
   is the one of m, cm, mm, inch, CMU-ASF unit (0.0254/0.45 m), dm, ft that
   makes the standing height closest to 1.75 m (adults are 1.6-1.9 m), unless
   given. Leading T-pose frames (a jump of > 0.25 m in one frame) are
   dropped, and the clip is resampled (linear interpolation) to ``rate_hz``.
"""

from __future__ import annotations

import logging
import re
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from numpy.typing import NDArray

from hrc_ompl.errors import InputError, ModelFileError
from hrc_ompl.forecast.motion import MotionClip
from hrc_ompl.human import JOINT_INDEX, JOINTS, N_JOINTS

log = logging.getLogger(__name__)

#: Length units tried by the unit detection (name -> metres per file unit).
UNITS_M: dict[str, float] = {
    "m": 1.0,
    "dm": 0.1,
    "cm": 0.01,
    "mm": 0.001,
    "inch": 0.0254,
    "cmu_asf": 0.0254 / 0.45,
    "ft": 0.3048,
}
#: Expected standing height (m) used to pick the unit.
NOMINAL_HEIGHT_M = 1.75
# Virtual-marker rules, as fractions of the hip-midpoint -> shoulder height.
L3_FRACTION = 0.34
C7_FRACTION = 1.17
CLAV_FRACTION = 1.07
CLAV_FORWARD = 0.15
TPOSE_JUMP_M = 0.25


@dataclass(frozen=True)
class BvhJoint:
    """One node of the hierarchy. End Sites are joints with no channels, ``end_site=True``."""

    name: str
    parent: int
    offset: NDArray[np.float64]
    channels: tuple[str, ...]
    end_site: bool
    line: int


@dataclass(frozen=True)
class BvhData:
    """A parsed BVH file.

    joints: hierarchy in file order (parents before children);
    motion: ``(F, C)`` channel values, degrees for rotations, file units for positions;
    channel_start: first column of each joint's channels in ``motion``.
    """

    path: str
    joints: tuple[BvhJoint, ...]
    frame_time_s: float
    motion: NDArray[np.float64]
    channel_start: tuple[int, ...]

    @property
    def n_frames(self) -> int:
        return self.motion.shape[0]

    @property
    def names(self) -> list[str]:
        return [j.name for j in self.joints]

    def index(self, name: str) -> int:
        for i, j in enumerate(self.joints):
            if j.name == name:
                return i
        raise KeyError(name)


_CHANNELS = {"Xposition", "Yposition", "Zposition", "Xrotation", "Yrotation", "Zrotation"}


def parse_bvh(path: str | Path) -> BvhData:
    """Parse a BVH file; raise :class:`ModelFileError` with ``file:line`` on any defect."""
    path = Path(path)
    try:
        text = path.read_text(encoding="utf-8", errors="replace")
    except OSError as exc:
        raise ModelFileError(f"{path}: cannot read BVH file: {exc}") from exc
    lines = text.splitlines()

    def fail(lineno: int, msg: str) -> ModelFileError:
        return ModelFileError(f"{path}:{lineno}: {msg}")

    joints: list[BvhJoint] = []
    stack: list[int] = []
    i = 0
    n = len(lines)

    queue: list[tuple[int, list[str]]] = []

    def next_tokens() -> tuple[int, list[str]]:
        """Next statement; braces sharing a line with a declaration become their own."""
        nonlocal i
        if queue:
            return queue.pop(0)
        while i < n:
            toks = lines[i].split()
            i += 1
            if not toks:
                continue
            k = len(toks)
            while k > 0 and toks[k - 1] == "}":
                k -= 1
            main, closes = toks[:k], [(i, ["}"]) for _ in toks[k:]]
            if len(main) > 1 and main[0] in ("ROOT", "JOINT", "End") and main[-1] == "{":
                stmts = [(i, main[:-1]), (i, ["{"])]
            else:
                stmts = [(i, main)] if main else []
            stmts += closes
            queue.extend(stmts[1:])
            return stmts[0]
        raise fail(n, "unexpected end of file in HIERARCHY")

    ln, toks = next_tokens()
    if toks[0] != "HIERARCHY":
        raise fail(ln, f"expected 'HIERARCHY', got {toks[0]!r}")
    pending: dict | None = None  # joint being declared (name, parent, line, end_site)
    current: dict | None = None
    open_nodes: list[dict] = []
    while True:
        ln, toks = next_tokens()
        key = toks[0]
        if key in ("ROOT", "JOINT"):
            if key == "ROOT" and open_nodes:
                raise fail(ln, "ROOT inside another joint")
            if key == "JOINT" and not open_nodes:
                raise fail(ln, "JOINT outside any ROOT")
            if len(toks) < 2:
                raise fail(ln, f"{key} without a name")
            name = " ".join(toks[1:])
            pending = {"name": name, "end": False, "line": ln}
        elif key == "End":
            if not open_nodes:
                raise fail(ln, "End Site outside any joint")
            pending = {"name": open_nodes[-1]["name"] + "_End", "end": True, "line": ln}
        elif key == "{":
            if pending is None:
                raise fail(ln, "'{' without a joint declaration")
            parent = open_nodes[-1]["index"] if open_nodes else -1
            if parent == -1 and joints:
                raise fail(ln, "more than one ROOT is not supported")
            pending.update(index=len(joints), parent=parent, offset=None, channels=())
            joints.append(None)  # placeholder, filled at '}'
            open_nodes.append(pending)
            current, pending = pending, None
        elif key == "}":
            if not open_nodes:
                raise fail(ln, "unbalanced '}'")
            node = open_nodes.pop()
            if node["offset"] is None:
                raise fail(node["line"], f"joint {node['name']!r} has no OFFSET")
            joints[node["index"]] = BvhJoint(
                node["name"], node["parent"], node["offset"], node["channels"],
                node["end"], node["line"],
            )  # fmt: skip
            current = open_nodes[-1] if open_nodes else None
            if not open_nodes:
                break
        elif key == "OFFSET":
            if current is None:
                raise fail(ln, "OFFSET outside a joint")
            try:
                vals = [float(v) for v in toks[1:]]
            except ValueError as exc:
                raise fail(ln, f"OFFSET needs 3 numbers: {exc}") from exc
            if len(vals) != 3:
                raise fail(ln, f"OFFSET needs 3 numbers, got {len(vals)}")
            current["offset"] = np.array(vals)
        elif key == "CHANNELS":
            if current is None or current["end"]:
                raise fail(ln, "CHANNELS outside a joint")
            try:
                count = int(toks[1])
            except (IndexError, ValueError) as exc:
                raise fail(ln, "CHANNELS needs a count") from exc
            names = tuple(toks[2:])
            if len(names) != count:
                raise fail(ln, f"CHANNELS declares {count} channels but lists {len(names)}")
            bad = [c for c in names if c not in _CHANNELS]
            if bad:
                raise fail(ln, f"unknown channel(s) {bad}")
            current["channels"] = names
        else:
            raise fail(ln, f"unexpected token {key!r} in HIERARCHY")
    del stack
    # MOTION header
    ln, toks = next_tokens()
    if toks[0] != "MOTION":
        raise fail(ln, f"expected 'MOTION', got {toks[0]!r}")
    ln, toks = next_tokens()
    if toks[0] != "Frames:" or len(toks) != 2:
        raise fail(ln, "expected 'Frames: N'")
    try:
        n_frames = int(toks[1])
    except ValueError as exc:
        raise fail(ln, f"bad frame count {toks[1]!r}") from exc
    ln, toks = next_tokens()
    if toks[:2] != ["Frame", "Time:"] or len(toks) != 3:
        raise fail(ln, "expected 'Frame Time: dt'")
    try:
        frame_time = float(toks[2])
    except ValueError as exc:
        raise fail(ln, f"bad frame time {toks[2]!r}") from exc
    if not np.isfinite(frame_time) or frame_time <= 0:
        raise fail(ln, f"frame time must be > 0, got {frame_time}")
    starts, c = [], 0
    for j in joints:
        starts.append(c)
        c += len(j.channels)
    n_ch = c
    first = i  # 0-based index of the first motion line
    body = [(k, s) for k, s in enumerate(lines[first:], start=first + 1) if s.strip()]
    if len(body) < n_frames:
        raise fail(n, f"file declares {n_frames} frames but has {len(body)}")
    body = body[:n_frames]
    try:
        flat = np.array(" ".join(s for _, s in body).split(), dtype=np.float64)
    except ValueError:
        flat = None
    if flat is None or flat.size != n_frames * n_ch:
        for k, s in body:  # slow path: find the offending line
            parts = s.split()
            if len(parts) != n_ch:
                raise fail(k, f"motion line has {len(parts)} values, expected {n_ch}")
            try:
                [float(v) for v in parts]
            except ValueError as exc:
                raise fail(k, f"non-numeric motion value: {exc}") from exc
        raise fail(first + 1, "malformed MOTION block")
    motion = flat.reshape(n_frames, n_ch)
    if not np.all(np.isfinite(motion)):
        row = int(np.flatnonzero(~np.all(np.isfinite(motion), axis=1))[0])
        raise fail(body[row][0], "non-finite motion value")
    return BvhData(str(path), tuple(joints), frame_time, motion, tuple(starts))


def _axis_rotations(axis: str, deg: NDArray) -> NDArray:
    a = np.deg2rad(deg)
    c, s = np.cos(a), np.sin(a)
    R = np.zeros((*a.shape, 3, 3))
    i = "XYZ".index(axis)
    j, k = (i + 1) % 3, (i + 2) % 3
    R[..., i, i] = 1.0
    R[..., j, j] = c
    R[..., k, k] = c
    R[..., j, k] = -s
    R[..., k, j] = s
    return R


def _subset_closure(bvh: BvhData, wanted: set[int]) -> list[int]:
    need = set()
    for j in wanted:
        while j >= 0 and j not in need:
            need.add(j)
            j = bvh.joints[j].parent
    return sorted(need)


def forward_kinematics(
    bvh: BvhData, *, joints: set[int] | None = None, rest: bool = False
) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """World positions ``(F, J, 3)`` (file units, file axes) and rotations ``(F, J, 3, 3)``.

    ``joints`` restricts the work to those joints and their ancestors (others
    stay NaN); ``rest=True`` evaluates the rest pose (all channels zero, F = 1).
    """
    nj = len(bvh.joints)
    idx = list(range(nj)) if joints is None else _subset_closure(bvh, joints)
    motion = np.zeros((1, bvh.motion.shape[1])) if rest else bvh.motion
    F = motion.shape[0]
    pos = np.full((F, nj, 3), np.nan)
    rot = np.full((F, nj, 3, 3), np.nan)
    for j in idx:
        jt = bvh.joints[j]
        local_t = np.broadcast_to(jt.offset, (F, 3)).copy()
        local_r = np.broadcast_to(np.eye(3), (F, 3, 3)).copy()
        s = bvh.channel_start[j]
        for c, ch in enumerate(jt.channels):
            v = motion[:, s + c]
            if ch.endswith("position"):
                local_t[:, "XYZ".index(ch[0])] += v
            else:
                local_r = local_r @ _axis_rotations(ch[0], v)
        if jt.parent < 0:
            pos[:, j] = local_t
            rot[:, j] = local_r
        else:
            Rp = rot[:, jt.parent]
            pos[:, j] = pos[:, jt.parent] + np.einsum("fab,fb->fa", Rp, local_t)
            rot[:, j] = Rp @ local_r
    return pos, rot


# --------------------------------------------------------------------------- naming
_NAMESPACE = re.compile(r"^.*[:|]")
_PREFIXES = ("cc_base_", "mixamorig", "bip001", "bip01", "character1_", "def-", "org-", "b_")
_SIDE_WORD = re.compile(r"^(left|right)", re.IGNORECASE)
_SIDE_LETTER = re.compile(r"^([LRlr])(?=[A-Z_\s.\-])")
_SIDE_SUFFIX = re.compile(r"(?:[_\s.\-]([lr])|(left|right))$", re.IGNORECASE)
_HELPER = re.compile(r"twist|roll|share|nub|helper|adjust|corrective|_end$|end$", re.IGNORECASE)
_HAND = re.compile(r"^(hand|wrist|handwrist|lhand|rhand)$")
_FOOT = re.compile(r"^(foot|ankle)$")
_TOE = re.compile(r"^(toe|toes|toebase|ball|toe0|toe01|footend)")
_HEAD = re.compile(r"^head$")
_NECK = re.compile(r"^neck")


def split_name(name: str) -> tuple[str, str]:
    """``(side, base)`` of a joint name: side in {"L", "R", ""}, base lower-case without separators.

    >>> split_name("mixamorig:LeftForeArm")
    ('L', 'forearm')
    >>> split_name("CC_Base_R_Thigh")
    ('R', 'thigh')
    >>> split_name("LowerBack")
    ('', 'lowerback')
    """
    s = _NAMESPACE.sub("", name).strip()
    low = s.lower()
    for p in _PREFIXES:
        if low.startswith(p):
            s = s[len(p) :].lstrip("_ ")
            break
    side = ""
    m = _SIDE_WORD.match(s) or _SIDE_LETTER.match(s)
    if m and len(s) > len(m.group(0)):
        side = m.group(1)[0].upper()
        s = s[len(m.group(0)) :]
    else:
        m = _SIDE_SUFFIX.search(s)
        if m and len(s) > len(m.group(0)):
            side = (m.group(1) or m.group(2))[0].upper()
            s = s[: m.start()]
    base = re.sub(r"[^a-z0-9]", "", s.lower())
    return side, base


@dataclass(frozen=True)
class Marker:
    """A 15-joint point rigidly attached to BVH joint ``joint``: ``p = P_j + R_j @ local``."""

    joint: int
    local: NDArray[np.float64]


@dataclass(frozen=True)
class SkeletonMapping:
    """How each of the 15 joints is obtained from a BVH hierarchy.

    markers: one :class:`Marker` per joint in :data:`hrc_ompl.human.JOINTS` order;
    sources: human-readable description per joint (BVH joint name or rule);
    height_units: standing height of the rest pose in file units.
    """

    markers: tuple[Marker, ...]
    sources: dict[str, str]
    height_units: float

    def apply(self, pos: NDArray, rot: NDArray) -> NDArray[np.float64]:
        """``(F, J, 3)``, ``(F, J, 3, 3)`` FK output -> ``(F, 15, 3)`` in file units/axes."""
        out = np.empty((pos.shape[0], N_JOINTS, 3))
        for k, mk in enumerate(self.markers):
            out[:, k] = pos[:, mk.joint] + np.einsum("fab,b->fa", rot[:, mk.joint], mk.local)
        return out


def _children(bvh: BvhData) -> list[list[int]]:
    ch: list[list[int]] = [[] for _ in bvh.joints]
    for i, j in enumerate(bvh.joints):
        if j.parent >= 0:
            ch[j.parent].append(i)
    return ch


def _ancestors(bvh: BvhData, j: int) -> list[int]:
    out = []
    j = bvh.joints[j].parent
    while j >= 0:
        out.append(j)
        j = bvh.joints[j].parent
    return out


def _find_roles(bvh: BvhData) -> tuple[dict[str, int], int]:
    """Name/structure matching of the limb joints; returns (roles, head index)."""
    names = bvh.names
    parts = [split_name(n) for n in names]

    def find(pattern: re.Pattern, side: str) -> int | None:
        hits = [
            i for i, (s, b) in enumerate(parts)
            if s == side and pattern.match(b) and not bvh.joints[i].end_site
        ]  # fmt: skip
        if not hits:
            return None
        # the one closest to the root (e.g. Hand, not a Hand helper below it)
        return min(hits, key=lambda i: len(_ancestors(bvh, i)))

    def up_chain(j: int) -> int | None:
        """Nearest ancestor that is not a helper bone and not coincident with ``j``."""
        for a in _ancestors(bvh, j):
            if _HELPER.search(names[a]):
                continue
            # coincident: every joint from a down to j has a zero offset
            k, zero = j, True
            while k != a:
                zero &= float(np.linalg.norm(bvh.joints[k].offset)) < 1e-9
                k = bvh.joints[k].parent
            if zero:
                continue
            return a
        return None

    roles: dict[str, int] = {}
    missing: list[str] = []
    for side in ("L", "R"):
        hand = find(_HAND, side)
        foot = find(_FOOT, side)
        if hand is None:
            missing.append(f"{side} hand/wrist")
        else:
            roles[f"{side}WPS"] = hand
            elbow = up_chain(hand)
            shoulder = up_chain(elbow) if elbow is not None else None
            if elbow is None or shoulder is None:
                missing.append(f"{side} elbow/shoulder")
            else:
                roles[f"{side}AEL"], roles[f"{side}SHO"] = elbow, shoulder
        if foot is None:
            missing.append(f"{side} foot/ankle")
        else:
            roles[f"{side}ANK"] = foot
            knee = up_chain(foot)
            hip = up_chain(knee) if knee is not None else None
            if knee is None or hip is None:
                missing.append(f"{side} knee/hip")
            else:
                roles[f"{side}KNE"], roles[f"{side}HIP"] = knee, hip
    head = find(_HEAD, "")
    if head is None:
        head = find(_NECK, "")
    if head is None:
        missing.append("head/neck")
    if missing:
        raise ModelFileError(
            f"{bvh.path}: cannot map the skeleton to the 15 joints; not found: "
            + ", ".join(missing)
            + f" (joint names: {', '.join(names[:40])}...)"
        )
    return roles, head


def _subtree(children: list[list[int]], j: int) -> list[int]:
    sub, stack = [], list(children[j])
    while stack:
        c = stack.pop()
        sub.append(c)
        stack.extend(children[c])
    return sub


def skeleton_mapping(
    bvh: BvhData, pos: NDArray | None = None, rot: NDArray | None = None
) -> SkeletonMapping:
    """Find the 15 joints in a BVH hierarchy (see the module docstring for the rules).

    The virtual markers are defined on the clip's most upright frame (the
    zero-rotation rest pose of many rigs is not a standing pose), with "up"
    the median hip-to-head direction of the clip. ``pos``/``rot`` are
    :func:`forward_kinematics` output (computed here when None).
    Raises :class:`ModelFileError` naming the file and the joints it could not find.
    """
    names = bvh.names
    children = _children(bvh)
    roles, head = _find_roles(bvh)
    hips = (roles["LHIP"], roles["RHIP"])
    anc_sets = [set([h, *_ancestors(bvh, h)]) for h in (*hips, head)]
    common = anc_sets[0] & anc_sets[1] & anc_sets[2]
    lca = max(common, key=lambda a: len(_ancestors(bvh, a)))
    path = [head]
    while path[-1] != lca:
        path.append(bvh.joints[path[-1]].parent)
    path = path[::-1]  # lca ... head
    feet_sub = {s: _subtree(children, roles[f"{s}ANK"]) for s in ("L", "R")}
    head_sub = _subtree(children, head)
    if pos is None or rot is None:
        need = set(roles.values()) | set(path) | set(head_sub)
        need |= set(feet_sub["L"]) | set(feet_sub["R"])
        pos, rot = forward_kinematics(bvh, joints=need)
    mid_all = 0.5 * (pos[:, hips[0]] + pos[:, hips[1]])
    up = np.median(pos[:, head] - mid_all, axis=0)
    norm = np.linalg.norm(up)
    if not np.isfinite(norm) or norm < 1e-9:
        raise ModelFileError(f"{bvh.path}: degenerate skeleton (head at the hips)")
    up /= norm
    low_pts = [roles["LANK"], roles["RANK"], *feet_sub["L"], *feet_sub["R"]]
    extent = np.max(pos[:, [head, *head_sub]] @ up, axis=1) - np.min(pos[:, low_pts] @ up, axis=1)
    f0 = int(np.argmax(extent))
    rp, rr = pos[f0], rot[f0]
    height_units = float(extent[f0])
    mid_hips = mid_all[f0]
    left = rp[roles["LSHO"]] - rp[roles["RSHO"]]
    left -= up * (left @ up)
    if np.linalg.norm(left) < 1e-9:
        left = rp[hips[0]] - rp[hips[1]]
        left -= up * (left @ up)
    left /= max(np.linalg.norm(left), 1e-12)
    forward = np.cross(left, up)

    def height(p: NDArray) -> float:
        return float((p - mid_hips) @ up)

    trunk = 0.5 * (height(rp[roles["LSHO"]]) + height(rp[roles["RSHO"]]))
    if trunk <= 0:
        raise ModelFileError(f"{bvh.path}: shoulders are not above the hips in the rest pose")
    # Polyline through the chain, each segment owned by its first joint.
    pts = [mid_hips] + [rp[j] for j in path]
    owners = [path[0]] + path  # the segment mid_hips->lca is attached to the lca frame

    def chain_point(target_h: float) -> tuple[int, NDArray]:
        hs = [height(p) for p in pts]
        for s in range(len(pts) - 1):
            h0, h1 = hs[s], hs[s + 1]
            if h1 > h0 and h0 <= target_h <= h1:
                f = (target_h - h0) / (h1 - h0)
                return owners[s], pts[s] + f * (pts[s + 1] - pts[s])
        if target_h < hs[0]:
            return owners[0], pts[0] + up * (target_h - hs[0])
        # above the head: extend along up from the highest point
        top = int(np.argmax(hs))
        return owners[top], pts[top] + up * (target_h - hs[top])

    def marker(j: int, p_rest: NDArray) -> Marker:
        return Marker(j, rr[j].T @ (p_rest - rp[j]))

    markers: dict[str, Marker] = {}
    sources: dict[str, str] = {}
    for jn in ("LSHO", "RSHO", "LAEL", "RAEL", "LWPS", "RWPS", "LHIP", "RHIP", "LKNE", "RKNE"):
        markers[jn] = Marker(roles[jn], np.zeros(3))
        sources[jn] = names[roles[jn]]
    owner, p = chain_point(L3_FRACTION * trunk)
    markers["L3"] = marker(owner, p)
    sources["L3"] = f"spine chain at {L3_FRACTION:.2f} x shoulder height, on {names[owner]}"
    # C7 and CLAV ride on the chest: the common ancestor of the two shoulders.
    sh = [set([roles[s], *_ancestors(bvh, roles[s])]) for s in ("LSHO", "RSHO")]
    chest = max(sh[0] & sh[1], key=lambda a: len(_ancestors(bvh, a)))
    _, p = chain_point(C7_FRACTION * trunk)
    markers["C7"] = marker(chest, p)
    sources["C7"] = f"spine chain at {C7_FRACTION:.2f} x shoulder height, on {names[chest]}"
    _, p = chain_point(CLAV_FRACTION * trunk)
    markers["CLAV"] = marker(chest, p + CLAV_FORWARD * trunk * forward)
    sources["CLAV"] = (
        f"spine chain at {CLAV_FRACTION:.2f} x shoulder height + forward, on {names[chest]}"
    )
    for side in ("L", "R"):
        foot = roles[f"{side}ANK"]
        markers[f"{side}HEE"] = Marker(foot, np.zeros(3))
        sources[f"{side}HEE"] = f"{names[foot]} (ankle centre)"
    return SkeletonMapping(tuple(markers[j] for j in JOINTS), sources, float(height_units))


def detect_unit(height_units: float) -> tuple[str, float]:
    """Pick the unit (name, metres per unit) giving a height closest to 1.75 m."""
    if not np.isfinite(height_units) or height_units <= 0:
        raise InputError(f"height_units must be > 0, got {height_units}")
    name = min(UNITS_M, key=lambda u: abs(np.log(height_units * UNITS_M[u] / NOMINAL_HEIGHT_M)))
    return name, UNITS_M[name]


def _up_rotation(spine: NDArray) -> tuple[str, NDArray]:
    """Rotation taking the dominant axis of the median spine vector ``(F, 3)`` to +Z."""
    med = np.median(spine, axis=0)
    ax = int(np.argmax(np.abs(med)))
    sign = "+" if med[ax] > 0 else "-"
    R = {
        (2, "+"): np.eye(3),
        (2, "-"): np.diag([1.0, -1.0, -1.0]),
        (1, "+"): np.array([[1.0, 0, 0], [0, 0, -1], [0, 1, 0]]),  # Y-up -> Z-up
        (1, "-"): np.array([[1.0, 0, 0], [0, 0, 1], [0, -1, 0]]),
        (0, "+"): np.array([[0, 0, -1.0], [0, 1, 0], [1, 0, 0]]),
        (0, "-"): np.array([[0, 0, 1.0], [0, 1, 0], [-1, 0, 0]]),
    }[(ax, sign)]
    return sign + "XYZ"[ax], R


def load_bvh(
    path: str | Path,
    *,
    rate_hz: float | None = 10.0,
    unit_m: float | None = None,
    drop_tpose: bool = True,
    phase_s: float = 0.0,
    speed: float = 1.0,
    group: str | None = None,
) -> MotionClip:
    """Load a BVH file as a 15-joint :class:`MotionClip` (metres, Z up, floor at z = 0).

    Parameters
    ----------
    path : file name.
    rate_hz : output rate (None keeps the file's rate).
    unit_m : metres per file unit; None detects it from the standing height.
    drop_tpose : drop leading frames that jump > 0.25 m to the next (T-pose frame 0).
    phase_s, speed : resampling start time and playback speed (augmentation).
    group : the clip's group label (default: the file stem up to the last ``_``).

    The floor is put at the lowest heel of the clip's first second; x, y keep
    the file's origin.
    """
    bvh = parse_bvh(path)
    mapping = skeleton_mapping(bvh)
    wanted = {mk.joint for mk in mapping.markers}
    pos, rot = forward_kinematics(bvh, joints=wanted)
    sk = mapping.apply(pos, rot)
    if unit_m is None:
        unit_name, unit_m = detect_unit(mapping.height_units)
    else:
        unit_name = "given"
    height_m = mapping.height_units * unit_m
    if not 1.2 <= height_m <= 2.2:
        log.warning(
            "%s: standing height %.2f m is implausible (unit %s)", path, height_m, unit_name
        )
    sk = sk * unit_m
    hips = 0.5 * (sk[:, JOINT_INDEX["LHIP"]] + sk[:, JOINT_INDEX["RHIP"]])
    up_name, R = _up_rotation(sk[:, JOINT_INDEX["C7"]] - hips)
    sk = sk @ R.T
    start = 0
    if drop_tpose:
        for f in range(min(3, sk.shape[0] - 1)):
            jump = np.max(np.linalg.norm(sk[f + 1] - sk[f], axis=-1))
            if jump > TPOSE_JUMP_M:
                start = f + 1
    sk = sk[start:]
    if sk.shape[0] < 2:
        raise ModelFileError(f"{path}: fewer than 2 usable frames")
    rate_in = 1.0 / bvh.frame_time_s
    n0 = max(1, int(round(rate_in)))
    floor = np.min(sk[:n0, [JOINT_INDEX["LHEE"], JOINT_INDEX["RHEE"]], 2])
    sk[..., 2] -= floor
    stem = Path(path).stem
    clip = MotionClip(
        sk, rate_in, name=stem,
        group=group if group is not None else stem.rsplit("_", 1)[0],
        meta={
            "source": str(path), "unit": unit_name, "unit_m": unit_m, "height_m": height_m,
            "up_axis": up_name, "dropped_frames": start, "rate_in_hz": rate_in,
            "mapping": mapping.sources,
        },
    )  # fmt: skip
    if rate_hz is not None:
        clip = clip.resampled(rate_hz, speed=speed, phase_s=phase_s)
    return clip


def load_bvh_dir(path: str | Path, **kwargs) -> list[MotionClip]:
    """Load every ``*.bvh`` under ``path`` (a file or a folder, sorted by name)."""
    p = Path(path)
    if p.is_file():
        return [load_bvh(p, **kwargs)]
    if not p.is_dir():
        raise InputError(f"bvh path {p} is neither a file nor a folder")
    files = sorted(p.rglob("*.bvh"))
    if not files:
        raise InputError(f"no .bvh files under {p}")
    return [load_bvh(f, **kwargs) for f in files]
