"""The SAPIEN digital twin: UR16e + capsule people + table, with ground truth every step.

Physics only: the scene is ``sapien.Scene([sapien.physx.PhysxCpuSystem()])``
and nothing asks for a rendering device (a default ``sapien.Scene()`` needs
Vulkan, DESIGN.md). The URDF's ``<visual>`` elements are stripped before
loading for the same reason (SAPIEN builds render materials for them).

- **Robot**: ``urdf/ur16e.urdf`` as a fixed-base articulation; its
  collision capsules are the URDF's (SAPIEN's loader turns URDF z-axis
  capsules into its own x-axis ones). Joint drives are PD (``force`` mode,
  force-limited at the URDF efforts) fed by
  :class:`~hrc_ompl.twin.controller.JointTrajectoryController`, plus
  gravity and Coriolis feed-forward from ``compute_passive_force``.
- **People**: one kinematic capsule actor per body capsule of
  :class:`hrc_ompl.human.HumanModel` (14 bones + head), posed every physics
  step from a :class:`~hrc_ompl.twin.motion.HumanMotion` with
  ``set_kinematic_target``. SAPIEN capsules lie along the actor's local x
  axis, so each actor is rotated to map +x onto its bone. PhysX capsule
  lengths are fixed when built (the median bone length of the clip); the
  ground-truth clearance uses the exact per-frame segments.
- **Workcell**: the table, the task object and any walls of
  :class:`hrc_ompl.robot.Workcell`; the floor is a ground plane.
- **Task object**: a dynamic box resting where the workcell puts it.
  :meth:`DigitalTwin.attach_object` grasps it: it turns kinematic, stops
  colliding with the arm, and from then on is posed rigidly on the tool
  flange after every physics step with the flange-to-object offset measured
  at the grasp; :meth:`DigitalTwin.release_object` hands it back to physics.
  While carried it is part of the robot for the ground truth (below).

Ground truth (:class:`GroundTruth`, every physics step): the robot–human
contacts reported by PhysX (which robot link touched which capsule of which
person), robot contacts with the workcell, and the exact minimum
robot–human clearance: signed capsule–capsule distance between the robot's
capsules at the simulated joint positions and every person's capsules.
A carried task object counts as a robot link named ``"task_object"``: its
exact box–capsule distance to every person enters the clearance, an overlap
(distance at most ``contact_tolerance_m``) is a robot–human
:class:`Contact`, and a corner or edge of it sunk more than
``object_penetration_tol_m`` into the table, the floor or a wall is a
workcell contact. These are geometric because PhysX generates no contacts
between a kinematic body and kinematic (people) or static (workcell) ones.
:class:`TruthSummary` accumulates them over a trial.

Collision filtering (PhysX: a pair collides when either shape's group-0
bits meet the other's group-1 mask): robot links collide with people,
the workcell, the task object and each other (non-adjacent links); people
only with the robot and the object; the base link ignores the floor it
stands on; a carried object not with the arm that holds it (measured: with
only its own mask cleared, PhysX still reports wrist–object contacts, since
the wrist's mask enables the pair).
"""

from __future__ import annotations

import logging
import os
import tempfile
import time
import warnings
import xml.etree.ElementTree as ET
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
from numpy.typing import ArrayLike, NDArray

from hrc_ompl._checks import as_float_array, require_positive
from hrc_ompl.errors import InputError, ModelFileError
from hrc_ompl.human import CAPSULE_NAMES, HumanModel
from hrc_ompl.timing import TimedTrajectory
from hrc_ompl.twin._kernels import (
    box_capsule_distances,
    box_point_closest,
    capsule_actor_poses,
    closest_capsule_pair,
)
from hrc_ompl.twin.controller import JointCommand, JointTrajectoryController
from hrc_ompl.twin.motion import HumanMotion

logger = logging.getLogger(__name__)

__all__ = ["Contact", "DigitalTwin", "GroundTruth", "TruthSummary", "TwinConfig"]

# Collision group bits (group 0 = "I am", group 1 = "I collide with").
_ROBOT, _HUMAN, _TABLE, _FLOOR, _OBJECT = 1, 2, 4, 8, 16
_ALL = _ROBOT | _HUMAN | _TABLE | _FLOOR | _OBJECT
#: The group bit of the carried object: in no robot link's mask (and the robot
#: is not in its mask), so neither side enables the pair.
_CARRIED = 32

#: Default PD gains: stiff position control like a real joint servo. With the
#: passive-force feed-forward these keep the tracking error below 0.3° at
#: the UR16e's full speed and the default accelerations (timestep 1/250 s).
DEFAULT_STIFFNESS = (2.0e4, 2.0e4, 1.0e4, 3.0e3, 3.0e3, 3.0e3)
DEFAULT_DAMPING = (2.0e3, 2.0e3, 1.0e3, 1.5e2, 1.5e2, 1.5e2)


