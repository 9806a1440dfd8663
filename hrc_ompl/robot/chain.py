"""The kinematic tree of a parsed URDF as flat arrays, and batched FK over it.

:class:`KinematicChain` turns a :class:`~hrc_ompl.robot.urdf.UrdfModel` into
arrays (one slot per link, in URDF file order) that both the numpy reference
path and the fused numba kernels read. The robot is whatever the URDF says:
no link length or joint offset is written in Python.

Frames: the root link frame is the world frame (robot base at the origin,
Z up). ``link_poses`` returns world-from-link transforms.
"""

from __future__ import annotations

import logging
from dataclasses import dataclass, field

import numpy as np
from numpy.typing import NDArray

from hrc_ompl.errors import InputError, ModelFileError
from hrc_ompl.robot.urdf import UrdfModel

__all__ = ["KinematicChain"]

logger = logging.getLogger(__name__)

FIXED, REVOLUTE_Z, REVOLUTE, PRISMATIC = 0, 1, 2, 3
_AXIS_TOL = 1e-12


@dataclass(frozen=True, eq=False)
class KinematicChain:
    """Flat-array description of a URDF kinematic tree with capsule geometry.

    Attributes
    ----------
    link_names : tuple of str
        K links in URDF file order; slot ``k`` of every per-link array.
    joint_names : tuple of str
        The n moving joints, parents first (the order of ``q``'s columns).
    parent : (K,) int
        Parent link slot, -1 for the root.
    order : (K,) int
        Link slots, parents before children.
    origin : (K, 4, 4) float
        Pose of the joint frame that carries link ``k`` in its parent's frame
        (identity for the root).
    axis : (K, 3) float
        Unit joint axis in the joint frame.
    jtype : (K,) int
        0 fixed, 1 revolute about z, 2 revolute (general axis), 3 prismatic.
    qidx : (K,) int
        Column of ``q`` that moves link ``k``; -1 for fixed.
    lower, upper, velocity, effort : (n,) float
        Joint limits from the URDF (rad or m; rad/s or m/s; N·m or N).
    cap_link : (L,) int
        Link slot of each capsule (URDF order of links, then of collisions).
    cap_local : (L, 2, 3) float
        Capsule segment end points in their link frame (m).
    cap_radius : (L,) float
        Capsule radii (m).
    masses : (K,) float
        Link masses from ``<inertial>`` (kg; 0 where absent).
    """

    link_names: tuple[str, ...]
    joint_names: tuple[str, ...]
    parent: NDArray[np.int64]
    order: NDArray[np.int64]
    origin: NDArray[np.float64]
    axis: NDArray[np.float64]
    jtype: NDArray[np.int64]
    qidx: NDArray[np.int64]
    lower: NDArray[np.float64]
    upper: NDArray[np.float64]
    velocity: NDArray[np.float64]
    effort: NDArray[np.float64]
    cap_link: NDArray[np.int64]
    cap_local: NDArray[np.float64]
    cap_radius: NDArray[np.float64]
    masses: NDArray[np.float64] = field(repr=False)

    # ------------------------------------------------------------------ build
    @classmethod
    def from_urdf(cls, model: UrdfModel) -> KinematicChain:
        """Build the arrays from a parsed URDF.

        Raises
        ------
        ModelFileError
            The joints do not form a single tree (two roots, a link with two
            parents, a cycle).
        """
        names = tuple(link.name for link in model.links)
        slot = {n: i for i, n in enumerate(names)}
        K = len(names)
        parent = np.full(K, -1, dtype=np.int64)
        origin = np.tile(np.eye(4), (K, 1, 1))
        axis = np.zeros((K, 3))
        axis[:, 2] = 1.0
        jtype = np.zeros(K, dtype=np.int64)
        joint_of: dict[int, object] = {}
        for j in model.joints:
            c = slot[j.child]
            if c in joint_of:
                raise ModelFileError(
                    f"{model.path}: link {j.child!r} is the child of two joints "
                    f"({joint_of[c].name!r} and {j.name!r})"  # type: ignore[attr-defined]
                )
            joint_of[c] = j
            parent[c] = slot[j.parent]
            origin[c] = j.origin
            axis[c] = j.axis
            if j.type == "fixed":
                jtype[c] = FIXED
            elif j.type == "prismatic":
                jtype[c] = PRISMATIC
            elif np.allclose(j.axis, (0.0, 0.0, 1.0), rtol=0, atol=_AXIS_TOL):
                jtype[c] = REVOLUTE_Z
            else:
                jtype[c] = REVOLUTE
        roots = [names[k] for k in range(K) if parent[k] < 0]
        if len(roots) != 1:
            raise ModelFileError(f"{model.path}: expected one root link, found {roots}")
        # topological order (parents first); a cycle leaves links unvisited
        children: dict[int, list[int]] = {k: [] for k in range(K)}
        for k in range(K):
            if parent[k] >= 0:
                children[int(parent[k])].append(k)
        order: list[int] = []
        stack = [slot[roots[0]]]
        while stack:
            k = stack.pop(0)
            order.append(k)
            stack.extend(children[k])
        if len(order) != K:
            missing = sorted(set(names) - {names[k] for k in order})
            raise ModelFileError(f"{model.path}: links {missing} are not connected to the root")
        qidx = np.full(K, -1, dtype=np.int64)
        moving = [k for k in order if jtype[k] != FIXED]
        for i, k in enumerate(moving):
            qidx[k] = i
        joints = [joint_of[k] for k in moving]
        caps_link, caps_local, caps_r = [], [], []
        for k, link in enumerate(model.links):
            for col in link.collisions:
                if col.kind in ("capsule", "sphere"):
                    half = 0.5 * col.length
                    ends = np.array([[0.0, 0.0, -half, 1.0], [0.0, 0.0, half, 1.0]])
                    caps_link.append(k)
                    caps_local.append((col.origin @ ends.T).T[:, :3])
                    caps_r.append(col.radius)
                else:
                    logger.warning(
                        "%s: link %r has <%s> collision geometry; only capsules and spheres "
                        "are used",
                        model.path,
                        link.name,
                        col.kind,
                    )
        return cls(
            link_names=names,
            joint_names=tuple(j.name for j in joints),  # type: ignore[attr-defined]
            parent=parent,
            order=np.array(order, dtype=np.int64),
            origin=np.ascontiguousarray(origin),
            axis=np.ascontiguousarray(axis),
            jtype=jtype,
            qidx=qidx,
            lower=np.array([j.lower for j in joints], dtype=np.float64),  # type: ignore[attr-defined]
            upper=np.array([j.upper for j in joints], dtype=np.float64),  # type: ignore[attr-defined]
            velocity=np.array([j.velocity for j in joints], dtype=np.float64),  # type: ignore[attr-defined]
            effort=np.array([j.effort for j in joints], dtype=np.float64),  # type: ignore[attr-defined]
            cap_link=np.array(caps_link, dtype=np.int64),
            cap_local=np.array(caps_local, dtype=np.float64).reshape(-1, 2, 3),
            cap_radius=np.array(caps_r, dtype=np.float64),
            masses=np.array([link.mass for link in model.links], dtype=np.float64),
        )

    # ------------------------------------------------------------- queries
    @property
    def n_joints(self) -> int:
        """Number of moving joints n (columns of ``q``)."""
        return len(self.joint_names)

    def slot(self, link: str) -> int:
        """Slot index of ``link`` in ``link_names``."""
        try:
            return self.link_names.index(link)
        except ValueError:
            raise InputError(f"link must be one of {self.link_names}, got {link!r}") from None

    def path_to(self, link: int) -> NDArray[np.int64]:
        """Link slots from the root to ``link`` (inclusive), parents first."""
        path = [link]
        while self.parent[path[-1]] >= 0:
            path.append(int(self.parent[path[-1]]))
        return np.array(path[::-1], dtype=np.int64)

    def needed_for(self, links: NDArray[np.int64]) -> NDArray[np.int64]:
        """Slots in ``order`` that the poses of ``links`` depend on (parents first)."""
        need: set[int] = set()
        for k in np.unique(links):
            need.update(int(s) for s in self.path_to(int(k)))
        return np.array([k for k in self.order if int(k) in need], dtype=np.int64)

    # ------------------------------------------------------ numpy reference
    def link_poses_numpy(self, q: NDArray[np.float64]) -> NDArray[np.float64]:
        """World poses of every link, plain numpy: q (B, n) -> (B, K, 4, 4)."""
        B = q.shape[0]
        out = np.empty((B, len(self.link_names), 4, 4))
        for k in self.order:
            p = self.parent[k]
            A = self.origin[k] if p < 0 else out[:, p] @ self.origin[k]
            t = self.jtype[k]
            if t == FIXED:
                out[:, k] = A
                continue
            x = q[:, self.qidx[k]]
            J = np.broadcast_to(np.eye(4), (B, 4, 4)).copy()
            if t == PRISMATIC:
                J[:, :3, 3] = x[:, None] * self.axis[k]
            else:
                u = self.axis[k]
                c, s = np.cos(x)[:, None, None], np.sin(x)[:, None, None]
                ux = np.array([[0.0, -u[2], u[1]], [u[2], 0.0, -u[0]], [-u[1], u[0], 0.0]])
                J[:, :3, :3] = c * np.eye(3) + s * ux + (1.0 - c) * np.outer(u, u)
            out[:, k] = A @ J
        return out
