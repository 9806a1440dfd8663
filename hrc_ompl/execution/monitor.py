"""The 10 Hz execution monitor: rescore, hold, replan, commit, resume, rejoin.

States and transitions (every one logged as a :class:`~.events.Transition`
with its :class:`~.events.Cause`)::

    NOMINAL --risk/fault/SSM--> HOLD --replan--> REPLAN --commit--> AVOID
       ^                         |  ^              |                  |
       |<----risk cleared--------+  +---failure----+                  |
       |<---------------- rejoin nominal / segment done --------------+

Every tick (``tick_s`` of simulated time) the monitor

1. ingests the perception frames that have arrived (out-of-order frames are
   refused, implausible jumps flagged);
2. checks freshness: a frame older than ``stale_limit_s``, an identical
   skeleton repeated for ``frozen_limit_s``, a jump, or a person lost inside
   the cell are *faults* that hold the arm;
3. forecasts ``H`` steps with any :class:`~hrc_ompl.forecast.Predictor` (a
   non-finite forecast or a predictor error is a fault) and builds the risk
   field from the current pose + forecast;
4. rescores the next second of the active motion, each sample against the
   forecast step at its own time: its risk (``RiskField.at_steps``) and its
   predicted clearance (``RiskField.clearance(q, steps)``) against the floor
   ``min_clearance_m + d_stop`` (``d_stop``: the distance the arm needs to
   stop from that sample's velocity; see :class:`~.config.MonitorConfig`);
5. decides: hold + replan when the prefix risk reaches ``tau`` *or* its
   clearance drops below the floor; resume a held motion, or go back to the
   nominal path, after ``hysteresis_ticks`` ticks below
   ``release_fraction * tau`` and ``clearance_band_m`` above the floor;
   protective stop on a negative SSM margin when enforced. The band between
   the two thresholds (a Schmitt trigger) keeps a forecast that hovers near
   τ from toggling the arm between moving and holding.

**One measure for trigger and commit.** A trajectory reaches the drives
(replanned detour, resume, rejoin) only if the same time-indexed rescoring
that triggers a hold stays inside the release band: ``U <
release_fraction * tau`` and clearance ``>= floor + clearance_band_m`` at
every sample. So a committed plan is never one that the next tick would
trigger on (unless the forecast changes). There is no "escape" commit
toward the goal above the thresholds: when the person comes to the arm,
the arm holds, and when holding itself is unsafe it *retreats* (below).

**Fail-safe hold.** While holding, the held prefix is rescored with the
same measure. When it is unsafe (``U >= tau`` or clearance below the bare
floor: the person approaches the stopped arm) and ``retreat`` is on, the arm
backs away along the path it came by (the commanded configurations of the
last ``retreat_history_s``, collision-free by construction) to the most
recent configuration that is safe against the whole forecast, if the
retreat keeps the predicted clearance at every step at least that of
holding and raises its minimum; it stops again as soon as stopping would be
safer. It stays in HOLD throughout. A retreat is judged against the
forecast, but it must also be safe against the person *as perceived now*
(the forecast can be wrong: a hand that keeps coming): its path is cut
where its own motion would bring any robot capsule (payload included)
closer to the latest perceived skeleton, and every tick of a retreat stops
it as soon as its motion approaches that skeleton (``retreat_guard_m``).
A retreat is committed only once the hold's stop has ended, so the log's
retreat begins when the arm begins to back away. When the task goal itself is unsafe (the
person stands on it) the planner is not called: the arm holds or retreats
and looks again every ``goal_unsafe_retry_s``.

**Time and concurrency.** The loop is a discrete-event simulation in sim
time with the semantics of a monitor thread and a planner thread. Each tick
runs at its tick time; its wall-clock cost is charged by the
:class:`~.config.LatencyModel` and its decision reaches the drives at
``t_tick + forecast + scoring + actuation``. A tick that is still busy when
the next one is due makes that tick a *miss*. A replan snapshots its inputs
when it starts, runs at once (wall time measured), and its result becomes
available ``plan`` seconds later in sim time; the ticks in between run as
usual (the person keeps moving while the arm thinks); TOPP-RA and the
commit-time verification add ``timing`` seconds before the new trajectory
reaches the drives. The commit verifies the plan against the *newest*
forecast, so a plan that went stale while it was computed is refused. This
keeps results reproducible (``LatencyModel(mode="fixed")`` makes them exact)
while charging every computation. It ignores CPU contention between the two
"threads" (on a real controller they would share cores).

**Motions.** The arm follows a chain of timed trajectories; every switch
happens from rest (a retreat, too, starts once the stop has ended): a hold
decelerates along the current heading within the acceleration limits
(:func:`hrc_ompl.timing.stop_trajectory`), and the next trajectory starts
where the stop ends. A replan plans from the stop's end configuration, so
the plan starts exactly where the arm will be. A held
motion is resumed from the stop point through its remaining waypoints
(re-timed with TOPP-RA); a detour returns to the nominal path at the
nearest nominal waypoint when that is quicker than finishing the detour.
A held motion resumed after a retreat first retraces the retreat. Every
trajectory is re-checked densely (workcell collision, ``verify_step_rad``)
and against the newest forecast before it reaches the drives.
"""

from __future__ import annotations

import heapq
import itertools
import logging
import math
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field, replace
from typing import Any, Protocol

import numpy as np
from numpy.typing import NDArray

from hrc_ompl.errors import InputError
from hrc_ompl.execution.config import MonitorConfig
from hrc_ompl.execution.events import (
    Cause,
    FaultRecord,
    MonitorState,
    ReplanRecord,
    TickRecord,
    Transition,
)
from hrc_ompl.execution.observations import Observation, ObservationBuffer
from hrc_ompl.human import ROOT
from hrc_ompl.timing import DEFAULT_ACCELERATION_LIMITS, TimedTrajectory, stop_trajectory

logger = logging.getLogger(__name__)

__all__ = [
    "ExecutionMonitor",
    "Motion",
    "PlanOutcome",
    "PrefixScore",
    "RiskFieldLike",
    "Segment",
    "SsmReading",
    "time_scaled",
]

#: Tolerance (s) when comparing event and step times.
TIME_EPS = 1e-9
#: Ticks ahead (10 Hz: 30 s) a commit check follows a candidate at most.
MAX_CHECK_TICKS = 300
#: Beyond the near ticks, the clearance floor is checked on every this many samples.
FAR_CLEARANCE_STRIDE = 2
#: Predicted clearance (m) a retreat must gain over holding, inside the floor's window ...
RETREAT_GAIN_NEAR_M = 0.01
#: ... or at the time holding is predicted to be closest.
RETREAT_GAIN_WORST_M = 0.03
#: Motion kinds of the fail-safe hold: backing away along the trail, or the escape part
#: of a plan from an unsafe hold.
RETREAT_KINDS = ("retreat", "escape")
#: Joint-space spacing (rad, max-norm) at which a retreat path is checked against the
#: person as perceived now.
RETREAT_CHECK_STEP_RAD = 0.01
#: Sim-time spacing (s) of the commanded states the per-tick retreat guard checks.
RETREAT_GUARD_DT_S = 0.02


class RiskFieldLike(Protocol):
    """What the monitor needs of :class:`hrc_ompl.risk.RiskField`."""

    tau: float

    def total(self, q: NDArray) -> NDArray: ...

    def at_steps(self, q: NDArray, steps: NDArray) -> NDArray: ...

    # Optional: ``clearance(q (B,6), steps (B,) | None) -> (B,)`` metres. A field
    # without it is judged by its risk only (the clearance floor is skipped).


@dataclass(frozen=True)
class SsmReading:
    """One speed-and-separation evaluation (ISO/TS 15066).

    ``margin_m`` is separation minus the protective separation distance
    (negative = too close for the current robot speed); ``terms`` holds every
    term of ``S_p`` for the log.
    """

    margin_m: float
    separation_m: float
    protective_distance_m: float
    terms: dict = field(default_factory=dict)


@dataclass(frozen=True)
class PlanOutcome:
    """A planner result normalised for the monitor."""

    ok: bool
    timeout: bool
    status: str
    reason: str
    path: NDArray[np.float64] | None
    nodes_explored: int
    nodes_used: int


@dataclass(frozen=True)
class Segment:
    """One leg of the task: reach ``goal`` following ``nominal``, after ``dwell_before_s``.

    ``nominal`` is the person-free timed trajectory from the previous goal
    (or the start) to ``goal``; ``dwell_before_s`` is a pause at its start
    (gripper closing/opening).
    """

    goal: NDArray[np.float64]
    nominal: TimedTrajectory
    dwell_before_s: float = 0.0
    name: str = ""


@dataclass(frozen=True, eq=False)
class Motion:
    """A timed trajectory placed at ``t_start`` (s) on the sim clock."""

    traj: TimedTrajectory
    t_start: float
    kind: str  # nominal | detour | resume | rejoin | stop
    segment: int

    @property
    def t_end(self) -> float:
        return self.t_start + self.traj.duration_s

    @property
    def reaches_goal(self) -> bool:
        return self.kind != "stop"


@dataclass
class _Assessment:
    """What a tick computed (applied when its decision reaches the drives)."""

    t: float
    version: int
    faults: dict[Cause, str]
    person: bool
    field: Any
    t_ref: float
    forecast_ready: float
    risk: float = math.nan
    risk_current: float = math.nan
    candidate_risk: float = math.nan
    rejoin_index: int = -1
    ssm: SsmReading | None = None
    #: the active prefix's minimum predicted clearance (m) and margin above the floor (m)
    clearance: float = math.inf
    margin: float = math.inf
    #: time offset (s) of the prefix sample with the smallest margin
    margin_at_s: float = 0.0
    #: the resume / rejoin candidate's margin above the floor (m)
    candidate_margin: float = math.inf
    #: the resume candidate passes the commit rule / the rejoin prefix the release band
    candidate_ok: bool = False
    #: HOLD with a retreat under way: stopping now would be safer than going on
    stop_retreat: bool = False
    #: why (logged with the stop)
    stop_retreat_why: str = ""


@dataclass(frozen=True)
class PrefixScore:
    """A motion's rescoring over the horizon: the measure the monitor triggers and commits by.

    Attributes
    ----------
    risk : float
        Time-indexed APF risk ``U`` (see :meth:`ExecutionMonitor._prefix_risk`).
    clearance_m : (K,) ndarray
        Predicted robot-human clearance of each sample against the forecast
        step at its own time (m; +inf when the field has no clearance).
    stop_m : (K,) ndarray
        ``stop_model="bound"``: stopping distance of each sample from its
        commanded velocity (m), subtracted from its clearance; else zeros.
    floor_m : float
        ``min_clearance_m`` the margins are measured against.
    n_floor : int or None
        The floor applies to the first ``n_floor`` samples (None: all).
    stop_clearance_m : (K,) ndarray or None
        ``stop_model="path"``: predicted clearance of the stop a hold at each
        sample would make (the smaller of its midpoint and its end, each
        against the forecast step of its own time); None otherwise.
    """

    risk: float
    clearance_m: NDArray[np.float64]
    stop_m: NDArray[np.float64]
    floor_m: float
    n_floor: int | None = None
    stop_clearance_m: NDArray[np.float64] | None = None

    @property
    def margins_m(self) -> NDArray[np.float64]:
        """``(n_floor,)`` clearance above the floor (m), stop included; negative = below."""
        m = self.clearance_m - self.stop_m
        if self.stop_clearance_m is not None:
            m = np.minimum(m, self.stop_clearance_m)
        m = m - self.floor_m
        return m if self.n_floor is None else m[: self.n_floor]

    @property
    def margin_m(self) -> float:
        m = self.margins_m
        return float(np.min(m)) if len(m) else math.inf

    @property
    def min_clearance_m(self) -> float:
        return float(np.min(self.clearance_m)) if len(self.clearance_m) else math.inf

    @property
    def worst_index(self) -> int:
        m = self.margins_m
        return int(np.argmin(m)) if len(m) else 0


