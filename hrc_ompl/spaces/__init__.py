"""OMPL state spaces for the arm: the UR16e joint space with modulo-2π steering.

>>> from hrc_ompl.spaces import make_ur16e_space, states_to_array, array_to_states
>>> space = make_ur16e_space()                      # SO2 x 6, bounds from the URDF
>>> ss = og.SimpleSetup(space)                      # doctest: +SKIP

Importing this package also routes OMPL's console output into Python
logging (:mod:`hrc_ompl.spaces.ompl_logging`).
"""

from hrc_ompl.spaces import ompl_logging
from hrc_ompl.spaces.joint_space import (
    JointStateSpace,
    array_to_state,
    array_to_states,
    joint_difference,
    joint_distance,
    joint_interpolate,
    make_joint_space,
    make_ur16e_space,
    path_length,
    state_to_array,
    states_to_array,
    unwrap_path,
    wrap_to_pi,
)

__all__ = [
    "JointStateSpace",
    "array_to_state",
    "array_to_states",
    "joint_difference",
    "joint_distance",
    "joint_interpolate",
    "make_joint_space",
    "make_ur16e_space",
    "ompl_logging",
    "path_length",
    "state_to_array",
    "states_to_array",
    "unwrap_path",
    "wrap_to_pi",
]
