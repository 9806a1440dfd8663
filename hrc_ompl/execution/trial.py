"""One closed-loop trial: UR16e pick-and-place in the twin while a person moves around it.

:func:`run_trial` builds everything from a :class:`TrialConfig`:

1. the task: tool poses over the table (:class:`TaskSpec`) -> joint goals by
   analytic IK (the collision-free solution nearest the reference posture),
   with a vertical lift after the pick and set-down before the place;
2. the nominal path of every leg, planned once with no person (the straight
   joint-space segments when they are collision-free, else the planner with
   an empty cell) and timed with TOPP-RA; the person-free task time is the sum;
3. the plant: the SAPIEN twin (:class:`TwinPlant`) or the kinematic
   stand-in, the person from the configured motion clip, and the task
   object resting on the table under the pick pose (:func:`task_workcell`);
   a :class:`PickPlaceGripper` grasps it in the pick dwell and lets go in the
   place dwell, whatever path the monitor made the arm take in between;
4. perception (ground truth + noise, faults), the predictor, the risk
   field, the planner and the SSM layer, wired into an
   :class:`~.monitor.ExecutionMonitor`;
5. the closed loop (:func:`~.loop.run_loop`) and the metrics
   (:class:`~.metrics.TrialResult`, with ``object_placed`` and
   ``object_place_error_m``), optionally logged to Rerun.

Gripper geometry: the tool points down and holds the object's centre
``grasp_offset_m`` below the flange (a parallel gripper of about
Robotiq-2F-85 size; it has no collision model of its own). With the default
table (top z = 0.08 m) and the 0.1 m tall object, the default pick and place
flange height 0.28 m puts the object on the table; the transfer runs
``approach_m`` = 0.07 m higher (the flange at 0.35 m, the object's bottom
7 cm above the table).

:func:`walk_by_trial` and :func:`standing_trial` are ready-made configurations
(the demo's walk-by and the "person standing in the path" check); a
campaign builds its own :class:`TrialConfig` per scenario and method
(:mod:`.methods`).
"""

from __future__ import annotations

import contextlib
import logging
import math
import sys
import time
from dataclasses import dataclass, field, replace
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from hrc_ompl._checks import require_positive
from hrc_ompl.errors import InputError, PlanningError
from hrc_ompl.execution.config import MonitorConfig
from hrc_ompl.execution.loop import run_loop
from hrc_ompl.execution.metrics import TrialResult, trial_metrics
from hrc_ompl.execution.monitor import ExecutionMonitor, Segment
from hrc_ompl.execution.plant import GroundTruth
from hrc_ompl.execution.sensing import (
    Fault,
    PerceptionConfig,
    PerceptionStream,
    PersonTrack,
    TimeoutPlanner,
)

logger = logging.getLogger(__name__)

__all__ = [
    "TOOL_DOWN",
    "PickPlaceGripper",
    "TaskSpec",
    "TrialConfig",
    "TwinPlant",
    "build_task",
    "run_trial",
    "standing_trial",
    "task_workcell",
    "walk_by_trial",
]

#: Tool orientation for picking from above: flange z axis pointing down (world).
TOOL_DOWN = np.array([[1.0, 0.0, 0.0], [0.0, -1.0, 0.0], [0.0, 0.0, -1.0]])
#: Reference posture for choosing among IK solutions: elbow up, wrist down,
#: arm facing +X (the table).
REFERENCE_Q = np.array([np.pi, -1.3, 1.9, -2.2, -np.pi / 2, 0.0])


