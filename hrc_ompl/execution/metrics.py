"""Per-trial metrics of a closed-loop run, and their time series.

:func:`trial_metrics` turns a monitor's logs and a :class:`~.loop.LoopLog`
into a :class:`TrialResult`: safety (contact, links, minimum clearance, SSM
margin), reactivity (replans, planning latency, prediction-to-actuation,
nodes), productivity (task time against the person-free task, path length),
loop health (tick misses, loop rate) and the task outcome (``object_placed``,
``object_place_error_m``, filled in by :func:`~.trial.run_trial`).
:meth:`TrialResult.summary` is the
flat row a campaign writes; :meth:`TrialResult.to_dict` adds the event logs.

Latency definitions (s of sim time, charged by the monitor's latency model):

- ``plan_latency_*``: one planner call, start to result;
- ``pred_to_act_*``: every tick with a forecast, forecast ready -> that tick's
  decision at the drives (rescoring + decision + actuation delay): the loop's
  reaction path;
- ``reaction_latency_max_s``: the same, for the ticks that triggered a hold;
- ``replan_pred_to_act_*``: forecast that triggered a replan ready -> the
  replanned trajectory at the drives (includes planning and TOPP-RA).
"""

from __future__ import annotations

import json
import math
from dataclasses import asdict, dataclass, field, fields

import numpy as np
from numpy.typing import NDArray

from hrc_ompl.execution.events import STATE_CODE, Cause, MonitorState
from hrc_ompl.execution.loop import LoopLog
from hrc_ompl.execution.monitor import ExecutionMonitor

__all__ = ["TrialResult", "TrialSeries", "percentile", "trial_metrics"]


def percentile(values, q: float) -> float:
    """``q``-th percentile (0-100) of ``values``, NaN when empty."""
    v = np.asarray([x for x in values if x is not None and math.isfinite(x)], dtype=np.float64)
    return float(np.percentile(v, q)) if v.size else math.nan


@dataclass
class TrialSeries:
    """Time series at the tick rate (for plots): one entry per tick.

    ``clearance_m`` is the ground truth at the tick; ``risk`` the rescored
    prefix risk (NaN when not scored); ``state`` the integer code of
    :class:`~.events.MonitorState` (see :data:`~.events.STATE_CODE`).
    """

    t_s: NDArray[np.float64]
    clearance_m: NDArray[np.float64]
    risk: NDArray[np.float64]
    risk_current: NDArray[np.float64]
    state: NDArray[np.int64]
    ssm_margin_m: NDArray[np.float64]
    #: minimum predicted clearance of the rescored prefix (m, NaN when not scored)
    predicted_clearance_m: NDArray[np.float64] = field(default_factory=lambda: np.zeros(0))

    def to_dict(self) -> dict:
        return {k: np.asarray(v).tolist() for k, v in asdict(self).items()}


