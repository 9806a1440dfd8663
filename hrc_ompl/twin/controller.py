"""The twin's joint trajectory controller: follow a :class:`~hrc_ompl.timing.TimedTrajectory`.

Every physics step the twin asks the controller for the set point at the
*end* of the step (PhysX drives are implicit: they pull toward the target
over the step) and writes it to the joint drives: position target ``q(t)``
and velocity target ``qd(t)`` for the PD drive, plus the feed-forward torques
for gravity and Coriolis/centrifugal effects that the twin computes with
``compute_passive_force``. Between trajectories, and after one ends, the
controller holds the last commanded position.

Swapping trajectories mid-motion (a hold, a replanned detour) is the
caller's responsibility to make continuous: start the new trajectory at the
current commanded state, e.g. with :func:`hrc_ompl.timing.stop_trajectory`.
"""

from __future__ import annotations

import logging
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray

from hrc_ompl._checks import as_float_array
from hrc_ompl.errors import InputError
from hrc_ompl.timing import TimedTrajectory, hold_trajectory

logger = logging.getLogger(__name__)

__all__ = ["JointCommand", "JointTrajectoryController"]


@dataclass(frozen=True)
class JointCommand:
    """One set point: ``q, qd, qdd`` are ``(6,)`` rad, rad/s, rad/s² at ``time_s``."""

    time_s: float
    q: NDArray[np.float64]
    qd: NDArray[np.float64]
    qdd: NDArray[np.float64]


class JointTrajectoryController:
    """Follows timed joint trajectories; holds position when none is active.

    Parameters
    ----------
    joints : sequence of PhysxArticulationJoint, optional
        The 6 active joints whose drives receive the targets. ``None`` makes a
        controller that only computes set points (useful for tests and for
        the monitor's own bookkeeping).
    q_hold : (6,) array
        Initial hold position (rad).
    """

    def __init__(self, joints=None, *, q_hold: ArrayLike) -> None:
        q0 = as_float_array(q_hold, "q_hold")
        if q0.shape != (6,):
            raise InputError(f"q_hold must have shape (6,), got {q0.shape}")
        if joints is not None and len(joints) != 6:
            raise InputError(f"joints must be the 6 active joints, got {len(joints)}")
        self._joints = list(joints) if joints is not None else None
        self._trajectory: TimedTrajectory = hold_trajectory(q0, 0.0)
        self._start_time_s = 0.0
        self._last: JointCommand | None = None

    @property
    def trajectory(self) -> TimedTrajectory:
        """The active trajectory (a zero-length hold when idle)."""
        return self._trajectory

    @property
    def start_time_s(self) -> float:
        """Simulated time at which the active trajectory's ``t = 0`` plays."""
        return self._start_time_s

    @property
    def end_time_s(self) -> float:
        """Simulated time at which the active trajectory ends."""
        return self._start_time_s + self._trajectory.duration_s

    @property
    def last_command(self) -> JointCommand | None:
        """The last set point written to the drives."""
        return self._last

    def follow(self, trajectory: TimedTrajectory, start_time_s: float) -> None:
        """Play ``trajectory`` with its ``t = 0`` at simulated time ``start_time_s``."""
        if not isinstance(trajectory, TimedTrajectory):
            raise InputError(
                f"trajectory must be a TimedTrajectory, got {type(trajectory).__name__}"
            )
        if not np.isfinite(start_time_s):
            raise InputError(f"start_time_s must be finite, got {start_time_s!r}")
        self._trajectory = trajectory
        self._start_time_s = float(start_time_s)
        logger.debug(
            "follow %s trajectory of %.3f s from t=%.3f",
            trajectory.kind,
            trajectory.duration_s,
            start_time_s,
        )

    def hold(self, q: ArrayLike, time_s: float = 0.0) -> None:
        """Hold position ``q (6,)`` from ``time_s`` on."""
        self.follow(hold_trajectory(q, 0.0), time_s)

    def finished(self, time_s: float) -> bool:
        """True when the active trajectory has ended at ``time_s``."""
        return time_s >= self.end_time_s

    def command(self, time_s: float) -> JointCommand:
        """The set point at simulated time ``time_s`` (clamped to the trajectory's ends)."""
        q, qd, qdd = self._trajectory.sample(float(time_s) - self._start_time_s)
        return JointCommand(float(time_s), q, qd, qdd)

    def apply(self, time_s: float) -> JointCommand:
        """Write the set point at ``time_s`` to the joint drives and return it."""
        cmd = self.command(time_s)
        if self._joints is not None:
            for joint, q, qd in zip(self._joints, cmd.q, cmd.qd, strict=True):
                joint.set_drive_target(float(q))
                joint.set_drive_velocity_target(float(qd))
        self._last = cmd
        return cmd
