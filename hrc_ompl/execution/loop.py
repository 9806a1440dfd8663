"""The closed loop: person -> perception -> monitor -> drives -> plant, one physics step at a time.

:func:`run_loop` advances sim time in steps of the plant's ``dt_s``. At each
step ``t`` it poses the person, records the ground truth (clearance,
contacts) of the current state, delivers the perception frames that have
arrived, lets the monitor run its due events and tick, and sends the
monitor's command to the plant. The monitor's tick period must be a whole
number of physics steps so ticks fall exactly on steps.
"""

from __future__ import annotations

import logging
import math
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from numpy.typing import NDArray

from hrc_ompl.errors import InputError
from hrc_ompl.execution.monitor import ExecutionMonitor
from hrc_ompl.execution.plant import Plant
from hrc_ompl.execution.sensing import PerceptionStream, PersonTrack

logger = logging.getLogger(__name__)

__all__ = ["LoopLog", "run_loop"]


@dataclass
class LoopLog:
    """Per-physics-step record of one closed-loop run.

    Attributes
    ----------
    t_s : (S,) sim times (s).
    q : (S, 6) measured joint positions (rad).
    q_cmd : (S, 6) commanded joint positions (rad).
    clearance_m : (S,) ground-truth clearance (m, +inf without a person).
    contact_links : robot links that touched the person at any step.
    contact_steps : number of steps with a contact.
    person : (S, 15, 3) true person pose (NaN without one), kept when requested.
    """

    t_s: NDArray[np.float64]
    q: NDArray[np.float64]
    q_cmd: NDArray[np.float64]
    clearance_m: NDArray[np.float64]
    contact_links: tuple[str, ...]
    contact_steps: int
    dt_s: float
    person: NDArray[np.float64] | None = None
    extra: dict = field(default_factory=dict)


def run_loop(
    monitor: ExecutionMonitor,
    plant: Plant,
    stream: PerceptionStream,
    *,
    person: PersonTrack | None,
    t_max_s: float,
    settle_s: float = 0.0,
    hooks: tuple[Any, ...] = (),
    keep_person: bool = False,
) -> LoopLog:
    """Run until the monitor is done (plus ``settle_s``) or ``t_max_s`` of sim time.

    ``monitor.start`` must have been called and the plant reset to the
    start configuration. ``hooks`` are objects with a writable ``now``
    attribute (e.g. :class:`~.sensing.TimeoutPlanner`) set to the sim time
    before every monitor step.
    """
    dt = float(plant.dt_s)
    ratio = monitor.config.tick_s / dt
    if abs(ratio - round(ratio)) > 1e-6:
        raise InputError(f"tick_s={monitor.config.tick_s} must be a multiple of dt_s={dt}")
    n_max = int(math.ceil(t_max_s / dt)) + 1
    ts, qs, qcs, cl, pp = [], [], [], [], []
    links: set[str] = set()
    contact_steps = 0
    done_at = None
    for k in range(n_max):
        t = k * dt
        if abs(plant.time_s - t) > 1e-6:
            raise InputError(f"plant time {plant.time_s:.6f} s is not the loop time {t:.6f} s")
        pose = None if person is None else person.pose_at(t)
        plant.set_person(pose)
        q, qd = plant.state()
        gt = plant.ground_truth()
        if gt.contact_links:
            contact_steps += 1
            links.update(gt.contact_links)
        for h in hooks:
            h.now = t
        for obs in stream.poll(t):
            monitor.receive(obs)
        monitor.step(t, q, qd)
        q_cmd, _ = monitor.command(t)
        ts.append(t)
        qs.append(q)
        qcs.append(q_cmd)
        cl.append(gt.clearance_m)
        if keep_person:
            pp.append(np.full((15, 3), np.nan) if pose is None else pose)
        if monitor.done:
            if done_at is None:
                done_at = t
            if t - done_at >= settle_s:
                break
        plant.step(monitor.motion_at(t + dt))
    return LoopLog(
        t_s=np.asarray(ts),
        q=np.asarray(qs),
        q_cmd=np.asarray(qcs),
        clearance_m=np.asarray(cl),
        contact_links=tuple(sorted(links)),
        contact_steps=contact_steps,
        dt_s=dt,
        person=np.asarray(pp) if keep_person else None,
    )
