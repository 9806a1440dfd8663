"""Skeleton observations as the monitor receives them, and the history it forecasts from.

An :class:`Observation` is one processed perception frame: its capture time
(``stamp_s``), and the person's 15 joints (NaN + mask where a joint is not
seen) or ``None`` when the frame shows nobody. :class:`ObservationBuffer`
accepts frames in arrival order, refuses out-of-order and implausible ones,
tracks how fresh and how alive the stream is, and resamples what it holds to
the predictor's fixed 10 Hz history grid.
"""

from __future__ import annotations

import logging
from collections import deque
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from hrc_ompl.errors import InputError
from hrc_ompl.human import N_JOINTS, ROOT, check_skeleton

logger = logging.getLogger(__name__)

__all__ = ["IngestResult", "Observation", "ObservationBuffer"]


@dataclass(frozen=True, eq=False)
class Observation:
    """One perception frame.

    Attributes
    ----------
    stamp_s : float
        Capture time (s, simulated clock).
    pose : (15, 3) ndarray or None
        Joint positions (m, world frame), NaN where unobserved; None = the
        frame was processed and shows no person.
    mask : (15,) bool ndarray or None
        True = observed; None = "every finite joint is observed".
    """

    stamp_s: float
    pose: NDArray[np.float64] | None
    mask: NDArray[np.bool_] | None = None

    def __post_init__(self) -> None:
        if not np.isfinite(self.stamp_s):
            raise InputError(f"stamp_s must be finite, got {self.stamp_s!r}")
        if self.pose is None:
            return
        p = check_skeleton(self.pose, "pose")
        if p.shape != (N_JOINTS, 3):
            raise InputError(f"pose must have shape ({N_JOINTS}, 3), got {p.shape}")
        m = np.all(np.isfinite(p), axis=-1)
        if self.mask is not None:
            mk = np.asarray(self.mask, dtype=bool)
            if mk.shape != (N_JOINTS,):
                raise InputError(f"mask must have shape ({N_JOINTS},), got {mk.shape}")
            m = m & mk
        p = np.where(m[:, None], p, np.nan)
        object.__setattr__(self, "pose", p)
        object.__setattr__(self, "mask", m)

    @property
    def has_person(self) -> bool:
        """True when at least one joint is observed."""
        return self.pose is not None and bool(self.mask.any())


@dataclass(frozen=True)
class IngestResult:
    """What :meth:`ObservationBuffer.ingest` did with a frame."""

    accepted: bool
    reason: str = ""
    jump: bool = False


