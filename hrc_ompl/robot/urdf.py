"""A small URDF reader (``xml.etree``) for the parts kinematics and collision need.

It reads links (with their ``<collision>`` geometry) and joints (type, parent,
child, ``<origin>``, ``<axis>``, ``<limit>``). Anything it cannot use raises
:class:`hrc_ompl.errors.ModelFileError` naming the file and the element, so a
typo in a model file never turns into a silently wrong robot.

Frames follow the URDF specification: a joint's ``<origin>`` is the pose of
the joint frame (= child link frame at zero motion) in the parent link frame;
``rpy`` is fixed-axis roll-pitch-yaw, ``R = Rz(yaw) Ry(pitch) Rx(roll)``.
"""

from __future__ import annotations

import re
import xml.etree.ElementTree as ET
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from numpy.typing import NDArray

from hrc_ompl.errors import ModelFileError

__all__ = [
    "UrdfCollision",
    "UrdfJoint",
    "UrdfLink",
    "UrdfModel",
    "parse_urdf",
    "physics_only_urdf_text",
    "rpy_to_matrix",
]

#: Joint types the kinematics supports (``floating`` and ``planar`` are not).
SUPPORTED_JOINT_TYPES = ("revolute", "continuous", "prismatic", "fixed")


@dataclass(frozen=True)
class UrdfCollision:
    """One ``<collision>`` element.

    Attributes
    ----------
    kind : str
        ``"capsule"``, ``"cylinder"``, ``"sphere"``, ``"box"`` or ``"mesh"``.
    origin : (4, 4) ndarray
        Pose of the geometry in its link frame (capsule/cylinder axis = local z).
    radius, length : float
        Capsule/cylinder radius and cylindrical length (m); sphere radius; 0 otherwise.
    size : (3,) ndarray
        Box edge lengths (m); zeros otherwise.
    """

    kind: str
    origin: NDArray[np.float64]
    radius: float = 0.0
    length: float = 0.0
    size: NDArray[np.float64] | None = None


@dataclass(frozen=True)
class UrdfLink:
    """A ``<link>``: its name, mass (kg, 0 when absent) and collision elements."""

    name: str
    mass: float
    collisions: tuple[UrdfCollision, ...]


@dataclass(frozen=True)
class UrdfJoint:
    """A ``<joint>``.

    Attributes
    ----------
    origin : (4, 4) ndarray
        Joint frame in the parent link frame.
    axis : (3,) ndarray
        Unit motion axis in the joint frame (``(1, 0, 0)`` when absent, as URDF says).
    lower, upper : float
        Position limits (rad or m); ``-inf``/``inf`` for continuous and fixed joints.
    velocity, effort : float
        Limits from ``<limit>`` (rad/s or m/s; N·m or N); ``inf`` when absent.
    """

    name: str
    type: str
    parent: str
    child: str
    origin: NDArray[np.float64]
    axis: NDArray[np.float64]
    lower: float
    upper: float
    velocity: float
    effort: float


@dataclass(frozen=True)
class UrdfModel:
    """A parsed URDF: the robot name, links in file order and joints in file order."""

    name: str
    path: Path
    links: tuple[UrdfLink, ...]
    joints: tuple[UrdfJoint, ...]

    def link(self, name: str) -> UrdfLink:
        """Return the link called ``name`` (``KeyError`` if there is none)."""
        for link in self.links:
            if link.name == name:
                return link
        raise KeyError(name)


def rpy_to_matrix(rpy: NDArray[np.float64]) -> NDArray[np.float64]:
    """Rotation matrix ``Rz(yaw) @ Ry(pitch) @ Rx(roll)`` of URDF ``rpy`` (rad), ``(3, 3)``."""
    r, p, y = (float(v) for v in rpy)
    cr, sr, cp, sp, cy, sy = np.cos(r), np.sin(r), np.cos(p), np.sin(p), np.cos(y), np.sin(y)
    return np.array(
        [
            [cy * cp, cy * sp * sr - sy * cr, cy * sp * cr + sy * sr],
            [sy * cp, sy * sp * sr + cy * cr, sy * sp * cr - cy * sr],
            [-sp, cp * sr, cp * cr],
        ]
    )


