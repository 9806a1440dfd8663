"""Small stand-ins for the twin, the risk field and the planner (pure-logic monitor tests).

The "robot" is a point: joints 0-2 are its x, y, z (m), joints 3-5 are unused.
Its risk and its predicted clearance against a person are functions of the
horizontal distance to the person's spine; the planner detours sideways
around the person's current position. The person is a real 15-joint
skeleton (:func:`neutral_pose`), so the ground-truth clearance uses the real
capsule model.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import pytest

from hrc_ompl.execution import (
    ExecutionMonitor,
    KinematicPlant,
    MonitorConfig,
    PerceptionConfig,
    PerceptionStream,
    PersonTrack,
    Segment,
    run_loop,
    trial_metrics,
)
from hrc_ompl.human import ROOT, HumanModel, neutral_pose
from hrc_ompl.timing import time_parameterize

VLIM = np.full(6, 0.5)
ALIM = np.full(6, 1.0)
RISK_SCALE = 50.0
BODY_RADIUS = 0.3
ROBOT_RADIUS = 0.05
INFLUENCE = 0.5


class PointRobot:
    """A point "arm" at ``q[:3]`` with a 5 cm capsule."""

    capsule_links = ("tool",)
    capsule_radii = np.array([0.05])

    def capsules(self, q):
        q = np.atleast_2d(np.asarray(q, dtype=np.float64))
        p = q[:, None, :3]
        return np.stack([p, p], axis=2)  # (B, 1, 2, 3)

    def tool_pose(self, q):
        q = np.atleast_2d(np.asarray(q, dtype=np.float64))
        out = np.tile(np.eye(4), (len(q), 1, 1))
        out[:, :3, 3] = q[:, :3]
        return out


class FakeField:
    """U at step i = w_i * 50 * max(0, 1 - (horizontal distance to the spine - 0.3) / 0.5).

    Clearance at step i = horizontal distance to the spine - 0.3 (body) - 0.05 (robot).
    """

    tau = 20.0

    def __init__(self, poses):
        self.roots = np.asarray(poses)[:, ROOT, :2]
        self.w = np.full(len(self.roots), 1.0 / len(self.roots))

    def _u(self, q, steps):
        q = np.atleast_2d(q)
        d = np.linalg.norm(q[:, None, :2] - self.roots[None], axis=-1) - BODY_RADIUS
        u = self.w * RISK_SCALE * np.clip(1.0 - d / INFLUENCE, 0.0, None)
        if steps is None:
            return u.sum(axis=1)
        return u[np.arange(len(q)), np.asarray(steps)]

    def total(self, q):
        return self._u(q, None)

    def at_steps(self, q, steps):
        return self._u(q, steps)

    def clearance(self, q, steps=None):
        q = np.atleast_2d(q)
        d = np.linalg.norm(q[:, None, :2] - self.roots[None], axis=-1) - BODY_RADIUS - ROBOT_RADIUS
        if steps is None:
            return d.min(axis=1)
        return d[np.arange(len(q)), np.asarray(steps)]


@dataclass
class FakeResult:
    status: str
    reason: str
    path: np.ndarray | None
    planning_time_s: float = 0.0
    nodes_explored: int = 0
    nodes_used: int = 0
    tree_edges: np.ndarray | None = None  # (E, 2, 6), as PlanResult carries A-RRT*'s trees


class DetourPlanner:
    """Detour sideways (+x) around the person's current position; fails ``fail_first`` times."""

    def __init__(self, fail_first: int = 0):
        self.calls = 0
        self.fail_first = fail_first

    def __call__(self, start, goal, field, *, time_limit_s, seed):
        self.calls += 1
        if self.calls <= self.fail_first:
            return FakeResult("timeout", "stand-in failure", None, time_limit_s, 10, 0)
        root = field.roots[0]
        for off in (0.8, 1.0, 1.3, 1.7):
            via1 = np.array([root[0] + off, start[1] + 0.2 * (goal[1] - start[1]), start[2]])
            via2 = np.array([root[0] + off, goal[1] - 0.2 * (goal[1] - start[1]), goal[2]])
            pts = np.vstack([start[:3], via1, via2, goal[:3]])
            path = np.zeros((4, 6))
            path[:, :3] = pts
            dense = np.vstack(
                [np.linspace(a, b, 50) for a, b in zip(path[:-1], path[1:], strict=True)]
            )
            if np.all(field.total(dense) < 0.8 * field.tau):  # the release threshold
                tree = np.stack([path[:-1], path[1:]], axis=1)  # the path as a 3-edge "tree"
                return FakeResult("exact", "ok", path, 0.001, 120, 4, tree)
        return FakeResult("approximate", "no detour", None, 0.001, 200, 0)


def timing(path):
    return time_parameterize(path, velocity_limits=VLIM, acceleration_limits=ALIM)


class World:
    """Builds the monitor + loop around the stand-ins."""

    def __init__(self):
        self.robot = PointRobot()
        self.human = HumanModel()

    def segments(self, start, goal):
        path = np.zeros((2, 6))
        path[0, :3], path[1, :3] = start, goal
        return [Segment(goal=path[1], nominal=timing(path), name="leg")]

    def run(
        self,
        *,
        person_xy=(0.0, 0.0),
        person=True,
        config=None,
        predictor=None,
        planner=None,
        faults=(),
        t_max_s=20.0,
        start=(0.0, -1.5, 0.5),
        goal=(0.0, 1.5, 0.5),
        track=None,
        noise_m=0.005,
        keep_frames=False,
    ):
        from hrc_ompl.execution.sensing import TimeoutPlanner
        from hrc_ompl.forecast.base import ConstantVelocityPredictor

        config = config or MonitorConfig(predictor="constant_velocity")
        planner = planner or DetourPlanner()
        wrapped = TimeoutPlanner(planner, faults)
        monitor = ExecutionMonitor(
            config,
            predictor=predictor or ConstantVelocityPredictor(),
            risk_factory=lambda poses, mask, spread: FakeField(poses),
            planner=wrapped,
            timing=timing,
            checker=None,
            acceleration_limits=ALIM,
            robot=self.robot,
        )
        if track is None and person:
            track = PersonTrack(neutral_pose(person_xy, yaw=np.pi)[None], 10.0)
        segs = self.segments(start, goal)
        plant = KinematicPlant(self.robot, self.human, dt_s=0.02)
        plant.reset(segs[0].nominal.start)
        stream = PerceptionStream(track, PerceptionConfig(noise_m=noise_m), faults=faults, seed=1)
        monitor.keep_frames = keep_frames
        monitor.start(0.0, segs)
        log = run_loop(
            monitor,
            plant,
            stream,
            person=track,
            t_max_s=t_max_s,
            hooks=(wrapped,),
            keep_person=keep_frames,
        )
        nominal = sum(s.nominal.duration_s for s in segs)
        res = trial_metrics(monitor, log, robot=self.robot, nominal_task_time_s=nominal)
        return monitor, log, res, planner


@pytest.fixture
def world() -> World:
    return World()


@pytest.fixture
def detour_planner():
    """The stand-in planner class (``detour_planner(fail_first=2)``)."""
    return DetourPlanner
