"""Run a campaign: one closed-loop trial per (scenario, method, seed, τ, d_th, fault), resumably.

:class:`TrialSpec` is one trial as plain data (it pickles to a spawned
process or a Ray worker). :func:`execute_trial` runs it in the digital twin
and returns the CSV row (every metric of
:class:`~hrc_ompl.execution.metrics.TrialResult` plus the campaign's own,
:data:`CAMPAIGN_COLUMNS`) and a detail record (time series, replans, events).
:func:`run_campaign` runs the trials that are not finished yet, in parallel
local processes (``concurrent.futures`` with a *spawn* context) or as Ray
tasks, and appends each row to ``trials.csv`` the moment its trial ends.

Resumability: a trial is identified by :attr:`TrialSpec.trial_id` (scenario
name and definition hash, method, fault set, τ, d_th, plant, latency mode,
seed). Its detail file is written first (write to a temporary name, then an
atomic rename), then its row is appended with one ``write`` of a whole line,
flushed and fsync'ed. Rerunning with the same folder skips every trial that
has an ``ok`` row; a torn last line from a killed run is cut off. Nothing
that finished is lost or redone.

Reproducibility: with ``latency="fixed"`` the monitor charges fixed compute
times (:class:`~hrc_ompl.execution.config.LatencyModel`), so a trial's
outcome depends only on its spec (the A-RRT* node budget bounds the planner;
a planner call that hits its wall-clock limit first is the one exception),
and local and Ray runs give identical rows except the measured wall-clock
columns (:data:`WALL_CLOCK_COLUMNS`). With the default
``latency="measured"`` the measured compute time of every forecast,
rescoring and planner call is charged to simulated time, which is what the
latency targets are about; outcomes then vary slightly with machine load.
"""

from __future__ import annotations

import csv
import io
import json
import logging
import math
import os
import time
import traceback
from collections.abc import Callable, Iterable, Sequence
from dataclasses import dataclass, fields
from pathlib import Path
from typing import Any

import numpy as np

from hrc_ompl.errors import InputError, OptionalDependencyError

logger = logging.getLogger(__name__)

__all__ = [
    "CAMPAIGN_COLUMNS",
    "DEFAULT_D_TH_M",
    "DEFAULT_TAU",
    "WALL_CLOCK_COLUMNS",
    "CampaignStore",
    "TrialSpec",
    "columns",
    "execute_trial",
    "file_stem",
    "run_campaign",
]

#: Paper defaults of the two sensitivity knobs.
DEFAULT_TAU = 20.0
DEFAULT_D_TH_M = 0.6

#: Columns the campaign adds to the trial metrics (in CSV order).
CAMPAIGN_COLUMNS: tuple[str, ...] = (
    "trial_id",
    "status",
    "error",
    "group",
    "scenario",
    "scenario_hash",
    "method",
    "fault",
    "seed",
    "tau",
    "d_th_m",
    "plant",
    "latency_mode",
    "clearance_target_m",
    "person_intrusion",
    "person_intrusion_state_rule",
    "breach_states",
    "breach_arm_closing_max_mps",
    "breach_person_approach_max_mps",
    "clearance_ok",
    "missed_hazard",
    "contact_while_moving",
    "breach_s",
    "breach_moving_s",
    "intervened",
    "plan_calls",
    "plan_wall_p50_s",
    "plan_wall_p95_s",
    "fault_holds",
    "fault_hold_s",
    "fault_detected",
    "time_to_recover_s",
    "faults_injected",
    "params",
)

#: Columns that hold measured wall-clock values (differ between runs on any backend).
WALL_CLOCK_COLUMNS: tuple[str, ...] = (
    "wall_time_s",
    "plan_wall_p50_s",
    "plan_wall_p95_s",
    "worker_pid",
)

#: Monitor causes that count as fault-protective holds.
FAULT_CAUSES = frozenset(
    {
        "stale perception",
        "frozen perception",
        "implausible skeleton jump",
        "no person observed",
        "invalid forecast",
        "planner failure",
        "planner timeout",
        "plan rejected at commit",
    }
)
#: A joint speed above this (rad/s) means the arm is moving (the old, state-based rule).
MOVING_RAD_S = 0.02
#: A breach step is the arm's doing when the arm's own motion over the step closed
#: the distance to the person faster than this (m/s); 1 cm/s is far above the
#: twin's tracking jitter at rest and far below any commanded motion.
ARM_CLOSING_MPS = 0.01
#: Monitor states in which the arm is being stopped (decelerating to a hold).
STOPPING_LABELS = ("hold", "replan")


def metric_columns() -> tuple[str, ...]:
    """The scalar fields of :class:`TrialResult` (its ``summary()`` keys), in declaration order."""
    from hrc_ompl.execution.metrics import TrialResult

    skip = set(TrialResult._LISTS) | {"scenario", "method", "seed"}
    return tuple(f.name for f in fields(TrialResult) if f.name not in skip)