def _dedupe_index(path: NDArray, tol: float = 1e-4) -> NDArray[np.int64]:
    """Indices of the waypoints :func:`_dedupe` keeps (increasing, the first always)."""
    path = np.asarray(path, dtype=np.float64)
    keep = [0]
    for i in range(1, len(path)):
        if np.max(np.abs(path[i] - path[keep[-1]])) > tol:
            keep.append(i)
    return np.asarray(keep, dtype=np.int64)


def _dedupe(path: NDArray, tol: float = 1e-4) -> NDArray[np.float64]:
    """``path (N, 6)`` without waypoints closer than ``tol`` (rad, max-norm) to the previous."""
    path = np.asarray(path, dtype=np.float64)
    return path[_dedupe_index(path, tol)]


def time_scaled(traj: TimedTrajectory, scale: float) -> TimedTrajectory:
    """``traj`` played uniformly slower: speed ``x scale``, acceleration ``x scale**2``.

    ``q'(t) = q(scale t)`` on ``[0, duration / scale]``: the same path, within
    the same (or lower) limits, for ``0 < scale <= 1``.
    """
    k = float(scale)
    if not 0.0 < k <= 1.0:
        raise InputError(f"scale must be in (0, 1], got {scale!r}")
    if k == 1.0:
        return traj
    return replace(
        traj,
        waypoint_times=np.asarray(traj.waypoint_times) / k,
        grid_t=np.asarray(traj.grid_t) / k,
        grid_sd=np.asarray(traj.grid_sd) * k,
        grid_u=np.asarray(traj.grid_u) * k * k,
    )


def _normalise_plan(res: Any) -> PlanOutcome:
    """Map a planner result (any object with status/reason/path/nodes_*) to :class:`PlanOutcome`."""
    status = getattr(res, "status", "")
    name = str(getattr(status, "name", status) or "").lower()
    value = str(getattr(status, "value", status) or "").lower()
    path = getattr(res, "path", None)
    ok_attr = getattr(res, "ok", None)
    if ok_attr is None:
        ok_attr = getattr(res, "success", None)
    text = name + " " + value
    ok = bool(ok_attr) if ok_attr is not None else ("exact" in text or "success" in text)
    if path is not None:
        path = np.asarray(path, dtype=np.float64)
        if path.ndim != 2 or path.shape[1] != 6 or len(path) < 1 or not np.all(np.isfinite(path)):
            ok, path = False, None
    else:
        ok = False
    timeout = ("timeout" in text or "time" in str(getattr(res, "reason", "")).lower()) and not ok
    return PlanOutcome(
        ok=ok,
        timeout=timeout,
        status=name or value or ("ok" if ok else "failed"),
        reason=str(getattr(res, "reason", "")),
        path=path,
        nodes_explored=int(getattr(res, "nodes_explored", 0) or 0),
        nodes_used=int(getattr(res, "nodes_used", 0) or 0),
    )