@dataclass(frozen=True)
class TaskSpec:
    """Pick-and-place as tool positions (m, world frame), tool pointing down.

    The arm starts at ``home_m``, goes to ``pick_m``, dwells ``dwell_s``
    (the gripper closes halfway through), goes to ``place_m`` lifting the
    object ``approach_m`` off the table and setting it down vertically,
    dwells (the gripper opens halfway through), and (``return_home``) goes
    back.

    Attributes
    ----------
    home_m, pick_m, place_m : (3,) tuple
        Flange (``tool0``) positions; the defaults hold the object on the
        default table at pick and place (see the module docstring).
    dwell_s : float
        Pause at pick and place (s).
    return_home : bool
    velocity_scale, acceleration_scale : float
        Speed and acceleration override (0, 1] of the TOPP-RA timing.
    grasp_offset_m : float
        Flange to the grasped object's centre along the tool axis (m).
    approach_m : float
        Lift above the pick and set-down height above the place (m) of the
        loaded leg; 0 = go straight from pick to place.
    grasp_tolerance_m : float
        The gripper closes only when the object's centre is within this of
        the grasp point (m); otherwise the grasp misses.
    place_tolerance_m : float
        ``object_placed`` when the object ends within this of the place
        target (m): its resting pose under ``place_m``.
    """

    home_m: tuple[float, float, float] = (0.30, 0.0, 0.60)
    pick_m: tuple[float, float, float] = (0.55, 0.25, 0.28)
    place_m: tuple[float, float, float] = (0.55, -0.30, 0.28)
    dwell_s: float = 0.3
    return_home: bool = True
    velocity_scale: float = 0.6
    acceleration_scale: float = 0.6
    grasp_offset_m: float = 0.15
    approach_m: float = 0.07
    grasp_tolerance_m: float = 0.02
    place_tolerance_m: float = 0.03

    def __post_init__(self) -> None:
        for name in ("home_m", "pick_m", "place_m"):
            v = np.asarray(getattr(self, name), dtype=np.float64)
            if v.shape != (3,) or not np.all(np.isfinite(v)):
                raise InputError(f"{name} must be 3 finite numbers, got {getattr(self, name)!r}")
        require_positive(self.dwell_s, "dwell_s", allow_zero=True)
        for name in ("velocity_scale", "acceleration_scale"):
            v = require_positive(getattr(self, name), name)
            if v > 1:
                raise InputError(f"{name} must be in (0, 1], got {v!r}")
        require_positive(self.grasp_offset_m, "grasp_offset_m", allow_zero=True)
        require_positive(self.approach_m, "approach_m", allow_zero=True)
        require_positive(self.grasp_tolerance_m, "grasp_tolerance_m")
        require_positive(self.place_tolerance_m, "place_tolerance_m")

    def object_center(self, tool_m: ArrayLike) -> NDArray[np.float64]:
        """Centre ``(3,)`` of the grasped object when the flange is at ``tool_m`` (tool down)."""
        return np.asarray(tool_m, dtype=np.float64) - (0.0, 0.0, self.grasp_offset_m)

    def approach_point(self, tool_m: ArrayLike) -> NDArray[np.float64]:
        """Flange position ``(3,)`` ``approach_m`` above ``tool_m``."""
        return np.asarray(tool_m, dtype=np.float64) + (0.0, 0.0, self.approach_m)

    def tool_positions(self) -> list[tuple[str, NDArray[np.float64]]]:
        out = [("home", self.home_m), ("pick", self.pick_m), ("place", self.place_m)]
        if self.return_home:
            out.append(("home", self.home_m))
        return [(n, np.asarray(p, dtype=np.float64)) for n, p in out]


@dataclass(frozen=True, eq=False)
class TrialConfig:
    """Everything one trial needs; a campaign varies ``person``, ``monitor`` and ``faults``.

    Attributes
    ----------
    scenario, method : str
        Labels copied into the result.
    monitor : MonitorConfig
        Monitor settings and method switches (see :mod:`.methods`).
    person : MotionClip-like or None
        The person's motion (``positions (T, 15, 3)`` world frame, ``rate_hz``);
        None = an empty cell.
    person_start_s : float
        Sim time at which the clip's frame 0 plays.
    perception : PerceptionConfig
    faults : tuple of Fault
    task : TaskSpec
    plant : {"twin", "kinematic"}
        The SAPIEN twin, or the ideal kinematic arm (no simulator).
    timestep_s : float
        Physics step (s); the tick must be a whole number of steps.
    t_max_s : float
        Sim-time limit (s); a trial that has not finished is "not completed".
    risk_config : RiskConfig or None
        Risk-field settings (tau, d_th, weights); None = defaults. The monitor's
        ``tau`` (when set) overrides the field's for triggering.
    ssm_config : SsmConfig or None
    planner_config : object or None
        Handed to :func:`hrc_ompl.planners.plan_joint_path` (None = defaults).
    estimator : callable or None
        Pose estimator for :class:`~.sensing.PerceptionStream` (e.g. the
        synthetic camera); None = ground truth + noise.
    keep_frames : bool
        Keep the per-tick data a recording needs (poses, forecasts, paths).
    compute_threads : int or None
        Torch intra-op and numba threads during the trial (restored
        afterwards); None leaves both alone. One thread is the fastest for
        the forecaster's single-history calls and is immune to CPU
        contention (measured here under load: 8 ms with 1 thread, 300-400 ms
        with 2). Numba is included because its OpenMP threading layer resets
        the OpenMP thread count that torch reads on every parallel launch.
    """

    scenario: str = "custom"
    method: str = "ours"
    monitor: MonitorConfig = field(default_factory=MonitorConfig)
    person: Any = None
    person_start_s: float = 0.0
    perception: PerceptionConfig = field(default_factory=PerceptionConfig)
    faults: tuple[Fault, ...] = ()
    task: TaskSpec = field(default_factory=TaskSpec)
    plant: str = "twin"
    timestep_s: float = 0.004
    t_max_s: float = 40.0
    risk_config: Any = None
    ssm_config: Any = None
    planner_config: Any = None
    estimator: Any = None
    keep_frames: bool = False
    compute_threads: int | None = 1

    def __post_init__(self) -> None:
        if self.compute_threads is not None and int(self.compute_threads) < 1:
            raise InputError(f"compute_threads must be >= 1 or None, got {self.compute_threads!r}")
        if self.plant not in ("twin", "kinematic"):
            raise InputError(f"plant must be 'twin' or 'kinematic', got {self.plant!r}")
        require_positive(self.timestep_s, "timestep_s")
        require_positive(self.t_max_s, "t_max_s")
        ratio = self.monitor.tick_s / self.timestep_s
        if abs(ratio - round(ratio)) > 1e-6:
            raise InputError(
                f"timestep_s={self.timestep_s} must divide tick_s={self.monitor.tick_s}"
            )
        for f in self.faults:
            if not isinstance(f, Fault):
                raise InputError(f"faults must hold Fault objects, got {type(f).__name__}")
        object.__setattr__(self, "faults", tuple(self.faults))