def _floats(text: str | None, n: int, what: str, where: str) -> NDArray[np.float64]:
    if text is None:
        raise ModelFileError(f"{where}: {what} is missing")
    try:
        vals = np.array([float(t) for t in text.split()], dtype=np.float64)
    except ValueError as exc:
        raise ModelFileError(f"{where}: {what}={text!r} is not {n} numbers") from exc
    if vals.shape != (n,) or not np.all(np.isfinite(vals)):
        raise ModelFileError(f"{where}: {what}={text!r} must be {n} finite numbers")
    return vals


def _float(text: str | None, what: str, where: str, default: float | None = None) -> float:
    if text is None:
        if default is None:
            raise ModelFileError(f"{where}: attribute {what} is missing")
        return default
    return float(_floats(text, 1, what, where)[0])


def _origin(elem: ET.Element | None, where: str) -> NDArray[np.float64]:
    T = np.eye(4)
    if elem is None:
        return T
    xyz = _floats(elem.get("xyz", "0 0 0"), 3, "origin xyz", where)
    rpy = _floats(elem.get("rpy", "0 0 0"), 3, "origin rpy", where)
    T[:3, :3] = rpy_to_matrix(rpy)
    T[:3, 3] = xyz
    return T


def _collision(elem: ET.Element, where: str) -> UrdfCollision:
    origin = _origin(elem.find("origin"), where)
    geom = elem.find("geometry")
    if geom is None or len(geom) != 1:
        raise ModelFileError(f"{where}: <geometry> must hold exactly one shape element")
    shape = geom[0]
    w = f"{where} <{shape.tag}>"
    if shape.tag in ("capsule", "cylinder"):
        r = _float(shape.get("radius"), "radius", w)
        length = _float(shape.get("length"), "length", w)
        if r <= 0 or length < 0:
            raise ModelFileError(f"{w}: radius must be > 0 and length >= 0, got {r}, {length}")
        return UrdfCollision(shape.tag, origin, radius=r, length=length)
    if shape.tag == "sphere":
        r = _float(shape.get("radius"), "radius", w)
        if r <= 0:
            raise ModelFileError(f"{w}: radius must be > 0, got {r}")
        return UrdfCollision("sphere", origin, radius=r)
    if shape.tag == "box":
        size = _floats(shape.get("size"), 3, "size", w)
        return UrdfCollision("box", origin, size=size)
    if shape.tag == "mesh":
        return UrdfCollision("mesh", origin)
    raise ModelFileError(f"{w}: unknown geometry element")


def _link(elem: ET.Element, path: Path, index: int) -> UrdfLink:
    name = elem.get("name")
    if not name:
        raise ModelFileError(f"{path}: <link> #{index} has no name attribute")
    where = f"{path}: <link name={name!r}>"
    mass = 0.0
    inertial = elem.find("inertial")
    if inertial is not None:
        m = inertial.find("mass")
        if m is None:
            raise ModelFileError(f"{where} <inertial>: <mass> is missing")
        mass = _float(m.get("value"), "value", f"{where} <inertial><mass>")
    cols = tuple(
        _collision(c, f"{where} <collision #{i}>") for i, c in enumerate(elem.findall("collision"))
    )
    return UrdfLink(name, mass, cols)