def columns() -> tuple[str, ...]:
    """All CSV columns: the campaign's, then the trial metrics, then the worker id."""
    return (*CAMPAIGN_COLUMNS, *metric_columns(), "worker_pid")


@dataclass(frozen=True)
class TrialSpec:
    """One trial of a campaign (plain, picklable data).

    Attributes
    ----------
    scenario : ScenarioSpec
    method : str
        One of :data:`hrc_ompl.execution.methods.METHODS`.
    seed : int
        Trial seed: fixes the person (scenario draw), noise, faults and planner seeds.
    tau, d_th_m : float
        APF threshold and influence distance (m).
    fault : str
        Fault set (:data:`~hrc_ompl.campaign.faults.FAULT_SETS`) or ``"none"``.
    plant : {"twin", "kinematic"}
    latency : {"measured", "fixed"}
        The monitor's latency model (see the module docstring).
    clearance_target_m : float
        Clearance (m) below which a moment counts as a breach.
    group : str
        Why the trial was asked for (``main``, ``sweep``, ``faults``); a label
        only, not part of the identity (a sweep point equal to a main trial reuses it).
    """

    scenario: Any
    method: str
    seed: int
    tau: float = DEFAULT_TAU
    d_th_m: float = DEFAULT_D_TH_M
    fault: str = "none"
    plant: str = "twin"
    latency: str = "measured"
    clearance_target_m: float = 0.25
    group: str = "main"

    @property
    def trial_id(self) -> str:
        s = self.scenario
        return (
            f"{s.name}@{s.digest()}|{self.method}|{self.fault}|tau={self.tau:g}|"
            f"dth={self.d_th_m:g}|{self.plant}|{self.latency}|seed={int(self.seed)}"
        )

    @property
    def file_stem(self) -> str:
        """A file-system-safe name for this trial's detail file."""
        return file_stem(self.trial_id)


def file_stem(trial_id: str) -> str:
    """The detail file name (without ``.json``) of a trial id."""
    return "".join(c if c.isalnum() or c in "-_.=@" else "_" for c in trial_id)


# -------------------------------------------------------------------- worker

_CACHE: dict[str, Any] = {}


def _init_worker() -> None:
    """One thread per process for torch/BLAS (workers = cores; oversubscription costs 10-25x)."""
    if _CACHE.get("init"):
        return
    for var in ("OMP_NUM_THREADS", "MKL_NUM_THREADS", "OPENBLAS_NUM_THREADS"):
        os.environ.setdefault(var, "1")
    try:
        import torch

        torch.set_num_threads(1)
    except Exception:  # torch missing or already initialised elsewhere
        pass
    _CACHE["init"] = True


def _robot_and_checker():
    if "robot" not in _CACHE:
        from hrc_ompl.robot import CollisionChecker, UR16e, Workcell

        robot = UR16e()
        _CACHE["robot"] = robot
        _CACHE["checker"] = CollisionChecker(robot, Workcell())
    return _CACHE["robot"], _CACHE["checker"]


def _predictor(name: str, horizon: int):
    key = f"predictor:{name}:{horizon}"
    if key not in _CACHE:
        from hrc_ompl.execution.parts import resolve_predictor

        _CACHE[key] = resolve_predictor(name, horizon)
    return _CACHE[key]


def _warm_up(config: Any, predictor: Any) -> None:
    """Run each lazily-initialised part once before the first trial of a process.

    Under the ``measured`` latency model the first forecast (torch start-up),
    the first risk evaluation (numba kernels loaded from the cache) and the
    first planner call (OMPL import) would otherwise be charged to the first
    trial's simulated time as a multi-second stall. A real controller is
    warmed up before it starts; so is every campaign worker.
    """
    key = f"warm:{config.monitor.predictor}:{config.monitor.use_prediction}"
    if _CACHE.get(key):
        return
    from hrc_ompl.human import neutral_pose
    from hrc_ompl.risk import RiskField

    robot, checker = _robot_and_checker()
    h = config.monitor.horizon_steps
    hist = np.repeat(neutral_pose((1.2, 0.0), yaw=np.pi)[None], config.monitor.history_frames, 0)
    hist = hist + np.linspace(0.0, 0.05, len(hist))[:, None, None]
    if predictor is not None:
        try:
            predictor.predict(hist, None)
        except Exception as exc:  # the trial will meet (and log) the same problem
            logger.debug("warm-up forecast failed: %s", exc)
    field = RiskField(robot, np.repeat(hist[-1][None], h + 1, 0), config=config.risk_config)
    q = np.zeros((4, 6))
    field.total(q)
    field.at_steps(q, np.zeros(4, dtype=np.int64))
    checker.in_collision(q)
    if config.monitor.replan or config.monitor.nominal_around_person:
        try:
            from hrc_ompl.planners import plan_joint_path

            plan_joint_path(q[0] + 0.1, q[0] + 0.2, field, checker, time_limit_s=0.2, seed=0)
        except Exception as exc:
            logger.debug("warm-up plan failed: %s", exc)
    _CACHE[key] = True