# ------------------------------------------------------------------------ task


def _unwrap_near(q: NDArray, ref: NDArray) -> NDArray:
    """Each joint of ``q`` shifted by a multiple of 2π to lie closest to ``ref``."""
    return ref + (q - ref + np.pi) % (2.0 * np.pi) - np.pi


def solve_goal(robot: Any, checker: Any, position: NDArray, ref: NDArray) -> NDArray[np.float64]:
    """The collision-free IK solution for ``position`` (tool down) nearest ``ref`` (6,)."""
    T = np.eye(4)
    T[:3, :3] = TOOL_DOWN
    T[:3, 3] = position
    sols = robot.ik(T)
    if len(sols) == 0:
        raise PlanningError(f"tool position {np.round(position, 3).tolist()} is out of reach")
    sols = _unwrap_near(sols, ref)
    sols = sols[np.all((sols >= robot.lower) & (sols <= robot.upper), axis=1)]
    if checker is not None and len(sols):
        sols = sols[~np.asarray(checker.in_collision(sols), dtype=bool)]
    if len(sols) == 0:
        raise PlanningError(f"no collision-free IK solution for {np.round(position, 3).tolist()}")
    return sols[int(np.argmin(np.linalg.norm(sols - ref, axis=1)))]


def _segment_free(checker: Any, a: NDArray, b: NDArray, step: float) -> bool:
    n = max(2, int(math.ceil(np.linalg.norm(b - a) / step)) + 1)
    qs = a + np.linspace(0.0, 1.0, n)[:, None] * (b - a)
    return checker is None or not bool(np.any(checker.in_collision(qs)))


def build_task(
    task: TaskSpec,
    robot: Any,
    checker: Any,
    timing: Any,
    *,
    planner: Any = None,
    empty_field: Any = None,
    verify_step_rad: float = 0.01,
    seed: int = 0,
) -> tuple[NDArray[np.float64], list[Segment]]:
    """Start configuration ``(6,)`` and the nominal segments of the task.

    Each leg's nominal path is the polyline of straight joint segments
    through its via points when every segment is collision-free (checked
    every ``verify_step_rad``), else the planner's path in ``empty_field``
    (no person) from goal to goal. Only the loaded leg, pick -> place, has via
    points: ``task.approach_m`` above the pick (lift) and above the place
    (set down), so the carried object clears the table. Raises :class:`PlanningError` when a leg has
    no nominal path.
    """
    names_pos = task.tool_positions()
    qs = []
    ref = REFERENCE_Q
    for _, p in names_pos:
        q = solve_goal(robot, checker, p, ref)
        qs.append(q)
        ref = q
    segments = []
    for i in range(1, len(qs)):
        a, b = qs[i - 1], qs[i]
        via = []
        if task.approach_m > 0.0 and (names_pos[i - 1][0], names_pos[i][0]) == ("pick", "place"):
            # the loaded leg: lift straight up off the table, set down straight
            via = [
                solve_goal(robot, checker, task.approach_point(names_pos[k][1]), qs[k])
                for k in (i - 1, i)
            ]
        points = np.stack([a, *via, b])
        if all(
            _segment_free(checker, points[k], points[k + 1], verify_step_rad)
            for k in range(len(points) - 1)
        ):
            path = points
        else:
            if planner is None or empty_field is None:
                raise PlanningError(f"leg {i} is not a free straight segment and no planner given")
            res = planner(a, b, empty_field, time_limit_s=5.0, seed=seed + i)
            path = getattr(res, "path", None)
            if path is None or len(path) < 2:
                raise PlanningError(f"no nominal path for leg {i}: {getattr(res, 'reason', '')}")
            path = np.asarray(path, dtype=np.float64)
        segments.append(
            Segment(
                goal=b,
                nominal=timing(path),
                dwell_before_s=task.dwell_s if i > 1 else 0.0,
                name=names_pos[i][0],
            )
        )
    return qs[0], segments


# ---------------------------------------------------------------- task object


def _support_top(workcell: Any, xy: NDArray) -> float:
    """Height (m) under ``xy (2,)``: the table top inside its footprint, else the floor."""
    table = workcell.table
    if table is not None:
        local = table.rotation.T @ (np.array([xy[0], xy[1], table.center[2]]) - table.center)
        if np.all(np.abs(local[:2]) <= np.asarray(table.size[:2]) / 2.0):
            return float(table.top_z)
    return float(workcell.floor_z_m)


def resting_center(workcell: Any, xy: ArrayLike) -> NDArray[np.float64]:
    """Centre ``(3,)`` of the workcell's task object standing upright on the surface at ``xy``."""
    xy = np.asarray(xy, dtype=np.float64)[:2]
    h = float(workcell.task_object.size[2])
    return np.array([xy[0], xy[1], _support_top(workcell, xy) + h / 2.0])