@dataclass(frozen=True)
class TwinConfig:
    """Settings of the digital twin.

    Attributes
    ----------
    timestep_s : float
        Physics step (s). 1/250 s: people move < 1 cm per step at 2 m/s and
        the drives track within 0.3°; 1/500 s halves the error and the speed.
    stiffness, damping : (6,) tuple
        Joint drive gains (N·m/rad, N·m·s/rad).
    force_limits : (6,) tuple or None
        Drive torque limits (N·m); None = the URDF ``effort`` limits.
    gravity_compensation : bool
        Add ``compute_passive_force`` (gravity, Coriolis, centrifugal) as
        joint feed-forward torque every step.
    solver_position_iterations, solver_velocity_iterations : int
        PhysX articulation solver iterations.
    contact_tolerance_m : float
        A PhysX contact point counts as touching when its separation is at
        most this (m); PhysX also reports pairs that are merely within the
        contact offset.
    truth_every : int
        Compute the ground truth every this many physics steps (1 = every
        step; contacts are then only those of the steps checked).
    human_model : HumanModel
        Capsule radii of the people.
    object_density_kg_m3 : float
        Density of the task object (kg/m³).
    object_penetration_tol_m : float
        A carried object sunk deeper than this (m) into the workcell is a
        workcell contact (the grasp and the release, on the table, stay
        within it).
    """

    timestep_s: float = 1.0 / 250.0
    stiffness: tuple[float, ...] = DEFAULT_STIFFNESS
    damping: tuple[float, ...] = DEFAULT_DAMPING
    force_limits: tuple[float, ...] | None = None
    gravity_compensation: bool = True
    solver_position_iterations: int = 8
    solver_velocity_iterations: int = 1
    contact_tolerance_m: float = 1e-3
    truth_every: int = 1
    human_model: HumanModel = field(default_factory=HumanModel)
    object_density_kg_m3: float = 500.0
    object_penetration_tol_m: float = 3e-3

    def __post_init__(self) -> None:
        require_positive(self.timestep_s, "timestep_s")
        if self.timestep_s > 0.02:
            raise InputError(f"timestep_s must be <= 0.02 s, got {self.timestep_s!r}")
        for name in ("stiffness", "damping") + (("force_limits",) if self.force_limits else ()):
            arr = as_float_array(getattr(self, name), name)
            if arr.shape != (6,) or np.any(arr < 0):
                raise InputError(f"{name} must be 6 values >= 0, got {getattr(self, name)!r}")
            object.__setattr__(self, name, tuple(float(x) for x in arr))
        for name in ("solver_position_iterations", "solver_velocity_iterations", "truth_every"):
            if int(getattr(self, name)) < 1:
                raise InputError(f"{name} must be >= 1, got {getattr(self, name)!r}")
        require_positive(self.contact_tolerance_m, "contact_tolerance_m", allow_zero=True)
        require_positive(self.object_density_kg_m3, "object_density_kg_m3")
        require_positive(self.object_penetration_tol_m, "object_penetration_tol_m", allow_zero=True)


@dataclass(frozen=True)
class Contact:
    """One touching pair reported by PhysX at ``time_s``.

    ``robot_link`` touched ``other`` (``"task_object"`` for the object the
    robot carries): ``"<person>/<capsule>"`` for a person
    (then ``person`` is the person's index and ``capsule`` the capsule
    name, e.g. ``"LAEL-LWPS"``), otherwise a workcell name (``"table"``,
    ``"floor"``, ``"task_object"``, a wall, or another robot link for
    self-contact). ``separation_m`` is the deepest point's separation
    (negative = penetration), ``impulse_ns`` the total normal impulse (N·s).
    """

    time_s: float
    robot_link: str
    other: str
    person: int | None
    capsule: str | None
    separation_m: float
    impulse_ns: float


@dataclass(frozen=True)
class GroundTruth:
    """The twin's ground truth after one physics step.

    Attributes
    ----------
    time_s : float
        Simulated time (s) at the end of the step.
    q, qd : (6,) ndarray
        Simulated joint positions (rad) and velocities (rad/s).
    command : JointCommand
        The set point the drives were given for this time.
    tracking_error_rad : (6,) ndarray
        ``q - command.q``.
    clearance_m : float
        Minimum signed distance between robot and human capsules (m;
        negative = overlap; ``inf`` without people).
    closest_robot_link : str or None
        Link of the robot capsule closest to a person (``"task_object"``
        when the carried object is the closest part).
    closest_person : int or None
    closest_capsule : str or None
        The person's closest capsule.
    robot_point, human_point : (3,) ndarray or None
        Closest points on the two capsule *surfaces* (m, world frame).
    contacts : tuple of Contact
        Robot–human contacts from PhysX.
    env_contacts : tuple of Contact
        Robot contacts with the workcell or itself.
    """

    time_s: float
    q: NDArray[np.float64]
    qd: NDArray[np.float64]
    command: JointCommand
    tracking_error_rad: NDArray[np.float64]
    clearance_m: float
    closest_robot_link: str | None
    closest_person: int | None
    closest_capsule: str | None
    robot_point: NDArray[np.float64] | None
    human_point: NDArray[np.float64] | None
    contacts: tuple[Contact, ...]
    env_contacts: tuple[Contact, ...]

    @property
    def in_contact(self) -> bool:
        """True when PhysX reports a robot–human contact, or the capsules overlap."""
        return bool(self.contacts) or self.clearance_m <= 0.0