def _joint(elem: ET.Element, path: Path, index: int) -> UrdfJoint:
    name = elem.get("name")
    if not name:
        raise ModelFileError(f"{path}: <joint> #{index} has no name attribute")
    where = f"{path}: <joint name={name!r}>"
    jtype = elem.get("type")
    if jtype not in SUPPORTED_JOINT_TYPES:
        raise ModelFileError(
            f"{where}: type={jtype!r} is not supported (expected one of {SUPPORTED_JOINT_TYPES})"
        )
    ends = []
    for tag in ("parent", "child"):
        e = elem.find(tag)
        if e is None or not e.get("link"):
            raise ModelFileError(f"{where}: <{tag} link=...> is missing")
        ends.append(e.get("link"))
    origin = _origin(elem.find("origin"), f"{where} <origin>")
    axis = np.array([1.0, 0.0, 0.0])
    ax = elem.find("axis")
    if ax is not None:
        axis = _floats(ax.get("xyz"), 3, "axis xyz", f"{where} <axis>")
    n = float(np.linalg.norm(axis))
    if jtype != "fixed" and n < 1e-12:
        raise ModelFileError(f"{where} <axis>: the axis must not be zero")
    axis = axis / n if n > 0 else axis
    lower, upper, velocity, effort = -np.inf, np.inf, np.inf, np.inf
    lim = elem.find("limit")
    lw = f"{where} <limit>"
    if jtype in ("revolute", "prismatic"):
        if lim is None:
            raise ModelFileError(f"{where}: a {jtype} joint needs a <limit> element")
        lower = _float(lim.get("lower"), "lower", lw, 0.0)
        upper = _float(lim.get("upper"), "upper", lw, 0.0)
        if not lower <= upper:
            raise ModelFileError(f"{lw}: lower={lower} > upper={upper}")
    if lim is not None and jtype != "fixed":
        velocity = _float(lim.get("velocity"), "velocity", lw)
        effort = _float(lim.get("effort"), "effort", lw)
        if velocity <= 0:
            raise ModelFileError(f"{lw}: velocity must be > 0, got {velocity}")
    return UrdfJoint(name, jtype, ends[0], ends[1], origin, axis, lower, upper, velocity, effort)


def parse_urdf(path: str | Path) -> UrdfModel:
    """Read a URDF file.

    Parameters
    ----------
    path : str or Path
        The ``.urdf`` file.

    Returns
    -------
    UrdfModel

    Raises
    ------
    ModelFileError
        The file is missing or unreadable, is not XML, has no ``<robot>`` root,
        or an element is malformed; the message names the file and the element.
    """
    path = Path(path)
    if not path.is_file():
        raise ModelFileError(f"URDF file not found: {path}")
    try:
        root = ET.parse(path).getroot()
    except ET.ParseError as exc:
        raise ModelFileError(f"{path}: not well-formed XML ({exc})") from exc
    except OSError as exc:
        raise ModelFileError(f"{path}: cannot read ({exc})") from exc
    if root.tag != "robot":
        raise ModelFileError(f"{path}: root element is <{root.tag}>, expected <robot>")
    links = tuple(_link(e, path, i) for i, e in enumerate(root.findall("link")))
    joints = tuple(_joint(e, path, i) for i, e in enumerate(root.findall("joint")))
    if not links:
        raise ModelFileError(f"{path}: <robot> has no <link> elements")
    names = [link.name for link in links]
    if len(set(names)) != len(names):
        dup = sorted({n for n in names if names.count(n) > 1})
        raise ModelFileError(f"{path}: duplicate <link name> {dup}")
    jnames = [j.name for j in joints]
    if len(set(jnames)) != len(jnames):
        dup = sorted({n for n in jnames if jnames.count(n) > 1})
        raise ModelFileError(f"{path}: duplicate <joint name> {dup}")
    known = set(names)
    for j in joints:
        for end in (j.parent, j.child):
            if end not in known:
                raise ModelFileError(
                    f"{path}: <joint name={j.name!r}> refers to unknown link {end!r}"
                )
    return UrdfModel(root.get("name", ""), path, links, joints)


def physics_only_urdf_text(path: str | Path) -> str:
    """The URDF text with every ``<visual>`` element removed.

    SAPIEN's URDF loader creates a render material for each visual and so
    needs a rendering device; a physics-only scene loads this text instead
    (write it next to the original so relative paths still resolve).
    """
    path = Path(path)
    if not path.is_file():
        raise ModelFileError(f"URDF file not found: {path}")
    text = path.read_text()
    return re.sub(r"<visual\b.*?</visual>", "", text, flags=re.S)