def build_trial(spec: TrialSpec) -> tuple[Any, Any, tuple]:
    """``(TrialConfig, ScenarioInstance, faults)`` of ``spec``."""
    from hrc_ompl.campaign.faults import Phantom, PhantomInjector, make_faults
    from hrc_ompl.campaign.methods import build_configs
    from hrc_ompl.execution.sensing import PerceptionConfig
    from hrc_ompl.execution.trial import TrialConfig

    sc = spec.scenario
    inst = sc.instance(spec.seed)
    mcfg, rcfg = build_configs(spec.method, tau=spec.tau, d_th_m=spec.d_th_m, latency=spec.latency)
    faults = tuple(sc.faults) + make_faults(spec.fault, inst, spec.seed)
    estimator = inst.estimator()
    if any(isinstance(f, Phantom) for f in faults):
        estimator = PhantomInjector(
            estimator,
            faults,
            noise_m=sc.perception.noise_m,
            seed=np.random.default_rng([int(spec.seed), 13]),
        )
    config = TrialConfig(
        scenario=sc.name,
        method=spec.method,
        monitor=mcfg,
        person=inst.clip,
        person_start_s=inst.person_start_s,
        perception=PerceptionConfig(
            noise_m=sc.perception.noise_m, latency_s=sc.perception.latency_s
        ),
        faults=faults,
        task=sc.task,
        plant=spec.plant,
        t_max_s=float(sc.t_max_s),
        risk_config=rcfg,
        estimator=estimator,
    )
    return config, inst, faults


def _state_at(transitions: list[dict], ts: np.ndarray) -> np.ndarray:
    """Monitor state (``dst`` of the latest transition) at each time of ``ts``."""
    return _labels_at(transitions, ts, retreats=False)


def _labels_at(transitions: list[dict], ts: np.ndarray, *, retreats: bool = True) -> np.ndarray:
    """Monitor state at each time of ``ts``; ``"retreat"`` for a hold with a retreat under way."""
    times = np.array([tr["t_s"] for tr in transitions], dtype=np.float64)
    labels = []
    for tr in transitions:
        lab = str(tr["dst"])
        if retreats and tr.get("cause") == "retreat":
            lab = "hold" if str(tr.get("detail", "")).startswith("retreat stopped") else "retreat"
        labels.append(lab)
    dsts = np.array(labels, dtype=object)
    idx = np.searchsorted(times, ts + 1e-9, side="right") - 1
    if not len(dsts):
        return np.full(len(ts), "nominal", dtype=object)
    return np.where(idx >= 0, dsts[np.clip(idx, 0, None)], "nominal")


def _carried_object(log: Any) -> tuple[float, float, np.ndarray, np.ndarray] | None:
    """``(t_grasp, t_release, flange->object (4, 4), half size (3,))`` of the carried object."""
    g = (log.extra or {}).get("gripper") or {}
    size = (log.extra or {}).get("object_size_m")
    if g.get("grasp_time_s") is None or g.get("grasp_offset") is None or size is None:
        return None
    t1 = g.get("release_time_s")
    return (
        float(g["grasp_time_s"]),
        math.inf if t1 is None else float(t1),
        np.asarray(g["grasp_offset"], dtype=np.float64),
        np.asarray(size, dtype=np.float64) / 2.0,
    )


