"""The person as the monitor sees them: a motion source, simulated perception, injected faults.

:class:`PersonTrack` poses the person at any sim time from a
:class:`~hrc_ompl.forecast.motion.MotionClip` (procedural, BVH, or any
``(T, 15, 3)`` array with a rate). :class:`PerceptionStream` turns the true
pose into :class:`~.observations.Observation` frames at the perception rate:
ground truth plus Gaussian joint noise by default, or any *pose estimator*
callable (e.g. the synthetic RGB-D camera front end), delayed by the
perception latency, and passed through the configured faults.

Faults are data (frozen dataclasses, each with a time window), so a campaign
lists them in its configuration; see :data:`FAULT_TYPES`:

- :class:`Dropout`: frames missing;
- :class:`FrozenStream`: the same skeleton repeated with fresh stamps;
- :class:`CorruptJoints`: NaN or inf joint values;
- :class:`JointJump`: the skeleton jumps by an offset (ID swap, phantom person);
- :class:`LatencySpike`: frames arrive ``extra_s`` later;
- :class:`OutOfOrder`: consecutive frames arrive swapped;
- :class:`PlannerTimeout`: the planner is forced to time out (wraps the planner).
"""

from __future__ import annotations

import logging
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from numpy.typing import NDArray

from hrc_ompl._checks import as_float_array, require_positive
from hrc_ompl.errors import InputError
from hrc_ompl.execution.observations import Observation
from hrc_ompl.human import N_JOINTS, check_skeleton

logger = logging.getLogger(__name__)

__all__ = [
    "FAULT_TYPES",
    "CorruptJoints",
    "Dropout",
    "Fault",
    "FrozenStream",
    "JointJump",
    "LatencySpike",
    "OutOfOrder",
    "PerceptionConfig",
    "PerceptionStream",
    "PersonTrack",
    "PlannerTimeout",
    "TimeoutPlanner",
    "fault_from_dict",
]


# ---------------------------------------------------------------------------- person


class PersonTrack:
    """The true pose of a person over sim time.

    Parameters
    ----------
    positions : (T, 15, 3) array
        Joint positions (m, world frame) sampled at ``rate_hz``.
    rate_hz : float
        Sampling rate of ``positions``.
    t_offset_s : float
        Sim time at which frame 0 plays. Before it the person holds frame 0;
        after the last frame they hold the last one.
    present : (t0, t1) or None
        Sim-time window in which the person is in the cell (None = always).
    """

    def __init__(
        self,
        positions: NDArray,
        rate_hz: float,
        *,
        t_offset_s: float = 0.0,
        present: tuple[float, float] | None = None,
    ) -> None:
        p = check_skeleton(positions, "positions")
        if p.ndim != 3 or p.shape[0] < 1:
            raise InputError(f"positions must have shape (T, 15, 3) with T >= 1, got {p.shape}")
        if not np.all(np.isfinite(p)):
            raise InputError("positions of the true person must be finite (no missing joints)")
        self.positions = p
        self.rate_hz = require_positive(rate_hz, "rate_hz")
        self.t_offset_s = float(t_offset_s)
        self.present = present

    @classmethod
    def from_clip(cls, clip: Any, **kwargs) -> PersonTrack:
        """From a :class:`~hrc_ompl.forecast.motion.MotionClip` (``positions``, ``rate_hz``)."""
        return cls(clip.positions, clip.rate_hz, **kwargs)

    @property
    def duration_s(self) -> float:
        return (self.positions.shape[0] - 1) / self.rate_hz

    def pose_at(self, t: float) -> NDArray[np.float64] | None:
        """``(15, 3)`` pose at sim time ``t`` (linear interpolation), None when absent."""
        if self.present is not None and not (self.present[0] <= t <= self.present[1]):
            return None
        x = np.clip((t - self.t_offset_s) * self.rate_hz, 0.0, self.positions.shape[0] - 1)
        i0 = int(np.floor(x))
        i1 = min(i0 + 1, self.positions.shape[0] - 1)
        w = x - i0
        return (1.0 - w) * self.positions[i0] + w * self.positions[i1]


# ---------------------------------------------------------------------------- faults


@dataclass(frozen=True)
class Fault:
    """Base of all faults: active on ``[t_start_s, t_start_s + duration_s)`` (sim time, s)."""

    t_start_s: float = 0.0
    duration_s: float = 0.5

    def __post_init__(self) -> None:
        if not np.isfinite(self.t_start_s):
            raise InputError(f"t_start_s must be finite, got {self.t_start_s!r}")
        require_positive(self.duration_s, "duration_s")

    def active(self, t: float) -> bool:
        return self.t_start_s <= t < self.t_start_s + self.duration_s


@dataclass(frozen=True)
class Dropout(Fault):
    """Frames captured in the window never arrive."""


@dataclass(frozen=True)
class FrozenStream(Fault):
    """Frames in the window repeat the skeleton of the first frame of the window (new stamps)."""


