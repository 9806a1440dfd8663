"""Batched distance kernels between points, segments and capsules.

The functions exported here are the fast (numba) versions; the plain numpy
ground truth they are tested against lives in :mod:`hrc_ompl.geometry.reference`
and a torch version (any device) in :mod:`hrc_ompl.geometry.torch_kernels`
(imported on demand, so ``import hrc_ompl.geometry`` does not load torch).

All lengths are metres; points are ``(..., 3)`` arrays in any common frame.

>>> import numpy as np
>>> from hrc_ompl.geometry import segment_segment_distance
>>> float(segment_segment_distance([0, 0, 0], [1, 0, 0], [0.5, -1, 1], [0.5, 1, 1]))
1.0
"""

from hrc_ompl.geometry.fast import (
    PARALLEL_MIN_PAIRS,
    benchmark_segseg,
    capsule_distance,
    capsule_distance_matrix,
    point_segment_distance,
    segment_segment_closest,
    segment_segment_distance,
    segment_segment_distance_matrix,
    segment_segment_distance_pairs,
)

__all__ = [
    "PARALLEL_MIN_PAIRS",
    "benchmark_segseg",
    "capsule_distance",
    "capsule_distance_matrix",
    "point_segment_distance",
    "segment_segment_closest",
    "segment_segment_distance",
    "segment_segment_distance_matrix",
    "segment_segment_distance_pairs",
]
