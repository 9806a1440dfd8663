"""Monitor states and the records the monitor logs (transitions, faults, replans, ticks).

Every state change is a :class:`Transition` with a :class:`Cause`; every
planner call is a :class:`ReplanRecord`; every fault onset and clearance is a
:class:`FaultRecord`. Together they are the monitor's audit trail: a trial
can be explained from them alone.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass
from enum import StrEnum

__all__ = ["Cause", "FaultRecord", "MonitorState", "ReplanRecord", "TickRecord", "Transition"]


class MonitorState(StrEnum):
    """States of the execution monitor.

    NOMINAL: following the nominal (person-free) path.
    HOLD: decelerating or at rest because of risk, a fault or an SSM stop.
    REPLAN: at rest (or stopping) while the planner runs.
    AVOID: following a replanned detour.
    DONE: the task is finished.
    """

    NOMINAL = "nominal"
    HOLD = "hold"
    REPLAN = "replan"
    AVOID = "avoid"
    DONE = "done"


#: Integer code of each state for plots and time series.
STATE_CODE: dict[MonitorState, int] = {s: i for i, s in enumerate(MonitorState)}


class Cause(StrEnum):
    """Why a transition or fault happened."""

    START = "start"
    RISK = "risk above tau"
    STALE_PERCEPTION = "stale perception"
    FROZEN_PERCEPTION = "frozen perception"
    IMPLAUSIBLE_JUMP = "implausible skeleton jump"
    NO_PERSON = "no person observed"
    INVALID_FORECAST = "invalid forecast"
    SSM_STOP = "ssm protective stop"
    SSM_CLEARED = "ssm margin restored"
    REPLAN_STARTED = "replan started"
    PLANNER_FAILURE = "planner failure"
    PLANNER_TIMEOUT = "planner timeout"
    PLAN_REJECTED = "plan rejected at commit"
    CLEARANCE = "predicted clearance below floor"
    GOAL_UNSAFE = "goal unsafe"
    RETREAT = "retreat"
    PLAN_COMMITTED = "plan committed"
    RISK_CLEARED = "risk cleared"
    REJOIN_NOMINAL = "rejoin nominal"
    SEGMENT_DONE = "segment done"
    TASK_DONE = "task done"


@dataclass(frozen=True)
class Transition:
    """One state change at simulated time ``t_s`` (s)."""

    t_s: float
    src: MonitorState
    dst: MonitorState
    cause: Cause
    detail: str = ""

    def to_dict(self) -> dict:
        return {
            "t_s": self.t_s,
            "src": self.src.value,
            "dst": self.dst.value,
            "cause": self.cause.value,
            "detail": self.detail,
        }


@dataclass(frozen=True)
class FaultRecord:
    """A fault became active (``active=True``) or cleared at ``t_s``."""

    t_s: float
    cause: Cause
    active: bool
    detail: str = ""

    def to_dict(self) -> dict:
        return {
            "t_s": self.t_s,
            "cause": self.cause.value,
            "active": self.active,
            "detail": self.detail,
        }


@dataclass(frozen=True)
class ReplanRecord:
    """One planner attempt, from trigger to commit (or rejection).

    Attributes
    ----------
    t_trigger_s : float
        Sim time the planner started (s).
    t_ready_s : float
        Sim time its result was available (``t_trigger_s + plan_latency_s``).
    t_commit_s : float or None
        Sim time the new trajectory reached the drives (None if not committed).
    forecast_ready_s : float
        Sim time the forecast that triggered the replan was ready.
    status, reason : str
        The planner's status and reason (or the monitor's reason for rejecting).
    plan_latency_s, plan_wall_s : float
        Charged and measured planner time (s).
    timing_latency_s : float
        Charged TOPP-RA + verification time (s).
    nodes_explored, nodes_used : int
    path_length_rad : float
        Joint-space length of the returned path (0 on failure).
    duration_s : float
        Duration of the timed trajectory (0 on failure).
    committed : bool
    attempt : int
        Consecutive attempt number for this hold (1 = first).
    """

    t_trigger_s: float
    t_ready_s: float
    t_commit_s: float | None
    forecast_ready_s: float
    status: str
    reason: str
    plan_latency_s: float
    plan_wall_s: float
    timing_latency_s: float
    nodes_explored: int
    nodes_used: int
    path_length_rad: float
    duration_s: float
    committed: bool
    attempt: int

    @property
    def pred_to_actuation_s(self) -> float | None:
        """Forecast ready -> replanned trajectory at the drives (s), None if not committed."""
        if self.t_commit_s is None:
            return None
        return self.t_commit_s - self.forecast_ready_s

    def to_dict(self) -> dict:
        d = asdict(self)
        d["pred_to_actuation_s"] = self.pred_to_actuation_s
        return d


@dataclass(frozen=True)
class TickRecord:
    """What one 10 Hz tick saw and decided (the time series of a trial).

    ``risk`` is the rescored risk of the active motion's 1 s prefix (NaN when
    not scored, +inf when the person is unknown); ``risk_current`` the risk of
    holding the current pose; ``ssm_margin_m`` separation minus the
    protective separation distance (NaN without a person).
    """

    t_s: float
    state: MonitorState
    risk: float
    risk_current: float
    ssm_margin_m: float
    obs_age_s: float
    compute_s: float
    missed: bool = False
    #: minimum predicted clearance (m) of the rescored prefix (NaN when not scored)
    clearance_m: float = float("nan")
    #: its minimum margin above the floor ``min_clearance_m + d_stop`` (m)
    clearance_margin_m: float = float("nan")