def exact_clearance(
    robot: Any,
    q: np.ndarray,
    poses: np.ndarray,
    *,
    human: Any = None,
    carried: np.ndarray | None = None,
    obj: tuple | None = None,
) -> np.ndarray:
    """Exact signed clearance (m) of arm configurations to person poses, pairwise by row.

    The twin's ground-truth geometry: the robot's capsules against the
    person's 15 capsules (closest pair), and the carried task object (an
    oriented box rigid on the flange) where ``carried`` is True.

    Parameters
    ----------
    robot : UR16e-like
    q : (N, 6) joint positions (rad).
    poses : (N, 15, 3) person skeletons (m, world); a row with NaN gives ``+inf``.
    human : HumanModel, optional (default ``HumanModel()``, the twin's).
    carried : (N,) bool, optional
        Rows at which the object rides on the flange (needs ``obj``).
    obj : tuple, optional
        ``(t0, t1, flange->object (4, 4), half size (3,))`` (see :func:`_carried_object`).

    Returns
    -------
    (N,) float array
    """
    from hrc_ompl.human import HumanModel
    from hrc_ompl.twin._kernels import box_capsule_distances, closest_capsule_pair

    human = human or HumanModel()
    q = np.asarray(q, dtype=np.float64).reshape(-1, 6)
    poses = np.asarray(poses, dtype=np.float64).reshape(-1, 15, 3)
    if len(q) != len(poses):
        raise InputError(f"q and poses must have the same length, got {len(q)} and {len(poses)}")
    out = np.full(len(q), math.inf)
    if not len(q):
        return out
    caps = np.ascontiguousarray(robot.capsules(q), dtype=np.float64)
    rr = np.ascontiguousarray(robot.capsule_radii, dtype=np.float64)
    segs, radii = human.capsules(poses)
    tools = robot.tool_pose(q) if carried is not None and obj is not None else None
    for i in range(len(q)):
        if not np.all(np.isfinite(segs[i])):
            continue
        hs = np.ascontiguousarray(segs[i])
        hr = np.ascontiguousarray(radii[i])
        d = float(closest_capsule_pair(caps[i], rr, hs, hr)[0])
        if tools is not None and carried[i]:
            db, _ = box_capsule_distances(np.ascontiguousarray(tools[i] @ obj[2]), obj[3], hs, hr)
            d = min(d, float(np.min(db)))
        out[i] = d
    return out


def breach_attribution(
    log: Any,
    transitions: list[dict],
    clearance_target_m: float,
    *,
    robot: Any = None,
    human: Any = None,
) -> dict[str, Any]:
    """Who closed the distance at each breach step: the arm's motion or the person's.

    A *breach step* is a logged physics step ``k >= 1`` whose ground-truth
    clearance is below ``clearance_target_m``. The change of clearance over
    the step that led to it splits exactly into the arm's part (the arm moved,
    the person held still) and the person's::

        arm    = d(q_k,   P_{k-1}) - d(q_{k-1}, P_{k-1})
        person = d(q_k,   P_k)     - d(q_k,     P_{k-1})

    with the exact capsule (and carried-object) distance ``d``
    (:func:`exact_clearance`). The step is the arm's doing when the arm's
    closing speed ``-arm / dt`` exceeds :data:`ARM_CLOSING_MPS` (a retreat or
    detour that swings a link closer counts against the arm), except in the
    arm's *stopping envelope*: a step of a stop (HOLD/REPLAN, arm being held)
    that began before the step's breach window did — the remaining motion is
    the stopping distance, and the person walked into it. Without
    the person's pose in the log (``log.person`` None) a breach step counts
    against the arm whenever the arm moves (conservative).

    Returns
    -------
    dict
        ``breach (S,) bool``, ``arm_fault (S,) bool`` (breach steps that are
        the arm's doing), ``arm_closing_mps`` and ``person_approach_mps``
        ``(S,)`` (NaN off breach steps), ``labels (S,)`` monitor state per step
        (``retreat`` for a hold with a retreat under way), ``state_rule_fault
        (S,) bool`` (the old rule: moving under a NOMINAL/AVOID command).
    """
    dt = float(log.dt_s)
    ts = np.asarray(log.t_s, dtype=np.float64)
    q = np.asarray(log.q, dtype=np.float64)
    cl = np.asarray(log.clearance_m, dtype=np.float64)
    n = len(ts)
    breach = cl < clearance_target_m
    qd = np.gradient(q, dt, axis=0) if n > 1 else np.zeros_like(q)
    moving = np.max(np.abs(qd), axis=1) > MOVING_RAD_S
    states = _state_at(transitions, ts)
    state_rule_fault = breach & moving & np.isin(states, ["nominal", "avoid"])
    arm = np.full(n, math.nan)
    person = np.full(n, math.nan)
    ks = np.flatnonzero(breach)
    ks = ks[ks >= 1]
    poses = getattr(log, "person", None)
    if poses is not None and len(ks):
        if robot is None:
            robot = _robot_and_checker()[0]
        poses = np.asarray(poses, dtype=np.float64)
        obj = _carried_object(log)
        carried = None
        if obj is not None:
            t_prev = ts[ks - 1]
            carried = (t_prev > obj[0] - 1e-9) & (t_prev < obj[1] + 1e-9)
            carried = np.concatenate([carried, carried, carried])
        qq = np.concatenate([q[ks - 1], q[ks], q[ks]])
        pp = np.concatenate([poses[ks - 1], poses[ks - 1], poses[ks]])
        d = exact_clearance(robot, qq, pp, human=human, carried=carried, obj=obj)
        d0, d_arm, d1 = np.split(d, 3)
        with np.errstate(invalid="ignore"):
            arm[ks] = (d0 - d_arm) / dt  # closing speed of the arm's motion (m/s)
            person[ks] = (d_arm - d1) / dt  # approach speed of the person's motion (m/s)
        arm_fault = np.zeros(n, dtype=bool)
        arm_fault[ks] = np.nan_to_num(arm[ks], nan=0.0) > ARM_CLOSING_MPS
    else:
        arm_fault = breach & moving
    labels = _labels_at(transitions, ts)
    # the person walked into the arm's stopping envelope: the arm was already being
    # stopped (a hold, or a replan with the arm held) when this breach window began,
    # so its remaining motion is its stopping distance, not a motion it chose
    envelope = _stopping_envelope(breach, labels)
    arm_fault &= ~envelope
    return {
        "breach": breach,
        "arm_fault": arm_fault,
        "stopping_envelope": envelope,
        "arm_closing_mps": arm,
        "person_approach_mps": person,
        "labels": labels,
        "state_rule_fault": state_rule_fault,
    }