def task_workcell(task: TaskSpec, base: Any = None) -> Any:
    """``base`` (default ``Workcell()``) with its task object standing under ``task.pick_m``.

    The object keeps its size and stands upright on the table (or the floor
    outside the table) where the gripper picks it. When the pick height does
    not hold the object there (``task.object_center(pick_m)`` more than 5 mm
    from its resting centre) a warning says the grasp will miss.
    """
    from hrc_ompl.robot import Box, Workcell

    base = Workcell() if base is None else base
    if base.task_object is None:
        return base
    center = resting_center(base, task.pick_m)
    gap = float(np.linalg.norm(task.object_center(task.pick_m) - center))
    if gap > 5e-3:
        logger.warning(
            "the object rests %.3f m from the grasp point of pick_m=%s (grasp_offset_m=%.3f): "
            "the gripper will not reach it",
            gap,
            list(task.pick_m),
            task.grasp_offset_m,
        )
    obj = base.task_object
    return replace(base, task_object=Box(obj.name, tuple(center), obj.size))


#: Radius margin (m) of the payload capsule around the carried object's corners.
PAYLOAD_MARGIN_M = 0.0025


def payload_robot(robot: Any, task: TaskSpec, workcell: Any) -> Any:
    """``robot`` plus one capsule for the gripper and the object it carries (or ``robot``).

    The capsule runs along the tool axis from the flange to the object's far
    end (``grasp_offset_m`` + half its height) with the radius of the
    object's half-diagonal across the tool axis (+ :data:`PAYLOAD_MARGIN_M`),
    so it contains the held box and the gripper between it and the flange.
    It is on for the whole task — before the grasp and after the release it
    over-approximates the empty gripper, which errs on the safe side — so the
    risk field, the clearance the monitor judges by and the planner see what
    the arm holds (the static collision check keeps the bare arm: the object
    is lifted clear of the table by ``approach_m``). Without a task object
    ``robot`` is returned unchanged.
    """
    obj = getattr(workcell, "task_object", None)
    if obj is None:
        return robot
    sx, sy, sz = (float(x) for x in obj.size)
    far = float(task.grasp_offset_m) + 0.5 * sz
    radius = 0.5 * math.hypot(sx, sy) + PAYLOAD_MARGIN_M
    return robot.with_payload([[0.0, 0.0, 0.0], [0.0, 0.0, far]], radius)


class _TwinCarrier:
    """The task object of the SAPIEN twin (physics decides where it rests)."""

    def __init__(self, twin: Any) -> None:
        self.twin = twin

    def tool_pose(self) -> NDArray:
        return self.twin.tool_pose()

    def object_pose(self) -> NDArray:
        return self.twin.object_pose()

    def attach(self) -> None:
        self.twin.attach_object()

    def release(self) -> None:
        self.twin.release_object()

    def settle(self, duration_s: float) -> None:
        if duration_s > 0:
            self.twin.run_until(self.twin.time_s + duration_s)


class _KinematicCarrier:
    """The task object of the kinematic plant: rigid on the flange, dropped upright when let go."""

    def __init__(self, robot: Any, plant: Any, workcell: Any) -> None:
        self.robot, self.plant, self.workcell = robot, plant, workcell
        self._pose = np.array(workcell.task_object.pose, dtype=np.float64)
        self._offset: NDArray | None = None

    def tool_pose(self) -> NDArray:
        return self.robot.tool_pose(self.plant.state()[0])[0]

    def object_pose(self) -> NDArray:
        if self._offset is not None:
            return self.tool_pose() @ self._offset
        return self._pose.copy()

    def attach(self) -> None:
        self._offset = np.linalg.inv(self.tool_pose()) @ self._pose

    def release(self) -> None:
        pose = self.object_pose()
        self._offset = None
        pose[:3, 3] = resting_center(self.workcell, pose[:2, 3])
        self._pose = pose

    def settle(self, duration_s: float) -> None:
        return None


