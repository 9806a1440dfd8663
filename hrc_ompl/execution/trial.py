"""One closed-loop trial: UR16e pick-and-place in the twin while a person moves around it.

:func:`run_trial` builds everything from a :class:`TrialConfig`:

1. the task: tool poses over the table (:class:`TaskSpec`) -> joint goals by
   analytic IK (the collision-free solution nearest the reference posture);
2. the nominal path of every leg, planned once with no person (the straight
   joint-space segment when it is collision-free, else the planner with an
   empty cell) and timed with TOPP-RA; the person-free task time is the sum;
3. the plant: the SAPIEN twin (:class:`TwinPlant`) or the kinematic
   stand-in, the person from the configured motion clip;
4. perception (ground truth + noise, faults), the predictor, the risk
   field, the planner and the SSM layer, wired into an
   :class:`~.monitor.ExecutionMonitor`;
5. the closed loop (:func:`~.loop.run_loop`) and the metrics
   (:class:`~.metrics.TrialResult`), optionally logged to Rerun.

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
from numpy.typing import NDArray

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
    "TaskSpec",
    "TrialConfig",
    "TwinPlant",
    "build_task",
    "run_trial",
    "standing_trial",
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
    (gripper), goes to ``place_m``, dwells, and (``return_home``) goes back.

    Attributes
    ----------
    home_m, pick_m, place_m : (3,) tuple
        Flange (``tool0``) positions; defaults lie over the default table.
    dwell_s : float
        Pause at pick and place (s).
    return_home : bool
    velocity_scale, acceleration_scale : float
        Speed and acceleration override (0, 1] of the TOPP-RA timing.
    """

    home_m: tuple[float, float, float] = (0.30, 0.0, 0.60)
    pick_m: tuple[float, float, float] = (0.55, 0.25, 0.35)
    place_m: tuple[float, float, float] = (0.55, -0.30, 0.35)
    dwell_s: float = 0.3
    return_home: bool = True
    velocity_scale: float = 0.6
    acceleration_scale: float = 0.6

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

    Each leg's nominal path is the straight joint segment when it is
    collision-free (checked every ``verify_step_rad``), else the planner's
    path in ``empty_field`` (no person). Raises :class:`PlanningError` when a
    leg has no nominal path.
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
        if _segment_free(checker, a, b, verify_step_rad):
            path = np.stack([a, b])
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
    workcell = Workcell()
    if checker is None:
        from hrc_ompl.robot import CollisionChecker

        checker = CollisionChecker(robot, workcell)
    human = HumanModel()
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
    empty = _empty_field(robot, config.risk_config, human, mcfg.horizon_steps)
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
        initial = _initial_person_field(config, track, robot, human)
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
        risk_factory=parts.make_risk_factory(robot, config.risk_config, human),
        planner=wrapped,
        timing=timing,
        checker=checker,
        ssm=parts.make_ssm(robot, human, config.ssm_config, accel),
        acceleration_limits=accel,
        robot=robot,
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
    else:
        from hrc_ompl.execution.plant import KinematicPlant

        plant = KinematicPlant(robot, human, dt_s=config.timestep_s)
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
            keep_person=monitor.keep_frames,
        )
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
    if config.plant == "twin":
        result.max_tracking_error_deg = float(
            np.rad2deg(np.max(plant.twin.truth.max_tracking_error_rad))
        )
        env = plant.twin.truth.env_contact_pairs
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