def _stopping_envelope(breach: np.ndarray, labels: np.ndarray) -> np.ndarray:
    """Breach steps inside a stop that began before their breach window (``(S,)`` bool).

    A breach window is a run of consecutive breach steps; a stop is a run of
    :data:`STOPPING_LABELS` states. A step is in the stopping envelope when
    it is stopping and its stop started strictly before its window did.
    """
    n = len(breach)
    out = np.zeros(n, dtype=bool)
    stopping = np.isin(labels, STOPPING_LABELS)
    stop_start = -1
    window_start = -1
    for k in range(n):
        if stopping[k] and (k == 0 or not stopping[k - 1]):
            stop_start = k
        if breach[k]:
            if k == 0 or not breach[k - 1]:
                window_start = k
            out[k] = bool(stopping[k]) and stop_start < window_start
    return out


def _nanmax(x: np.ndarray) -> float:
    x = x[np.isfinite(x)]
    return float(x.max()) if x.size else math.nan


def outcome_metrics(
    result: Any, faults: Sequence[Any], clearance_target_m: float, *, robot: Any = None
) -> dict:
    """The campaign's derived metrics of one finished trial (see :data:`CAMPAIGN_COLUMNS`).

    *Breach*: a physics step with ground-truth clearance below
    ``clearance_target_m``. A breach step is the arm's doing when the arm's
    own motion closed the distance to the person over that step (closing
    speed above :data:`ARM_CLOSING_MPS`, see :func:`breach_attribution`)
    outside a stop issued before the breach; otherwise the person closed it
    (they walked or reached into the arm's stopping envelope by themselves).
    ``person_intrusion`` marks a trial with breaches none of which is the
    arm's doing; such trials are reported separately. ``missed_hazard``: any
    breach step that is the arm's doing. ``person_intrusion_state_rule``: the
    earlier rule (every breach with the arm at rest or not under a
    NOMINAL/AVOID command), kept for comparison. ``breach_states``: the
    monitor states seen at breach steps; ``breach_arm_closing_max_mps`` and
    ``breach_person_approach_max_mps``: the largest closing speeds (m/s) of
    the arm's and of the person's motion over the breach steps.
    """
    from hrc_ompl.campaign.faults import fault_windows

    log = result.log
    out: dict[str, Any] = {}
    if log is not None and len(log.t_s):
        dt = float(log.dt_s)
        att = breach_attribution(log, result.transitions, clearance_target_m, robot=robot)
        cl = np.asarray(log.clearance_m)
        breach, at_fault = att["breach"], att["arm_fault"]
        out["breach_s"] = float(np.count_nonzero(breach) * dt)
        out["breach_moving_s"] = float(np.count_nonzero(at_fault) * dt)
        out["contact_while_moving"] = bool(np.any(at_fault & (cl <= 0.0)))
        out["person_intrusion"] = bool(breach.any() and not at_fault.any())
        out["person_intrusion_state_rule"] = bool(
            breach.any() and not att["state_rule_fault"].any()
        )
        out["breach_states"] = "+".join(dict.fromkeys(att["labels"][breach].tolist()))
        out["breach_arm_closing_max_mps"] = _nanmax(att["arm_closing_mps"][breach])
        out["breach_person_approach_max_mps"] = _nanmax(att["person_approach_mps"][breach])
    else:
        out.update(breach_s=math.nan, breach_moving_s=math.nan, contact_while_moving=False,
                   person_intrusion=False, person_intrusion_state_rule=False, breach_states="",
                   breach_arm_closing_max_mps=math.nan,
                   breach_person_approach_max_mps=math.nan)  # fmt: skip
    out["missed_hazard"] = bool(out["breach_moving_s"] > 0 or out["contact_while_moving"])
    out["clearance_ok"] = not out["missed_hazard"]
    out["intervened"] = bool(result.holds > 0 or result.replans > 0 or result.protective_stops > 0)
    walls = [r["plan_wall_s"] for r in result.replan_records]
    out["plan_calls"] = len(result.replan_records)
    out["plan_wall_p50_s"] = float(np.percentile(walls, 50)) if walls else math.nan
    out["plan_wall_p95_s"] = float(np.percentile(walls, 95)) if walls else math.nan
    holds = [tr for tr in result.transitions if tr["dst"] == "hold" and tr["cause"] in FAULT_CAUSES]
    out["fault_holds"] = len(holds)
    out["fault_hold_s"] = _fault_hold_s(result)
    out["fault_detected"] = any(f["active"] for f in result.fault_records)
    windows = fault_windows(faults)
    out["faults_injected"] = "+".join(w[0] for w in windows)
    out["time_to_recover_s"] = _recovery(result, windows) if windows else math.nan
    return out


