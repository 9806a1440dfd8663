"""What the closed loop drives: a plant that follows joint commands and reports ground truth.

:class:`Plant` is the protocol the loop needs; the SAPIEN digital twin
(:mod:`hrc_ompl.twin`) implements it through :mod:`hrc_ompl.execution.twin_plant`,
and :class:`KinematicPlant` implements it without a simulator (the arm is
exactly where it is commanded; ground truth from exact capsule distances),
which is what unit tests and quick sweeps use.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, Protocol

import numpy as np
from numpy.typing import NDArray

from hrc_ompl._checks import require_positive

__all__ = ["GroundTruth", "KinematicPlant", "Plant", "capsule_clearance"]


@dataclass(frozen=True)
class GroundTruth:
    """Robot-person truth at one physics step.

    ``clearance_m`` is the exact minimum robot-capsule to human-capsule
    distance (m; +inf without a person, negative when overlapping);
    ``contact_links`` names the robot links touching the person.
    """

    clearance_m: float
    contact_links: tuple[str, ...] = ()


class Plant(Protocol):
    """A robot the closed loop commands once per physics step of ``dt_s``.

    :meth:`step` advances from ``time_s`` to ``time_s + dt_s`` while the
    drives follow ``target`` (a :class:`~.monitor.Motion`: a timed
    trajectory placed on the sim clock), as a joint trajectory controller
    does; :meth:`set_person` poses the person for the ground truth (a plant
    that animates the person itself may ignore it).
    """

    dt_s: float
    time_s: float

    def reset(self, q0: NDArray) -> None: ...

    def set_person(self, pose: NDArray | None) -> None: ...

    def step(self, target: Any) -> None: ...

    def state(self) -> tuple[NDArray, NDArray]: ...

    def ground_truth(self) -> GroundTruth: ...


def capsule_clearance(
    robot: Any, human: Any, q: NDArray, pose: NDArray | None
) -> tuple[float, tuple[str, ...]]:
    """Exact min distance (m) between the robot's link capsules at ``q (6,)`` and a person.

    ``pose`` ``(15, 3)`` (or None: ``+inf``). Returns the clearance and the
    names of the robot capsule links that overlap the person.
    """
    if pose is None:
        return float("inf"), ()
    caps = robot.capsules(np.asarray(q, dtype=np.float64)[None])[0]
    segs, radii = human.capsules(pose)
    return _clearance(robot, caps, segs, radii)


def _clearance(robot, caps, segs, radii) -> tuple[float, tuple[str, ...]]:
    from hrc_ompl.geometry import capsule_distance_matrix

    d = capsule_distance_matrix(caps, robot.capsule_radii, segs, radii)
    per_link = d.min(axis=1)
    names = tuple(str(robot.capsule_links[i]) for i in np.flatnonzero(per_link < 0.0))
    return float(per_link.min()), names


class KinematicPlant:
    """An ideal arm: the joint state equals the command at every step.

    Parameters
    ----------
    robot : UR16e-like
        ``capsules(q) -> (B, L, 2, 3)``, ``capsule_radii (L,)``, ``capsule_links``.
    human : HumanModel
        Capsule model of the person for the ground-truth clearance.
    dt_s : float
        Physics/control step (s).
    """

    def __init__(self, robot: Any, human: Any, dt_s: float = 0.01) -> None:
        self.robot = robot
        self.human = human
        self.dt_s = require_positive(dt_s, "dt_s")
        self._q = np.zeros(6)
        self._qd = np.zeros(6)
        self.time_s = 0.0
        self._steps = 0
        self._pose: NDArray | None = None
        self._caps_key: NDArray | None = None
        self._human_caps = None

    def reset(self, q0: NDArray) -> None:
        self._q = np.array(q0, dtype=np.float64)
        self._qd = np.zeros(6)
        self.time_s = 0.0
        self._steps = 0

    def set_person(self, pose: NDArray | None) -> None:
        self._pose = None if pose is None else np.asarray(pose, dtype=np.float64)

    def step(self, target: Any) -> None:
        self._steps += 1
        self.time_s = self._steps * self.dt_s
        q, qd, _ = target.traj.sample(self.time_s - target.t_start)
        self._q, self._qd = q, qd

    def state(self) -> tuple[NDArray, NDArray]:
        return self._q.copy(), self._qd.copy()

    def ground_truth(self) -> GroundTruth:
        if self._pose is None:
            return GroundTruth(float("inf"))
        if self._caps_key is None or not np.array_equal(self._caps_key, self._pose):
            self._caps_key = self._pose.copy()
            self._human_caps = self.human.capsules(self._pose)
        caps = self.robot.capsules(self._q[None])[0]
        c, links = _clearance(self.robot, caps, *self._human_caps)
        return GroundTruth(c, links)