class PickPlaceGripper:
    """Closes on the task object in the pick dwell, opens in the place dwell.

    The monitor reports when each segment's task motion has ended
    (``segment_end_times``): the arm is then at that segment's goal, and
    the next segment starts after its dwell. The gripper closes
    ``dwell_s / 2`` after the end of the segment named ``"pick"``, if the
    object's centre lies within ``task.grasp_tolerance_m`` of the grasp
    point (``grasp_offset_m`` down the tool axis; it retries every step
    otherwise), and opens ``dwell_s / 2`` after the end of the following
    ``"place"`` segment. In between the object rides on the flange along
    whatever the arm does (detours, holds, retreats, rejoins).

    Parameters
    ----------
    monitor : ExecutionMonitor
        Its ``segment_end_times`` (s) drive the gripper.
    segments : sequence of Segment
    task : TaskSpec
    carrier : object
        ``tool_pose() -> (4, 4)``, ``object_pose() -> (4, 4)``, ``attach()``,
        ``release()``, ``settle(duration_s)``.
    place_target_m : (3,) array
        Where the object's centre should end (its resting pose under ``place_m``).
    """

    #: let the released object come to rest this long before it is measured (s)
    SETTLE_S = 0.3

    def __init__(self, monitor: Any, segments: Any, task: TaskSpec, carrier: Any, place_target_m):
        names = [s.name for s in segments]
        self.monitor, self.task, self.carrier = monitor, task, carrier
        self.pick_index = names.index("pick") if "pick" in names else None
        self.place_index = None
        if self.pick_index is not None and "place" in names[self.pick_index + 1 :]:
            self.place_index = names.index("place", self.pick_index + 1)
        self.place_target_m = np.asarray(place_target_m, dtype=np.float64)
        self.state = "open"  # open -> carrying -> released
        self.grasp_time_s: float | None = None
        self.release_time_s: float | None = None
        self.grasp_error_m = math.nan
        #: largest change (m) of the object's offset from the flange while carried
        self.max_offset_change_m = 0.0
        self._offset: NDArray | None = None
        self.notes: list[str] = []

    def _due(self, index: int | None, t: float) -> bool:
        ends = self.monitor.segment_end_times
        if index is None or len(ends) <= index:
            return False
        return t + 1e-9 >= ends[index] + self.task.dwell_s / 2.0

    def grasp_error(self) -> float:
        """Distance (m) of the object's centre from the grasp point of the flange now."""
        tip = self.carrier.tool_pose() @ np.array([0.0, 0.0, self.task.grasp_offset_m, 1.0])
        return float(np.linalg.norm(self.carrier.object_pose()[:3, 3] - tip[:3]))

    def update(self, t: float) -> None:
        """Act at sim time ``t`` (call before every physics step)."""
        if self.state == "open" and self._due(self.pick_index, t):
            err = self.grasp_error()
            if err <= self.task.grasp_tolerance_m:
                self.carrier.attach()
                self.state, self.grasp_time_s, self.grasp_error_m = "carrying", t, err
                self._offset = np.linalg.inv(self.carrier.tool_pose()) @ self.carrier.object_pose()
                logger.info("t=%.2f gripper closed on the object (%.1f mm off)", t, err * 1e3)
            elif math.isnan(self.grasp_error_m):
                self.grasp_error_m = err
                logger.warning("t=%.2f grasp missed: object %.3f m from the gripper", t, err)
        elif self.state == "carrying":
            rel = np.linalg.inv(self.carrier.tool_pose()) @ self.carrier.object_pose()
            change = float(np.linalg.norm(rel[:3, 3] - self._offset[:3, 3]))
            self.max_offset_change_m = max(self.max_offset_change_m, change)
            if self._due(self.place_index, t):
                self.carrier.release()
                self.state, self.release_time_s = "released", t
                logger.info("t=%.2f gripper opened", t)

    def finish(self, t_end: float) -> None:
        """After the loop: open a gripper whose place dwell was cut off; let the object settle."""
        ends = self.monitor.segment_end_times
        if (
            self.state == "carrying"
            and self.place_index is not None
            and len(ends) > self.place_index
        ):
            self.carrier.release()
            self.state, self.release_time_s = "released", t_end
        if self.release_time_s is not None:
            self.carrier.settle(self.release_time_s + self.SETTLE_S - t_end)
        if self.state == "open" and self.pick_index is not None:
            self.notes.append(
                "grasp missed"
                if not math.isnan(self.grasp_error_m)
                else "the arm never reached the pick dwell"
            )

    def place_error_m(self) -> float:
        """Distance (m) of the object's centre from the place target now."""
        return float(np.linalg.norm(self.carrier.object_pose()[:3, 3] - self.place_target_m))

    def record(self) -> dict:
        return {
            "state": self.state,
            "grasp_time_s": self.grasp_time_s,
            "release_time_s": self.release_time_s,
            "grasp_error_m": self.grasp_error_m,
            "max_offset_change_m": self.max_offset_change_m,
            "segment_end_times": list(self.monitor.segment_end_times),
            "object_pose": self.carrier.object_pose().tolist(),
            # the carried object's pose in the flange frame (4, 4) while carried, else None
            "grasp_offset": None if self._offset is None else self._offset.tolist(),
        }