def _intervals(events: list[tuple[float, bool]], t_end: float) -> list[tuple[float, float]]:
    """``(t, on)`` switch events (sorted) -> the ``[t0, t1)`` intervals where it was on."""
    out, since = [], None
    for t, on in events:
        if on and since is None:
            since = t
        elif not on and since is not None:
            out.append((since, t))
            since = None
    if since is not None:
        out.append((since, max(since, t_end)))
    return out


def _fault_hold_s(result: Any) -> float:
    """Seconds during which the monitor had a fault active *and* held the arm."""
    t_end = float(result.sim_time_s)
    active: dict[str, bool] = {}
    fault_events = []
    for f in sorted(result.fault_records, key=lambda f: f["t_s"]):
        active[f["cause"]] = bool(f["active"])
        fault_events.append((float(f["t_s"]), any(active.values())))
    hold_events = [(float(tr["t_s"]), tr["dst"] in ("hold", "replan")) for tr in result.transitions]
    total = 0.0
    for a0, a1 in _intervals(fault_events, t_end):
        for b0, b1 in _intervals(hold_events, t_end):
            total += max(0.0, min(a1, b1) - max(a0, b0))
    return total


def _recovery(result: Any, windows: list[tuple[str, float, float]]) -> float:
    """Time (s) from the end of the last fault window until the arm drives again (or is done)."""
    t_end = max(w[2] for w in windows)
    trs = result.transitions
    state = "nominal"
    for tr in trs:
        if tr["t_s"] <= t_end:
            state = tr["dst"]
    if state in ("nominal", "avoid", "done"):
        return 0.0
    for tr in trs:
        if tr["t_s"] > t_end and tr["dst"] in ("nominal", "avoid", "done"):
            return float(tr["t_s"] - t_end)
    return math.nan


def execute_trial(spec: TrialSpec) -> dict:
    """Run one trial; returns ``{"row": dict, "detail": dict}`` (never raises for a trial error).

    A trial that raises is returned with ``status="error"`` and the message,
    so one bad trial does not stop a campaign (a rerun retries it).
    """
    _init_worker()
    base = {
        "trial_id": spec.trial_id,
        "group": spec.group,
        "scenario": spec.scenario.name,
        "scenario_hash": spec.scenario.digest(),
        "method": spec.method,
        "fault": spec.fault,
        "seed": int(spec.seed),
        "tau": float(spec.tau),
        "d_th_m": float(spec.d_th_m),
        "plant": spec.plant,
        "latency_mode": spec.latency,
        "clearance_target_m": float(spec.clearance_target_m),
        "worker_pid": os.getpid(),
    }
    try:
        from hrc_ompl.execution.trial import run_trial

        config, inst, faults = build_trial(spec)
        robot, checker = _robot_and_checker()
        predictor = None
        if config.monitor.rescore and config.monitor.use_prediction:
            predictor = _predictor(config.monitor.predictor, config.monitor.horizon_steps)
        _warm_up(config, predictor)
        result = run_trial(config, seed=spec.seed, predictor=predictor, robot=robot,
                           checker=checker)  # fmt: skip
        row = dict(base, status="ok", error="")
        summary = result.summary()
        for k in ("scenario", "method", "seed"):
            summary.pop(k, None)
        row.update(summary)
        row.update(outcome_metrics(result, faults, spec.clearance_target_m, robot=robot))
        row["params"] = json.dumps(_jsonable(inst.params), sort_keys=True)
        detail = result.to_dict()
        detail.update(
            trial_id=spec.trial_id,
            params=inst.params,
            fault_windows=[list(w) for w in _windows(faults)],
            outcome={k: row[k] for k in CAMPAIGN_COLUMNS if k in row},
        )
        return {"row": row, "detail": _jsonable(detail)}
    except Exception as exc:
        logger.exception("trial %s failed", spec.trial_id)
        tb = traceback.format_exc(limit=6)
        row = dict(base, status="error", error=f"{type(exc).__name__}: {exc}"[:500])
        return {"row": row, "detail": {"trial_id": spec.trial_id, "traceback": tb}}