@dataclass
class TrialResult:
    """Everything measured in one trial (see the module docstring for the latency terms)."""

    scenario: str
    method: str
    seed: int
    completed: bool
    task_time_s: float
    nominal_task_time_s: float
    task_time_overhead: float
    contact: bool
    contact_links: tuple[str, ...]
    contact_time_s: float
    min_clearance_m: float
    replans: int
    replans_committed: int
    replan_failures: int
    holds: int
    hold_time_s: float
    protective_stops: int
    plan_latency_p50_s: float
    plan_latency_p95_s: float
    plan_latency_max_s: float
    pred_to_act_p50_s: float
    pred_to_act_p95_s: float
    pred_to_act_max_s: float
    reaction_latency_max_s: float
    replan_pred_to_act_p95_s: float
    nodes_explored_mean: float
    nodes_used_mean: float
    ssm_margin_min_m: float
    ssm_time_below_zero_s: float
    path_length_rad: float
    tool_path_length_m: float
    ticks: int
    tick_misses: int
    loop_rate_hz: float
    faults_detected: int
    sim_time_s: float
    wall_time_s: float = math.nan
    max_tracking_error_deg: float = math.nan
    #: fail-safe retreats (the held arm backed away from an approaching person)
    retreats: int = 0
    #: replans skipped because the task goal was unsafe (the arm waited instead)
    goal_unsafe_waits: int = 0
    #: ticks whose rescored prefix triggered on the clearance floor (not on U)
    clearance_triggers: int = 0
    #: the task object ended within ``TaskSpec.place_tolerance_m`` of the place
    #: target in a completed trial (False for a trial that ended early)
    object_placed: bool = False
    #: distance (m) of the object's centre from the place target at the end
    #: (NaN without a task object)
    object_place_error_m: float = math.nan
    nodes_explored: list[int] = field(default_factory=list)
    nodes_used: list[int] = field(default_factory=list)
    plan_latencies_s: list[float] = field(default_factory=list)
    transitions: list[dict] = field(default_factory=list)
    replan_records: list[dict] = field(default_factory=list)
    fault_records: list[dict] = field(default_factory=list)
    series: TrialSeries | None = None
    notes: list[str] = field(default_factory=list)
    #: the per-step loop log (not serialised)
    log: LoopLog | None = field(default=None, repr=False, compare=False)

    _LISTS = (
        "nodes_explored",
        "nodes_used",
        "plan_latencies_s",
        "transitions",
        "replan_records",
        "fault_records",
        "series",
        "notes",
        "log",
    )

    def summary(self) -> dict:
        """Flat scalar metrics (one campaign row); ``contact_links`` joined with ``+``."""
        out = {}
        for f in fields(self):
            if f.name in self._LISTS:
                continue
            v = getattr(self, f.name)
            out[f.name] = "+".join(v) if f.name == "contact_links" else v
        return out

    def to_dict(self) -> dict:
        """Summary plus the event logs, per-replan lists and the time series (JSON-ready)."""
        d = self.summary()
        d["contact_links"] = list(self.contact_links)
        for k in (
            "nodes_explored",
            "nodes_used",
            "plan_latencies_s",
            "transitions",
            "replan_records",
            "fault_records",
            "notes",
        ):
            d[k] = getattr(self, k)
        d["series"] = None if self.series is None else self.series.to_dict()
        return d

    def to_json(self, **kwargs) -> str:
        return json.dumps(_jsonable(self.to_dict()), **kwargs)


def _jsonable(x):
    if isinstance(x, dict):
        return {k: _jsonable(v) for k, v in x.items()}
    if isinstance(x, (list, tuple)):
        return [_jsonable(v) for v in x]
    if isinstance(x, (np.floating, float)):
        v = float(x)
        return v if math.isfinite(v) else None
    if isinstance(x, np.integer):
        return int(x)
    if isinstance(x, np.bool_):
        return bool(x)
    return x


def _state_time(monitor: ExecutionMonitor, t_end: float, states: set[MonitorState]) -> float:
    total, since = 0.0, None
    for tr in monitor.transitions:
        if tr.dst in states and since is None:
            since = tr.t_s
        elif tr.dst not in states and since is not None:
            total += tr.t_s - since
            since = None
    if since is not None:
        total += max(0.0, t_end - since)
    return total