class ObservationBuffer:
    """Accepted frames, newest last, with freshness, liveness and plausibility checks.

    Parameters
    ----------
    dt_s : float
        History grid step (s), the forecaster's rate (0.1).
    max_joint_speed_mps : float
        Faster apparent joint motion between consecutive frames is a jump.
    capacity : int
        Frames kept.
    """

    def __init__(self, dt_s: float = 0.1, max_joint_speed_mps: float = 5.0, capacity: int = 64):
        self.dt_s = float(dt_s)
        self.max_joint_speed_mps = float(max_joint_speed_mps)
        self._frames: deque[Observation] = deque(maxlen=int(capacity))
        self._last_stamp = -np.inf
        self._last_change_stamp = -np.inf
        self._last_person: Observation | None = None
        self.rejected_out_of_order = 0
        self.jumps = 0

    @property
    def latest(self) -> Observation | None:
        """The newest accepted frame (with or without a person)."""
        return self._frames[-1] if self._frames else None

    @property
    def last_person(self) -> Observation | None:
        """The newest accepted frame that showed a person."""
        return self._last_person

    def age_s(self, t_s: float) -> float:
        """Seconds since the newest accepted frame was captured (inf if none)."""
        return float(t_s - self._last_stamp)

    def frozen_for_s(self) -> float:
        """How long (s) the stream has repeated an identical skeleton (0 if it is changing)."""
        if self._last_person is None or self.latest is None or not self.latest.has_person:
            return 0.0
        return float(self._last_stamp - self._last_change_stamp)

    def ingest(self, obs: Observation) -> IngestResult:
        """Accept ``obs`` unless it is out of order; flag implausible jumps.

        A jump (some joint observed in both frames moved faster than
        ``max_joint_speed_mps``) still accepts the frame, but clears the
        history before it: the old track and the new one are not the same
        person as far as the forecaster is concerned.
        """
        if obs.stamp_s <= self._last_stamp:
            self.rejected_out_of_order += 1
            return IngestResult(
                False, f"out of order: stamp {obs.stamp_s:.3f} <= {self._last_stamp:.3f}"
            )
        jump = False
        prev = self._last_person
        if obs.has_person and prev is not None:
            both = obs.mask & prev.mask
            dt = obs.stamp_s - prev.stamp_s
            if both.any() and dt > 0:
                speed = np.linalg.norm(obs.pose[both] - prev.pose[both], axis=-1).max() / dt
                if speed > self.max_joint_speed_mps:
                    jump = True
            changed = not (
                np.array_equal(obs.mask, prev.mask)
                and np.array_equal(obs.pose[obs.mask], prev.pose[prev.mask])
            )
        else:
            changed = True
        if jump:
            self.jumps += 1
            self._frames.clear()
        self._frames.append(obs)
        self._last_stamp = obs.stamp_s
        if obs.has_person:
            if changed or jump:
                self._last_change_stamp = obs.stamp_s
            self._last_person = obs
        return IngestResult(True, "jump" if jump else "", jump)

    def history(self, n_frames: int) -> tuple[NDArray[np.float64], NDArray[np.bool_], float]:
        """The last ``n_frames`` on the 10 Hz grid ending at the newest person frame.

        Grid time ``g_i = t_ref - (n_frames - 1 - i) dt``; each grid point
        takes the frame captured within ``dt / 2`` of it, else it is missing
        (NaN, mask False). Frames without a person are missing too.

        Returns
        -------
        history : (n_frames, 15, 3) ndarray
        mask : (n_frames, 15) bool ndarray
        t_ref : float
            Capture time of the newest person frame (the forecast's "now").
        """
        last = self._last_person
        hist = np.full((n_frames, N_JOINTS, 3), np.nan)
        mask = np.zeros((n_frames, N_JOINTS), dtype=bool)
        if last is None:
            return hist, mask, -np.inf
        t_ref = last.stamp_s
        frames = [f for f in self._frames if f.has_person]
        stamps = np.array([f.stamp_s for f in frames])
        grid = t_ref - (n_frames - 1 - np.arange(n_frames)) * self.dt_s
        idx = np.clip(np.searchsorted(stamps, grid), 0, len(stamps) - 1)
        for i, g in enumerate(grid):
            best = None
            for j in (idx[i] - 1, idx[i]):
                if (
                    0 <= j < len(stamps)
                    and abs(stamps[j] - g) <= 0.5 * self.dt_s + 1e-9
                    and (best is None or abs(stamps[j] - g) < abs(stamps[best] - g))
                ):
                    best = j
            if best is not None:
                hist[i] = frames[best].pose
                mask[i] = frames[best].mask
        return hist, mask, t_ref

    def person_velocity(self) -> NDArray[np.float64]:
        """``(15, 3)`` m/s velocity from the last two person frames (zeros if unknown)."""
        frames = [f for f in self._frames if f.has_person][-2:]
        if len(frames) < 2:
            return np.zeros((N_JOINTS, 3))
        a, b = frames
        dt = b.stamp_s - a.stamp_s
        both = a.mask & b.mask
        v = np.zeros((N_JOINTS, 3))
        if dt > 0:
            v[both] = (b.pose[both] - a.pose[both]) / dt
            # Unseen joints move with the body: use the root's (or the mean) velocity.
            ref = v[ROOT] if both[ROOT] else (v[both].mean(axis=0) if both.any() else 0.0)
            v[~both] = ref
        return v
