"""Settings of the execution monitor: one frozen dataclass per concern.

:class:`MonitorConfig` holds everything the 10 Hz monitor decides with,
including the *method switches* that turn the same loop into each of the
compared methods (ours, constant velocity, no prediction, static person,
RRTConnect, plain speed-and-separation monitoring; see
:mod:`hrc_ompl.execution.methods`). :class:`LatencyModel` says how computation
time is charged to simulated time (measured wall clock, or fixed values for
exactly reproducible campaigns).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

from hrc_ompl._checks import require_positive
from hrc_ompl.errors import InputError

__all__ = ["PLANNERS", "PREDICTORS", "LatencyModel", "MonitorConfig", "RetryPolicy"]

#: Planner names :class:`MonitorConfig` accepts.
PLANNERS: tuple[str, ...] = ("arrtstar", "rrtconnect")
#: Predictor names :class:`MonitorConfig` accepts ("default" = shipped CNN-BiLSTM,
#: falling back to constant velocity with a warning when the checkpoint is absent).
PREDICTORS: tuple[str, ...] = ("default", "constant_velocity", "constant_acceleration", "zero")
#: Latency model modes.
LATENCY_MODES: tuple[str, ...] = ("measured", "fixed")


@dataclass(frozen=True)
class LatencyModel:
    """How the monitor charges computation to simulated time.

    The closed loop is a discrete-event simulation (see
    :mod:`hrc_ompl.execution.monitor`): a computation that starts at sim time
    ``t`` delivers its result at ``t + charge``. With ``mode="measured"`` the
    charge is the computation's wall-clock time on this machine times
    ``scale``; with ``mode="fixed"`` it is the fixed value below, so a
    campaign is bit-for-bit reproducible whatever the machine load (the
    planner itself must then be deterministic for a seed, e.g. bounded by a
    node budget rather than wall time).

    Attributes
    ----------
    mode : {"measured", "fixed"}
    scale : float
        Multiplier on measured wall times (> 0): 1 = this machine; < 1 to
        emulate a faster target computer.
    forecast_s, score_s, plan_s, timing_s : float
        Fixed charges (s) of one forecast, one risk rescoring + decision, one
        planner call and one TOPP-RA call + verification (``mode="fixed"``).
    actuation_s : float
        Command transport delay from the monitor to the drives (s, both
        modes; added after every decision).
    """

    mode: str = "measured"
    scale: float = 1.0
    forecast_s: float = 0.01
    score_s: float = 0.003
    plan_s: float = 0.1
    timing_s: float = 0.01
    actuation_s: float = 0.002

    def __post_init__(self) -> None:
        if self.mode not in LATENCY_MODES:
            raise InputError(f"mode must be one of {LATENCY_MODES}, got {self.mode!r}")
        require_positive(self.scale, "scale")
        for name in ("forecast_s", "score_s", "plan_s", "timing_s", "actuation_s"):
            require_positive(getattr(self, name), name, allow_zero=True)

    def charge(self, kind: str, measured_s: float) -> float:
        """Simulated seconds charged for a computation of ``kind`` that took ``measured_s``.

        ``kind`` is one of ``"forecast"``, ``"score"``, ``"plan"``, ``"timing"``.
        """
        if self.mode == "measured":
            return max(0.0, float(measured_s)) * self.scale
        try:
            return float(getattr(self, f"{kind}_s"))
        except AttributeError as exc:
            raise InputError(f"unknown latency kind {kind!r}") from exc


@dataclass(frozen=True)
class RetryPolicy:
    """What the monitor does after a planner failure, timeout or rejected plan.

    The arm holds; a new attempt starts ``backoff_s`` later (seconds of sim
    time, growing by ``backoff_growth`` per consecutive failure up to
    ``max_backoff_s``). ``max_attempts`` consecutive failures (None = never
    give up) leave the arm holding until the risk clears by itself.
    """

    backoff_s: float = 0.1
    backoff_growth: float = 1.5
    max_backoff_s: float = 1.0
    max_attempts: int | None = None

    def __post_init__(self) -> None:
        require_positive(self.backoff_s, "backoff_s", allow_zero=True)
        if not (math.isfinite(self.backoff_growth) and self.backoff_growth >= 1.0):
            raise InputError(f"backoff_growth must be >= 1, got {self.backoff_growth!r}")
        require_positive(self.max_backoff_s, "max_backoff_s", allow_zero=True)
        if self.max_attempts is not None and int(self.max_attempts) < 1:
            raise InputError(f"max_attempts must be >= 1 or None, got {self.max_attempts!r}")

    def delay_s(self, failures: int) -> float:
        """Backoff (s) before the next attempt after ``failures`` consecutive failures."""
        return min(self.max_backoff_s, self.backoff_s * self.backoff_growth ** max(0, failures - 1))


@dataclass(frozen=True)
class MonitorConfig:
    """Settings of the 10 Hz execution monitor (defaults reproduce the paper).

    Timing
    ------
    tick_s : float
        Monitor period (s); 0.1 = 10 Hz, equal to the forecast step.
    horizon_steps : int
        Forecast steps H rescored ahead (10 = 1 s).
    history_frames : int
        Skeleton frames handed to the predictor (30 = 3 s at 10 Hz).

    Risk
    ----
    tau : float or None
        APF threshold; None uses the risk field's own ``tau`` (20). A
        trajectory prefix is unsafe when its rescored risk
        ``U = sum_k at_steps(q(t + k dt), k)`` exceeds ``tau``.
    hysteresis_ticks : int
        Consecutive safe ticks required before resuming a held motion or
        returning to the nominal path.
    release_fraction : float
        In (0, 1]: a hold is released, a plan committed, the nominal path
        rejoined only below ``release_fraction * tau`` (hysteresis band), and
        the planner plans against that lower threshold.
    min_clearance_m : float
        Hard clearance floor (m, >= 0), stopping distance included. Every
        sample ``k`` of a rescored prefix (the configuration commanded at
        ``t + k dt``, against the forecast step at its own time,
        ``RiskField.clearance(q, steps)``) must keep the predicted
        robot-human clearance at or above ``min_clearance_m``, *and so must
        the stop the arm would make if held at that sample* (see
        ``stop_model``): the arm can always still stop ``min_clearance_m``
        away. A prefix below the floor triggers a hold exactly like
        ``U >= tau``; a motion at rest needs the bare floor. 0.25 m is the
        campaign's clearance target. The prefix is rescored every tick, so
        one more tick before the hold is covered by the next sample.
    stop_model : {"path", "bound"}
        How the stopping distance enters the floor. The hold decelerates
        along the heading for ``T_k = max_j |qd_j| / a_j``
        (:func:`hrc_ompl.timing.stop_trajectory`). ``"path"`` (default):
        the stop's midpoint and end configurations, each against the
        forecast step of its own time, must keep ``min_clearance_m``.
        ``"bound"``: the sample's clearance minus ``d_stop = v_k T_k / 2``
        (``v_k`` the fastest robot-capsule end point) must, i.e. the floor
        becomes ``min_clearance_m + d_stop`` as if the arm stopped heading
        straight at the person: more holds when the arm passes a person
        sideways (measured, S1/S2/S4 x 20 trials, fixed latency: task-time
        overhead 9/3/36 % against 6/2/31 % for ``"path"``, same clearances).
    clearance_horizon_s : float
        The floor is enforced on the first ``clearance_horizon_s`` of each
        tick's prefix (0.5 s: longer than the UR16e's stopping time at task
        speed plus a tick). A violation predicted further ahead can still be
        avoided by holding at a later tick (the floor already contains the
        stopping distance), while a forecast's position that far ahead
        jitters by decimetres; the risk ``U`` covers the whole horizon.
    slow_speed_scales : tuple of float
        When a candidate (replanned detour, resume) fails the commit rule on
        the clearance floor only, it is tried again uniformly slowed to each
        of these fractions of its TOPP-RA speed, in order (the stopping
        distance falls with the square of the speed): the arm passes the
        person slowly instead of waiting for them to leave, as speed and
        separation monitoring would. Empty = never slow down.
    commit_lookahead_ticks : int
        A commit rescores the candidate as every coming tick will, under the
        newest forecast, until the candidate ends (samples past the horizon
        against the forecast's last step and the current pose, the worse
        counting): the next ``commit_lookahead_ticks`` ticks after it starts
        must stay inside the release band (``U < release_fraction * tau``,
        clearance ``clearance_band_m`` above the floor), every later tick
        must merely not trigger. A close pass 0.8 s ahead weighs little in
        this tick's ``U`` but much at the tick just before it, so checking
        the current tick alone commits plans that trigger a tick or two later
        (the hold -> replan -> commit -> hold cycle).
    clearance_band_m : float
        Hysteresis of the floor (m, >= 0): a plan is committed, a hold
        released and the nominal rejoined only with ``clearance_band_m`` to
        spare above the floor.
    retreat : bool
        Fail-safe hold: when holding still is itself unsafe (the held
        prefix, rescored like any motion, has ``U >= tau`` or clearance below
        the floor: the person approaches the stopped arm), move away rather
        than wait to be reached: back along the path the arm came by (its
        commanded configurations, collision-free by construction), or, when
        that does not help, along the planner's escape ramp (A-RRT* starts
        a plan from an unsafe configuration with edges of strictly falling
        ``U``) to a configuration safe to rest at. Such a motion is used only
        if, rescored, it is nowhere closer to the person than holding within
        ``clearance_horizon_s``, nowhere closer than holding at its worst,
        clearer by 1 cm (within that window) or 3 cm (where holding is
        worst), and no riskier; otherwise the arm holds. It stays in HOLD
        while it retreats (logged with :attr:`~.events.Cause.RETREAT`) and
        stops as soon as stopping would be safer. A retreat is committed only
        once the hold's stop has ended (from rest).
    retreat_history_s : float
        How far back (s of commanded motion) the retreat may retrace.
    retreat_guard_m : float
        Fail-safe of the retreat against the person *as perceived now* (the
        forecast may be wrong: a hand that keeps coming): a retreat path is
        cut, before it is judged, where its own motion would bring any robot
        capsule (payload included) closer to the latest perceived skeleton,
        and every tick of a retreat stops it (hold) when its motion, the
        commanded states from the last tick to the end of a stop issued now,
        approaches that skeleton. Only capsules within ``retreat_guard_m``
        (m) of the person are watched (a link far away may approach).
    retreat_approach_tol_m : float
        Approach (m) of a watched capsule, below its largest clearance so far
        along the retreat, that counts as approaching (numerical slack).
    goal_unsafe_retry_s : float
        When the task goal itself is unsafe (``U(goal) >=`` the planner's
        threshold: the person stands on it), no planner call is made; the arm
        holds (or retreats) and checks again after this long (s), logged with
        :attr:`~.events.Cause.GOAL_UNSAFE`. The resume check still runs every
        tick.

    Fail-safe
    ---------
    stale_limit_s : float
        Perception older than this (s, capture stamp to tick) holds the arm.
    frozen_limit_s : float
        A stream repeating the *identical* skeleton for this long (s) is
        treated as stale (a live sensor is never noise-free).
    max_joint_speed_mps : float
        A joint that moves faster than this between two frames (m/s) is an
        implausible jump (ID swap, phantom person): hold and restart the
        history from the new pose.

    Planning
    --------
    planner : {"arrtstar", "rrtconnect"}
    planner_time_limit_s : float
        Wall-clock budget handed to the planner per attempt (s).
    retry : RetryPolicy
    verify_step_rad : float
        Joint-space resolution (rad) of the dense collision re-check of every
        trajectory before it is committed.

    Method switches
    ---------------
    predictor : str
        One of :data:`PREDICTORS` (a ``Predictor`` object passed to the
        monitor overrides it).
    use_prediction : bool
        False = risk of the current pose only (a zero-velocity "forecast"):
        the reactive, kinematic-only approach.
    use_spread : bool
        Hand the forecaster's per-joint spread to the risk field, which
        inflates the person's capsules by ``k_sigma * spread`` (uncertainty
        on). False uses the forecast mean only.
    rescore : bool
        False = never rescore after the start ("static person": the nominal
        path is planned once around the person's initial pose).
    replan : bool
        False = never replan (plain SSM: protective stop and resume only).
    ssm_enforce : bool
        Protective stop when the ISO/TS 15066 separation margin goes negative
        (the SSM terms are computed and logged either way).
    ssm_resume_margin_m : float
        Margin (m) the separation must exceed, for ``hysteresis_ticks``
        ticks, before an SSM stop is released.
    rejoin_nominal : bool
        While avoiding, go back to the nominal path when its rescored risk
        stays below ``tau`` and rejoining is quicker than finishing the detour.
    nominal_around_person : bool
        Plan the nominal path of every leg once, at the start, around the
        person's initial pose (with ``rescore=False``: the "static person"
        baseline).

    Other
    -----
    latency : LatencyModel
    seed : int
        Seeds the planner (attempt ``k`` uses ``seed + k``).
    """

    tick_s: float = 0.1
    horizon_steps: int = 10
    history_frames: int = 30
    tau: float | None = None
    hysteresis_ticks: int = 3
    release_fraction: float = 0.8
    min_clearance_m: float = 0.25
    clearance_band_m: float = 0.03
    stop_model: str = "path"
    clearance_horizon_s: float = 0.5
    commit_lookahead_ticks: int = 3
    slow_speed_scales: tuple[float, ...] = (0.6, 0.35)
    retreat: bool = True
    retreat_history_s: float = 4.0
    retreat_guard_m: float = 0.5
    retreat_approach_tol_m: float = 0.001
    goal_unsafe_retry_s: float = 0.5
    stale_limit_s: float = 0.3
    frozen_limit_s: float = 0.3
    max_joint_speed_mps: float = 5.0
    planner: str = "arrtstar"
    planner_time_limit_s: float = 1.0
    retry: RetryPolicy = field(default_factory=RetryPolicy)
    verify_step_rad: float = 0.01
    predictor: str = "default"
    use_prediction: bool = True
    use_spread: bool = False
    rescore: bool = True
    replan: bool = True
    ssm_enforce: bool = False
    ssm_resume_margin_m: float = 0.05
    rejoin_nominal: bool = True
    nominal_around_person: bool = False
    latency: LatencyModel = field(default_factory=LatencyModel)
    seed: int = 0

    def __post_init__(self) -> None:
        for name in (
            "tick_s",
            "stale_limit_s",
            "frozen_limit_s",
            "max_joint_speed_mps",
            "planner_time_limit_s",
            "verify_step_rad",
        ):
            require_positive(getattr(self, name), name)
        require_positive(self.ssm_resume_margin_m, "ssm_resume_margin_m", allow_zero=True)
        for name in (
            "min_clearance_m",
            "clearance_band_m",
            "retreat_history_s",
            "retreat_guard_m",
            "retreat_approach_tol_m",
        ):
            require_positive(getattr(self, name), name, allow_zero=True)
        require_positive(self.goal_unsafe_retry_s, "goal_unsafe_retry_s")
        if self.stop_model not in ("path", "bound"):
            raise InputError(f"stop_model must be 'path' or 'bound', got {self.stop_model!r}")
        require_positive(self.clearance_horizon_s, "clearance_horizon_s", allow_zero=True)
        scales = tuple(float(x) for x in self.slow_speed_scales)
        if not all(0.0 < x < 1.0 for x in scales):
            raise InputError(
                f"slow_speed_scales must lie in (0, 1), got {self.slow_speed_scales!r}"
            )
        object.__setattr__(self, "slow_speed_scales", scales)
        if int(self.commit_lookahead_ticks) != self.commit_lookahead_ticks or (
            self.commit_lookahead_ticks < 0
        ):
            raise InputError(
                "commit_lookahead_ticks must be an integer >= 0, got "
                f"{self.commit_lookahead_ticks!r}"
            )
        for name in ("horizon_steps", "history_frames", "hysteresis_ticks"):
            v = getattr(self, name)
            if int(v) != v or v < 1:
                raise InputError(f"{name} must be a positive integer, got {v!r}")
        if self.tau is not None:
            require_positive(self.tau, "tau")
        if not 0.0 < self.release_fraction <= 1.0:
            raise InputError(f"release_fraction must be in (0, 1], got {self.release_fraction!r}")
        if self.planner not in PLANNERS:
            raise InputError(f"planner must be one of {PLANNERS}, got {self.planner!r}")
        if self.predictor not in PREDICTORS:
            raise InputError(f"predictor must be one of {PREDICTORS}, got {self.predictor!r}")
        if not isinstance(self.retry, RetryPolicy):
            raise InputError(f"retry must be a RetryPolicy, got {type(self.retry).__name__}")
        if not isinstance(self.latency, LatencyModel):
            raise InputError(f"latency must be a LatencyModel, got {type(self.latency).__name__}")
        if int(self.seed) != self.seed:
            raise InputError(f"seed must be an integer, got {self.seed!r}")
