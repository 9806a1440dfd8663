"""Scene builders shared by the risk tests (imported by name; not a test module)."""

from __future__ import annotations

import numpy as np

from hrc_ompl.human import neutral_pose


def walking(start_xy, velocity_xy, n_steps=11, yaw=None, dt=0.1):
    """A person walking in a straight line: ``(n_steps, 15, 3)`` (perfect CV forecast)."""
    v = np.asarray(velocity_xy, float)
    if yaw is None:
        yaw = float(np.arctan2(v[1], v[0])) if np.any(v) else 0.0
    return np.stack(
        [neutral_pose(tuple(np.asarray(start_xy) + v * dt * i), yaw=yaw) for i in range(n_steps)]
    )


def random_scene(rng, n_people=1, n_steps=11, spread_ok=False):
    """People scattered 0.2-1.2 m from the base with random walks; returns (poses, spread)."""
    people, spreads = [], []
    for _ in range(n_people):
        r, a = rng.uniform(0.2, 1.2), rng.uniform(-np.pi, np.pi)
        start = (r * np.cos(a), r * np.sin(a))
        p = walking(start, rng.uniform(-1.0, 1.0, 2), n_steps, yaw=rng.uniform(-np.pi, np.pi))
        p = p + rng.normal(0.0, 0.03, p.shape)
        people.append(p)
        spreads.append(rng.uniform(0.0, 0.05, (n_steps, 15)) if spread_ok else None)
    return people, spreads
