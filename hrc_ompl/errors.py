"""The package's exception hierarchy: one base class, narrow subclasses.

Bad *arguments* (wrong shape, NaN, out-of-range settings) raise
:class:`InputError`, which is also a :class:`ValueError`, so callers that
catch ``ValueError`` keep working.
"""

from __future__ import annotations


class HrcOmplError(Exception):
    """Base class of every error raised by hrc-ompl."""


class InputError(HrcOmplError, ValueError):
    """An argument has the wrong shape, type or value; the message names it."""


class ModelFileError(HrcOmplError, ValueError):
    """A model file (URDF, BVH, checkpoint, recording) is missing or malformed.

    The message names the file and, where known, the element or line.
    """


class PlanningError(HrcOmplError):
    """A planner could not produce a safe path; the message says why."""


class TimingError(HrcOmplError):
    """Time parameterisation (TOPP-RA) failed or got invalid input."""


class SafetyHold(HrcOmplError):
    """Raised where fail-safe logic must stop the arm (stale or invalid data)."""


class OptionalDependencyError(HrcOmplError, ImportError):
    """An optional extra (``mediapipe``, ``ray``) is missing; the message says what to install."""