def _windows(faults):
    from hrc_ompl.campaign.faults import fault_windows

    return fault_windows(faults)


def _jsonable(x: Any) -> Any:
    if isinstance(x, dict):
        return {str(k): _jsonable(v) for k, v in x.items()}
    if isinstance(x, list | tuple):
        return [_jsonable(v) for v in x]
    if isinstance(x, np.ndarray):
        return _jsonable(x.tolist())
    if isinstance(x, np.bool_):
        return bool(x)
    if isinstance(x, np.integer):
        return int(x)
    if isinstance(x, float | np.floating):
        v = float(x)
        return v if math.isfinite(v) else None
    return x


# --------------------------------------------------------------------- store


def _cell(v: Any) -> str:
    if v is None:
        return ""
    if isinstance(v, bool | np.bool_):
        return "True" if v else "False"
    if isinstance(v, float | np.floating):
        return repr(float(v))
    return str(v)


class CampaignStore:
    """The output folder of a campaign: ``trials.csv`` rows and ``trials/*.json`` details.

    Parameters
    ----------
    out_dir : path
        Created if missing.
    """

    CSV = "trials.csv"
    DETAILS = "trials"

    def __init__(self, out_dir: str | Path) -> None:
        self.root = Path(out_dir)
        self.root.mkdir(parents=True, exist_ok=True)
        (self.root / self.DETAILS).mkdir(exist_ok=True)
        self.csv_path = self.root / self.CSV
        self._repair()
        self.header = self._read_header() or list(columns())
        if self.header != list(columns()):
            missing = set(columns()) - set(self.header)
            if missing:
                logger.warning(
                    "%s has an older header; appending with it (dropping %s)",
                    self.csv_path,
                    sorted(missing),
                )

    def _repair(self) -> None:
        """Cut a torn last line (a run killed mid-write) so every line is a whole row."""
        p = self.csv_path
        if not p.exists() or p.stat().st_size == 0:
            return
        with open(p, "rb+") as fh:
            fh.seek(0, os.SEEK_END)
            size = fh.tell()
            fh.seek(max(0, size - 1))
            if fh.read(1) == b"\n":
                return
            data = p.read_bytes()
            cut = data.rfind(b"\n") + 1
            fh.truncate(cut)
            logger.warning("%s: removed a torn last line (%d bytes)", p, size - cut)

    def _read_header(self) -> list[str] | None:
        if not self.csv_path.exists() or self.csv_path.stat().st_size == 0:
            return None
        with open(self.csv_path, newline="") as fh:
            return next(csv.reader(fh), None)

    def rows(self) -> list[dict[str, str]]:
        """Every row as strings (latest row per trial id last)."""
        if not self.csv_path.exists() or self.csv_path.stat().st_size == 0:
            return []
        with open(self.csv_path, newline="") as fh:
            return list(csv.DictReader(fh))

    def finished(self) -> set[str]:
        """Trial ids with an ``ok`` row."""
        return {r["trial_id"] for r in self.rows() if r.get("status") == "ok"}

    def detail_path(self, spec_or_stem: Any) -> Path:
        stem = getattr(spec_or_stem, "file_stem", spec_or_stem)
        return self.root / self.DETAILS / f"{stem}.json"

    def write(self, spec: TrialSpec, result: dict) -> None:
        """Store one finished trial: the detail file (atomic rename), then its CSV row."""
        path = self.detail_path(spec)
        tmp = path.with_suffix(".json.tmp")
        tmp.write_text(json.dumps(result["detail"], separators=(",", ":")))
        os.replace(tmp, path)
        self.append(result["row"])

    def append(self, row: dict) -> None:
        """Append one row as a single ``write`` of a whole line, then flush and fsync."""
        new = not self.csv_path.exists() or self.csv_path.stat().st_size == 0
        buf = io.StringIO()
        w = csv.writer(buf, lineterminator="\n")
        if new:
            w.writerow(self.header)
        w.writerow([_cell(row.get(c)) for c in self.header])
        data = buf.getvalue().encode()
        fd = os.open(self.csv_path, os.O_WRONLY | os.O_APPEND | os.O_CREAT, 0o644)
        try:
            os.write(fd, data)
            os.fsync(fd)
        finally:
            os.close(fd)


# -------------------------------------------------------------------- runner


def _progress(total: int, initial: int, enabled: bool):
    from tqdm.auto import tqdm

    return tqdm(total=total, initial=initial, disable=not enabled, unit="trial",
                desc="trials", dynamic_ncols=True, smoothing=0.1)  # fmt: skip


