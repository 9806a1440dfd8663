"""APF-gated state validity and batched motion validation, for OMPL and plain numpy.

>>> from hrc_ompl.validity import ApfValidityChecker, BatchedMotionValidator
>>> vc = ApfValidityChecker(si, CollisionChecker(robot, Workcell()), field)   # doctest: +SKIP
>>> si.setStateValidityChecker(vc)
>>> si.setMotionValidator(BatchedMotionValidator(si, vc))

The numpy engine (:mod:`hrc_ompl.validity.core`: :class:`StateEvaluator`,
:class:`EdgeResolution`, the escape rule) and the dense re-verification
(:func:`verify_path`) need no OMPL objects.
"""

from hrc_ompl.validity.core import (
    EdgeResolution,
    SegmentCheck,
    StateEvaluator,
    admissible_prefix,
    check_segments,
    check_segments_reference,
    is_admissible_path,
    lever_arms,
    segment_points,
    segment_points_reference,
)
from hrc_ompl.validity.ompl_adapters import ApfValidityChecker, BatchedMotionValidator
from hrc_ompl.validity.verify import PathCheck, densify_path, verify_path

__all__ = [
    "ApfValidityChecker",
    "BatchedMotionValidator",
    "EdgeResolution",
    "PathCheck",
    "SegmentCheck",
    "StateEvaluator",
    "admissible_prefix",
    "check_segments",
    "check_segments_reference",
    "densify_path",
    "is_admissible_path",
    "lever_arms",
    "segment_points",
    "segment_points_reference",
    "verify_path",
]
