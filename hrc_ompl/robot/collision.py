"""The static workcell and batched robot collision checking (python-fcl reference + fast path).

The cell (all in the world frame: robot base at the origin, Z up, metres):

- **floor**: the plane z = 0, modelled as a large thin box whose top face is
  z = 0. The UR16e stands directly on it (floor-mounted, no pedestal).
- **table**: a low work platform in front of the robot (+X) — a pallet-height
  staging table whose top is at z = 0.08 m, 0.10 m below the shoulder-lift
  axis (z = 0.1807 m); x from 0.35 to 0.95 m, y from −0.5 to 0.5 m, solid
  down to the floor. Low, so that parts are picked from above inside the
  UR16e's 0.9 m reach while a person walks by at full height.
- **task object**: a 60 × 60 × 100 mm box standing on the table at
  (0.55, 0.20) m.
- **walls**: none by default; pass :class:`Box` obstacles in ``walls``.

Checks (:class:`CollisionChecker`): every robot capsule (from the URDF)
against every obstacle, and robot self-collision between capsule pairs that
are neither on adjacent links nor touching in every configuration. Pairs
that touch at every configuration (the base standing on the floor, for
instance) are found by sampling and skipped; :attr:`CollisionChecker.excluded`
says which and why.

Two backends give the same answers: ``"numba"`` (analytic capsule–capsule
and capsule–box signed distances, the fast path used by planners) and
``"fcl"`` (python-fcl ``collide``/``distance`` on ``fcl.Capsule``/``fcl.Box``
objects placed from the URDF link poses, the reference).
"""

from __future__ import annotations

import logging
from dataclasses import dataclass, field

import numpy as np
from numpy.typing import ArrayLike, NDArray

from hrc_ompl._checks import as_batch, as_float_array, require_positive
from hrc_ompl.errors import InputError
from hrc_ompl.robot.model import RobotModel
from hrc_ompl.robot.urdf import rpy_to_matrix

__all__ = ["Box", "CollisionChecker", "ExcludedPair", "FclScene", "Workcell"]

logger = logging.getLogger(__name__)

BACKENDS = ("numba", "fcl")


@dataclass(frozen=True)
class Box:
    """A box obstacle.

    Parameters
    ----------
    name : str
        Label used in reports (``"table"``, ``"wall_back"``, ...).
    center : (3,) float
        Box centre in the world frame (m).
    size : (3,) float
        Full edge lengths along the box's own x, y, z (m), each > 0.
    rpy : (3,) float
        Orientation, URDF roll-pitch-yaw (rad).
    """

    name: str
    center: tuple[float, float, float]
    size: tuple[float, float, float]
    rpy: tuple[float, float, float] = (0.0, 0.0, 0.0)

    def __post_init__(self) -> None:
        c = as_float_array(self.center, f"{self.name}.center")
        s = as_float_array(self.size, f"{self.name}.size")
        r = as_float_array(self.rpy, f"{self.name}.rpy")
        for arr, what in ((c, "center"), (s, "size"), (r, "rpy")):
            if arr.shape != (3,):
                raise InputError(f"Box {self.name!r}: {what} must have 3 values, got {arr.shape}")
        if np.any(s <= 0):
            raise InputError(f"Box {self.name!r}: size must be > 0, got {tuple(s)}")
        object.__setattr__(self, "center", tuple(float(v) for v in c))
        object.__setattr__(self, "size", tuple(float(v) for v in s))
        object.__setattr__(self, "rpy", tuple(float(v) for v in r))

    @property
    def rotation(self) -> NDArray[np.float64]:
        """World-from-box rotation ``(3, 3)``."""
        return rpy_to_matrix(np.array(self.rpy))

    @property
    def pose(self) -> NDArray[np.float64]:
        """World-from-box transform ``(4, 4)``."""
        T = np.eye(4)
        T[:3, :3] = self.rotation
        T[:3, 3] = self.center
        return T

    @property
    def top_z(self) -> float:
        """Highest z of the box (m)."""
        R = self.rotation
        corners = np.array(np.meshgrid([-1, 1], [-1, 1], [-1, 1])).reshape(3, -1).T
        pts = self.center + (corners * (np.array(self.size) / 2.0)) @ R.T
        return float(pts[:, 2].max())


