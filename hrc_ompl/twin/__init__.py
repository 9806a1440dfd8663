"""The SAPIEN digital twin (the only subpackage that imports ``sapien``).

- :class:`DigitalTwin`: UR16e + capsule people + workcell, physics only, with
  ground truth (contacts, exact clearance) every step; :class:`TwinConfig`.
- :class:`JointTrajectoryController`: follows a
  :class:`~hrc_ompl.timing.TimedTrajectory` through the joint drives.
- :class:`HumanMotion`: a ``(T, 15, 3)`` clip placed in space and time
  (numpy only; importing it does not load SAPIEN).

``import hrc_ompl.twin`` stays cheap: SAPIEN loads when a twin is built.
"""

from hrc_ompl.twin.controller import JointCommand, JointTrajectoryController
from hrc_ompl.twin.motion import HumanMotion

__all__ = [
    "Contact",
    "DigitalTwin",
    "GroundTruth",
    "HumanMotion",
    "JointCommand",
    "JointTrajectoryController",
    "TruthSummary",
    "TwinConfig",
]

_SCENE = {"Contact", "DigitalTwin", "GroundTruth", "TruthSummary", "TwinConfig"}


def __getattr__(name: str):
    if name in _SCENE:
        from hrc_ompl.twin import scene

        return getattr(scene, name)
    raise AttributeError(f"module 'hrc_ompl.twin' has no attribute {name!r}")