class ExecutionMonitor:
    """The execution monitor of one trial (see the module docstring).

    Parameters
    ----------
    config : MonitorConfig
    predictor : Predictor or None
        Forecaster (``predict(history (T,15,3), mask (T,15)) -> Forecast``);
        required when ``config.rescore``.
    risk_factory : callable
        ``(poses (H+1,15,3), mask (H+1,15) | None, spread (H+1,15) | None)
        -> RiskField``; required when ``config.rescore``.
    planner : callable or None
        ``(start (6,), goal (6,), field, *, time_limit_s, seed) -> result``
        with ``status``, ``reason``, ``path (N,6)``, ``nodes_explored``,
        ``nodes_used``; required when ``config.replan``.
    timing : callable
        ``(path (N,6)) -> TimedTrajectory`` (TOPP-RA).
    checker : object or None
        ``in_collision(q (B,6)) -> (B,)`` bool, workcell + self collision,
        for the dense re-check of every trajectory before commit.
    ssm : callable or None
        ``(q (6,), qd (6,), pose (15,3), person_velocity (15,3)) -> SsmReading``.
    acceleration_limits : (6,) array, optional
        Deceleration limits of holds (rad/s²), default the timing defaults.
    robot : object, optional
        ``capsules(q (B,6)) -> (B, L, 2, 3)`` world-frame capsule axes, for
        the stopping distance of the clearance floor (default: the risk
        field's ``robot``; without either the stopping distance is 0).
    zone_radius_m : float
        A person whose last seen root was within this distance of the robot
        base and who disappears is *lost inside the cell*: the arm holds
        until they are seen again. One last seen farther away has left.
    clock : callable
        Wall clock for measured latencies (``time.perf_counter``).
    """

    def __init__(
        self,
        config: MonitorConfig,
        *,
        predictor: Any = None,
        risk_factory: Callable[..., RiskFieldLike] | None = None,
        planner: Callable[..., Any] | None = None,
        timing: Callable[[NDArray], TimedTrajectory],
        checker: Any = None,
        ssm: Callable[..., SsmReading] | None = None,
        acceleration_limits: NDArray | None = None,
        zone_radius_m: float = 2.5,
        clock: Callable[[], float] = time.perf_counter,
        robot: Any = None,
    ) -> None:
        if not isinstance(config, MonitorConfig):
            raise InputError(f"config must be a MonitorConfig, got {type(config).__name__}")
        if config.rescore and (predictor is None or risk_factory is None):
            raise InputError("rescore=True needs a predictor and a risk_factory")
        if config.replan and planner is None:
            raise InputError("replan=True needs a planner")
        if config.ssm_enforce and ssm is None:
            raise InputError("ssm_enforce=True needs an ssm callable")
        if predictor is not None and config.use_prediction:
            h = int(getattr(predictor, "horizon", config.horizon_steps))
            if h < config.horizon_steps:
                raise InputError(
                    f"predictor horizon must be >= horizon_steps={config.horizon_steps}, got {h}"
                )
        self.config = config
        self.predictor = predictor
        self.risk_factory = risk_factory
        self.planner = planner
        self.timing = timing
        self.checker = checker
        self.ssm = ssm
        self.accel_limits = np.asarray(
            DEFAULT_ACCELERATION_LIMITS if acceleration_limits is None else acceleration_limits,
            dtype=np.float64,
        )
        self.zone_radius_m = float(zone_radius_m)
        self.clock = clock
        self.robot = robot
        self.buffer = ObservationBuffer(config.tick_s, config.max_joint_speed_mps)
        # Logs.
        self.transitions: list[Transition] = []
        self.faults: list[FaultRecord] = []
        self.replans: list[ReplanRecord] = []
        self.ticks: list[TickRecord] = []
        self.tick_latencies_s: list[float] = []  # forecast ready -> decision at the drives
        self.reaction_latencies_s: list[float] = []  # forecast ready -> hold command, per trigger
        self.protective_stops = 0
        #: retreats committed (the fail-safe hold moving the arm away from the person)
        self.retreats = 0
        #: replans skipped because the task goal was unsafe
        self.goal_unsafe_waits = 0
        self.segment_end_times: list[float] = []
        self.done_time_s: float | None = None
        #: per-tick (t, observed pose (15,3)|None, mask, poses (H+1,15,3)|None), when keep_frames
        self.keep_frames = False
        self.frames: list[tuple[float, Any, Any, Any]] = []
        #: (t_commit, path (N,6), kind) of every committed detour/resume/rejoin
        self.committed_paths: list[tuple[float, NDArray, str]] = []
        #: (t_plan_started, tree edges (E, 2, 6) joint space) of every A-RRT* call, for Rerun
        self.plan_trees: list[tuple[float, NDArray]] = []
        self._started = False

    # ------------------------------------------------------------------ setup

    def start(self, t0: float, segments: Sequence[Segment]) -> None:
        """Begin the task at sim time ``t0`` with the nominal ``segments`` (at least one)."""
        if not segments:
            raise InputError("segments must hold at least one Segment, got none")
        self.segments = list(segments)
        self.state = MonitorState.NOMINAL
        self._events: list[tuple[float, int, Callable[[float], None]]] = []
        self._seq = itertools.count()
        self._version = 0
        self._segment = 0
        first = self.segments[0]
        self._chain: list[Motion] = [Motion(first.nominal, t0 + first.dwell_before_s, "nominal", 0)]
        self._next_tick = t0
        self._busy_until = -math.inf
        self._inbox: list[Observation] = []
        self._active_faults: dict[Cause, str] = {}
        self._latest: _Assessment | None = None
        self._safe_count = 0
        self._rejoin_count = 0
        self._rejoin_blocked_version = -1
        self._hold_cause: Cause | None = None
        self._interrupted: Motion | None = None
        self._interrupt_t = t0
        self._resume_cache: tuple[int, TimedTrajectory | None] | None = None
        self._plan_job: int | None = None
        self._job_ids = itertools.count(1)
        self._attempts = 0
        self._planner_calls = 0
        self._retry_at = -math.inf
        self._retreat_at = -math.inf
        self._lost_person = False
        #: commanded configurations of the recent past, (t, q (6,)), for retreats
        self._trail: list[tuple[float, NDArray[np.float64]]] = []
        #: configurations of the retreats of the current hold, in retreat order
        self._retreat_trail: list[NDArray[np.float64]] = []
        self._log(t0, MonitorState.NOMINAL, MonitorState.NOMINAL, Cause.START, "task started")
        self._started = True

    # ------------------------------------------------------------- interface

    def receive(self, obs: Observation) -> None:
        """Deliver a perception frame (call at its arrival time)."""
        self._inbox.append(obs)

    def step(self, t: float, q: NDArray, qd: NDArray) -> None:
        """Advance the monitor to sim time ``t`` (call every control/physics step).

        ``q``, ``qd`` (6,) are the measured joint state. Runs every event due
        by ``t``, detects finished motions, and runs the tick when one is due.
        """
        if not self._started:
            raise InputError("call start() before step()")
        self._run_events(t)
        self._check_motion_end(t)
        if self.state is not MonitorState.DONE and t + TIME_EPS >= self._next_tick:
            t_tick = self._next_tick
            self._next_tick = t_tick + self.config.tick_s
            self._tick(t_tick, np.asarray(q, dtype=np.float64), np.asarray(qd, dtype=np.float64))
            self._run_events(t)

    def command(self, t: float) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        """Joint position and velocity targets ``(6,), (6,)`` for the drives at sim time ``t``."""
        m = self._motion_at(t)
        q, qd, _ = m.traj.sample(t - m.t_start)
        return q, qd

    def motion_at(self, t: float) -> Motion:
        """The motion the drives follow at sim time ``t`` (as currently planned)."""
        return self._motion_at(t)

    @property
    def done(self) -> bool:
        return self._started and self.state is MonitorState.DONE

    @property
    def segment_index(self) -> int:
        return self._segment

    @property
    def planner_calls(self) -> int:
        return self._planner_calls

    # ------------------------------------------------------------ internals

    def _log(self, t: float, src: MonitorState, dst: MonitorState, cause: Cause, detail: str = ""):
        self.transitions.append(Transition(float(t), src, dst, cause, detail))
        if src is not dst:
            logger.info("t=%.2f %s -> %s (%s) %s", t, src.value, dst.value, cause.value, detail)

    def _set_state(self, t: float, dst: MonitorState, cause: Cause, detail: str = "") -> None:
        src = self.state
        self.state = dst
        self._log(t, src, dst, cause, detail)

    def _schedule(self, t: float, fn: Callable[[float], None]) -> None:
        heapq.heappush(self._events, (float(t), next(self._seq), fn))

    def _run_events(self, t: float) -> None:
        while self._events and self._events[0][0] <= t + TIME_EPS:
            t_ev, _, fn = heapq.heappop(self._events)
            fn(t_ev)

    def _motion_at(self, t: float) -> Motion:
        m = self._chain[0]
        for cand in self._chain[1:]:
            if cand.t_start <= t + TIME_EPS:
                m = cand
        return m

    def _q_at(self, ts: NDArray, chain: Sequence[Motion] | None = None) -> NDArray[np.float64]:
        """Commanded configurations ``(n, 6)`` at sim times ``ts`` along ``chain``."""
        return self._state_at(ts, chain)[0]

    def _state_at(
        self, ts: NDArray, chain: Sequence[Motion] | None = None
    ) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        """Commanded positions and velocities ``(n, 6), (n, 6)`` at sim times ``ts``."""
        chain = self._chain if chain is None else chain
        ts = np.asarray(ts, dtype=np.float64)
        which = np.zeros(len(ts), dtype=np.int64)
        for k, cand in enumerate(chain[1:], start=1):
            which[ts + TIME_EPS >= cand.t_start] = k
        out = np.empty((len(ts), 6))
        vel = np.empty((len(ts), 6))
        for k in np.unique(which):
            sel = which == k
            m = chain[k]
            q, qd, _ = m.traj.sample(ts[sel] - m.t_start)
            out[sel] = q
            # Before its start a motion is held at its first point (a chained motion
            # starts from rest; the first motion of a chain is sampled from t_start on).
            vel[sel] = np.where((ts[sel] < m.t_start - TIME_EPS)[:, None], 0.0, qd)
        return out, vel

    def _set_chain(self, chain: list[Motion]) -> None:
        self._chain = chain
        self._version += 1
        self._resume_cache = None
        self._rejoin_count = 0

    def _task_motion(self) -> Motion | None:
        """The last motion of the chain that carries the task (not a stop)."""
        for m in reversed(self._chain):
            if m.kind != "stop":
                return m
        return None

    def _check_motion_end(self, t: float) -> None:
        if self.state not in (MonitorState.NOMINAL, MonitorState.AVOID):
            return
        last = self._chain[-1]
        if last.kind == "stop" or t + TIME_EPS < last.t_end:
            return
        # The task motion of this segment is finished: the arm is at the goal.
        self.segment_end_times.append(last.t_end)
        nxt = self._segment + 1
        if nxt >= len(self.segments):
            self.done_time_s = last.t_end
            self._set_state(last.t_end, MonitorState.DONE, Cause.TASK_DONE)
            return
        self._segment = nxt
        seg = self.segments[nxt]
        self._set_chain([Motion(seg.nominal, last.t_end + seg.dwell_before_s, "nominal", nxt)])
        if self.state is MonitorState.AVOID:
            self._set_state(last.t_end, MonitorState.NOMINAL, Cause.SEGMENT_DONE, f"segment {nxt}")

    # ---------------------------------------------------------------- tick

    def _tick(self, t: float, q: NDArray, qd: NDArray) -> None:
        cfg = self.config
        if t < self._busy_until - TIME_EPS:
            self.ticks.append(
                TickRecord(t, self.state, math.nan, math.nan, math.nan, math.nan, 0.0, True)
            )
            return
        charge = 0.0
        w0 = self.clock()
        self._remember(t)
        # 1. ingest what has arrived
        inbox, self._inbox = self._inbox, []
        faults: dict[Cause, str] = {}
        for obs in sorted(inbox, key=lambda o: o.stamp_s):
            res = self.buffer.ingest(obs)
            if res.jump:
                faults[Cause.IMPLAUSIBLE_JUMP] = f"frame {obs.stamp_s:.3f}"
        watch = cfg.rescore or cfg.ssm_enforce
        person, t_ref = False, -math.inf
        age = self.buffer.age_s(t)
        latest = self.buffer.latest
        if watch:
            if age > cfg.stale_limit_s:
                faults[Cause.STALE_PERCEPTION] = f"age {age:.3f} s > {cfg.stale_limit_s} s"
            if self.buffer.frozen_for_s() > cfg.frozen_limit_s:
                faults[Cause.FROZEN_PERCEPTION] = (
                    f"identical skeleton for {self.buffer.frozen_for_s():.2f} s"
                )
        if latest is not None and latest.has_person:
            person = True
            self._lost_person = False
        elif self.buffer.last_person is not None:
            root = self.buffer.last_person.pose[ROOT]
            if not np.all(np.isfinite(root)):
                root = np.nanmean(self.buffer.last_person.pose, axis=0)
            inside = float(np.linalg.norm(root[:2])) < self.zone_radius_m
            if inside:
                self._lost_person = True
        if watch and self._lost_person:
            faults[Cause.NO_PERSON] = "person lost inside the cell"
        # 2. forecast + field
        field_, forecast_ready, poses = None, t, None
        if person and cfg.rescore:
            field_, t_ref, fault, poses = self._forecast_field()
            if fault:
                faults[Cause.INVALID_FORECAST] = fault
        if self.keep_frames:
            lp = latest if latest is not None and latest.has_person else None
            self.frames.append(
                (t, None if lp is None else lp.pose, None if lp is None else lp.mask, poses)
            )
        w1 = self.clock()
        charge += cfg.latency.charge("forecast", w1 - w0) if person and cfg.rescore else 0.0
        forecast_ready = t + charge
        a = _Assessment(t, self._version, faults, person, field_, t_ref, forecast_ready)
        # 3. rescoring
        timing_used = False
        if field_ is not None and not faults:
            timing_used = self._score(a, t, q)
        if person and self.ssm is not None:
            a.ssm = self._ssm_reading(q, qd)
        w2 = self.clock()
        charge += cfg.latency.charge("score", w2 - w1)
        if timing_used and cfg.latency.mode == "fixed":
            charge += cfg.latency.timing_s
        t_apply = t + charge + cfg.latency.actuation_s
        self._busy_until = t + charge
        self.tick_latencies_s.append(t_apply - forecast_ready)
        self.ticks.append(
            TickRecord(
                t,
                self.state,
                a.risk,
                a.risk_current,
                math.nan if a.ssm is None else a.ssm.margin_m,
                age,
                charge,
                clearance_m=a.clearance if math.isfinite(a.risk) else math.nan,
                clearance_margin_m=a.margin if math.isfinite(a.risk) else math.nan,
            )
        )
        self._schedule(t_apply, lambda te, a=a: self._apply(te, a))

    def _forecast_field(self) -> tuple[Any, float, str, Any]:
        """Forecast and build the risk field; returns ``(field, t_ref, fault, poses)``."""
        cfg = self.config
        hist, mask, t_ref = self.buffer.history(cfg.history_frames)
        current = hist[-1]
        cur_mask = mask[-1]
        h = cfg.horizon_steps
        spread = None
        if cfg.use_prediction:
            try:
                fc = self.predictor.predict(hist, mask)
                mean = np.asarray(fc.mean, dtype=np.float64)[:h]
            except Exception as exc:  # a broken forecaster must hold the arm, not crash the loop
                return None, t_ref, f"predictor raised {type(exc).__name__}: {exc}", None
            if mean.shape != (h, *current.shape) or not np.all(np.isfinite(mean)):
                bad = int(np.count_nonzero(~np.isfinite(mean))) if mean.size else 0
                return (
                    None,
                    t_ref,
                    f"forecast shape {mean.shape} with {bad} non-finite values",
                    None,
                )
            fsp = getattr(fc, "spread", None) if cfg.use_spread else None
            if fsp is not None:
                fsp = np.asarray(fsp, dtype=np.float64)[:h]
                if not np.all(np.isfinite(fsp)):
                    return None, t_ref, "forecast spread is non-finite", None
                spread = np.concatenate([np.zeros((1, fsp.shape[1])), fsp], axis=0)
        else:
            mean = np.repeat(current[None], h, axis=0)
        cur = np.where(cur_mask[:, None], current, mean[0])
        poses = np.concatenate([cur[None], mean], axis=0)
        # A joint unseen now is "missing" at every step: the risk field fills it
        # from the bone chain with worst-case inflation instead of trusting the
        # forecaster's imputation of it.
        step_mask = np.repeat(cur_mask[None], poses.shape[0], axis=0)
        field_ = self.risk_factory(poses, step_mask, spread)
        return field_, t_ref, "", poses

    def _prefix_times(self, t: float) -> NDArray[np.float64]:
        return t + self.config.tick_s * np.arange(self.config.horizon_steps + 1)

    def _steps_for(self, ts: NDArray, t_ref: float) -> NDArray[np.int64]:
        h = self.config.horizon_steps
        return np.clip(np.rint((ts - t_ref) / self.config.tick_s), 0, h).astype(np.int64)

    def _prefix_risk(self, field_: Any, t_ref: float, ts: NDArray, qs: NDArray) -> float:
        """Risk of the arm at times ``ts (K,)`` in configurations ``qs (K, 6)``.

        Sample ``k`` is scored against the forecast step nearest its own
        time, but carries the weight ``w_k`` of its position in the prefix:
        ``U = sum_k (w_k / w_{s_k}) at_steps(q_k, s_k)``. A prefix that
        starts later than the forecast's "now" (a plan that begins when the
        arm has stopped) is then on the same scale as the tick's own
        rescoring and as τ, instead of losing the large ``w_0``.
        """
        steps = self._steps_for(ts, t_ref)
        u = np.asarray(field_.at_steps(qs, steps), dtype=np.float64)
        w = getattr(field_, "weights", None)
        if w is not None:
            w = np.asarray(w, dtype=np.float64)
            k = np.minimum(np.arange(len(ts)), len(w) - 1)
            ws = w[steps]
            u = u * np.where(ws > 0, w[k] / np.where(ws > 0, ws, 1.0), 1.0)
        return float(np.sum(u)) if np.all(np.isfinite(u)) else math.inf

    def _window_risk(
        self, field_: Any, t_ref: float, ts: NDArray, qs: NDArray, n_prefix: int
    ) -> NDArray[np.float64]:
        """Prefix risks ``(len(ts) - n_prefix + 1,)`` of every window of ``n_prefix`` samples.

        Entry ``j`` is :meth:`_prefix_risk` of samples ``j .. j + n_prefix - 1``:
        what the tick at ``ts[j]`` will compute for this motion if the current
        forecast holds. A sample past the forecast's horizon is scored against
        its last step and against the current pose, the larger counting (the
        person assumed to stay where forecast at +H or where they are now:
        the far end of a forecast drifts).
        """
        steps = self._steps_for(ts, t_ref)
        u = np.asarray(field_.at_steps(qs, steps), dtype=np.float64)
        n_win = len(ts) - n_prefix + 1
        far = self._beyond_horizon(ts, t_ref)
        w = getattr(field_, "weights", None)
        w = None if w is None else np.asarray(w, dtype=np.float64)

        def unweighted(vals, st):
            if w is None:
                return vals
            ws = w[st]
            return np.where(ws > 0, vals / np.where(ws > 0, ws, 1.0), vals)

        raw = unweighted(u, steps)
        if far.any():
            now = np.zeros(int(far.sum()), dtype=np.int64)
            raw[far] = np.maximum(raw[far], unweighted(field_.at_steps(qs[far], now), now))
        if not np.all(np.isfinite(raw)):
            return np.full(max(n_win, 1), math.inf)
        wk = np.ones(n_prefix) if w is None else w[np.minimum(np.arange(n_prefix), len(w) - 1)]
        win = np.lib.stride_tricks.sliding_window_view(raw, n_prefix)  # (n_win, n_prefix)
        return win @ wk

    def _beyond_horizon(self, ts: NDArray, t_ref: float) -> NDArray[np.bool_]:
        """``(K,)`` samples later than the forecast's last step."""
        return (ts - t_ref) / self.config.tick_s > self.config.horizon_steps + 0.5

    def _clearance_robust(self, field_: Any, qs: NDArray, ts: NDArray, t_ref: float) -> NDArray:
        """Clearance of each sample at its forecast step; past the horizon, the smaller of
        that (the last step) and the current pose's (see :meth:`_window_risk`)."""
        cl = np.asarray(field_.clearance(qs, self._steps_for(ts, t_ref)), dtype=np.float64)
        far = self._beyond_horizon(ts, t_ref)
        if far.any():
            now = np.zeros(int(far.sum()), dtype=np.int64)
            cl[far] = np.minimum(cl[far], np.asarray(field_.clearance(qs[far], now)))
        return np.where(np.isnan(cl), -math.inf, cl)

    def _tau(self, field_: Any) -> float:
        return float(self.config.tau if self.config.tau is not None else field_.tau)

    def _release(self, field_: Any) -> float:
        """The lower threshold of the hysteresis band: what releases a hold."""
        return self.config.release_fraction * self._tau(field_)

    def _evaluate(
        self, field_: Any, t_ref: float, ts: NDArray, chain: Sequence[Motion] | None = None
    ) -> PrefixScore:
        """Rescore the commanded motion along ``chain`` at times ``ts (K,)``: the one measure.

        Risk as :meth:`_prefix_risk`; clearance of each sample against the
        forecast step at its own time; stopping distance of each sample from
        its commanded velocity (see :class:`~.config.MonitorConfig`).
        """
        qs, qds = self._state_at(ts, chain)
        return self._score_states(field_, t_ref, ts, qs, qds)

    def _score_states(
        self, field_: Any, t_ref: float, ts: NDArray, qs: NDArray, qds: NDArray | None
    ) -> PrefixScore:
        u = self._prefix_risk(field_, t_ref, ts, qs)
        n = len(ts)
        clear_fn = getattr(field_, "clearance", None)
        if clear_fn is None or not self.config.rescore:
            inf = np.full(n, math.inf)
            return PrefixScore(u, inf, np.zeros(n), float(self.config.min_clearance_m))
        cl = np.asarray(clear_fn(qs, self._steps_for(ts, t_ref)), dtype=np.float64)
        cl = np.where(np.isnan(cl), -math.inf, cl)
        stop, stop_cl = self._stop_terms(field_, t_ref, ts, qs, qds)
        floor = float(self.config.min_clearance_m)
        return PrefixScore(u, cl, stop, floor, self._n_floor(), stop_cl)

    def _stop_terms(
        self, field_: Any, t_ref: float, ts: NDArray, qs: NDArray, qds: NDArray | None
    ) -> tuple[NDArray[np.float64], NDArray[np.float64] | None]:
        """``(stop_m, stop_clearance_m)`` of :class:`PrefixScore` for ``stop_model``.

        A hold started at sample ``k`` decelerates along the heading for
        ``T = max_j |qd_j| / a_j`` and travels ``qd T / 2`` in joint space
        (:func:`hrc_ompl.timing.stop_trajectory`); at ``T / 2`` it has done
        3/4 of that. ``"path"`` scores those two configurations against the
        forecast at ``t_k + T / 2`` and ``t_k + T``; ``"bound"`` subtracts
        ``v T / 2`` (``v``: the fastest capsule end point) from the sample's
        clearance, as if the arm stopped heading straight at the person.
        """
        n = len(ts)
        if qds is None:
            return np.zeros(n), None
        if self.config.stop_model == "bound":
            return self._stop_distance(qs, qds, field_), None
        qds = np.asarray(qds, dtype=np.float64)
        t_stop = np.max(np.abs(qds) / self.accel_limits, axis=1)
        out = np.full(n, math.inf)
        moving = np.flatnonzero(t_stop > 1e-6)
        if len(moving):
            tk, qk, vk = t_stop[moving, None], qs[moving], qds[moving]
            pts = np.vstack([qk + 0.375 * vk * tk, qk + 0.5 * vk * tk])
            times = np.concatenate([ts[moving] + 0.5 * tk[:, 0], ts[moving] + tk[:, 0]])
            cl = self._clearance_robust(field_, pts, times, t_ref)
            out[moving] = np.minimum(cl[: len(moving)], cl[len(moving) :])
        return np.zeros(n), out

    def _n_floor(self, extra: int = 0) -> int:
        """Samples of a prefix (plus ``extra`` later ticks' worth) the floor applies to."""
        c = self.config
        return int(math.floor(c.clearance_horizon_s / c.tick_s + 1e-9)) + 1 + int(extra)

    def _stop_distance(self, qs: NDArray, qds: NDArray, field_: Any = None) -> NDArray[np.float64]:
        """``(K,)`` distance (m) the arm travels while stopping from ``(qs, qds)`` (K, 6).

        The hold decelerates along the heading in ``T = max_j |qd_j| / a_j``
        (:func:`hrc_ompl.timing.stop_trajectory`), so no capsule end point
        travels more than ``v T / 2`` with ``v`` its current speed.
        """
        qds = np.asarray(qds, dtype=np.float64)
        t_stop = np.max(np.abs(qds) / self.accel_limits, axis=1)
        out = np.zeros(len(qs))
        moving = t_stop > 1e-9
        robot = self.robot if self.robot is not None else getattr(field_, "robot", None)
        if robot is None or not moving.any():
            return out
        h = 1e-3  # s: a finite difference of the forward kinematics along qd
        q0 = np.asarray(qs, dtype=np.float64)[moving]
        caps = np.asarray(robot.capsules(np.vstack([q0, q0 + h * qds[moving]])))
        c0, c1 = caps[: len(q0)], caps[len(q0) :]
        speed = np.linalg.norm(c1 - c0, axis=-1).reshape(len(q0), -1).max(axis=1) / h
        out[moving] = 0.5 * speed * t_stop[moving]
        return out

    def _score(self, a: _Assessment, t: float, q: NDArray) -> bool:
        """Fill ``a``'s risks for the current state; True if TOPP-RA was run."""
        ts = self._prefix_times(t)
        sc = self._evaluate(a.field, a.t_ref, ts)
        a.risk = sc.risk
        a.clearance, a.margin = sc.min_clearance_m, sc.margin_m
        a.margin_at_s = float(ts[sc.worst_index] - t)
        cur = float(np.asarray(a.field.total(q[None]))[0])
        a.risk_current = cur if math.isfinite(cur) else math.inf
        used = False
        if self.state is MonitorState.HOLD and self._retreating(t):
            # Going on with the retreat must stay at least as safe as stopping now.
            cur_m = self._motion_at(t)
            q_now, qd_now, _ = cur_m.traj.sample(t - cur_m.t_start)
            stop = Motion(stop_trajectory(q_now, qd_now, self.accel_limits), t, "stop", 0)
            st = self._evaluate(a.field, a.t_ref, ts, [stop])
            a.stop_retreat = st.min_clearance_m > sc.min_clearance_m + 0.01 or (
                st.risk < sc.risk and st.min_clearance_m > sc.min_clearance_m + 0.002
            )
            if a.stop_retreat:
                a.stop_retreat_why = "stopping is now safer than retreating further"
            else:
                why = self._retreat_approaches(a.field, t, q_now, qd_now)
                a.stop_retreat, a.stop_retreat_why = bool(why), why
        if self.state is MonitorState.HOLD and self._interrupted is not None:
            traj = self._resume_traj()
            used = True
            if traj is not None:
                # The commit rule itself (collision is checked at the commit).
                t0 = max(t, self._chain[-1].t_end)
                ok, _, u, _ = self._verify_any_speed(traj, t0, a, collision=False)
                a.candidate_ok, a.candidate_risk = ok, u
            else:
                a.candidate_risk = math.inf
        elif (
            self.state is MonitorState.AVOID
            and self.config.rejoin_nominal
            and self._rejoin_blocked_version != self._version
        ):
            nominal = self.segments[self._segment].nominal
            nts, nqs = self._nominal_samples()
            j = int(np.argmin(np.linalg.norm(nqs - q, axis=1)))
            if j < len(nqs) - 1:
                shifted = [Motion(nominal, t - float(nts[j]), "nominal", 0)]
                cand = self._evaluate(a.field, a.t_ref, ts, shifted)
                a.candidate_risk, a.candidate_margin = cand.risk, cand.margin_m
                a.candidate_ok = bool(
                    cand.risk < self._release(a.field)
                    and cand.margin_m >= self.config.clearance_band_m
                )
                a.rejoin_index = j
        return used

    def _ssm_reading(self, q: NDArray, qd: NDArray) -> SsmReading | None:
        obs = self.buffer.last_person
        if obs is None or self.ssm is None:
            return None
        pose = obs.pose
        vel = self.buffer.person_velocity()
        try:
            return self.ssm(q, qd, pose, vel)
        except Exception as exc:  # SSM must never crash the loop; a failure stops the arm
            logger.warning("SSM evaluation failed (%s): treating as margin -inf", exc)
            return SsmReading(-math.inf, math.nan, math.nan, {"error": str(exc)})

    # --------------------------------------------------------------- decide

    def _update_faults(self, t: float, faults: dict[Cause, str]) -> None:
        for cause, detail in faults.items():
            if cause not in self._active_faults:
                self.faults.append(FaultRecord(t, cause, True, detail))
                logger.warning("t=%.2f fault: %s (%s)", t, cause.value, detail)
        for cause in list(self._active_faults):
            if cause not in faults:
                self.faults.append(FaultRecord(t, cause, False, "cleared"))
        self._active_faults = dict(faults)

    def _apply(self, t: float, a: _Assessment) -> None:
        cfg = self.config
        if self.state is MonitorState.DONE:
            return
        self._update_faults(t, a.faults)
        self._latest = a
        stale_assessment = a.version != self._version
        ssm_bad = cfg.ssm_enforce and a.ssm is not None and not (a.ssm.margin_m >= 0.0)
        if self.state in (MonitorState.NOMINAL, MonitorState.AVOID):
            if a.faults:
                cause = next(iter(a.faults))
                self._hold(t, a, cause, a.faults[cause], replan=False)
                return
            if ssm_bad:
                self.protective_stops += 1
                self._hold(t, a, Cause.SSM_STOP, f"margin {a.ssm.margin_m:.3f} m", replan=False)
                return
            if stale_assessment or a.field is None or not cfg.rescore:
                return
            tau = self._tau(a.field)
            if a.risk >= tau:
                self._hold(t, a, Cause.RISK, f"U={a.risk:.2f} >= tau={tau:g}", replan=cfg.replan)
                return
            if a.margin < 0.0:
                detail = (
                    f"predicted clearance {a.clearance:.3f} m; {-a.margin:.3f} m below "
                    f"min_clearance + stopping distance at +{a.margin_at_s:.1f} s"
                )
                self._hold(t, a, Cause.CLEARANCE, detail, replan=cfg.replan)
                return
            if self.state is MonitorState.AVOID and a.rejoin_index >= 0:
                if self._candidate_ok(a):
                    self._rejoin_count += 1
                else:
                    self._rejoin_count = 0
                if self._rejoin_count >= cfg.hysteresis_ticks:
                    self._try_rejoin(t, a)
            return
        if self.state is MonitorState.REPLAN:
            # The planner's result decides (faults are checked at commit), unless holding
            # has become unsafe meanwhile: then the retreat cannot wait for the planner.
            if (
                cfg.retreat
                and not a.faults
                and not stale_assessment
                and a.field is not None
                and a.person
                and t + TIME_EPS >= self._retreat_at
                and self._hold_unsafe(a)
            ):
                self._start_retreat(t, a)
            return
        # HOLD
        if a.faults:
            self._safe_count = 0
            if self._retreating(t):
                self._stop_now(t, f"fault during the retreat: {next(iter(a.faults)).value}")
            return
        ssm_ok = not cfg.ssm_enforce or (a.ssm is None or a.ssm.margin_m >= cfg.ssm_resume_margin_m)
        unsafe = False
        if a.person and cfg.rescore:
            if stale_assessment or a.field is None:
                return
            risk_ok = self._candidate_ok(a)
            unsafe = self._hold_unsafe(a)
        else:
            risk_ok = True
        if self._retreating(t):
            if a.stop_retreat:
                self._stop_now(t, a.stop_retreat_why or "stopping is now safer")
            return  # no resume or replan while backing away
        self._safe_count = self._safe_count + 1 if (risk_ok and ssm_ok) else 0
        if self._safe_count >= cfg.hysteresis_ticks:
            self._resume(t, a)
            return
        if risk_ok or not ssm_ok or a.field is None:
            return
        retreat_due = unsafe and cfg.retreat and t + TIME_EPS >= self._retreat_at
        if retreat_due and self._start_retreat(t, a):
            return
        attempts_left = cfg.retry.max_attempts is None or self._attempts < cfg.retry.max_attempts
        if cfg.replan and t + TIME_EPS >= self._retry_at and attempts_left:
            self._try_replan(t, a)

    def _candidate_ok(self, a: _Assessment) -> bool:
        """The resume candidate passes the commit rule; the rejoin candidate's prefix is
        inside the release band (its commit is checked in full when tried)."""
        return bool(a.candidate_ok)

    def _hold_committable(self, a: _Assessment) -> bool:
        """The held prefix itself would pass the commit rule (else no plan from it can)."""
        return bool(a.risk < self._release(a.field) and a.margin >= self.config.clearance_band_m)

    def _hold_unsafe(self, a: _Assessment) -> bool:
        """Holding (the held prefix, rescored like any motion) would trigger a hold itself."""
        return bool(a.risk >= self._tau(a.field) or a.margin < 0.0)

    def _hold(self, t: float, a: _Assessment, cause: Cause, detail: str, *, replan: bool) -> None:
        """Decelerate to rest from the commanded state at ``t``; optionally start a replan."""
        task = self._task_motion()
        current = self._motion_at(t)
        if current.kind != "stop":
            q, qd, _ = current.traj.sample(t - current.t_start)
            current = Motion(stop_trajectory(q, qd, self.accel_limits), t, "stop", self._segment)
        # Already stopping (e.g. before a queued rejoin): keep that stop, drop what follows.
        self._interrupted = task
        self._interrupt_t = t
        self._set_chain([current])
        self._hold_cause = cause
        self._retreat_trail = []
        self._retreat_at = -math.inf
        self._safe_count = 0
        self._attempts = 0
        self._retry_at = -math.inf
        self.reaction_latencies_s.append(t - a.forecast_ready)
        self._set_state(t, MonitorState.HOLD, cause, detail)
        if replan and a.field is not None:
            self._try_replan(t, a)

    def _hold_config(self) -> NDArray[np.float64]:
        return self._chain[-1].traj.sample(self._chain[-1].traj.duration_s)[0]

    def _remaining_path(self) -> NDArray[np.float64]:
        """Hold configuration, back along any retreat, then the interrupted motion's rest."""
        m = self._interrupted
        progress = max(0.0, self._interrupt_t - m.t_start)
        wp, wt = m.traj.waypoints, m.traj.waypoint_times
        rest = wp[wt > progress + 1e-6]
        if len(rest) == 0:
            rest = wp[-1:]
        back = [q[None] for q in reversed(self._retreat_trail)]
        return _dedupe(np.vstack([self._hold_config()[None], *back, rest]))

    def _resume_traj(self) -> TimedTrajectory | None:
        if self._resume_cache is not None and self._resume_cache[0] == self._version:
            return self._resume_cache[1]
        try:
            traj = self.timing(self._remaining_path())
        except Exception as exc:
            logger.warning("resume timing failed: %s", exc)
            traj = None
        self._resume_cache = (self._version, traj)
        return traj

    def _resume(self, t: float, a: _Assessment) -> None:
        traj = self._resume_traj()
        if traj is None:
            return
        start = max(t, self._chain[-1].t_end)
        ok, why, _, traj = self._verify_any_speed(traj, start, a)
        if not ok:
            self._safe_count = 0
            logger.info("t=%.2f resume refused: %s", t, why)
            return
        was = self._interrupted.kind if self._interrupted is not None else "nominal"
        self._set_chain([*self._chain, Motion(traj, start, was, self._segment)])
        self.committed_paths.append((t, np.asarray(traj.waypoints), "resume"))
        self._interrupted = None
        self._retreat_trail = []
        dst = MonitorState.AVOID if was in ("detour",) else MonitorState.NOMINAL
        cause = Cause.SSM_CLEARED if self._hold_cause is Cause.SSM_STOP else Cause.RISK_CLEARED
        n = self.config.hysteresis_ticks
        note = f"; {why}" if why else ""
        self._set_state(t, dst, cause, f"resume {was} after {n} safe ticks{note}")

    def _collision_free(self, traj: TimedTrajectory) -> tuple[bool, str]:
        """Dense re-check of ``traj`` (every ``verify_step_rad``): workcell and self collision."""
        if self.checker is None or traj.duration_s <= 0:
            return True, ""
        s = np.asarray(traj.grid_s)
        n = max(2, int(math.ceil((s[-1] - s[0]) / self.config.verify_step_rad)) + 1)
        grid = np.linspace(s[0], s[-1], n)
        hit = np.asarray(self.checker.in_collision(traj.path(grid)), dtype=bool)
        if hit.any():
            return False, f"collision at s={grid[int(np.argmax(hit))]:.3f} rad"
        return True, ""

    def _verify(
        self, traj: TimedTrajectory, t_start: float, a: _Assessment | None
    ) -> tuple[bool, str, float]:
        """:meth:`_check` as ``(ok, why, U)``."""
        ok, why, u, _ = self._check(traj, t_start, a)
        return ok, why, u

    def _verify_any_speed(
        self,
        traj: TimedTrajectory,
        t_start: float,
        a: _Assessment | None,
        *,
        collision: bool = True,
    ) -> tuple[bool, str, float, TimedTrajectory]:
        """:meth:`_check` at full speed, then slowed (``slow_speed_scales``) when only the
        clearance floor refused it; returns ``(ok, why, U, trajectory to commit)``."""
        ok, why, u, floor_only = self._check(traj, t_start, a, collision=collision)
        if ok or not floor_only:
            return ok, why, u, traj
        for scale in self.config.slow_speed_scales:
            slow = time_scaled(traj, scale)
            ok_s, why_s, u_s, floor_only = self._check(slow, t_start, a, collision=False)
            if ok_s:
                logger.info("committable at %.0f %% speed (full speed: %s)", scale * 100, why)
                return True, f"slowed to {scale:.0%} speed ({why})", u_s, slow
            if not floor_only:
                break
        return False, why, u, traj

    def _check(
        self,
        traj: TimedTrajectory,
        t_start: float,
        a: _Assessment | None,
        *,
        collision: bool = True,
    ) -> tuple[bool, str, float, bool]:
        """Commit check: dense collision re-check, then the trigger's own measure, ahead.

        The chain with ``traj`` appended at ``t_start`` is rescored exactly as
        the coming ticks will rescore it under the newest forecast: tick
        ``j`` (at ``a.t + j dt``) sees the samples ``j .. j + H`` of the chain,
        each against the forecast step at its own time and weighted by its
        position in that tick's prefix (:meth:`_window_risk`); samples past
        the forecast horizon are scored against its last step and against the
        current pose, whichever is worse. This runs for every tick until
        the candidate has ended (at most :data:`MAX_CHECK_TICKS`; the far
        ticks' floor on every :data:`FAR_CLEARANCE_STRIDE`-th sample):

        - the next ``commit_lookahead_ticks`` ticks (counted from the
          candidate's start) need ``U < release_fraction * tau`` and every
          sample they floor-check ``clearance >= min_clearance_m + d_stop +
          clearance_band_m`` (the release band);
        - every later tick merely must not trigger: ``U < tau`` and
          ``clearance >= min_clearance_m + d_stop``.

        Checking only this tick would commit plans that the same forecast
        says will trigger a tick or a second later (a close pass 0.8 s ahead
        weighs little now and much just before it; a slowed-down path passes
        any finite horizon before it reaches the person). Returns
        ``(ok, why, U, floor_only)``: ``U`` the largest risk of the near ticks
        (NaN when not scored), ``floor_only`` True when only the clearance
        floor refused it.
        """
        ok, why = self._collision_free(traj) if collision else (True, "")
        if not ok:
            return False, why, math.nan, False
        if a is None or a.field is None or not self.config.rescore:
            return True, "", math.nan, False
        cfg = self.config
        release, tau = self._release(a.field), self._tau(a.field)
        band = cfg.clearance_band_m
        chain = [*self._chain, Motion(traj, t_start, "candidate", self._segment)]
        h, dt = cfg.horizon_steps, cfg.tick_s
        lead = max(0, int(math.ceil((t_start - a.t) / dt - 1e-9)))
        near = cfg.commit_lookahead_ticks + lead  # ticks 0..near need the release band
        to_end = int(math.ceil((t_start + traj.duration_s - a.t) / dt - 1e-9))
        ticks = min(max(near, to_end), MAX_CHECK_TICKS) + 1  # ticks 0 .. ticks-1
        ts = a.t + dt * np.arange(ticks + h)
        qs, qds = self._state_at(ts, chain)
        u_win = self._window_risk(a.field, a.t_ref, ts, qs, h + 1)[:ticks]
        u_near = float(np.max(u_win[: near + 1]))
        limit = np.where(np.arange(ticks) <= near, release, tau)
        bad = np.flatnonzero(~(u_win < limit))
        if len(bad):
            why = self._risk_refusal(a, ts, u_win, limit, bad, near, t_start)
            return False, why, u_near, False
        clear_fn = getattr(a.field, "clearance", None)
        if clear_fn is not None:
            n = ticks - 1 + self._n_floor()  # samples some tick floor-checks
            n_near = min(n, near + self._n_floor())  # ... with the band
            idx = np.concatenate(
                [np.arange(n_near), np.arange(n_near, n, FAR_CLEARANCE_STRIDE), [n - 1]]
            )
            idx = np.unique(idx[idx < n])
            cl = self._clearance_robust(a.field, qs[idx], ts[idx], a.t_ref)
            stop, stop_cl = self._stop_terms(a.field, a.t_ref, ts[idx], qs[idx], qds[idx])
            need_band = np.where(idx < n_near, band, 0.0)
            eff = cl - stop if stop_cl is None else np.minimum(cl, stop_cl)
            margin = eff - (cfg.min_clearance_m + need_band)
            logger.debug(
                "check (tick %.2f, start %.3f): near U=%.2f, min margin %.3f m over %d ticks",
                a.t,
                t_start,
                u_near,
                float(margin.min()),
                ticks,
            )
            if not np.all(margin >= 0.0):
                k = int(np.argmax(~(margin >= 0.0)))
                stopping = (
                    f"stop distance {stop[k]:.3f} m"
                    if stop_cl is None
                    else f"a stop from there ends at {stop_cl[k]:.3f} m"
                )
                t_k = float(ts[idx[k]])
                where = (
                    "the arm still holding"
                    if t_k < t_start - TIME_EPS
                    else f"+{t_k - t_start:.1f} s into the candidate"
                )
                why = (
                    f"predicted clearance {cl[k]:.3f} m at +{t_k - a.t:.1f} s ({where}), "
                    f"{stopping}: below floor {cfg.min_clearance_m:g} + band {need_band[k]:g}"
                )
                return False, why, u_near, True
        return True, "", u_near, False

    def _risk_refusal(
        self,
        a: _Assessment,
        ts: NDArray,
        u_win: NDArray,
        limit: NDArray,
        bad: NDArray,
        near: int,
        t_start: float,
    ) -> str:
        """Why :meth:`_check` refused a candidate on risk, in words.

        Names the first failing tick (offset from the assessment, its ``U``
        against the release threshold or ``tau``), whether the arm is still
        holding at that tick (the candidate has not started) or how far into
        the candidate it is, how many ticks fail, the worst one, and the
        risk the same tick would see if the arm just kept holding: when
        holding scores as high, the person is coming to the arm and no plan
        from this hold can pass (see the retreat in the module docstring).
        """
        dt, h = self.config.tick_s, self.config.horizon_steps
        j = int(bad[0])
        thr = "release" if j <= near else "tau"
        t_j = float(ts[j])
        where = (
            "the arm still holding (candidate not started)"
            if t_j < t_start - TIME_EPS
            else f"+{t_j - t_start:.1f} s into the candidate"
        )
        worst = int(bad[int(np.argmax(u_win[bad]))])
        hold_q = self._q_at(ts)
        hold_u = self._window_risk(a.field, a.t_ref, ts, hold_q, h + 1)[: len(u_win)]
        return (
            f"risk U={u_win[j]:.2f} >= {limit[j]:.3g} ({thr}) at the tick +{j * dt:.1f} s "
            f"against the newest forecast ({where}); {len(bad)} of {len(u_win)} ticks fail, "
            f"worst U={u_win[worst]:.2f} at +{worst * dt:.1f} s; holding instead: "
            f"U={hold_u[j]:.2f} at +{j * dt:.1f} s, max {float(np.max(hold_u[: near + 1])):.2f} "
            f"over the release-band ticks"
        )

    # ------------------------------------------------------------ retreat

    def _remember(self, t: float) -> None:
        """Keep the commanded configuration of this tick (the path a retreat can retrace)."""
        if not (self.config.retreat and self.config.rescore):
            return
        m = self._motion_at(t)
        if self._chain[-1].kind == "retreat":
            return  # retracing (or stopping before it): not a new way back
        q = m.traj.sample(t - m.t_start)[0]
        if not self._trail or np.max(np.abs(q - self._trail[-1][1])) > 1e-3:
            self._trail.append((t, q))
        horizon = self.config.retreat_history_s
        while self._trail and self._trail[0][0] < t - horizon:
            self._trail.pop(0)

    def _retreating(self, t: float) -> bool:
        last = self._chain[-1]
        return last.kind in RETREAT_KINDS and t < last.t_end - TIME_EPS

    def _stop_now(self, t: float, why: str) -> None:
        """Stop a retreat where it is (the arm stays in HOLD)."""
        current = self._motion_at(t)
        q, qd, _ = current.traj.sample(t - current.t_start)
        stop = Motion(stop_trajectory(q, qd, self.accel_limits), t, "stop", self._segment)
        end = stop.traj.end
        if self._retreat_trail:
            trail = np.asarray(self._retreat_trail)
            k = int(np.argmin(np.linalg.norm(trail - end, axis=1)))
            self._retreat_trail = list(trail[: k + 1])
        self._set_chain([stop])
        self._retreat_at = t + self.config.tick_s
        self._log(t, self.state, self.state, Cause.RETREAT, f"retreat stopped: {why}")
        logger.info("t=%.2f retreat stopped: %s", t, why)

    def _clearance_now(self, field_: Any, qs: NDArray) -> NDArray[np.float64]:
        """``(B, L)`` clearance (m) of each robot capsule to the person as perceived now.

        ``qs (B, 6)``. Exact signed capsule distances of the monitor's robot
        model (``self.robot``, payload capsule included; the field's robot
        when none was given) to the field's step-0 human capsules (the latest
        perceived skeleton, missing joints inflated as the field does),
        minimum over the human capsules. A field without capsules gives its
        step-0 ``clearance`` as one column. NaN (unknown) becomes ``-inf``.
        """
        qs = np.asarray(qs, dtype=np.float64).reshape(-1, 6)
        robot = self.robot if self.robot is not None else getattr(field_, "robot", None)
        segs = getattr(field_, "human_segments", None)
        radii = getattr(field_, "human_radii", None)
        if robot is None or segs is None or radii is None or getattr(field_, "unknown", False):
            clear_fn = getattr(field_, "clearance", None)
            if clear_fn is None:
                return np.full((len(qs), 1), math.inf)
            cl = np.asarray(clear_fn(qs, np.zeros(len(qs), dtype=np.int64)), dtype=np.float64)
            return np.where(np.isnan(cl), -math.inf, cl)[:, None]
        from hrc_ompl.geometry import capsule_distance_matrix

        caps = np.asarray(robot.capsules(qs), dtype=np.float64)  # (B, L, 2, 3)
        rr = np.asarray(robot.capsule_radii, dtype=np.float64)  # (L,)
        n_b, n_l = caps.shape[:2]
        hs = np.asarray(segs, dtype=np.float64)[0]  # (M, 2, 3) step 0 = now
        hr = np.asarray(radii, dtype=np.float64)[0]  # (M,)
        d = capsule_distance_matrix(caps.reshape(n_b * n_l, 2, 3), np.tile(rr, n_b), hs, hr)
        cl = np.asarray(d, dtype=np.float64).min(axis=1).reshape(n_b, n_l)
        return np.where(np.isnan(cl), -math.inf, cl)

    def _approach(self, cl: NDArray) -> NDArray[np.float64]:
        """``(B,)`` how far (m) the arm has come closer, at each of ``B`` successive states,
        than it was before along the same motion: per capsule, its largest clearance so
        far minus its clearance now, both capped at ``retreat_guard_m`` (a capsule
        farther away is not watched); the largest over the capsules. ``cl (B, L)``
        from :meth:`_clearance_now`; ``+inf`` where a clearance is not finite."""
        cap = np.minimum(np.asarray(cl, dtype=np.float64), self.config.retreat_guard_m)
        if not np.all(np.isfinite(cap)):
            bad = ~np.all(np.isfinite(cap), axis=1)
            cap = np.where(np.isfinite(cap), cap, 0.0)
            out = (np.maximum.accumulate(cap, axis=0) - cap).max(axis=1)
            out[bad] = math.inf
            return out
        return (np.maximum.accumulate(cap, axis=0) - cap).max(axis=1)

    def _cut_retreat(self, field_: Any, path: NDArray) -> tuple[NDArray[np.float64], int, str]:
        """``path (N, 6)`` up to where its own motion would approach the person as perceived
        now; returns ``(cut path (M, 6), waypoints passed, note)``.

        The path is walked every :data:`RETREAT_CHECK_STEP_RAD`; at the first
        point where a watched capsule has come ``retreat_approach_tol_m`` closer
        to the latest perceived skeleton than it was earlier along the path
        (:meth:`_approach`) the path ends at the point before. Timed, the cut
        path moves forward along it only, so the arm never approaches that
        skeleton by its own motion. ``waypoints passed`` counts the waypoints
        after ``path[0]`` reached in full (``N - 1`` when not cut); a cut path of
        one point means the very first step approaches.
        """
        path = np.asarray(path, dtype=np.float64)
        pts, owner = [path[:1]], [0]
        for i in range(1, len(path)):
            n = max(
                1, int(math.ceil(np.max(np.abs(path[i] - path[i - 1])) / RETREAT_CHECK_STEP_RAD))
            )
            f = np.linspace(0.0, 1.0, n + 1)[1:, None]
            pts.append(path[i - 1] + f * (path[i] - path[i - 1]))
            owner.extend([i] * n)
        dense = np.vstack(pts)
        cl = self._clearance_now(field_, dense)
        app = self._approach(cl)
        bad = np.flatnonzero(~(app <= self.config.retreat_approach_tol_m))
        if not len(bad):
            return path, len(path) - 1, ""
        k = int(bad[0])
        if k <= 1:
            return path[:1], 0, "its first step approaches the person as perceived now"
        keep = k - 1
        seg = owner[keep]  # dense[keep] lies on the segment path[seg - 1] -> path[seg]
        cut = np.vstack([path[:seg], dense[keep : keep + 1]])
        guard = self.config.retreat_guard_m
        per_link = np.minimum(cl[: k + 1].max(axis=0), guard) - np.minimum(cl[k], guard)
        link = int(np.argmax(per_link))
        note = (
            f"cut where capsule {link} would approach the person as perceived now "
            f"({cl[k, link]:.3f} m, {app[k] * 1e3:.1f} mm closer than before)"
        )
        return _dedupe(cut), seg - 1, note

    def _retreat_approaches(self, field_: Any, t: float, q_now: NDArray, qd_now: NDArray) -> str:
        """Why the retreat under way must stop now, or "": its motion approaches the person
        as perceived now.

        The commanded states of the retreat from the previous tick (``t -
        tick_s``, or its start) through the end of a stop issued at the next
        tick (``t + tick_s`` plus the stopping time from ``qd_now``) are checked,
        every :data:`RETREAT_GUARD_DT_S`, against the latest perceived skeleton
        (:meth:`_clearance_now`, :meth:`_approach`): the arm's own motion
        toward the person now is caught before the arm gets there, whatever
        the forecast said when the retreat was committed.
        """
        m = self._chain[-1]
        dt = self.config.tick_s
        t_stop = float(np.max(np.abs(np.asarray(qd_now)) / self.accel_limits))
        t0 = max(t - dt, m.t_start)
        t1 = min(t + dt + t_stop + dt, m.t_end)
        if t1 <= t0 + TIME_EPS:
            return ""
        n = max(2, int(math.ceil((t1 - t0) / RETREAT_GUARD_DT_S)) + 1)
        ts = np.linspace(t0, t1, n)
        qs = self._q_at(ts)
        cl = self._clearance_now(field_, qs)
        app = self._approach(cl)
        bad = np.flatnonzero(~(app <= self.config.retreat_approach_tol_m))
        if not len(bad):
            return ""
        k = int(bad[0])
        if not math.isfinite(float(app[k])):
            return "the clearance to the person as perceived now is unknown"
        return (
            f"its motion approaches the person as perceived now (clearance "
            f"{float(np.max(cl[: k + 1].min(axis=1))):.3f} -> {float(cl[k].min()):.3f} m, "
            f"{app[k] * 1e3:.1f} mm closer, at +{ts[k] - t:.2f} s)"
        )

    def _retreat_target(self, a: _Assessment, start: NDArray) -> tuple[int, str] | None:
        """Index into the trail of where to back away to, or None (no better place)."""
        if not self._trail:
            return None
        qs = np.asarray([q for _, q in self._trail])[::-1]  # most recent first
        field_ = a.field
        cand = np.vstack([start[None], qs])
        u = np.asarray(field_.total(cand), dtype=np.float64)
        clear_fn = getattr(field_, "clearance", None)
        cl = (
            np.full(len(cand), math.inf)
            if clear_fn is None
            else np.asarray(clear_fn(cand), dtype=np.float64)
        )
        need = self.config.min_clearance_m + self.config.clearance_band_m
        safe = (u[1:] < self._release(field_)) & (cl[1:] >= need)
        if safe.any():
            j = int(np.argmax(safe))
            return j, f"safe point {j + 1} back (U={u[j + 1]:.2f}, clearance {cl[j + 1]:.3f} m)"
        j = int(np.argmax(cl[1:]))
        if cl[j + 1] > cl[0] + 0.02 and u[j + 1] < u[0]:
            return j, f"best point {j + 1} back (clearance {cl[j + 1]:.3f} > {cl[0]:.3f} m)"
        return None

    def _start_retreat(self, t: float, a: _Assessment) -> bool:
        """Back away along the trail when that is safer than holding; True if committed."""
        self._retreat_at = t + self.config.tick_s
        w0 = self.clock()
        start = self._hold_config()
        pick = self._retreat_target(a, start)
        if pick is None:
            logger.info("t=%.2f hold unsafe, no retreat along the trail improves on it", t)
            return False
        j, why_target = pick
        trail = np.asarray([q for _, q in self._trail])[::-1][: j + 1]
        pts = np.vstack([start[None], trail])  # pts[i] = trail point i - 1 back, i >= 1
        keep = _dedupe_index(pts)
        passed = self._commit_retreat(t, a, pts[keep], "retreat", why_target, w0)
        if passed is None:
            return False
        # The retraced part of the trail is no longer a way back from the new rest point
        # (uncut: the trail ends at that point; cut: at the next point back, beyond it).
        last = int(keep[passed])
        removed = last - 1 if passed == len(keep) - 1 else last
        self._trail = self._trail[: len(self._trail) - max(removed, 0)]
        return True

    def _escape_part(self, a: _Assessment, path: NDArray) -> NDArray[np.float64] | None:
        """The planned path up to its first point that is safe to rest at, or None.

        A plan from an unsafe hold begins with the planner's escape ramp
        (risk strictly decreasing). Points every ~0.05 rad along ``path`` are
        judged against the whole forecast (``U`` below the release threshold,
        clearance at least ``min_clearance_m + clearance_band_m``); the path
        is cut at the first such point.
        """
        path = np.asarray(path, dtype=np.float64)
        pts, owner = [path[:1]], [0]
        for i in range(1, len(path)):
            n = max(1, int(math.ceil(np.max(np.abs(path[i] - path[i - 1])) / 0.05)))
            f = np.linspace(0.0, 1.0, n + 1)[1:, None]
            pts.append(path[i - 1] + f * (path[i] - path[i - 1]))
            owner.extend([i] * n)
        dense = np.vstack(pts)
        u = np.asarray(a.field.total(dense), dtype=np.float64)
        clear_fn = getattr(a.field, "clearance", None)
        cl = np.full(len(dense), math.inf) if clear_fn is None else np.asarray(clear_fn(dense))
        need = self.config.min_clearance_m + self.config.clearance_band_m
        safe = (u < self._release(a.field)) & (cl >= need)
        safe[0] = False
        if not safe.any():
            return None
        k = int(np.argmax(safe))
        return _dedupe(np.vstack([path[: owner[k]], dense[k : k + 1]]))

    def _commit_retreat(
        self, t: float, a: _Assessment, path: NDArray, kind: str, why_target: str, w0: float
    ) -> int | None:
        """Time ``path`` (from the hold configuration) and put it on the drives as a
        retreat; returns how many of its waypoints after the first it keeps in full
        (see :meth:`_cut_retreat`), or None when refused.

        Only from rest (the hold's stop has ended). The path is first cut where its
        own motion would approach the person as perceived now (:meth:`_cut_retreat`);
        the cut path is used if, rescored like any motion over the horizon: within
        ``clearance_horizon_s`` (where the forecast is reliable) no sample is closer to the
        person than holding at the same time, no sample at all is closer than holding at
        its worst; it gains :data:`RETREAT_GAIN_NEAR_M` within that window or
        :data:`RETREAT_GAIN_WORST_M` where holding is worst; and its risk is no higher.
        The arm stays in HOLD."""
        cfg = self.config
        if len(path) < 2:
            return None
        last = self._chain[-1]
        if last.kind == "stop" and t + TIME_EPS < last.t_end:
            # A retreat starts from rest; committing it now would put the stop's last
            # motion under the retreat's name. The next tick looks again.
            logger.info("t=%.2f %s waits: the arm stops until %.2f", t, kind, last.t_end)
            return None
        path, passed, cut_note = self._cut_retreat(a.field, path)
        if len(path) < 2:
            logger.info("t=%.2f %s refused: %s", t, kind, cut_note)
            return None
        try:
            traj = self.timing(path)
        except Exception as exc:
            logger.info("t=%.2f %s timing failed: %s", t, kind, exc)
            return None
        ok, why = self._collision_free(traj)
        t_lat = cfg.latency.charge("timing", self.clock() - w0)
        t_start = max(t + t_lat + cfg.latency.actuation_s, self._chain[-1].t_end)
        chain = [*self._chain, Motion(traj, t_start, kind, self._segment)]
        if ok:
            ts = self._prefix_times(a.t)
            hold = self._evaluate(a.field, a.t_ref, ts)
            back = self._evaluate(a.field, a.t_ref, ts, chain)
            # Where the forecast is reliable (the floor's window) never closer than holding
            # at the same time, nowhere closer than holding at its worst, and clearly
            # clearer where holding is worst or inside that window; no riskier.
            n = self._n_floor()
            hc, bc = hold.clearance_m, back.clearance_m
            never_closer = bool(np.all(bc[:n] >= hc[:n] - 2e-3)) and bool(
                np.all(bc >= hold.min_clearance_m - 2e-3)
            )
            worst = int(np.argmin(hc))
            gain_near = float(np.min(bc[:n]) - np.min(hc[:n]))
            gain_worst = float(bc[worst] - hc[worst])
            opens = gain_near >= RETREAT_GAIN_NEAR_M or gain_worst >= RETREAT_GAIN_WORST_M
            ok = never_closer and opens and back.risk <= hold.risk
            why = (
                f"predicted clearance in {cfg.clearance_horizon_s:g} s {np.min(hc[:n]):.3f} -> "
                f"{np.min(bc[:n]):.3f} m, at holding's worst (+{worst * cfg.tick_s:.1f} s) "
                f"{hc[worst]:.3f} -> {bc[worst]:.3f} m, U {hold.risk:.2f} -> {back.risk:.2f}"
            )
        if cut_note:
            why = f"{why}; {cut_note}"
        if not ok:
            logger.info("t=%.2f %s refused: %s", t, kind, why)
            return None
        if self.state is MonitorState.REPLAN:
            self._plan_job = None  # a pending plan's result arrives superseded
        self._set_chain(chain)
        self.committed_paths.append((t, path, kind))
        self._retreat_trail.extend(list(path[:-1]))
        self.retreats += 1
        self._safe_count = 0
        self._set_state(
            t,
            MonitorState.HOLD,
            Cause.RETREAT,
            f"{kind}: {len(path)} waypoints, {traj.duration_s:.2f} s to the {why_target}; {why}",
        )
        return passed

    def _nominal_samples(self) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        """Times ``(M,)`` and configurations ``(M, 6)`` every tick along this segment's nominal."""
        key = self._segment
        if getattr(self, "_nominal_cache", (None,))[0] != key:
            ts, qs = self.segments[key].nominal.sample_uniform(self.config.tick_s)
            self._nominal_cache = (key, ts, qs)
        return self._nominal_cache[1], self._nominal_cache[2]

    def _try_rejoin(self, t: float, a: _Assessment) -> None:
        cfg = self.config
        current = self._motion_at(t)
        q, qd, _ = current.traj.sample(t - current.t_start)
        stop = stop_trajectory(q, qd, self.accel_limits)
        _, nqs = self._nominal_samples()
        path = np.vstack([stop.end[None], nqs[a.rejoin_index + 1 :]])
        try:
            traj = self.timing(path)
        except Exception as exc:
            logger.info("rejoin timing failed: %s", exc)
            self._rejoin_blocked_version = self._version
            return
        remaining = self._chain[-1].t_end - t
        quicker = stop.duration_s + traj.duration_s < remaining - cfg.tick_s
        if not quicker:
            # Finishing the detour is quicker; do not reconsider until the chain changes.
            self._rejoin_blocked_version = self._version
            return
        ok, why, _ = self._verify(traj, t + stop.duration_s, a)
        if not ok:
            self._rejoin_count = 0
            logger.info("t=%.2f rejoin refused: %s", t, why)
            return
        self._set_chain(
            [
                Motion(stop, t, "stop", self._segment),
                Motion(traj, t + stop.duration_s, "rejoin", self._segment),
            ]
        )
        self.committed_paths.append((t, path, "rejoin"))
        self._set_state(
            t,
            MonitorState.NOMINAL,
            Cause.REJOIN_NOMINAL,
            f"nominal waypoint {a.rejoin_index}, risk {a.candidate_risk:.2f}",
        )

    # ------------------------------------------------------------- replan

    def _goal_risk(self, field_: Any) -> float:
        """APF risk of this segment's goal over the whole forecast (what the planner judges)."""
        goal = np.asarray(self.segments[self._segment].goal, dtype=np.float64)
        u = float(np.asarray(field_.total(goal[None]), dtype=np.float64)[0])
        return u if not math.isnan(u) else math.inf

    def _try_replan(self, t: float, a: _Assessment) -> None:
        """Start a replan unless the goal itself is unsafe (then wait and look again later).

        The planner plans below the release threshold and refuses a goal at
        or above it at once ("goal is unsafe"), so such a call only burns a
        retry: the arm holds (or retreats) instead, and the goal is checked
        again after ``goal_unsafe_retry_s``. The resume check runs every tick.
        """
        cfg = self.config
        if a.field is not None and cfg.rescore:
            u = self._goal_risk(a.field)
            thr = self._release(a.field)
            if not u < thr:
                self.goal_unsafe_waits += 1
                self._retry_at = t + cfg.goal_unsafe_retry_s
                detail = f"U(goal)={u:.2f} >= {thr:.3g}; next look in {cfg.goal_unsafe_retry_s:g} s"
                w0 = self.clock()
                target = None
                held = a.version == self._version  # a rescored the hold itself
                if cfg.retreat and held and a.person and not a.faults and self._hold_unsafe(a):
                    target = self._safe_target(a, self._hold_config())
                    detail += "; holding is unsafe: " + (
                        "escape to a safe configuration" if target is not None else "no safe one"
                    )
                self._log(t, self.state, self.state, Cause.GOAL_UNSAFE, detail)
                logger.info("t=%.2f goal unsafe: %s", t, detail)
                if target is not None:
                    self._start_replan(t, a, target=target, w0=w0)
                return
        self._start_replan(t, a)

    def _safe_target(self, a: _Assessment, start: NDArray) -> NDArray[np.float64] | None:
        """The nearest configuration the arm has been at that is safe to rest at, or None.

        Candidates: the trail of commanded configurations, the goals of the
        finished segments and the task's start; safe = ``U`` below the
        release threshold and clearance at least ``min_clearance_m +
        clearance_band_m`` against the whole forecast.
        """
        cand = [q for _, q in self._trail]
        cand += [np.asarray(seg.goal) for seg in self.segments[: self._segment]]
        cand.append(np.asarray(self.segments[0].nominal.start))
        qs = _dedupe(np.asarray(cand, dtype=np.float64), tol=1e-2)
        far = np.max(np.abs(qs - start), axis=1) > 0.05
        qs = qs[far]
        if not len(qs):
            return None
        u = np.asarray(a.field.total(qs), dtype=np.float64)
        clear_fn = getattr(a.field, "clearance", None)
        cl = np.full(len(qs), math.inf) if clear_fn is None else np.asarray(clear_fn(qs))
        need = self.config.min_clearance_m + self.config.clearance_band_m
        safe = np.flatnonzero((u < self._release(a.field)) & (cl >= need))
        if not len(safe):
            return None
        d = np.linalg.norm(qs[safe] - start, axis=1)
        return qs[safe[int(np.argmin(d))]]

    def _start_replan(
        self, t: float, a: _Assessment, *, target: NDArray | None = None, w0: float | None = None
    ) -> None:
        """Plan from the hold configuration to the segment's goal, or (``target``) an escape
        to a safe configuration; the result arrives ``plan`` seconds later."""
        cfg = self.config
        escape = target is not None
        goal = np.asarray(target if escape else self.segments[self._segment].goal, dtype=np.float64)
        start = self._hold_config()
        self._attempts += 1
        self._planner_calls += 1
        job = next(self._job_ids)
        self._plan_job = job
        what = "escape to a safe configuration, " if escape else ""
        self._set_state(
            t, MonitorState.REPLAN, Cause.REPLAN_STARTED, f"{what}attempt {self._attempts}"
        )
        w0 = self.clock() if w0 is None else w0
        try:
            raw = self.planner(
                start,
                goal,
                a.field,
                time_limit_s=cfg.planner_time_limit_s,
                seed=cfg.seed + self._planner_calls,
            )
            out = _normalise_plan(raw)
            edges = getattr(raw, "tree_edges", None)
            if edges is not None and len(edges):
                self.plan_trees.append((t, np.asarray(edges)))
            # Hook for injected faults: a result may say how long it "took" in sim time.
            forced = float(getattr(raw, "simulated_time_s", 0.0) or 0.0)
        except Exception as exc:  # a crashing planner is a planner failure: hold and retry
            logger.warning("planner raised %s: %s", type(exc).__name__, exc)
            out = PlanOutcome(False, False, "error", f"{type(exc).__name__}: {exc}", None, 0, 0)
            forced = 0.0
        wall = self.clock() - w0
        latency = max(cfg.latency.charge("plan", wall), forced)
        if (
            not escape
            and out.ok
            and out.path is not None
            and np.linalg.norm(out.path[-1] - goal) > 1e-6
        ):
            # The goal reached modulo 2π (a joint crossed the ±π seam): the next leg's nominal
            # starts at the goal itself, so this path cannot be committed. Hold and retry.
            off = np.round(out.path[-1] - goal, 3).tolist()
            out = PlanOutcome(
                False,
                False,
                "goal_offset",
                f"path ends at the goal + {off} rad (modulo 2π)",
                None,
                out.nodes_explored,
                out.nodes_used,
            )
        ctx = {
            "t_trigger": t,
            "forecast_ready": a.forecast_ready,
            "wall": wall,
            "latency": latency,
            "attempt": self._attempts,
            "escape": escape,
        }
        self._schedule(t + latency, lambda te: self._plan_ready(te, job, out, ctx))

    def _record(
        self,
        ctx: dict,
        out: PlanOutcome,
        *,
        t_ready: float,
        t_commit: float | None,
        timing_latency: float,
        duration: float,
        committed: bool,
        reason: str,
    ) -> None:
        length = 0.0
        if out.path is not None and len(out.path) > 1:
            length = float(np.linalg.norm(np.diff(out.path, axis=0), axis=1).sum())
        self.replans.append(
            ReplanRecord(
                t_trigger_s=ctx["t_trigger"],
                t_ready_s=t_ready,
                t_commit_s=t_commit,
                forecast_ready_s=ctx["forecast_ready"],
                status=out.status,
                reason=reason,
                plan_latency_s=ctx["latency"],
                plan_wall_s=ctx["wall"],
                timing_latency_s=timing_latency,
                nodes_explored=out.nodes_explored,
                nodes_used=out.nodes_used,
                path_length_rad=length,
                duration_s=duration,
                committed=committed,
                attempt=ctx["attempt"],
            )
        )

    def _fail_plan(self, t: float, cause: Cause, detail: str) -> None:
        self._retry_at = t + self.config.retry.delay_s(self._attempts)
        self._set_state(t, MonitorState.HOLD, cause, detail)

    def _plan_ready(self, t: float, job: int, out: PlanOutcome, ctx: dict) -> None:
        cfg = self.config
        if job != self._plan_job or self.state is not MonitorState.REPLAN:
            self._record(
                ctx,
                out,
                t_ready=t,
                t_commit=None,
                timing_latency=0.0,
                duration=0.0,
                committed=False,
                reason="superseded",
            )
            return
        if not out.ok:
            cause = Cause.PLANNER_TIMEOUT if out.timeout else Cause.PLANNER_FAILURE
            goal_unsafe = "goal" in out.status and "unsafe" in out.reason.lower()
            if goal_unsafe:
                cause = Cause.GOAL_UNSAFE
            self._record(
                ctx,
                out,
                t_ready=t,
                t_commit=None,
                timing_latency=0.0,
                duration=0.0,
                committed=False,
                reason=out.reason or out.status,
            )
            self._fail_plan(t, cause, f"{out.status}: {out.reason}")
            if goal_unsafe:
                self._retry_at = max(self._retry_at, t + cfg.goal_unsafe_retry_s)
            return
        w0 = self.clock()
        if ctx.get("escape"):
            self._escape_ready(t, out, ctx, w0)
            return
        traj, why = None, ""
        try:
            traj = self.timing(out.path)
        except Exception as exc:
            why = f"timing failed: {exc}"
        a = self._latest
        if traj is not None:
            start = max(t, self._chain[-1].t_end)
            ok, why, ctx["u_commit"], traj = self._verify_any_speed(traj, start, a)
            ctx["note"] = why if ok else ""
            if not ok:
                traj = None
                if self._try_escape(t, a, out, ctx, w0, why):
                    return
        t_lat = cfg.latency.charge("timing", self.clock() - w0)
        if traj is None:
            self._record(
                ctx,
                out,
                t_ready=t,
                t_commit=None,
                timing_latency=t_lat,
                duration=0.0,
                committed=False,
                reason=why,
            )
            self._fail_plan(t, Cause.PLAN_REJECTED, why)
            self._retry_at += t_lat
            return
        t_commit = t + t_lat + cfg.latency.actuation_s
        self._schedule(t_commit, lambda te: self._commit(te, job, out, ctx, traj, t, t_lat))

    def _escape_ready(self, t: float, out: PlanOutcome, ctx: dict, w0: float) -> None:
        """An escape plan to a safe configuration is ready: commit it as a retreat, or hold."""
        a = self._latest
        ok = (
            a is not None
            and a.field is not None
            and a.version == self._version
            and not a.faults
            and self._commit_retreat(t, a, out.path, "escape", "safe configuration", w0) is not None
        )
        if ok:
            t_start = self._chain[-1].t_start
            self._record(
                ctx,
                out,
                t_ready=t,
                t_commit=t_start,
                timing_latency=max(0.0, t_start - t - self.config.latency.actuation_s),
                duration=self._chain[-1].traj.duration_s,
                committed=True,
                reason="escape to a safe configuration committed as a retreat",
            )
            self._plan_job = None
            self._attempts = 0
            return
        why = "escape refused (not clearer than holding)" if a is not None else "no assessment"
        self._record(
            ctx,
            out,
            t_ready=t,
            t_commit=None,
            timing_latency=0.0,
            duration=0.0,
            committed=False,
            reason=why,
        )
        self._set_state(t, MonitorState.HOLD, Cause.PLAN_REJECTED, why)

    def _try_escape(
        self, t: float, a: _Assessment | None, out: PlanOutcome, ctx: dict, w0: float, why: str
    ) -> bool:
        """A plan refused at commit from a hold next to the person: use its escape ramp.

        The planner starts a plan from an unsafe configuration with edges of
        strictly decreasing risk (its escape rule). When the held prefix
        fails the commit rule itself (so no plan starting there can pass it:
        the person is at the stopped arm), that ramp, cut at its first point
        that is safe to rest at (:meth:`_escape_part`), is committed as a
        retreat if it passes the retreat rule (:meth:`_commit_retreat`); from
        there the next plan can be committed normally.
        """
        cfg = self.config
        if not (cfg.retreat and a is not None and a.field is not None and a.person):
            return False
        if a.version != self._version or a.faults or self._hold_committable(a):
            return False
        part = self._escape_part(a, out.path)
        if part is None:
            logger.info("t=%.2f no point of the refused plan is safe to rest at", t)
            return False
        if self._commit_retreat(t, a, part, "escape", "plan's escape", w0) is None:
            return False
        t_start = self._chain[-1].t_start
        self._record(
            ctx,
            out,
            t_ready=t,
            t_commit=t_start,
            timing_latency=max(0.0, t_start - t - cfg.latency.actuation_s),
            duration=self._chain[-1].traj.duration_s,
            committed=True,
            reason=f"escape part committed as a retreat ({why})",
        )
        self._plan_job = None
        self._attempts = 0
        return True

    def _commit(
        self,
        t: float,
        job: int,
        out: PlanOutcome,
        ctx: dict,
        traj: TimedTrajectory,
        t_ready: float,
        t_lat: float,
    ) -> None:
        cfg = self.config
        if job != self._plan_job or self.state is not MonitorState.REPLAN:
            self._record(
                ctx,
                out,
                t_ready=t_ready,
                t_commit=None,
                timing_latency=t_lat,
                duration=traj.duration_s,
                committed=False,
                reason="superseded",
            )
            return
        if self._active_faults or (
            cfg.ssm_enforce
            and self._latest is not None
            and self._latest.ssm is not None
            and not self._latest.ssm.margin_m >= cfg.ssm_resume_margin_m
        ):
            why = "fault active at commit: " + ", ".join(c.value for c in self._active_faults)
            self._record(
                ctx,
                out,
                t_ready=t_ready,
                t_commit=None,
                timing_latency=t_lat,
                duration=traj.duration_s,
                committed=False,
                reason=why,
            )
            self._fail_plan(t, Cause.PLAN_REJECTED, why)
            return
        start = max(t, self._chain[-1].t_end)
        self._set_chain([*self._chain, Motion(traj, start, "detour", self._segment)])
        self.committed_paths.append((t, np.asarray(out.path), "detour"))
        self._interrupted = None
        self._retreat_trail = []
        self._plan_job = None
        self._attempts = 0
        self._record(
            ctx,
            out,
            t_ready=t_ready,
            t_commit=t,
            timing_latency=t_lat,
            duration=traj.duration_s,
            committed=True,
            reason=out.reason,
        )
        self._set_state(
            t,
            MonitorState.AVOID,
            Cause.PLAN_COMMITTED,
            f"{len(out.path)} waypoints, {traj.duration_s:.2f} s, "
            f"latency {ctx['latency'] * 1e3:.0f} ms"
            + (f"; {ctx['note']}" if ctx.get("note") else ""),
        )