TABLE_TOP_Z_M = 0.08
_DEFAULT_TABLE = Box("table", center=(0.65, 0.0, TABLE_TOP_Z_M / 2), size=(0.6, 1.0, TABLE_TOP_Z_M))
_DEFAULT_OBJECT = Box(
    "task_object", center=(0.55, 0.20, TABLE_TOP_Z_M + 0.05), size=(0.06, 0.06, 0.10)
)


@dataclass(frozen=True)
class Workcell:
    """The static obstacles of the cell (see the module docstring for the layout).

    Parameters
    ----------
    floor : bool
        Include the floor (top face at z = ``floor_z_m``).
    floor_z_m : float
        Height of the floor surface (m); 0 = the robot stands on the floor.
    floor_half_extent_m : float
        Half width of the square floor slab (m).
    table : Box or None
        The table; None for a cell without one.
    task_object : Box or None
        The object to pick; None for none.
    walls : tuple of Box
        Extra fixed obstacles (fences, walls, a second table).
    """

    floor: bool = True
    floor_z_m: float = 0.0
    floor_half_extent_m: float = 1.5
    table: Box | None = _DEFAULT_TABLE
    task_object: Box | None = _DEFAULT_OBJECT
    walls: tuple[Box, ...] = field(default_factory=tuple)

    def __post_init__(self) -> None:
        require_positive(self.floor_half_extent_m, "floor_half_extent_m")
        if not np.isfinite(self.floor_z_m):
            raise InputError(f"floor_z_m must be finite, got {self.floor_z_m!r}")
        walls = tuple(self.walls)
        for w in walls:
            if not isinstance(w, Box):
                raise InputError(f"walls must hold Box objects, got {type(w).__name__}")
        object.__setattr__(self, "walls", walls)
        names = [b.name for b in self.obstacles()]
        if len(set(names)) != len(names):
            raise InputError(f"obstacle names must be unique, got {names}")

    def obstacles(self) -> tuple[Box, ...]:
        """All obstacles as boxes: floor slab, table, task object, walls (in that order)."""
        out: list[Box] = []
        if self.floor:
            thick = 0.1
            e = 2.0 * self.floor_half_extent_m
            out.append(Box("floor", (0.0, 0.0, self.floor_z_m - thick / 2), (e, e, thick)))
        if self.table is not None:
            out.append(self.table)
        if self.task_object is not None:
            out.append(self.task_object)
        out.extend(self.walls)
        return tuple(out)

    @classmethod
    def empty(cls) -> Workcell:
        """A cell with nothing in it (self-collision only)."""
        return cls(floor=False, table=None, task_object=None)

    @classmethod
    def fenced(cls, *, distance_m: float = 1.5, height_m: float = 2.0) -> Workcell:
        """The default cell plus a fence on the back (−X) and both sides (±Y)."""
        d = require_positive(distance_m, "distance_m")
        h = require_positive(height_m, "height_m")
        t = 0.05
        walls = (
            Box("wall_back", (-d - t / 2, 0.0, h / 2), (t, 2 * d, h)),
            Box("wall_left", (0.0, d + t / 2, h / 2), (2 * d, t, h)),
            Box("wall_right", (0.0, -d - t / 2, h / 2), (2 * d, t, h)),
        )
        return cls(walls=walls)


@dataclass(frozen=True)
class ExcludedPair:
    """A pair the checker skips: names of the two parts and why."""

    a: str
    b: str
    reason: str