class _GrippedPlant:
    """A plant whose gripper acts before every physics step.

    For the kinematic plant it also adds the carried object to the ground
    truth (the twin does that itself): its exact box-capsule distance to the
    person enters the clearance, and an overlap is a contact of link
    ``"task_object"``.
    """

    def __init__(self, plant: Any, gripper: PickPlaceGripper, human: Any = None) -> None:
        self.plant, self.gripper, self.human = plant, gripper, human
        self.dt_s = plant.dt_s
        self._pose: NDArray | None = None

    @property
    def time_s(self) -> float:
        return self.plant.time_s

    def reset(self, q0: NDArray) -> None:
        self.plant.reset(q0)

    def set_person(self, pose: NDArray | None) -> None:
        self._pose = pose
        self.plant.set_person(pose)

    def step(self, target: Any) -> None:
        self.gripper.update(self.plant.time_s)
        self.plant.step(target)

    def state(self) -> tuple[NDArray, NDArray]:
        return self.plant.state()

    def ground_truth(self) -> GroundTruth:
        gt = self.plant.ground_truth()
        if self.human is None or self._pose is None or self.gripper.state != "carrying":
            return gt
        from hrc_ompl.twin._kernels import box_capsule_distances

        segs, radii = self.human.capsules(self._pose)
        half = np.asarray(self.gripper.carrier.workcell.task_object.size, dtype=np.float64) / 2
        d, _ = box_capsule_distances(
            self.gripper.carrier.object_pose(),
            half,
            np.ascontiguousarray(segs, dtype=np.float64),
            np.ascontiguousarray(radii, dtype=np.float64),
        )
        d_min = float(d.min())
        links = gt.contact_links + (("task_object",) if d_min < 0.0 else ())
        return GroundTruth(min(gt.clearance_m, d_min), tuple(sorted(links)))


# ----------------------------------------------------------------------- plant


class TwinPlant:
    """:class:`~.plant.Plant` over the SAPIEN :class:`hrc_ompl.twin.DigitalTwin`.

    The twin poses its people itself (from :class:`hrc_ompl.twin.HumanMotion`),
    so :meth:`set_person` only checks the clocks agree; the controller follows
    the monitor's active motion (trajectory and start time) every step.
    """

    def __init__(self, twin: Any) -> None:
        self.twin = twin
        self.dt_s = float(twin.config.timestep_s)

    @property
    def time_s(self) -> float:
        return float(self.twin.time_s)

    def reset(self, q0: NDArray) -> None:
        self.twin.set_joint_state(q0)
        self.twin.reset_truth()

    def set_person(self, pose: NDArray | None) -> None:
        return None

    def step(self, target: Any) -> None:
        self.twin.follow(target.traj, target.t_start)
        self.twin.step()

    def state(self) -> tuple[NDArray, NDArray]:
        return self.twin.q, self.twin.qd

    def ground_truth(self) -> GroundTruth:
        gt = self.twin.last_truth
        links = {c.robot_link for c in gt.contacts}
        if gt.clearance_m <= 0.0 and gt.closest_robot_link is not None:
            links.add(gt.closest_robot_link)
        return GroundTruth(float(gt.clearance_m), tuple(sorted(links)))


# ----------------------------------------------------------------------- trial


def _empty_field(robot: Any, risk_config: Any, human: Any, horizon: int):
    """A risk field with the person far outside the cell (zero risk everywhere)."""
    from hrc_ompl.human import neutral_pose
    from hrc_ompl.risk import RiskField

    far = np.repeat(neutral_pose((100.0, 100.0))[None], horizon + 1, axis=0)
    return RiskField(robot, far, config=risk_config, human=human)


def _initial_person_field(config: TrialConfig, track: PersonTrack, robot, human):
    """Field of the person standing where they are at t = 0 (the static-person baseline)."""
    from hrc_ompl.risk import RiskField

    pose = track.pose_at(0.0)
    if pose is None:
        return None
    h = config.monitor.horizon_steps
    return RiskField(
        robot, np.repeat(pose[None], h + 1, axis=0), config=config.risk_config, human=human
    )