@dataclass(frozen=True)
class CorruptJoints(Fault):
    """``joints`` (indices; empty = all) read as ``value`` (NaN or inf) in the window."""

    joints: tuple[int, ...] = ()
    value: float = float("nan")

    def __post_init__(self) -> None:
        super().__post_init__()
        if np.isfinite(self.value):
            raise InputError(f"value must be NaN or inf, got {self.value!r}")
        for j in self.joints:
            if not 0 <= int(j) < N_JOINTS:
                raise InputError(f"joints must be in [0, {N_JOINTS}), got {j!r}")


@dataclass(frozen=True)
class JointJump(Fault):
    """The observed ``joints`` (empty = all) are offset by ``offset_m`` (3,) m in the window."""

    offset_m: tuple[float, float, float] = (0.0, 1.0, 0.0)
    joints: tuple[int, ...] = ()


@dataclass(frozen=True)
class LatencySpike(Fault):
    """Frames captured in the window arrive ``extra_s`` late."""

    extra_s: float = 0.3

    def __post_init__(self) -> None:
        super().__post_init__()
        require_positive(self.extra_s, "extra_s")


@dataclass(frozen=True)
class OutOfOrder(Fault):
    """In the window every other frame arrives ``delay_s`` late, after its successor."""

    delay_s: float = 0.15

    def __post_init__(self) -> None:
        super().__post_init__()
        require_positive(self.delay_s, "delay_s")


@dataclass(frozen=True)
class PlannerTimeout(Fault):
    """Planner calls starting in the window time out (after their full time limit)."""


#: Fault classes by name (for configuration files).
FAULT_TYPES: dict[str, type[Fault]] = {
    "dropout": Dropout,
    "frozen": FrozenStream,
    "corrupt": CorruptJoints,
    "jump": JointJump,
    "latency": LatencySpike,
    "out_of_order": OutOfOrder,
    "planner_timeout": PlannerTimeout,
}


def fault_from_dict(d: dict) -> Fault:
    """Build a fault from ``{"type": name, **fields}`` (see :data:`FAULT_TYPES`)."""
    d = dict(d)
    name = d.pop("type", None)
    if name not in FAULT_TYPES:
        raise InputError(f"fault type must be one of {sorted(FAULT_TYPES)}, got {name!r}")
    for key in ("joints", "offset_m"):
        if key in d:
            d[key] = tuple(d[key])
    return FAULT_TYPES[name](**d)


@dataclass(frozen=True)
class _TimeoutResult:
    status: str
    reason: str
    path: None
    planning_time_s: float
    nodes_explored: int = 0
    nodes_used: int = 0
    #: sim seconds the monitor charges for this call (its full time limit)
    simulated_time_s: float = 0.0


class TimeoutPlanner:
    """Wrap a planner so that calls made while a :class:`PlannerTimeout` is active time out.

    ``now`` (sim time, s) is set by the closed loop before each step.
    """

    def __init__(self, planner: Callable[..., Any], faults: Sequence[Fault]) -> None:
        self.planner = planner
        self.windows = [f for f in faults if isinstance(f, PlannerTimeout)]
        self.now = 0.0
        self.forced = 0

    def __call__(self, start, goal, field_, *, time_limit_s: float, seed: int):
        if any(w.active(self.now) for w in self.windows):
            self.forced += 1
            return _TimeoutResult(
                "timeout",
                "injected planner timeout",
                None,
                time_limit_s,
                simulated_time_s=time_limit_s,
            )
        return self.planner(start, goal, field_, time_limit_s=time_limit_s, seed=seed)


# ---------------------------------------------------------------------------- perception

#: ``(t_s, true_pose (15,3)) -> (pose (15,3) with NaN, mask (15,))``: a pose estimator.
PoseEstimator = Callable[[float, NDArray], tuple[NDArray, NDArray]]


@dataclass(frozen=True)
class PerceptionConfig:
    """Simulated perception.

    Attributes
    ----------
    rate_hz : float
        Frame rate (10 Hz, the forecaster's rate).
    latency_s : float
        Capture -> arrival at the monitor (s): camera exposure + pose
        estimation + transport.
    phase_s : float
        Frame ``k`` is captured at ``k / rate_hz + phase_s``; the default puts
        the capture 35 ms before each 10 Hz tick so a frame is 35 ms old when
        the tick uses it.
    noise_m : float
        Std of Gaussian noise per joint coordinate (m) on ground truth.
    preroll_s : float
        Perception runs this long (s) before the trial starts, so the
        forecaster has a full history at ``t = 0``.
    tracker : {"kalman", "one_euro", "none"}
        Temporal filter applied to ground truth + noise, as a skeleton
        tracker would (:mod:`hrc_ompl.perception.filtering`; the Kalman
        filter's measurement noise is set to ``noise_m``). Not applied to a
        pose estimator's output, which runs its own pipeline.
    """

    rate_hz: float = 10.0
    latency_s: float = 0.03
    phase_s: float = -0.035
    noise_m: float = 0.01
    preroll_s: float = 3.0
    tracker: str = "kalman"

    def __post_init__(self) -> None:
        require_positive(self.rate_hz, "rate_hz")
        require_positive(self.latency_s, "latency_s", allow_zero=True)
        require_positive(self.noise_m, "noise_m", allow_zero=True)
        require_positive(self.preroll_s, "preroll_s", allow_zero=True)
        if self.tracker not in ("kalman", "one_euro", "none"):
            raise InputError(
                f"tracker must be 'kalman', 'one_euro' or 'none', got {self.tracker!r}"
            )
        if not np.isfinite(self.phase_s):
            raise InputError(f"phase_s must be finite, got {self.phase_s!r}")


