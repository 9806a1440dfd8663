"""The UR16e model: URDF parsing, batched FK, capsules, analytic IK, collision.

``import hrc_ompl.robot`` is cheap (numpy only); numba compiles the FK
kernels on first use (cached on disk), torch loads only in
:meth:`RobotModel.torch_kinematics`, and python-fcl only with the collision
classes (:class:`CollisionChecker`, :class:`Workcell`, :class:`Box`).
"""

from __future__ import annotations

from typing import TYPE_CHECKING

from hrc_ompl.robot.limits import clip_to_limits, within_limits, wrap_angle
from hrc_ompl.robot.model import RobotModel, UR16e, default_urdf_path, load_robot

if TYPE_CHECKING:
    from hrc_ompl.robot.collision import Box, CollisionChecker, Workcell

__all__ = [
    "Box",
    "CollisionChecker",
    "RobotModel",
    "UR16e",
    "Workcell",
    "clip_to_limits",
    "default_urdf_path",
    "load_robot",
    "within_limits",
    "wrap_angle",
]

_LAZY = {"Box", "CollisionChecker", "Workcell"}


def __getattr__(name: str):
    if name in _LAZY:
        from hrc_ompl.robot import collision

        return getattr(collision, name)
    raise AttributeError(f"module 'hrc_ompl.robot' has no attribute {name!r}")
