"""The UR16e joint space for OMPL, with the angular continuity of the paper.

Each joint is one OMPL subspace of a :class:`ompl.base.CompoundStateSpace`:

- a joint whose URDF range covers at least a full turn (the UR16e: ±2π on
  every joint) is *periodic* and becomes an :class:`ompl.base.SO2StateSpace`
  — values live in ``[-π, π)``, distances and interpolation go the short
  way round. This is the paper's steering modulo 2π (DESIGN.md):
  ``q_new = q1 + Δ · d / ‖d‖`` with ``d = wrap(q2 − q1)``, and every OMPL
  planner that runs in this space inherits it;
- any other joint is a bounded real line (:class:`ompl.base.RealVectorStateSpace`
  of dimension 1) with the URDF limits.

The numpy functions below implement exactly the same semantics on arrays
(``(B, n)`` configurations), so batched code and OMPL agree to the bit:

``joint_difference(q1, q2)``
    The signed step from ``q1`` to ``q2``: for periodic joints
    ``d − 2π·round(d / 2π)`` with ``d = q2 − q1``, i.e. DESIGN.md's
    ``wrap(q2 − q1)`` except that a difference of exactly ±π keeps its sign
    (as :class:`~ompl.base.SO2StateSpace` does).
``joint_interpolate(q1, q2, t)``
    ``q1 + t · joint_difference(q1, q2)``, re-wrapped to ``[-π, π)``.
``joint_distance(q1, q2)``
    The Euclidean norm of the difference (rad). OMPL's compound space sums
    the per-joint distances instead (an L1 norm); the package's planners,
    objective and benchmark use this Euclidean one.

Joint limits. A path in wrapped coordinates is a path on the circle; the
robot executes :func:`unwrap_path` of it, which starts exactly at the real
start (which may lie outside ``[-π, π)``) and accumulates the short steps.
The last waypoint then equals the goal *modulo 2π* (exactly the goal unless
a joint crosses the ±π seam on the way); :func:`unwrap_path` reports
whether the unwrapped path stays inside the URDF limits.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np
from numpy.typing import ArrayLike, NDArray
from ompl import base as ob

from hrc_ompl._checks import as_batch, as_float_array
from hrc_ompl.errors import InputError
from hrc_ompl.spaces import ompl_logging

__all__ = [
    "JointStateSpace",
    "array_to_state",
    "array_to_states",
    "joint_difference",
    "joint_distance",
    "joint_interpolate",
    "make_joint_space",
    "make_ur16e_space",
    "path_length",
    "state_to_array",
    "states_to_array",
    "unwrap_path",
    "wrap_to_pi",
]

TWO_PI = 2.0 * math.pi
#: A joint is periodic when its range is at least this (rad): a full turn.
_FULL_TURN = TWO_PI - 1e-9

ompl_logging.install()


# --------------------------------------------------------------------------- numpy semantics
def _mask(periodic: ArrayLike | bool, n: int) -> NDArray[np.bool_]:
    m = np.asarray(periodic, dtype=bool)
    if m.ndim == 0:
        return np.full(n, bool(m))
    if m.shape != (n,):
        raise InputError(f"periodic must be a bool or shape ({n},), got {m.shape}")
    return m


def wrap_to_pi(q: ArrayLike, periodic: ArrayLike | bool = True) -> NDArray[np.float64]:
    """Canonical values: periodic joints wrapped to ``[-π, π)``, others unchanged.

    Parameters
    ----------
    q : (..., n) array
        Joint values (rad).
    periodic : bool or (n,) bool
        Which joints are periodic.
    """
    q = as_float_array(q, "q", finite=False)
    m = _mask(periodic, q.shape[-1])
    return np.where(m, np.mod(q + math.pi, TWO_PI) - math.pi, q)


def joint_difference(
    q1: ArrayLike, q2: ArrayLike, periodic: ArrayLike | bool = True
) -> NDArray[np.float64]:
    """Signed joint step from ``q1`` to ``q2`` (broadcasting ``(..., n)``), rad.

    Periodic joints take the short way round (``|d| <= π``).
    """
    q1 = np.asarray(q1, dtype=np.float64)
    q2 = np.asarray(q2, dtype=np.float64)
    d = q2 - q1
    m = _mask(periodic, d.shape[-1])
    return np.where(m, d - TWO_PI * np.round(d / TWO_PI), d)


def joint_distance(
    q1: ArrayLike, q2: ArrayLike, periodic: ArrayLike | bool = True
) -> NDArray[np.float64]:
    """Euclidean norm of :func:`joint_difference` (rad), shape ``(...)``."""
    return np.linalg.norm(joint_difference(q1, q2, periodic), axis=-1)


def joint_interpolate(
    q1: ArrayLike, q2: ArrayLike, t: ArrayLike, periodic: ArrayLike | bool = True
) -> NDArray[np.float64]:
    """Points ``q1 + t · joint_difference(q1, q2)``, periodic joints re-wrapped.

    Parameters
    ----------
    q1, q2 : (n,) or (E, n) array
        Segment ends (rad).
    t : (T,) array
        Fractions in ``[0, 1]``.

    Returns
    -------
    (T, n) or (E, T, n) ndarray
    """
    q1 = np.asarray(q1, dtype=np.float64)
    q2 = np.asarray(q2, dtype=np.float64)
    t = np.asarray(t, dtype=np.float64)
    d = joint_difference(q1, q2, periodic)
    pts = q1[..., None, :] + t[:, None] * d[..., None, :]
    return wrap_to_pi(pts, periodic)


def path_length(path: ArrayLike, periodic: ArrayLike | bool = True) -> float:
    """Sum of :func:`joint_distance` over consecutive waypoints of ``path (N, n)`` (rad)."""
    p = as_float_array(path, "path")
    if p.ndim != 2:
        raise InputError(f"path must have shape (N, n), got {p.shape}")
    if len(p) < 2:
        return 0.0
    return float(joint_distance(p[:-1], p[1:], periodic).sum())


def unwrap_path(
    path: ArrayLike,
    periodic: ArrayLike | bool = True,
    *,
    start: ArrayLike | None = None,
    lower: ArrayLike | None = None,
    upper: ArrayLike | None = None,
) -> tuple[NDArray[np.float64], bool]:
    """The continuous joint trajectory the robot executes for a wrapped path.

    Parameters
    ----------
    path : (N, n) array
        Waypoints (rad); periodic joints may be in any 2π branch.
    periodic : bool or (n,) bool
    start : (n,) array, optional
        The robot's real start configuration (equal to ``path[0]`` modulo 2π
        on periodic joints); default ``path[0]``.
    lower, upper : (n,) array, optional
        Joint limits to check (rad).

    Returns
    -------
    unwrapped : (N, n) ndarray
        ``unwrapped[0] == start`` and ``unwrapped[i] = unwrapped[i-1] +
        joint_difference(path[i-1], path[i])``.
    within_limits : bool
        True when every waypoint is inside ``[lower, upper]`` (always True
        without limits). Straight segments between waypoints stay inside
        then too (the limits are a box).
    """
    p = as_float_array(path, "path")
    if p.ndim != 2 or len(p) == 0:
        raise InputError(f"path must have shape (N, n) with N >= 1, got {p.shape}")
    n = p.shape[1]
    s = p[0] if start is None else as_float_array(start, "start", shape_tail=(n,))
    if s.shape != (n,):
        raise InputError(f"start must have shape ({n},), got {s.shape}")
    gap = joint_difference(s, p[0], periodic)
    if np.max(np.abs(gap)) > 1e-6:
        raise InputError(f"start must equal path[0] modulo 2π, differs by {gap}")
    steps = joint_difference(p[:-1], p[1:], periodic)
    out = np.empty_like(p)
    out[0] = s
    if len(p) > 1:
        out[1:] = s + np.cumsum(steps, axis=0)
    ok = True
    if lower is not None:
        ok &= bool(np.all(out >= np.asarray(lower, dtype=np.float64) - 1e-9))
    if upper is not None:
        ok &= bool(np.all(out <= np.asarray(upper, dtype=np.float64) + 1e-9))
    return out, ok


# --------------------------------------------------------------------------- OMPL space
_GET = ob.CompoundStateSpace.getValueAddressAtIndex


class JointStateSpace(ob.CompoundStateSpace):
    """An OMPL joint space: one SO2 (periodic) or bounded-R subspace per joint.

    Parameters
    ----------
    joint_names : sequence of str
        The n joints, in the column order of ``q``.
    lower, upper : (n,) array
        Joint limits from the URDF (rad).
    continuous : bool
        Treat joints whose range covers a full turn as periodic (SO2). With
        False every joint is a bounded real line and paths are plain linear
        interpolation in joint coordinates.

    Attributes
    ----------
    joint_names : tuple of str
    lower, upper : (n,) ndarray
        The URDF limits (rad).
    periodic : (n,) bool ndarray
        Joints represented by SO2 (values in ``[-π, π)``).
    bounds_low, bounds_high : (n,) ndarray
        The bounds OMPL samples in: ``±π`` on periodic joints, the limits on
        the others.

    Notes
    -----
    Conversions (:meth:`to_array`, :meth:`set_state`) cost about 2 µs and
    6 µs per state; batched code should stay in numpy and convert only at
    the OMPL boundary.
    """

    def __init__(
        self,
        joint_names: Sequence[str],
        lower: ArrayLike,
        upper: ArrayLike,
        *,
        continuous: bool = True,
    ) -> None:
        super().__init__()
        names = tuple(str(x) for x in joint_names)
        n = len(names)
        lo = as_float_array(lower, "lower", shape_tail=(n,))
        hi = as_float_array(upper, "upper", shape_tail=(n,))
        if lo.shape != (n,) or hi.shape != (n,):
            raise InputError(f"lower/upper must have shape ({n},), got {lo.shape}, {hi.shape}")
        if np.any(hi <= lo):
            raise InputError(f"upper must be > lower for every joint, got {lo} .. {hi}")
        self.joint_names = names
        self.lower = lo.copy()
        self.upper = hi.copy()
        self.periodic = np.asarray(
            [bool(continuous) and (h - lo_) >= _FULL_TURN for lo_, h in zip(lo, hi, strict=True)]
        )
        self.bounds_low = np.where(self.periodic, -math.pi, lo)
        self.bounds_high = np.where(self.periodic, math.pi, hi)
        self.dimension = n
        for i, name in enumerate(names):
            if self.periodic[i]:
                sub = ob.SO2StateSpace()
            else:
                sub = ob.RealVectorStateSpace(1)
                sub.setBounds(float(lo[i]), float(hi[i]))
            sub.setName(name)
            self.addSubspace(sub, 1.0)
        self.setName("UR16eJointSpace" if n == 6 else "JointSpace")
        # no bound method on self: a nanobind instance is not garbage-collected
        # through a reference cycle, and the space would outlive the interpreter
        self._so2 = tuple(bool(x) for x in self.periodic)

    # -- conversions ---------------------------------------------------------
    def state_to_array(self, state: ob.State) -> NDArray[np.float64]:
        """``(n,)`` joint values of one OMPL state (rad)."""
        g = _GET
        return np.array([g(self, state, i) for i in range(self.dimension)])

    def to_array(self, states: Sequence[ob.State]) -> NDArray[np.float64]:
        """``(N, n)`` joint values of a sequence of OMPL states (rad)."""
        g, n = _GET, self.dimension
        out = np.empty((len(states), n))
        for k, s in enumerate(states):
            out[k] = [g(self, s, i) for i in range(n)]
        return out

    def set_state(self, state: ob.State, q: ArrayLike) -> None:
        """Write ``q (n,)`` into an OMPL state (periodic joints wrapped to ``[-π, π)``)."""
        v = self.canonical(np.asarray(q, dtype=np.float64).reshape(self.dimension))
        for i, so2 in enumerate(self._so2):
            if so2:
                state[i].value = float(v[i])
            else:
                state[i][0] = float(v[i])

    def from_array(self, q: ArrayLike, si: ob.SpaceInformation) -> list[ob.State]:
        """New OMPL states (owned by Python) for ``q (N, n)`` or ``(n,)``."""
        qb, _ = as_batch(q, "q", self.dimension)
        out = []
        for row in qb:
            s = si.allocState()
            self.set_state(s, row)
            out.append(s)
        return out

    # -- numpy semantics (the same as the OMPL space) ------------------------
    def canonical(self, q: ArrayLike) -> NDArray[np.float64]:
        """:func:`wrap_to_pi` with this space's periodic joints."""
        return wrap_to_pi(q, self.periodic)

    def joint_difference(self, q1: ArrayLike, q2: ArrayLike) -> NDArray[np.float64]:
        """:func:`joint_difference` with this space's periodic joints."""
        return joint_difference(q1, q2, self.periodic)

    def joint_distance(self, q1: ArrayLike, q2: ArrayLike) -> NDArray[np.float64]:
        """:func:`joint_distance` (Euclidean, rad) with this space's periodic joints."""
        return joint_distance(q1, q2, self.periodic)

    def joint_interpolate(self, q1: ArrayLike, q2: ArrayLike, t: ArrayLike):
        """:func:`joint_interpolate` with this space's periodic joints."""
        return joint_interpolate(q1, q2, t, self.periodic)

    def in_bounds(self, q: ArrayLike) -> NDArray[np.bool_]:
        """``(B,)`` True where the non-periodic joints are inside their limits."""
        qb, _ = as_batch(q, "q", self.dimension, finite=False)
        ok = (qb >= self.bounds_low - 1e-12) | self.periodic
        ok &= (qb <= self.bounds_high + 1e-12) | self.periodic
        return np.all(ok & np.isfinite(qb), axis=1)

    def sample_uniform(self, rng: np.random.Generator, n: int) -> NDArray[np.float64]:
        """``(n, dim)`` configurations uniform in the sampling bounds."""
        return rng.uniform(self.bounds_low, self.bounds_high, size=(int(n), self.dimension))