def run_trial(
    config: TrialConfig,
    seed: int = 0,
    *,
    predictor: Any = None,
    planner: Any = None,
    recorder: Any = None,
    robot: Any = None,
    checker: Any = None,
) -> TrialResult:
    """Run one closed-loop trial and return its metrics.

    Parameters
    ----------
    config : TrialConfig
    seed : int
        Seeds perception noise, the planner and anything else random.
    predictor : Predictor, optional
        Overrides ``config.monitor.predictor`` (e.g. a preloaded model).
    planner : callable, optional
        Overrides the planner built from ``config.monitor.planner``.
    recorder : hrc_ompl.viz.RunRecorder, optional
        When given, the trial is logged to it after the run.
    robot, checker : optional
        Preloaded UR16e and CollisionChecker (reused across trials).
    """
    from hrc_ompl.execution import parts
    from hrc_ompl.human import HumanModel
    from hrc_ompl.robot import UR16e, Workcell

    wall0 = time.perf_counter()
    mcfg = replace(config.monitor, seed=int(seed) * 1000 + config.monitor.seed)
    robot = robot or UR16e()
    workcell = task_workcell(config.task, Workcell())
    if checker is None:
        from hrc_ompl.robot import CollisionChecker

        checker = CollisionChecker(robot, workcell)
    human = HumanModel()
    # risk, clearance, SSM and the monitor judge the arm with what it holds
    held = payload_robot(robot, config.task, workcell)
    from hrc_ompl.timing import TimingConfig

    timing_cfg = TimingConfig(
        velocity_scale=config.task.velocity_scale, acceleration_scale=config.task.acceleration_scale
    )
    timing = parts.make_timing(config=timing_cfg)
    from hrc_ompl.timing import DEFAULT_ACCELERATION_LIMITS

    accel = DEFAULT_ACCELERATION_LIMITS
    need_planner = mcfg.replan or mcfg.nominal_around_person
    if planner is None and need_planner:
        planner = parts.make_planner(mcfg, checker, config.planner_config)
    empty = _empty_field(held, config.risk_config, human, mcfg.horizon_steps)
    q0, free_segments = build_task(
        config.task,
        robot,
        checker,
        timing,
        planner=planner,
        empty_field=empty,
        verify_step_rad=mcfg.verify_step_rad,
        seed=mcfg.seed,
    )
    nominal_time = sum(s.dwell_before_s + s.nominal.duration_s for s in free_segments)

    track = None
    if config.person is not None:
        track = PersonTrack.from_clip(config.person, t_offset_s=config.person_start_s)
    segments = free_segments
    if mcfg.nominal_around_person and track is not None:
        initial = _initial_person_field(config, track, held, human)
        segments = _replan_nominal_around(free_segments, q0, planner, timing, mcfg, initial)

    if mcfg.rescore and predictor is None:
        predictor = parts.resolve_predictor(mcfg.predictor, mcfg.horizon_steps)
    if not mcfg.use_prediction:
        from hrc_ompl.forecast.base import ZeroVelocityPredictor

        predictor = ZeroVelocityPredictor(mcfg.horizon_steps)
    wrapped = TimeoutPlanner(planner, config.faults) if planner is not None else None
    monitor = ExecutionMonitor(
        mcfg,
        predictor=predictor if mcfg.rescore else None,
        risk_factory=parts.make_risk_factory(held, config.risk_config, human),
        planner=wrapped,
        timing=timing,
        checker=checker,
        ssm=parts.make_ssm(held, human, config.ssm_config, accel),
        acceleration_limits=accel,
        robot=held,
    )
    if config.plant == "twin":
        from hrc_ompl.twin import DigitalTwin, HumanMotion, TwinConfig

        twin = DigitalTwin(
            TwinConfig(timestep_s=config.timestep_s, human_model=human),
            robot=robot,
            workcell=workcell,
            q0=q0,
        )
        if track is not None:
            twin.add_person(
                HumanMotion(track.positions, track.rate_hz, start_time_s=track.t_offset_s)
            )
        plant = TwinPlant(twin)
        carrier = _TwinCarrier(twin) if workcell.task_object is not None else None
    else:
        from hrc_ompl.execution.plant import KinematicPlant

        plant = KinematicPlant(robot, human, dt_s=config.timestep_s)
        carrier = None
        if workcell.task_object is not None:
            carrier = _KinematicCarrier(robot, plant, workcell)
    gripper = None
    if carrier is not None:
        place_target = resting_center(workcell, config.task.place_m)
        gripper = PickPlaceGripper(monitor, segments, config.task, carrier, place_target)
        plant = _GrippedPlant(plant, gripper, human if config.plant == "kinematic" else None)
    plant.reset(q0)
    stream = PerceptionStream(
        track,
        config.perception,
        faults=config.faults,
        estimator=config.estimator,
        seed=np.random.default_rng([int(seed), 7]),
    )
    monitor.keep_frames = bool(config.keep_frames or recorder is not None)
    monitor.start(0.0, segments)
    hooks = (wrapped,) if wrapped is not None else ()
    uses_torch = predictor is not None and not type(predictor).__module__.startswith(
        "hrc_ompl.forecast.base"
    )
    with _compute_threads(config.compute_threads, load_torch=uses_torch):
        warm_up(monitor, q0, segments[0].goal, robot)
        log = run_loop(
            monitor,
            plant,
            stream,
            person=track,
            t_max_s=config.t_max_s,
            hooks=hooks,
            keep_person=True,  # the campaign splits clearance changes into arm vs person
        )
    if gripper is not None:
        gripper.finish(plant.time_s)
        log.extra["gripper"] = gripper.record()
        log.extra["object_size_m"] = tuple(workcell.task_object.size)
    result = trial_metrics(
        monitor,
        log,
        robot=robot,
        nominal_task_time_s=nominal_time,
        scenario=config.scenario,
        method=config.method,
        seed=seed,
        wall_time_s=time.perf_counter() - wall0,
    )
    if gripper is not None:
        result.object_place_error_m = gripper.place_error_m()
        result.object_placed = bool(
            result.completed
            and gripper.state == "released"
            and result.object_place_error_m <= config.task.place_tolerance_m
        )
        result.notes.extend(gripper.notes)
        if gripper.state == "released" and not result.object_placed and result.completed:
            result.notes.append(f"object placed {result.object_place_error_m:.3f} m off target")
    if config.plant == "twin":
        twin = plant.plant.twin if isinstance(plant, _GrippedPlant) else plant.twin
        result.max_tracking_error_deg = float(np.rad2deg(np.max(twin.truth.max_tracking_error_rad)))
        env = twin.truth.env_contact_pairs
        if env:
            result.notes.append("workcell contacts: " + ", ".join(f"{a}|{b}" for a, b in env))
    if recorder is not None:
        from hrc_ompl.execution.record import log_trial

        log_trial(
            recorder, monitor, log, robot=robot, workcell=workcell, segments=segments, human=human
        )
    return result