@dataclass
class FclScene:
    """python-fcl objects of a checker: robot capsules (moved per query) and fixed obstacles."""

    capsules: list
    capsule_geometries: list
    obstacles: list
    obstacle_geometries: list
    origins: NDArray[np.float64]  # (L, 4, 4) capsule pose in its link frame


class CollisionChecker:
    """Batched collision and clearance queries of a capsule robot in a :class:`Workcell`.

    Parameters
    ----------
    robot : RobotModel
        Provides the capsules (``capsules(q)``, ``capsule_radii``).
    workcell : Workcell, optional
        The obstacles; default :class:`Workcell()`.
    backend : {"numba", "fcl"}
        ``"numba"``: analytic kernels (fast); ``"fcl"``: python-fcl (reference).
    self_collision : bool
        Check robot self-collision (non-adjacent pairs).
    n_samples : int
        Random configurations used to find pairs that touch everywhere.
    seed : int
        Seed of those samples (the pair lists are deterministic).

    Attributes
    ----------
    env_pairs : (P_env, 2) int
        (capsule index, obstacle index) pairs that are checked.
    self_pairs : (P_self, 2) int
        (capsule index, capsule index) pairs that are checked.
    excluded : tuple of ExcludedPair
        Skipped pairs with the reason.
    """

    def __init__(
        self,
        robot: RobotModel,
        workcell: Workcell | None = None,
        *,
        backend: str = "numba",
        self_collision: bool = True,
        n_samples: int = 2000,
        seed: int = 0,
    ) -> None:
        if backend not in BACKENDS:
            raise InputError(f"backend must be one of {BACKENDS}, got {backend!r}")
        if int(n_samples) < 1:
            raise InputError(f"n_samples must be >= 1, got {n_samples!r}")
        self.robot = robot
        self.workcell = Workcell() if workcell is None else workcell
        self.backend = backend
        self.obstacles = self.workcell.obstacles()
        self.capsule_names = tuple(
            f"{name}#{i}" if robot.capsule_links.count(name) > 1 else name
            for i, name in enumerate(robot.capsule_links)
        )
        self.radii = np.ascontiguousarray(robot.capsule_radii)
        self._box_R = np.ascontiguousarray(
            np.array([b.rotation for b in self.obstacles]).reshape(-1, 3, 3)
        )
        self._box_c = np.ascontiguousarray(
            np.array([b.center for b in self.obstacles]).reshape(-1, 3)
        )
        self._box_h = np.ascontiguousarray(
            np.array([b.size for b in self.obstacles]).reshape(-1, 3) / 2.0
        )
        L, nb = len(self.radii), len(self.obstacles)
        env = [(i, j) for i in range(L) for j in range(nb)]
        excluded: list[ExcludedPair] = []
        slots = robot.chain.cap_link
        parent = robot.chain.parent
        cand_self = []
        if self_collision:
            for i in range(L):
                for j in range(i + 1, L):
                    a, b = int(slots[i]), int(slots[j])
                    if a == b or parent[a] == b or parent[b] == a:
                        why = "same link" if a == b else "adjacent links"
                        excluded.append(
                            ExcludedPair(self.capsule_names[i], self.capsule_names[j], why)
                        )
                    else:
                        cand_self.append((i, j))
        env_arr = np.array(env, dtype=np.int64).reshape(-1, 2)
        self_arr = np.array(cand_self, dtype=np.int64).reshape(-1, 2)
        # pairs in contact at every sampled configuration are structural contacts
        from hrc_ompl.robot import _collision_kernels as ck

        qs = robot.random_configurations(int(n_samples), np.random.default_rng(seed))
        d = np.empty((len(qs), len(env_arr) + len(self_arr)))
        ck.pair_distances(
            robot.capsules(qs),
            self.radii,
            self._box_R,
            self._box_c,
            self._box_h,
            env_arr,
            self_arr,
            d,
        )
        always = np.all(d <= 0.0, axis=0)
        for p in np.flatnonzero(always):
            if p < len(env_arr):
                i, j = env_arr[p]
                excluded.append(
                    ExcludedPair(self.capsule_names[i], self.obstacles[j].name, "touch everywhere")
                )
            else:
                i, j = self_arr[p - len(env_arr)]
                excluded.append(
                    ExcludedPair(self.capsule_names[i], self.capsule_names[j], "touch everywhere")
                )
        self.env_pairs = np.ascontiguousarray(env_arr[~always[: len(env_arr)]])
        self.self_pairs = np.ascontiguousarray(self_arr[~always[len(env_arr) :]])
        self.excluded = tuple(excluded)
        logger.debug(
            "collision pairs: %d env, %d self; excluded %s",
            len(self.env_pairs),
            len(self.self_pairs),
            self.excluded,
        )
        self._ck = ck
        self._fcl = None

    # ------------------------------------------------------------ queries
    @property
    def pair_names(self) -> tuple[tuple[str, str], ...]:
        """Names of the checked pairs, env pairs first (the columns of :meth:`pair_distances`)."""
        env = tuple((self.capsule_names[i], self.obstacles[j].name) for i, j in self.env_pairs)
        own = tuple((self.capsule_names[i], self.capsule_names[j]) for i, j in self.self_pairs)
        return env + own

    def _as_q_batch(self, q: ArrayLike) -> NDArray[np.float64]:
        """Validate joint positions and return them as a (B, n) batch."""
        q, _ = as_batch(q, "q", self.robot.dof)
        return q

    def in_collision(self, q: ArrayLike) -> NDArray[np.bool_]:
        """Whether each configuration collides with the cell or itself.

        Parameters
        ----------
        q : (B, n) or (n,) array
            Joint positions (rad).

        Returns
        -------
        (B,) bool ndarray
            True where some checked pair overlaps (signed distance ≤ 0).
        """
        q = self._as_q_batch(q)
        if self.backend == "fcl":
            return self._fcl_query(q, distance=False) <= 0.0
        return self.in_collision_capsules(self.robot.capsules(q))

    def in_collision_capsules(self, caps: NDArray[np.float64]) -> NDArray[np.bool_]:
        """:meth:`in_collision` of capsules already computed by ``robot.capsules(q)``.

        For callers that check the same configurations for collision and
        risk (one FK pass for both): ``caps`` ``(B, L, 2, 3)`` float64,
        C-contiguous, world frame (m), as :meth:`UR16e.capsules` returns it;
        it is not validated. Numba backend only (the FCL reference needs
        ``q``: it raises ``InputError``).
        """
        if self.backend != "numba":
            raise InputError("in_collision_capsules needs the numba backend; call in_collision(q)")
        out = np.empty(len(caps), dtype=np.bool_)
        self._ck.any_collision(
            caps,
            self.radii,
            self._box_R,
            self._box_c,
            self._box_h,
            self.env_pairs,
            self.self_pairs,
            0.0,
            out,
        )
        return out

    def distance(self, q: ArrayLike) -> NDArray[np.float64]:
        """Smallest signed distance to the cell or between checked robot parts.

        Parameters
        ----------
        q : (B, n) or (n,) array
            Joint positions (rad).

        Returns
        -------
        (B,) float ndarray
            Metres; ≤ 0 in collision (the overlap depth, as each backend
            measures it); ``inf`` when nothing is checked.
        """
        q = self._as_q_batch(q)
        if self.backend == "fcl":
            return self._fcl_query(q, distance=True)
        out = np.empty(len(q))
        self._ck.min_distance(
            self.robot.capsules(q),
            self.radii,
            self._box_R,
            self._box_c,
            self._box_h,
            self.env_pairs,
            self.self_pairs,
            out,
        )
        return out

    def pair_distances(self, q: ArrayLike) -> NDArray[np.float64]:
        """Signed distance of every checked pair, ``(B, P)`` (columns: :attr:`pair_names`)."""
        q = self._as_q_batch(q)
        if self.backend == "fcl":
            return self._fcl_query(q, distance=True, per_pair=True)
        out = np.empty((len(q), len(self.env_pairs) + len(self.self_pairs)))
        self._ck.pair_distances(
            self.robot.capsules(q),
            self.radii,
            self._box_R,
            self._box_c,
            self._box_h,
            self.env_pairs,
            self.self_pairs,
            out,
        )
        return out

    # ------------------------------------------------------- FCL reference
    def _fcl_objects(self) -> FclScene:
        if self._fcl is None:
            import fcl

            geoms, origins = [], []
            for link in self.robot.urdf.links:
                for col in link.collisions:
                    if col.kind == "capsule":
                        geoms.append(fcl.Capsule(col.radius, col.length))
                    elif col.kind == "sphere":
                        geoms.append(fcl.Sphere(col.radius))
                    else:
                        continue
                    origins.append(col.origin)
            box_geoms = [fcl.Box(*b.size) for b in self.obstacles]
            self._fcl = FclScene(
                capsules=[fcl.CollisionObject(g) for g in geoms],
                capsule_geometries=geoms,
                obstacles=[
                    fcl.CollisionObject(g, fcl.Transform(b.rotation, np.array(b.center)))
                    for g, b in zip(box_geoms, self.obstacles, strict=True)
                ],
                obstacle_geometries=box_geoms,
                origins=np.array(origins).reshape(-1, 4, 4),
            )
        return self._fcl

    def fcl_objects(self, q: ArrayLike) -> FclScene:
        """The python-fcl scene with the robot capsules placed at one configuration ``q`` (n,).

        The capsule transforms are ``link pose @ <collision><origin>`` from the
        URDF (FCL capsules lie along their local z, like URDF capsules). The
        returned objects are reused (moved) by later calls.
        """
        q = self._as_q_batch(q)
        if len(q) != 1:
            raise InputError(f"q must be one configuration, got {len(q)}")
        import fcl

        scene = self._fcl_objects()
        poses = self.robot.link_poses(q)[0][self.robot.chain.cap_link] @ scene.origins
        for obj, T in zip(scene.capsules, poses, strict=True):
            obj.setTransform(fcl.Transform(T[:3, :3], T[:3, 3]))
        return scene

    def _fcl_query(self, q, *, distance: bool, per_pair: bool = False):
        import fcl

        scene = self._fcl_objects()
        caps, boxes = scene.capsules, scene.obstacles
        poses = (
            self.robot.link_poses(q)[:, self.robot.chain.cap_link] @ scene.origins
        )  # (B, L, 4, 4)
        pairs = [(caps[i], boxes[j]) for i, j in self.env_pairs] + [
            (caps[i], caps[j]) for i, j in self.self_pairs
        ]
        dreq = fcl.DistanceRequest(enable_signed_distance=True)
        creq = fcl.CollisionRequest()
        out = np.full((len(q), len(pairs)) if per_pair else len(q), np.inf)
        for b in range(len(q)):
            for obj, T in zip(caps, poses[b], strict=True):
                obj.setTransform(fcl.Transform(T[:3, :3], T[:3, 3]))
            for p, (o1, o2) in enumerate(pairs):
                if distance:
                    d = fcl.distance(o1, o2, dreq, fcl.DistanceResult())
                    if per_pair:
                        out[b, p] = d
                    elif d < out[b]:
                        out[b] = d
                elif fcl.collide(o1, o2, creq, fcl.CollisionResult()):
                    out[b] = 0.0
                    break
        return out

    def __repr__(self) -> str:
        return (
            f"CollisionChecker(backend={self.backend!r}, capsules={len(self.radii)}, "
            f"obstacles={[b.name for b in self.obstacles]}, env_pairs={len(self.env_pairs)}, "
            f"self_pairs={len(self.self_pairs)}, excluded={len(self.excluded)})"
        )