@dataclass
class TruthSummary:
    """Ground truth accumulated over a trial (reset with :meth:`DigitalTwin.reset_truth`).

    Attributes
    ----------
    steps : int
        Ground-truth evaluations.
    min_clearance_m : float
        Minimum robot–human clearance seen (m; ``inf`` without people).
    min_clearance_time_s : float or None
    first_contact_time_s : float or None
        First robot–human contact (PhysX report or capsule overlap).
    contact_pairs : dict
        ``(robot_link, "<person>/<capsule>") -> first time (s)``.
    env_contact_pairs : dict
        ``(robot_link, other) -> first time (s)`` for workcell/self contacts.
    max_tracking_error_rad : (6,) ndarray
        Largest ``|q - q_cmd|`` per joint.
    """

    steps: int = 0
    min_clearance_m: float = float("inf")
    min_clearance_time_s: float | None = None
    first_contact_time_s: float | None = None
    contact_pairs: dict[tuple[str, str], float] = field(default_factory=dict)
    env_contact_pairs: dict[tuple[str, str], float] = field(default_factory=dict)
    max_tracking_error_rad: NDArray[np.float64] = field(default_factory=lambda: np.zeros(6))

    @property
    def contact(self) -> bool:
        """True if the robot touched a person at any time."""
        return self.first_contact_time_s is not None

    @property
    def contact_links(self) -> tuple[str, ...]:
        """Robot links that touched a person, sorted."""
        return tuple(sorted({link for link, _ in self.contact_pairs}))

    def update(self, gt: GroundTruth) -> None:
        self.steps += 1
        if gt.clearance_m < self.min_clearance_m:
            self.min_clearance_m = gt.clearance_m
            self.min_clearance_time_s = gt.time_s
        if gt.in_contact and self.first_contact_time_s is None:
            self.first_contact_time_s = gt.time_s
        for c in gt.contacts:
            self.contact_pairs.setdefault((c.robot_link, c.other), gt.time_s)
        if gt.clearance_m <= 0.0 and gt.closest_robot_link is not None:
            key = (gt.closest_robot_link, f"{gt.closest_person}/{gt.closest_capsule}")
            self.contact_pairs.setdefault(key, gt.time_s)
        for c in gt.env_contacts:
            self.env_contact_pairs.setdefault((c.robot_link, c.other), gt.time_s)
        np.maximum(
            self.max_tracking_error_rad,
            np.abs(gt.tracking_error_rad),
            out=self.max_tracking_error_rad,
        )

    def as_dict(self) -> dict:
        """JSON-friendly summary."""
        return {
            "steps": self.steps,
            "contact": self.contact,
            "contact_links": list(self.contact_links),
            "first_contact_time_s": self.first_contact_time_s,
            "min_clearance_m": self.min_clearance_m,
            "min_clearance_time_s": self.min_clearance_time_s,
            "env_contacts": sorted(f"{a}|{b}" for a, b in self.env_contact_pairs),
            "max_tracking_error_deg": np.rad2deg(self.max_tracking_error_rad).tolist(),
        }


def import_sapien():
    """Import ``sapien`` without its harmless "no system libvulkan" warning (physics needs none)."""
    with warnings.catch_warnings():
        warnings.filterwarnings("ignore", message=".*libvulkan.*")
        import sapien
    return sapien


def _physics_only_urdf(urdf_path: Path, out_dir: str) -> str:
    """Copy of the URDF without ``<visual>`` elements (they need a render device)."""
    try:
        tree = ET.parse(urdf_path)
    except (OSError, ET.ParseError) as exc:
        raise ModelFileError(f"cannot read URDF {urdf_path}: {exc}") from exc
    for link in tree.getroot().iter("link"):
        for visual in link.findall("visual"):
            link.remove(visual)
    path = os.path.join(out_dir, urdf_path.name)
    tree.write(path)
    return path


def _box_edges(half: NDArray[np.float64]) -> NDArray[np.float64]:
    """The 12 edges ``(12, 2, 3)`` of a box of half sizes ``half (3,)`` in its own frame."""
    corners = np.array([[x, y, z] for x in (-1, 1) for y in (-1, 1) for z in (-1, 1)], float)
    edges = [
        (a, b)
        for a in range(8)
        for b in range(a + 1, 8)
        if np.count_nonzero(corners[a] != corners[b]) == 1
    ]
    return np.ascontiguousarray(np.array([[corners[a], corners[b]] for a, b in edges]) * half)


