"""Fixtures shared by the perception tests: a camera, its mount, a person."""

from __future__ import annotations

import numpy as np
import pytest

from hrc_ompl.perception import CameraIntrinsics, CameraMount, reference_skeleton


@pytest.fixture(scope="session")
def intrinsics() -> CameraIntrinsics:
    """320x240, 70 deg horizontal field of view (fx = fy ~ 228 px)."""
    return CameraIntrinsics.from_fov(320, 240, 70.0)


@pytest.fixture(scope="session")
def front_mount() -> CameraMount:
    """A camera 3 m in front of the person at 1.6 m, looking at the hips."""
    return CameraMount.looking_at((3.0, 0.4, 1.6), (0.0, 0.0, 1.0))


@pytest.fixture(scope="session")
def standing() -> np.ndarray:
    """A 1.75 m adult at the origin facing the camera side (+X), turned 0.2 rad."""
    return reference_skeleton(1.75, (0.0, 0.0), facing_rad=0.2)