def trial_metrics(
    monitor: ExecutionMonitor,
    log: LoopLog,
    *,
    robot,
    nominal_task_time_s: float,
    scenario: str = "",
    method: str = "",
    seed: int = 0,
    wall_time_s: float = math.nan,
) -> TrialResult:
    """Collect a :class:`TrialResult` from a finished run."""
    t_end = float(log.t_s[-1]) if len(log.t_s) else 0.0
    completed = monitor.done_time_s is not None
    task_time = float(monitor.done_time_s) if completed else math.nan
    recs = monitor.replans
    lat = [r.plan_latency_s for r in recs]
    replan_p2a = [r.pred_to_actuation_s for r in recs if r.committed]
    ticks = monitor.ticks
    misses = sum(1 for tk in ticks if tk.missed)
    holds = sum(
        1
        for tr in monitor.transitions
        if tr.dst is MonitorState.HOLD and tr.src in (MonitorState.NOMINAL, MonitorState.AVOID)
    )
    hold_time = _state_time(monitor, t_end, {MonitorState.HOLD, MonitorState.REPLAN})
    margins = np.array([tk.ssm_margin_m for tk in ticks], dtype=np.float64)
    fin = np.isfinite(margins)
    ssm_min = float(margins[fin].min()) if fin.any() else math.nan
    below = float(np.count_nonzero(margins[fin] < 0.0)) * monitor.config.tick_s
    dq = np.diff(log.q, axis=0) if len(log.q) > 1 else np.zeros((0, 6))
    path_len = float(np.linalg.norm(dq, axis=1).sum())
    tool_len = math.nan
    if len(log.q) > 1:
        stride = max(1, int(round(0.02 / log.dt_s)))
        tp = robot.tool_pose(log.q[::stride])[:, :3, 3]
        tool_len = float(np.linalg.norm(np.diff(tp, axis=0), axis=1).sum())
    clearance = log.clearance_m
    min_cl = float(np.min(clearance)) if len(clearance) else math.inf
    sample = {round(float(t) / log.dt_s): i for i, t in enumerate(log.t_s)}
    t_ticks = np.array([tk.t_s for tk in ticks])
    cl_ticks = np.array(
        [
            clearance[sample[round(t / log.dt_s)]] if round(t / log.dt_s) in sample else math.nan
            for t in t_ticks
        ]
    )
    series = TrialSeries(
        t_s=t_ticks,
        clearance_m=cl_ticks,
        risk=np.array([tk.risk for tk in ticks]),
        risk_current=np.array([tk.risk_current for tk in ticks]),
        state=np.array([STATE_CODE[tk.state] for tk in ticks], dtype=np.int64),
        ssm_margin_m=margins,
        predicted_clearance_m=np.array([tk.clearance_m for tk in ticks], dtype=np.float64),
    )
    nominal = float(nominal_task_time_s)
    overhead = task_time / nominal - 1.0 if completed and nominal > 0 else math.nan
    run_ticks = len(ticks) - misses
    return TrialResult(
        scenario=scenario,
        method=method,
        seed=int(seed),
        completed=completed,
        task_time_s=task_time,
        nominal_task_time_s=nominal,
        task_time_overhead=overhead,
        contact=bool(log.contact_steps > 0),
        contact_links=log.contact_links,
        contact_time_s=log.contact_steps * log.dt_s,
        min_clearance_m=min_cl,
        replans=len(recs),
        replans_committed=sum(1 for r in recs if r.committed),
        replan_failures=sum(1 for r in recs if not r.committed),
        holds=holds,
        hold_time_s=hold_time,
        protective_stops=monitor.protective_stops,
        plan_latency_p50_s=percentile(lat, 50),
        plan_latency_p95_s=percentile(lat, 95),
        plan_latency_max_s=max(lat) if lat else math.nan,
        pred_to_act_p50_s=percentile(monitor.tick_latencies_s, 50),
        pred_to_act_p95_s=percentile(monitor.tick_latencies_s, 95),
        pred_to_act_max_s=max(monitor.tick_latencies_s) if monitor.tick_latencies_s else math.nan,
        reaction_latency_max_s=max(monitor.reaction_latencies_s)
        if monitor.reaction_latencies_s
        else math.nan,
        replan_pred_to_act_p95_s=percentile(replan_p2a, 95),
        nodes_explored_mean=float(np.mean([r.nodes_explored for r in recs])) if recs else math.nan,
        nodes_used_mean=float(np.mean([r.nodes_used for r in recs])) if recs else math.nan,
        ssm_margin_min_m=ssm_min,
        ssm_time_below_zero_s=below,
        path_length_rad=path_len,
        tool_path_length_m=tool_len,
        ticks=len(ticks),
        tick_misses=misses,
        loop_rate_hz=run_ticks / t_end if t_end > 0 else math.nan,
        faults_detected=sum(1 for f in monitor.faults if f.active),
        sim_time_s=t_end,
        wall_time_s=float(wall_time_s),
        retreats=int(getattr(monitor, "retreats", 0)),
        goal_unsafe_waits=int(getattr(monitor, "goal_unsafe_waits", 0)),
        clearance_triggers=sum(1 for tr in monitor.transitions if tr.cause is Cause.CLEARANCE),
        nodes_explored=[r.nodes_explored for r in recs],
        nodes_used=[r.nodes_used for r in recs],
        plan_latencies_s=lat,
        transitions=[tr.to_dict() for tr in monitor.transitions],
        replan_records=[r.to_dict() for r in recs],
        fault_records=[f.to_dict() for f in monitor.faults],
        series=series,
        log=log,
    )