class _Person:
    """The SAPIEN actors of one person, its motion and per-frame capsules."""

    def __init__(self, index, motion, actors, components, frame_segments, frame_radii, lengths):
        self.index = index
        self.motion = motion
        self.actors = actors
        self.components = components
        self.frame_segments = frame_segments  # (T, K, 2, 3)
        self.frame_radii = frame_radii  # (T, K)
        self.physx_lengths = lengths

    def capsules(self, t: float) -> tuple[NDArray, NDArray]:
        # radii are the model's nominal ones on every frame (no forecast spread here)
        return self.motion.interpolate(self.frame_segments, t), self.frame_radii[0]


class DigitalTwin:
    """UR16e + people + workcell in a SAPIEN physics scene, stepped in simulated time.

    Parameters
    ----------
    config : TwinConfig, optional
    robot : hrc_ompl.robot.UR16e, optional
        The kinematic model (default ``UR16e()``); its URDF is loaded into SAPIEN.
    workcell : hrc_ompl.robot.Workcell, optional
        Table, task object and walls (default ``Workcell()``).
    q0 : (6,) array, optional
        Initial joint positions (rad); default the robot's upright pose.

    Examples
    --------
    >>> twin = DigitalTwin()                                     # doctest: +SKIP
    >>> twin.add_person(HumanMotion(clip, 10.0, start_time_s=1))  # doctest: +SKIP
    >>> twin.follow(time_parameterize(path))                     # doctest: +SKIP
    >>> gt = twin.run_until(5.0)                                  # doctest: +SKIP
    >>> twin.truth.min_clearance_m, twin.truth.contact           # doctest: +SKIP
    """

    def __init__(
        self,
        config: TwinConfig | None = None,
        *,
        robot=None,
        workcell=None,
        q0: ArrayLike | None = None,
    ) -> None:
        from hrc_ompl.robot import UR16e, Workcell

        sapien = import_sapien()

        self.config = config or TwinConfig()
        self.robot = robot if robot is not None else UR16e()
        self.workcell = workcell if workcell is not None else Workcell()
        self._sapien = sapien
        self.scene = sapien.Scene([sapien.physx.PhysxCpuSystem()])
        self.scene.set_timestep(self.config.timestep_s)
        self._labels: dict[int, tuple[str, str, int | None, str | None]] = {}
        self._build_robot()
        self._build_workcell()
        self.people: list[_Person] = []
        self._capsule_cache = None
        self.time_s = 0.0
        self._step_count = 0
        self._wall_s = 0.0
        self._attached = None
        self.truth = TruthSummary()
        q_init = self.robot.upright if q0 is None else q0
        self.controller = JointTrajectoryController(self._joints, q_hold=q_init)
        self.set_joint_state(q_init)
        self._last_truth = self._ground_truth(self.controller.apply(self.time_s))

    # ------------------------------------------------------------------ build
    def _build_robot(self) -> None:
        cfg = self.config
        with tempfile.TemporaryDirectory(prefix="hrc_ompl_twin_") as tmp:
            urdf = _physics_only_urdf(Path(self.robot.urdf_path), tmp)
            loader = self.scene.create_urdf_loader()
            loader.fix_root_link = True
            self.articulation = loader.load(urdf)
        self.articulation.set_solver_position_iterations(cfg.solver_position_iterations)
        self.articulation.set_solver_velocity_iterations(cfg.solver_velocity_iterations)
        by_name = {j.name: j for j in self.articulation.get_active_joints()}
        missing = [n for n in self.robot.joint_names if n not in by_name]
        if missing:
            raise ModelFileError(f"SAPIEN articulation lacks joints {missing}")
        self._joints = [by_name[n] for n in self.robot.joint_names]
        self._qidx = np.array(
            [list(by_name).index(n) for n in self.robot.joint_names], dtype=np.int64
        )
        limits = cfg.force_limits or tuple(float(x) for x in self.robot.effort_limits)
        for joint, k, d, f in zip(self._joints, cfg.stiffness, cfg.damping, limits, strict=True):
            joint.set_drive_property(k, d, force_limit=f, mode="force")
            joint.set_friction(0.0)
        self._links = {link.name: link for link in self.articulation.get_links()}
        n_shapes = 0
        for name, link in self._links.items():
            mask = _ALL & ~_FLOOR if link.is_root else _ALL
            for shape in link.get_collision_shapes():
                shape.set_collision_groups([_ROBOT, mask, 0, 0])
                n_shapes += 1
            self._labels[link.entity.per_scene_id] = ("robot", name, None, None)
        if n_shapes != len(self.robot.capsule_links):
            raise ModelFileError(
                f"SAPIEN loaded {n_shapes} collision shapes, the URDF has "
                f"{len(self.robot.capsule_links)} capsules"
            )

    def _static_box(self, name: str, box, group: int, mask: int) -> None:
        sapien = self._sapien
        builder = self.scene.create_actor_builder()
        builder.add_box_collision(half_size=(np.asarray(box.size) / 2).tolist())
        builder.set_initial_pose(sapien.Pose(np.asarray(box.pose, dtype=np.float32)))
        entity = builder.build_static(name=name)
        self._set_groups(entity, group, mask)
        self._labels[entity.per_scene_id] = ("env", name, None, None)

    def _set_groups(self, entity, group: int, mask: int) -> None:
        for comp in entity.get_components():
            for shape in getattr(comp, "collision_shapes", []):
                shape.set_collision_groups([group, mask, 0, 0])

    def _build_workcell(self) -> None:
        sapien = self._sapien
        wc = self.workcell
        if wc.floor:
            ground = self.scene.add_ground(float(wc.floor_z_m), render=False)
            self._set_groups(ground, _FLOOR, _ROBOT | _OBJECT)
            self._labels[ground.per_scene_id] = ("env", "floor", None, None)
        if wc.table is not None:
            self._static_box(wc.table.name, wc.table, _TABLE, _ROBOT | _OBJECT)
        for wall in wc.walls:
            self._static_box(wall.name, wall, _TABLE, _ROBOT | _OBJECT)
        self.task_object = None
        #: (name, pose (4,4), half sizes (3,)) of the fixed obstacles, for the carried object
        self._obstacles = [
            (b.name, b.pose, np.asarray(b.size, dtype=np.float64) / 2.0)
            for b in wc.obstacles()
            if wc.task_object is None or b.name != wc.task_object.name
        ]
        if wc.task_object is not None:
            box = wc.task_object
            builder = self.scene.create_actor_builder()
            builder.add_box_collision(
                half_size=(np.asarray(box.size) / 2).tolist(),
                density=self.config.object_density_kg_m3,
            )
            builder.set_initial_pose(sapien.Pose(np.asarray(box.pose, dtype=np.float32)))
            entity = builder.build(name=box.name)
            self._set_groups(entity, _OBJECT, _ALL)
            self._labels[entity.per_scene_id] = ("env", box.name, None, None)
            self.task_object = entity
            self._object_body = entity.find_component_by_type(
                sapien.physx.PhysxRigidDynamicComponent
            )
            self._object_half = np.asarray(box.size, dtype=np.float64) / 2.0
            self._object_edges = _box_edges(self._object_half)

    # ----------------------------------------------------------------- people
    def add_person(self, motion: HumanMotion) -> int:
        """Add a person driven by ``motion``; returns the person's index.

        One kinematic capsule actor per capsule of ``config.human_model``;
        PhysX capsule lengths are the clip's median bone lengths. The
        capsules are placed on every frame of the clip once, here, and
        interpolated linearly in time: bone capsules then coincide exactly
        with the interpolated skeleton (:meth:`HumanMotion.pose`); the hand
        extension and the head, which follow bone directions, differ from
        capsules placed on the interpolated skeleton by at most 1-2 mm for
        10 Hz clips (measured: 1.3 mm on a procedural 1.6 m/s walk-by,
        0.9 mm on a reach).
        """
        if not isinstance(motion, HumanMotion):
            raise InputError(f"motion must be a HumanMotion, got {type(motion).__name__}")
        sapien = self._sapien
        index = len(self.people)
        model = self.config.human_model
        segs, frame_radii = model.capsules(motion.world_positions)  # (T, K, 2, 3), (T, K)
        lengths = np.median(np.linalg.norm(segs[:, :, 1] - segs[:, :, 0], axis=-1), axis=0)
        radii = np.asarray(frame_radii[0], dtype=np.float64)
        actors, comps = [], []
        for k, name in enumerate(CAPSULE_NAMES):
            builder = self.scene.create_actor_builder()
            builder.add_capsule_collision(
                radius=float(radii[k]), half_length=float(max(lengths[k], 1e-4) / 2)
            )
            builder.set_physx_body_type("kinematic")
            entity = builder.build(name=f"{motion.name}{index}/{name}")
            self._set_groups(entity, _HUMAN, _ROBOT | _OBJECT)
            self._labels[entity.per_scene_id] = ("human", f"{index}/{name}", index, name)
            actors.append(entity)
            comps.append(entity.find_component_by_type(sapien.physx.PhysxRigidDynamicComponent))
        person = _Person(index, motion, actors, comps, segs, frame_radii, lengths)
        self.people.append(person)
        self._capsule_cache = None
        self._pose_people(self.time_s, teleport=True)
        logger.debug("added person %d (%s), %d capsules", index, motion.name, len(actors))
        return index

    def _pose_people(self, t: float, *, teleport: bool) -> None:
        segs, _ = self.human_capsules(t)
        for person, seg in zip(self.people, segs, strict=True):
            self._pose_person(person, seg, teleport=teleport)

    def _pose_person(self, person: _Person, seg: NDArray, *, teleport: bool) -> None:
        make_pose = self._sapien.Pose
        poses = capsule_actor_poses(np.ascontiguousarray(seg)).astype(np.float32)
        for entity, comp, row in zip(person.actors, person.components, poses, strict=True):
            pose = make_pose(row[:3], row[3:])
            if teleport:
                entity.set_pose(pose)
            else:
                comp.set_kinematic_target(pose)

    def human_capsules(self, t: float | None = None) -> tuple[NDArray, NDArray]:
        """Every person's capsules at time ``t`` (default now): ``(P, K, 2, 3)``, ``(P, K)``."""
        t = self.time_s if t is None else float(t)
        if not self.people:
            return np.zeros((0, len(CAPSULE_NAMES), 2, 3)), np.zeros((0, len(CAPSULE_NAMES)))
        cache = self._capsule_cache
        if cache is not None and cache[0] == t:
            return cache[1], cache[2]
        out = [p.capsules(t) for p in self.people]
        segs = np.stack([s for s, _ in out])
        radii = np.stack([r for _, r in out])
        self._capsule_cache = (t, segs, radii)
        return segs, radii

    def human_poses(self, t: float | None = None) -> NDArray[np.float64]:
        """Every person's true skeleton at ``t`` (default now): ``(P, 15, 3)``."""
        t = self.time_s if t is None else float(t)
        return np.array([p.motion.pose(t) for p in self.people]).reshape(-1, 15, 3)

    def human_velocities(self, t: float | None = None) -> NDArray[np.float64]:
        """Every person's true joint velocities at ``t`` (default now): ``(P, 15, 3)`` m/s."""
        t = self.time_s if t is None else float(t)
        return np.array([p.motion.velocity(t) for p in self.people]).reshape(-1, 15, 3)

    # ------------------------------------------------------------------ robot
    @property
    def q(self) -> NDArray[np.float64]:
        """Simulated joint positions ``(6,)`` rad."""
        return np.asarray(self.articulation.get_qpos(), dtype=np.float64)[self._qidx]

    @property
    def qd(self) -> NDArray[np.float64]:
        """Simulated joint velocities ``(6,)`` rad/s."""
        return np.asarray(self.articulation.get_qvel(), dtype=np.float64)[self._qidx]

    def set_joint_state(self, q: ArrayLike, qd: ArrayLike | None = None) -> None:
        """Teleport the arm to ``q (6,)`` (and ``qd``, default rest); the controller holds ``q``."""
        qq = as_float_array(q, "q")
        vv = np.zeros(6) if qd is None else as_float_array(qd, "qd")
        if qq.shape != (6,) or vv.shape != (6,):
            raise InputError(f"q and qd must have shape (6,), got {qq.shape} and {vv.shape}")
        full_q = np.zeros(self.articulation.dof)
        full_v = np.zeros(self.articulation.dof)
        full_q[self._qidx] = qq
        full_v[self._qidx] = vv
        self.articulation.set_qpos(full_q.astype(np.float32))
        self.articulation.set_qvel(full_v.astype(np.float32))
        self.controller.hold(qq, self.time_s)

    def follow(self, trajectory: TimedTrajectory, start_time_s: float | None = None) -> None:
        """Start following ``trajectory`` at ``start_time_s`` (default now)."""
        self.controller.follow(trajectory, self.time_s if start_time_s is None else start_time_s)

    def robot_capsules(self, q: ArrayLike | None = None) -> NDArray[np.float64]:
        """Robot capsule segments ``(L, 2, 3)`` at ``q`` (default the simulated state)."""
        return self.robot.capsules(self.q if q is None else q)[0]

    def link_pose(self, name: str) -> NDArray[np.float64]:
        """World pose ``(4, 4)`` of robot link ``name`` as simulated."""
        if name not in self._links:
            raise InputError(f"no robot link {name!r}; links: {sorted(self._links)}")
        return np.asarray(self._links[name].entity_pose.to_transformation_matrix(), np.float64)

    def tool_pose(self) -> NDArray[np.float64]:
        """World pose ``(4, 4)`` of the tool flange (``tool0``) as simulated."""
        return self.link_pose(self.robot.tool_link)

    # ------------------------------------------------------------ task object
    @property
    def object_attached(self) -> bool:
        """True while the tool carries the task object."""
        return self._attached is not None

    def object_pose(self) -> NDArray[np.float64]:
        """World pose ``(4, 4)`` of the task object as simulated."""
        if self.task_object is None:
            raise InputError("the workcell has no task object")
        return np.asarray(self.task_object.get_pose().to_transformation_matrix(), np.float64)

    def grasp_offset(self) -> NDArray[np.float64] | None:
        """Flange-to-object transform ``(4, 4)`` of the current grasp (None when not carried)."""
        if self._attached is None:
            return None
        return np.asarray(self._attached.to_transformation_matrix(), np.float64)

    def attach_object(self) -> NDArray[np.float64]:
        """Grasp the task object where it is; returns the grasp offset ``(4, 4)`` (flange frame).

        The object becomes kinematic, stops colliding with the arm (it is
        part of the robot now: contacts with people and clearance count it
        as the link ``"task_object"``), and is posed at ``tool @ offset``
        after every physics step. Attaching an attached object keeps the
        first grasp.
        """
        if self.task_object is None:
            raise InputError("the workcell has no task object")
        if self._attached is None:
            tool = self._links[self.robot.tool_link].entity_pose
            self._attached = tool.inv() * self.task_object.get_pose()
            self._object_body.set_kinematic(True)
            self._regroup_object(_CARRIED, _ALL & ~_ROBOT, ("robot", "task_object", None, None))
            logger.debug("t=%.3f task object grasped", self.time_s)
        return self.grasp_offset()

    def release_object(self) -> None:
        """Let go of the task object: dynamic again, at rest, colliding with the arm again."""
        if self._attached is not None:
            self._object_body.set_kinematic(False)
            self._object_body.set_linear_velocity([0.0, 0.0, 0.0])
            self._object_body.set_angular_velocity([0.0, 0.0, 0.0])
            name = self.workcell.task_object.name
            self._regroup_object(_OBJECT, _ALL, ("env", name, None, None))
            self._attached = None
            logger.debug("t=%.3f task object released", self.time_s)

    def _regroup_object(self, group: int, mask: int, label: tuple) -> None:
        """New collision groups and contact label of the task object (from the next step)."""
        self._set_groups(self.task_object, group, mask)
        self._labels[self.task_object.per_scene_id] = label

    def _carry_object(self) -> None:
        """Pose the carried object on the flange as it is now (after a physics step)."""
        tool = self._links[self.robot.tool_link].entity_pose
        self.task_object.set_pose(tool * self._attached)

    # ------------------------------------------------------------- stepping
    def step(self, n: int = 1) -> GroundTruth:
        """Advance ``n`` physics steps; return the ground truth after the last one."""
        if int(n) < 1:
            raise InputError(f"n must be >= 1, got {n!r}")
        dt = self.config.timestep_s
        every = self.config.truth_every
        t0 = time.perf_counter()
        gt = self._last_truth
        for _ in range(int(n)):
            t_next = (self._step_count + 1) * dt
            cmd = self.controller.apply(t_next)
            if self.config.gravity_compensation:
                self.articulation.set_qf(
                    self.articulation.compute_passive_force(
                        gravity=True, coriolis_and_centrifugal=True
                    )
                )
            if self.people:
                self._pose_people(t_next, teleport=False)
            self.scene.step()
            if self._attached is not None:
                self._carry_object()
            self._step_count += 1
            self.time_s = t_next
            if self._step_count % every == 0:
                gt = self._ground_truth(cmd)
                self.truth.update(gt)
        self._wall_s += time.perf_counter() - t0
        self._last_truth = gt
        return gt

    def run_until(self, t_s: float) -> GroundTruth:
        """Step until the simulated time reaches ``t_s`` (at least one step)."""
        dt = self.config.timestep_s
        n = max(1, int(np.ceil((float(t_s) - self.time_s) / dt - 1e-9)))
        return self.step(n)

    @property
    def last_truth(self) -> GroundTruth:
        """Ground truth of the latest evaluated step."""
        return self._last_truth

    @property
    def real_time_factor(self) -> float:
        """Simulated seconds per wall-clock second spent in :meth:`step` so far."""
        sim = self._step_count * self.config.timestep_s
        return sim / self._wall_s if self._wall_s > 0 else float("nan")

    def reset_truth(self) -> None:
        """Start a fresh :class:`TruthSummary` (e.g. at the start of a trial)."""
        self.truth = TruthSummary()

    # ----------------------------------------------------------- ground truth
    def _ground_truth(self, cmd: JointCommand) -> GroundTruth:
        q, qd = self.q, self.qd
        rob = self.robot.capsules(q)[0]
        rob_r = self.robot.capsule_radii
        clearance = float("inf")
        link = person = capsule = None
        p_rob = p_hum = None
        if self.people:
            segs, radii = self.human_capsules(self.time_s)
            n_k = segs.shape[1]
            hum = np.ascontiguousarray(segs.reshape(-1, 2, 3))
            hum_r = np.ascontiguousarray(radii.reshape(-1))
            clearance, i, j, s, u = closest_capsule_pair(rob, rob_r, hum, hum_r)
            clearance = float(clearance)
            link = self.robot.capsule_links[i]
            person, capsule = int(j // n_k), CAPSULE_NAMES[j % n_k]
            a = rob[i, 0] + s * (rob[i, 1] - rob[i, 0])
            b = hum[j, 0] + u * (hum[j, 1] - hum[j, 0])
            ab = b - a
            n = np.linalg.norm(ab)
            unit = ab / n if n > 1e-12 else np.array([0.0, 0.0, 1.0])
            p_rob = a + rob_r[i] * unit
            p_hum = b - hum_r[j] * unit
        contacts, env = self._contacts()
        if self._attached is not None:
            obj = self._object_truth(clearance)
            if obj is not None and obj[0] is not None:
                clearance, link, person, capsule, p_rob, p_hum = obj[0]
            contacts = contacts + self._object_person_contacts(obj)
            env = env + self._object_env_contacts()
        return GroundTruth(
            time_s=self.time_s,
            q=q,
            qd=qd,
            command=cmd,
            tracking_error_rad=q - cmd.q,
            clearance_m=clearance,
            closest_robot_link=link,
            closest_person=person,
            closest_capsule=capsule,
            robot_point=p_rob,
            human_point=p_hum,
            contacts=contacts,
            env_contacts=env,
        )

    def _object_truth(self, clearance: float):
        """Carried object vs people, or None without people.

        Returns ``(closer, d (P*K,), K)``: ``closer`` is ``(clearance, "task_object",
        person, capsule, object point, person point)`` when the object is closer
        to a person than ``clearance`` (the robot capsules'), else None; ``d``
        the object's signed distance to every person capsule.
        """
        if not self.people:
            return None
        T = self.object_pose()
        segs, radii = self.human_capsules(self.time_s)
        n_k = segs.shape[1]
        hum = np.ascontiguousarray(segs.reshape(-1, 2, 3))
        hum_r = np.ascontiguousarray(radii.reshape(-1))
        d, t = box_capsule_distances(T, self._object_half, hum, hum_r)
        j = int(np.argmin(d))
        closer = None
        if d[j] < clearance:
            b = hum[j, 0] + t[j] * (hum[j, 1] - hum[j, 0])
            p_obj = box_point_closest(T, self._object_half, b)
            ab = b - p_obj
            n = np.linalg.norm(ab)
            unit = ab / n if n > 1e-12 else np.array([0.0, 0.0, 1.0])
            closer = (
                float(d[j]),
                "task_object",
                int(j // n_k),
                CAPSULE_NAMES[j % n_k],
                p_obj,
                b - hum_r[j] * unit,
            )
        return closer, d, n_k

    def _object_person_contacts(self, obj) -> tuple[Contact, ...]:
        if obj is None:
            return ()
        _, d, n_k = obj
        tol = self.config.contact_tolerance_m
        out = []
        for j in np.flatnonzero(d <= tol):
            person, cap = int(j // n_k), CAPSULE_NAMES[j % n_k]
            other = f"{person}/{cap}"
            out.append(Contact(self.time_s, "task_object", other, person, cap, float(d[j]), 0.0))
        return tuple(out)

    def _object_env_contacts(self) -> tuple[Contact, ...]:
        """The carried object's edges sunk into a fixed obstacle (geometric, see the module doc)."""
        T = self.object_pose()
        edges = self._object_edges @ T[:3, :3].T + T[:3, 3]  # (12, 2, 3) world
        zero = np.zeros(len(edges))
        tol = self.config.object_penetration_tol_m
        out = []
        for name, pose, half in self._obstacles:
            d, _ = box_capsule_distances(pose, half, edges, zero)
            depth = float(d.min())
            if depth < -tol:
                out.append(Contact(self.time_s, "task_object", name, None, None, depth, 0.0))
        return tuple(out)

    def _contacts(self) -> tuple[tuple[Contact, ...], tuple[Contact, ...]]:
        tol = self.config.contact_tolerance_m
        human: dict[tuple[str, str], Contact] = {}
        env: dict[tuple[str, str], Contact] = {}
        for c in self.scene.get_contacts():
            labels = [self._labels.get(b.entity.per_scene_id) for b in c.bodies]
            if labels[0] is None or labels[1] is None:
                continue
            kinds = (labels[0][0], labels[1][0])
            if "robot" not in kinds:
                continue
            points = c.points
            if not points:
                continue
            sep = min(float(p.separation) for p in points)
            if sep > tol:
                continue
            impulse = float(sum(np.linalg.norm(p.impulse) for p in points))
            r, o = (labels[0], labels[1]) if kinds[0] == "robot" else (labels[1], labels[0])
            key = (r[1], o[1])
            target = human if o[0] == "human" else env
            prev = target.get(key)
            if prev is None or sep < prev.separation_m:
                target[key] = Contact(self.time_s, r[1], o[1], o[2], o[3], sep, impulse)
        return tuple(human.values()), tuple(env.values())