class PerceptionStream:
    """Frames of a :class:`PersonTrack` as the monitor receives them.

    Call :meth:`poll(t)` every control step: it returns the frames whose
    arrival time is ``<= t`` in arrival order.

    Parameters
    ----------
    person : PersonTrack or None
        None = an empty cell (frames with no person).
    config : PerceptionConfig
    faults : sequence of Fault
    estimator : PoseEstimator, optional
        Replaces "ground truth + noise" (e.g. the synthetic camera front end).
    seed : int or Generator
    """

    def __init__(
        self,
        person: PersonTrack | None,
        config: PerceptionConfig | None = None,
        *,
        faults: Sequence[Fault] = (),
        estimator: PoseEstimator | None = None,
        seed: int | np.random.Generator = 0,
    ) -> None:
        self.person = person
        self.config = config or PerceptionConfig()
        self.faults = tuple(faults)
        self.estimator = estimator
        self.rng = seed if isinstance(seed, np.random.Generator) else np.random.default_rng(seed)
        period = 1.0 / self.config.rate_hz
        self._k = -int(np.floor(self.config.preroll_s / period + 1e-9))
        self._pending: list[tuple[float, int, Observation]] = []
        self._frozen: dict[int, NDArray] = {}
        self.captured = 0
        self.dropped = 0
        self.tracker = None
        if estimator is None and self.config.tracker != "none":
            from hrc_ompl.perception.filtering import (
                KalmanFilterConfig,
                OneEuroFilterConfig,
                make_filter,
            )

            if self.config.tracker == "kalman":
                fcfg = KalmanFilterConfig(measurement_noise_m=max(self.config.noise_m, 1e-3))
            else:
                fcfg = OneEuroFilterConfig()
            self.tracker = make_filter(fcfg)

    def _capture(self, k: int, t_cap: float) -> tuple[float, Observation] | None:
        cfg = self.config
        self.captured += 1
        arrival = t_cap + cfg.latency_s
        for f in self.faults:
            if not f.active(t_cap):
                continue
            if isinstance(f, Dropout):
                self.dropped += 1
                return None
            if isinstance(f, LatencySpike):
                arrival += f.extra_s
            if isinstance(f, OutOfOrder) and k % 2 == 0:
                arrival += f.delay_s
        true = None if self.person is None else self.person.pose_at(t_cap)
        if true is None:
            return arrival, Observation(t_cap, None)
        if self.estimator is not None:
            pose, mask = self.estimator(t_cap, true)
            pose = np.array(pose, dtype=np.float64)
            mask = np.asarray(mask, dtype=bool)
        else:
            pose = true + self.rng.normal(0.0, cfg.noise_m, true.shape) if cfg.noise_m else true
            mask = np.ones(N_JOINTS, dtype=bool)
            if self.tracker is not None:
                pose, mask, _ = self.tracker.update(t_cap, pose, mask)
            pose = np.array(pose, dtype=np.float64)
            mask = np.asarray(mask, dtype=bool)
        for i, f in enumerate(self.faults):
            if not f.active(t_cap):
                continue
            if isinstance(f, FrozenStream):
                pose = self._frozen.setdefault(i, pose.copy()).copy()
            elif isinstance(f, CorruptJoints):
                js = list(f.joints) or list(range(N_JOINTS))
                pose[js] = f.value
            elif isinstance(f, JointJump):
                js = list(f.joints) or list(range(N_JOINTS))
                pose[js] += as_float_array(f.offset_m, "offset_m", shape_tail=(3,))
        return arrival, Observation(t_cap, pose, mask)

    def poll(self, t: float) -> list[Observation]:
        """Frames arrived by sim time ``t`` (s), oldest arrival first."""
        cfg = self.config
        period = 1.0 / cfg.rate_hz
        while self._k * period + cfg.phase_s <= t + 1e-9:
            t_cap = self._k * period + cfg.phase_s
            got = self._capture(self._k, t_cap)
            if got is not None:
                self._pending.append((got[0], self._k, got[1]))
            self._k += 1
        self._pending.sort(key=lambda x: (x[0], x[1]))
        out = []
        while self._pending and self._pending[0][0] <= t + 1e-9:
            out.append(self._pending.pop(0)[2])
        return out


@dataclass(frozen=True)
class FaultPlan:
    """A list of faults as one configuration value (e.g. for a campaign row)."""

    faults: tuple[Fault, ...] = field(default_factory=tuple)

    @classmethod
    def from_dicts(cls, items: Sequence[dict]) -> FaultPlan:
        return cls(tuple(fault_from_dict(d) for d in items))
