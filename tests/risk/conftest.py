"""Fixtures for the risk-field tests: the UR16e, scenes, a duck-typed stand-in arm."""

from __future__ import annotations

import numpy as np
import pytest


class TwoLinkStandIn:
    """The smallest object RiskField accepts: ``capsules(q)`` and ``capsule_radii``.

    Two capsules along +X from the origin, turned about +Z by ``q[0]`` and
    lifted by ``q[1]`` (m); the other joints are ignored.
    """

    capsule_radii = np.array([0.08, 0.05])

    def capsules(self, q):
        q = np.atleast_2d(q)
        c, s = np.cos(q[:, 0]), np.sin(q[:, 0])
        z = 0.6 + q[:, 1]
        d = np.stack([c, s, np.zeros_like(c)], axis=-1)
        base = np.stack([np.zeros_like(c), np.zeros_like(c), z], axis=-1)
        mid, tip = base + 0.5 * d, base + 0.9 * d
        return np.stack([np.stack([base, mid], 1), np.stack([mid, tip], 1)], axis=1)


@pytest.fixture(scope="session")
def robot():
    from hrc_ompl.robot import UR16e

    return UR16e()


@pytest.fixture
def stand_in():
    return TwoLinkStandIn()