def _dedupe(specs: Iterable[TrialSpec]) -> list[TrialSpec]:
    seen: dict[str, TrialSpec] = {}
    for s in specs:
        seen.setdefault(s.trial_id, s)
    return list(seen.values())


def run_campaign(
    specs: Sequence[TrialSpec],
    out_dir: str | Path,
    *,
    workers: int | None = None,
    backend: str = "process",
    ray_address: str | None = None,
    progress: bool = True,
    max_trials: int | None = None,
    on_result: Callable[[TrialSpec, dict], None] | None = None,
) -> dict:
    """Run the unfinished trials of ``specs``, appending each row to ``out_dir/trials.csv``.

    Parameters
    ----------
    specs : sequence of TrialSpec
        Duplicates (same ``trial_id``) run once.
    workers : int, optional
        Local processes (default: the number of CPU cores).
    backend : {"process", "inline", "ray"}
        Spawned local processes, this process (debugging, tests), or Ray tasks.
    ray_address : str, optional
        Ray cluster address (``"auto"``, ``"ray://host:10001"``); None starts a local
        Ray instance on this machine with ``workers`` CPUs (Ray >= 2.x has no
        in-process "local mode" any more; a local instance is its replacement).
    max_trials : int, optional
        Stop after this many new trials (a partial run; rerun to continue).
    on_result : callable, optional
        Called with ``(spec, result)`` after each trial is stored.

    Returns
    -------
    dict
        ``{"total", "skipped", "ran", "errors", "wall_s"}``.
    """
    if backend not in ("process", "inline", "ray"):
        raise InputError(f"backend must be 'process', 'inline' or 'ray', got {backend!r}")
    store = CampaignStore(out_dir)
    specs = _dedupe(specs)
    done = store.finished()
    pending = [s for s in specs if s.trial_id not in done]
    if max_trials is not None:
        pending = pending[: max(0, int(max_trials))]
    skipped = sum(1 for s in specs if s.trial_id in done)
    stats = {"total": len(specs), "skipped": skipped, "ran": 0, "errors": 0}
    t0 = time.perf_counter()
    bar = _progress(skipped + len(pending), skipped, progress)

    def store_one(spec: TrialSpec, result: dict) -> None:
        store.write(spec, result)
        stats["ran"] += 1
        if result["row"].get("status") != "ok":
            stats["errors"] += 1
            logger.warning("trial %s: %s", spec.trial_id, result["row"].get("error"))
        bar.update(1)
        if on_result is not None:
            on_result(spec, result)

    try:
        if not pending:
            pass
        elif backend == "inline":
            for spec in pending:
                store_one(spec, execute_trial(spec))
        elif backend == "process":
            _run_processes(pending, workers, store_one)
        else:
            _run_ray(pending, ray_address, workers, store_one)
    finally:
        bar.close()
    stats["wall_s"] = time.perf_counter() - t0
    return stats


def _run_processes(pending: list[TrialSpec], workers: int | None, store_one) -> None:
    import multiprocessing as mp
    from concurrent.futures import FIRST_COMPLETED, ProcessPoolExecutor, wait

    n = max(1, int(workers or os.cpu_count() or 1))
    n = min(n, len(pending))
    ctx = mp.get_context("spawn")
    pool = ProcessPoolExecutor(max_workers=n, mp_context=ctx, initializer=_init_worker)
    try:
        # Keep at most 2 trials per worker in flight: an interrupt then cancels the rest cleanly.
        queue = list(reversed(pending))
        running: dict[Any, TrialSpec] = {}
        while queue or running:
            while queue and len(running) < 2 * n:
                spec = queue.pop()
                running[pool.submit(execute_trial, spec)] = spec
            finished, _ = wait(running, return_when=FIRST_COMPLETED)
            for fut in finished:
                spec = running.pop(fut)
                store_one(spec, fut.result())
    finally:
        pool.shutdown(wait=True, cancel_futures=True)


def _run_ray(pending: list[TrialSpec], address: str | None, workers: int | None, store_one):
    try:
        import ray
    except ImportError as exc:
        raise OptionalDependencyError(
            "--ray needs Ray: pip install 'hrc-ompl[ray]' (or pip install 'ray>=2.9')"
        ) from exc
    started = False
    if not ray.is_initialized():
        kwargs: dict[str, Any] = {"log_to_driver": False}
        if address is None:
            kwargs.update(num_cpus=int(workers or os.cpu_count() or 1), include_dashboard=False)
        ray.init(address=address, **kwargs)
        started = True
    try:
        task = ray.remote(num_cpus=1)(execute_trial)
        refs = {task.remote(spec): spec for spec in pending}
        while refs:
            ready, _ = ray.wait(list(refs), num_returns=1)
            for ref in ready:
                spec = refs.pop(ref)
                store_one(spec, ray.get(ref))
    finally:
        if started:
            ray.shutdown()