def make_joint_space(
    joint_names: Sequence[str], lower: ArrayLike, upper: ArrayLike, *, continuous: bool = True
) -> JointStateSpace:
    """A :class:`JointStateSpace` for any arm (names and URDF limits)."""
    return JointStateSpace(joint_names, lower, upper, continuous=continuous)


def make_ur16e_space(robot=None, *, continuous: bool = True) -> JointStateSpace:
    """The UR16e joint space, bounds from the URDF (every joint ±2π → SO2).

    Parameters
    ----------
    robot : RobotModel, optional
        Default :class:`hrc_ompl.robot.UR16e`.
    continuous : bool
        Periodic (SO2) joints with modulo-2π steering (the paper); False for
        plain bounded joint coordinates.

    Examples
    --------
    >>> space = make_ur16e_space()
    >>> ss = og.SimpleSetup(space)      # doctest: +SKIP
    """
    if robot is None:
        from hrc_ompl.robot import UR16e

        robot = UR16e()
    return JointStateSpace(robot.joint_names, robot.lower, robot.upper, continuous=continuous)


# --------------------------------------------------------------------------- free helpers
def _space_of(space_or_si) -> JointStateSpace:
    sp = space_or_si
    if isinstance(sp, ob.SpaceInformation):
        sp = sp.getStateSpace()
    if not isinstance(sp, JointStateSpace):
        raise InputError(
            f"expected a JointStateSpace (make_ur16e_space) or its SpaceInformation, "
            f"got {type(space_or_si).__name__}"
        )
    return sp


def states_to_array(states: Sequence[ob.State], space) -> NDArray[np.float64]:
    """``(N, n)`` joint values of OMPL states of ``space`` (a JointStateSpace or its SI)."""
    return _space_of(space).to_array(states)


def state_to_array(state: ob.State, space) -> NDArray[np.float64]:
    """``(n,)`` joint values of one OMPL state of ``space``."""
    return _space_of(space).state_to_array(state)


def array_to_states(q: ArrayLike, si: ob.SpaceInformation) -> list[ob.State]:
    """New OMPL states (owned by Python, freed with them) for ``q (N, n)`` or ``(n,)``."""
    return _space_of(si).from_array(q, si)


def array_to_state(q: ArrayLike, state: ob.State, space) -> None:
    """Write ``q (n,)`` into an existing OMPL state of ``space``."""
    _space_of(space).set_state(state, q)