@contextlib.contextmanager
def _compute_threads(n: int | None, *, load_torch: bool = False):
    """Set numba's and torch's thread counts for the block (torch if loaded or ``load_torch``)."""
    if n is None:
        yield
        return
    torch = sys.modules.get("torch")
    if torch is None and load_torch:
        import torch
    import numba

    prev_nb = numba.get_num_threads()
    numba.set_num_threads(min(int(n), numba.config.NUMBA_NUM_THREADS))
    prev_t = torch.get_num_threads() if torch is not None else None
    if torch is not None:
        torch.set_num_threads(int(n))
    try:
        yield
    finally:
        numba.set_num_threads(prev_nb)
        if torch is not None:
            torch.set_num_threads(prev_t)


def warm_up(monitor: ExecutionMonitor, q0: NDArray, goal: NDArray, robot: Any) -> float:
    """Run every per-tick computation once on dummy data; returns the wall time (s).

    The measured latency model charges wall time to sim time, so a first
    call that JIT-compiles (or loads) numba kernels or a model would
    otherwise be charged as a multi-second tick. A real controller warms up
    before it is enabled, too.
    """
    from hrc_ompl.human import neutral_pose

    t0 = time.perf_counter()
    h = monitor.config.horizon_steps
    pose = neutral_pose((1.0, 0.0), yaw=np.pi)
    qs = np.stack([q0, goal])

    def attempt(name, fn):
        try:
            fn()
        except Exception as exc:  # warm-up only: the loop turns real failures into holds
            logger.warning("warm-up of the %s failed (%s: %s)", name, type(exc).__name__, exc)

    field_ = None
    if monitor.risk_factory is not None:
        field_ = monitor.risk_factory(np.repeat(pose[None], h + 1, axis=0), None, None)
        field_.total(qs)
        field_.at_steps(qs, np.array([0, h]))
        if hasattr(field_, "clearance"):
            field_.clearance(qs)
    if monitor.planner is not None and field_ is not None:
        attempt("planner", lambda: monitor.planner(q0, goal, field_, time_limit_s=0.3, seed=0))
    if monitor.predictor is not None:
        hist = np.repeat(pose[None], monitor.config.history_frames, axis=0)
        attempt("predictor", lambda: monitor.predictor.predict(hist, None))
    if monitor.ssm is not None:
        attempt("SSM", lambda: monitor.ssm(q0, np.zeros(6), pose, np.zeros((15, 3))))
    if monitor.checker is not None:
        monitor.checker.in_collision(qs)
    robot.capsules(qs)
    return time.perf_counter() - t0


def _replan_nominal_around(segments, q0, planner, timing, mcfg, field_):
    """The static-person baseline: each leg planned once around the person's initial pose."""
    if field_ is None:
        return segments
    out = []
    start = q0
    for i, seg in enumerate(segments):
        res = planner(
            start,
            seg.goal,
            field_,
            time_limit_s=mcfg.planner_time_limit_s,
            seed=mcfg.seed + 100 + i,
        )
        path = getattr(res, "path", None)
        if path is None or len(path) < 2:
            logger.warning(
                "static-person nominal for leg %d failed (%s); keeping the free path",
                i,
                getattr(res, "reason", ""),
            )
            out.append(seg)
        else:
            out.append(replace(seg, nominal=timing(np.asarray(path, dtype=np.float64))))
        start = seg.goal
    return out


# ------------------------------------------------------------------- scenarios


def walk_by_trial(
    *,
    seed: int = 0,
    lane_x_m: float = 1.15,
    speed_mps: float = 1.0,
    start_y_m: float = -2.5,
    end_y_m: float = 2.5,
    person_start_s: float = -1.5,
    method: str = "ours",
    monitor: MonitorConfig | None = None,
    **overrides,
) -> TrialConfig:
    """The demo: a person walks across in front of the arm (along +y at ``x = lane_x_m``)
    while it does pick-and-place."""
    from hrc_ompl.forecast.procedural import walk_by

    clip = walk_by(
        (lane_x_m, start_y_m), (lane_x_m, end_y_m), speed_mps=speed_mps, seed=seed, pause_s=0.5
    )
    return TrialConfig(
        scenario="walk_by",
        method=method,
        monitor=monitor or MonitorConfig(),
        person=clip,
        person_start_s=person_start_s,
        **overrides,
    )


def standing_trial(
    *,
    seed: int = 0,
    position_m: tuple[float, float] = (1.05, 0.0),
    duration_s: float = 30.0,
    method: str = "ours",
    monitor: MonitorConfig | None = None,
    **overrides,
) -> TrialConfig:
    """A person standing (with sway) at ``position_m`` facing the robot."""
    from hrc_ompl.forecast.procedural import stand

    clip = stand(duration_s, position=position_m, heading_rad=np.pi, seed=seed)
    return TrialConfig(
        scenario="standing",
        method=method,
        monitor=monitor or MonitorConfig(),
        person=clip,
        **overrides,
    )
