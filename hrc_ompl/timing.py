"""Time parameterisation of joint paths with TOPP-RA, plus hold and stop trajectories.

A planner returns a joint path: ``N`` waypoints, no timing. :func:`time_parameterize`
turns it into a :class:`TimedTrajectory` that passes through every waypoint,
starts and ends at rest, and respects per-joint velocity and acceleration
limits (Pham & Pham, "A New Approach to Time-Optimal Path Parameterization
Based on Reachability Analysis", IEEE T-RO 2018, implemented by ``toppra``).

The geometric path is a natural cubic spline through the waypoints,
parameterised by cumulative joint-space chord length ``s`` (radians), so it
is C2 and TOPP-RA's second-order model is exact on it. Between two waypoints
a cubic spline can bulge away from the straight joint-space segment that a
planner checked; :meth:`TimedTrajectory.max_deviation_rad` measures that
bulge so a caller can re-verify the timed trajectory densely.

TOPP-RA's result is a path velocity ``sd_i`` on a grid ``s_i`` with constant
path acceleration ``u_i`` on each stage; :class:`TimedTrajectory` samples that
exact model (no refitting), so ``q(t)``, ``qd(t)`` and ``qdd(t)`` are
consistent with one another and with the limits (up to the grid
discretisation, which :data:`LIMIT_MARGIN` absorbs).

Units: radians, rad/s, rad/s², seconds. Joint order as in DESIGN.md.
"""

from __future__ import annotations

import bisect
import functools
import logging
import math
from dataclasses import dataclass, field
from typing import Protocol

import numpy as np
from numpy.typing import ArrayLike, NDArray

from hrc_ompl._checks import as_float_array, require_positive
from hrc_ompl.errors import InputError, TimingError

logger = logging.getLogger(__name__)

__all__ = [
    "DEFAULT_ACCELERATION_LIMITS",
    "LIMIT_MARGIN",
    "UR16E_DATASHEET_VELOCITY_LIMITS",
    "TimedTrajectory",
    "TimingConfig",
    "default_velocity_limits",
    "hold_trajectory",
    "stop_trajectory",
    "time_parameterize",
]

N_DOF = 6

#: UR16e maximum joint speeds from the data sheet (rad/s): 120 °/s on base and
#: shoulder, 180 °/s on the elbow and the three wrists. The URDF carries the
#: same values; :func:`default_velocity_limits` reads them from there.
UR16E_DATASHEET_VELOCITY_LIMITS: NDArray[np.float64] = np.deg2rad(
    [120.0, 120.0, 180.0, 180.0, 180.0, 180.0]
)

#: Default joint acceleration limits (rad/s²). Universal Robots publishes no
#: hard joint acceleration limit; URScript's ``movej`` default is 1.4 rad/s²
#: and the controller accepts far more. 3 rad/s² on the three heavy joints and
#: 5 rad/s² on the wrists is a brisk but smooth pick-and-place that a UR16e
#: with payload tracks comfortably (and the twin's drives follow within 1°).
DEFAULT_ACCELERATION_LIMITS: NDArray[np.float64] = np.array([3.0, 3.0, 3.0, 5.0, 5.0, 5.0])

#: Fraction by which the limits handed to TOPP-RA are tightened so that the
#: trajectory sampled *between* grid points still respects the nominal limits
#: (the solver enforces them at the grid points only).
LIMIT_MARGIN = 0.03

#: Consecutive waypoints closer than this (rad, Euclidean over 6 joints) are
#: one waypoint.
DUPLICATE_TOL_RAD = 1e-9

#: Interior samples per TOPP-RA stage at which the limits are re-checked.
_CHECKS_PER_STAGE = 3

#: When re-checking finds a limit exceeded, the time scaling aims this far
#: below the limit, covering peaks between the re-check samples.
_RESCALE_TARGET = 0.995

#: Paths shorter than this (rad) are treated as a single point (hold).
MIN_PATH_LENGTH_RAD = 1e-9


@dataclass(frozen=True)
class TimingConfig:
    """Settings of :func:`time_parameterize`.

    Attributes
    ----------
    velocity_scale : float
        Fraction (0, 1] of the velocity limits to use (a speed override).
    acceleration_scale : float
        Fraction (0, 1] of the acceleration limits to use.
    max_grid_step_rad : float
        Largest spacing of TOPP-RA grid points along the path (rad of chord
        length). Smaller is more accurate and slower (time is linear in the
        number of grid points).
    max_interp_error_rad : float
        Grid refinement target: the spline's second-order deviation from a
        straight line within one grid stage, ``0.5 max|q''| Δs²`` (rad).
        TOPP-RA's cost is ~50-80 µs per grid point here; measured on 50-point
        0.1 rad random walks: 1e-3 → ~750 points, 3e-3 → 460 points (40 %
        faster, 3.5 % longer trajectories), 1e-2 → 270 points (60 % faster,
        14 % longer).
    min_grid_points : int
        Lower bound on the number of grid points of a path.
    max_waypoint_spacing_rad : float or None
        Straight segments longer than this (rad, joint-space Euclidean) get
        extra collinear waypoints before the spline is fitted, which keeps
        the spline close to the planner's polyline: the largest deviation is
        about 0.09 × this spacing × the turning angle's sine at a corner
        (measured: 0.1 rad spacing → < 0.01 rad on sharp random corners)
        at the price of ~10 % more duration. ``None`` fits the spline
        through the given waypoints only (faster, bulges up to ~0.1 rad).
    """

    velocity_scale: float = 1.0
    acceleration_scale: float = 1.0
    max_grid_step_rad: float = 0.05
    max_interp_error_rad: float = 1e-3
    min_grid_points: int = 30
    max_waypoint_spacing_rad: float | None = 0.1

    def __post_init__(self) -> None:
        for name in ("velocity_scale", "acceleration_scale"):
            v = require_positive(getattr(self, name), name)
            if v > 1.0:
                raise InputError(f"{name} must be in (0, 1], got {v!r}")
        require_positive(self.max_grid_step_rad, "max_grid_step_rad")
        require_positive(self.max_interp_error_rad, "max_interp_error_rad")
        if int(self.min_grid_points) < 2:
            raise InputError(f"min_grid_points must be >= 2, got {self.min_grid_points!r}")
        if self.max_waypoint_spacing_rad is not None:
            require_positive(self.max_waypoint_spacing_rad, "max_waypoint_spacing_rad")


class _Path(Protocol):
    """A geometric path ``q(s)``: value and derivatives, batched and scalar."""

    def __call__(self, s: NDArray, nu: int = 0) -> NDArray: ...

    def eval3(self, s: NDArray) -> tuple[NDArray, NDArray, NDArray]: ...

    def eval3_scalar(self, s: float) -> tuple[NDArray, NDArray, NDArray]: ...


class _CubicPath:
    """A C2 cubic spline ``q(s)`` (scipy ``CubicSpline``) with fast evaluation of q, q', q''."""

    def __init__(self, spline) -> None:
        self.spline = spline
        self.x = np.ascontiguousarray(spline.x)
        self._x_list = self.x.tolist()
        self._coef = np.ascontiguousarray(np.moveaxis(spline.c, 0, 1))  # (n, 4, 6)

    def __call__(self, s: NDArray, nu: int = 0) -> NDArray:
        return self.spline(s, nu)

    def eval3(self, s: NDArray) -> tuple[NDArray, NDArray, NDArray]:
        i = np.clip(np.searchsorted(self.x, s, side="right") - 1, 0, len(self.x) - 2)
        h = (s - self.x[i])[:, None]
        c = self._coef[i]  # (M, 4, 6)
        c3, c2, c1, c0 = c[:, 0], c[:, 1], c[:, 2], c[:, 3]
        q = ((c3 * h + c2) * h + c1) * h + c0
        qs = (3.0 * c3 * h + 2.0 * c2) * h + c1
        qss = 6.0 * c3 * h + 2.0 * c2
        return q, qs, qss

    def eval3_scalar(self, s: float) -> tuple[NDArray, NDArray, NDArray]:
        i = min(max(bisect.bisect_right(self._x_list, s) - 1, 0), len(self._x_list) - 2)
        h = s - self._x_list[i]
        c3, c2, c1, c0 = self._coef[i]
        q = ((c3 * h + c2) * h + c1) * h + c0
        qs = (3.0 * h * c3 + 2.0 * c2) * h + c1
        qss = 6.0 * h * c3 + 2.0 * c2
        return q, qs, qss


class _ConstantPath:
    """``q(s) = q0`` for every ``s`` (used by hold trajectories)."""

    def __init__(self, q0: NDArray[np.float64]) -> None:
        self.q0 = q0

    def __call__(self, s: NDArray, nu: int = 0) -> NDArray:
        s = np.asarray(s, dtype=np.float64)
        out = np.zeros((*s.shape, N_DOF))
        if nu == 0:
            out[...] = self.q0
        return out

    def eval3(self, s: NDArray) -> tuple[NDArray, NDArray, NDArray]:
        return self(s, 0), self(s, 1), self(s, 2)

    def eval3_scalar(self, s: float) -> tuple[NDArray, NDArray, NDArray]:
        return self.q0.copy(), np.zeros(N_DOF), np.zeros(N_DOF)


class _LinePath:
    """``q(s) = q0 + s * direction`` with a unit ``direction`` (stop trajectories)."""

    def __init__(self, q0: NDArray[np.float64], direction: NDArray[np.float64]) -> None:
        self.q0 = q0
        self.direction = direction

    def __call__(self, s: NDArray, nu: int = 0) -> NDArray:
        s = np.asarray(s, dtype=np.float64)[..., None]
        if nu == 0:
            return self.q0 + s * self.direction
        if nu == 1:
            return np.broadcast_to(self.direction, (*s.shape[:-1], N_DOF)).copy()
        return np.zeros((*s.shape[:-1], N_DOF))

    def eval3(self, s: NDArray) -> tuple[NDArray, NDArray, NDArray]:
        return self(s, 0), self(s, 1), self(s, 2)

    def eval3_scalar(self, s: float) -> tuple[NDArray, NDArray, NDArray]:
        return self.q0 + s * self.direction, self.direction.copy(), np.zeros(N_DOF)


@dataclass(frozen=True, eq=False)
class TimedTrajectory:
    """A joint trajectory ``q(t)`` on ``[0, duration_s]`` that starts and ends at rest.

    Internally a geometric path ``q(s)`` and a piecewise-constant path
    acceleration: on stage ``i`` (``grid_t[i] <= t < grid_t[i+1]``)
    ``s(t) = s_i + sd_i τ + u_i τ² / 2`` with ``τ = t - grid_t[i]``. This is
    exactly TOPP-RA's model. Build one with :func:`time_parameterize`,
    :func:`hold_trajectory` or :func:`stop_trajectory`.

    Attributes
    ----------
    waypoints : (N, 6) ndarray
        The waypoints the trajectory passes through (rad), as given.
    waypoint_times : (N,) ndarray
        Time (s) at which the trajectory passes each waypoint; non-decreasing,
        ``waypoint_times[0] == 0`` and ``waypoint_times[-1] == duration_s``.
        Duplicate consecutive waypoints share a time.
    grid_s, grid_t, grid_sd : (G,) ndarray
        Path parameter (rad of chord), time (s) and path speed (1/s · rad) at
        the grid points.
    grid_u : (G-1,) ndarray
        Constant path acceleration on each stage.
    kind : str
        ``"toppra"``, ``"hold"`` or ``"stop"``.
    """

    waypoints: NDArray[np.float64]
    waypoint_times: NDArray[np.float64]
    grid_s: NDArray[np.float64]
    grid_t: NDArray[np.float64]
    grid_sd: NDArray[np.float64]
    grid_u: NDArray[np.float64]
    path: _Path = field(repr=False)
    kind: str = "toppra"

    @functools.cached_property
    def _lists(self) -> tuple[list[float], list[float], list[float], list[float]]:
        """The grid as Python lists (fast scalar look-ups in :meth:`_sample_scalar`)."""
        return (
            self.grid_t.tolist(),
            self.grid_s.tolist(),
            self.grid_sd.tolist(),
            self.grid_u.tolist(),
        )

    @property
    def duration_s(self) -> float:
        """Total duration (s)."""
        return float(self.grid_t[-1])

    @property
    def start(self) -> NDArray[np.float64]:
        """``(6,)`` configuration at ``t = 0``."""
        return self.path(np.float64(self.grid_s[0]))

    @property
    def end(self) -> NDArray[np.float64]:
        """``(6,)`` configuration at ``t = duration_s``."""
        return self.path(np.float64(self.grid_s[-1]))

    def sample(
        self, t: ArrayLike
    ) -> tuple[NDArray[np.float64], NDArray[np.float64], NDArray[np.float64]]:
        """Position, velocity and acceleration at times ``t``.

        Parameters
        ----------
        t : float or (...,) array
            Times in seconds from the trajectory start. Times before 0 give
            the start at rest; times after :attr:`duration_s` give the end at
            rest (velocity and acceleration zero).

        Returns
        -------
        q, qd, qdd : (..., 6) ndarray
            rad, rad/s, rad/s².
        """
        if isinstance(t, float | int | np.floating | np.integer):
            return self._sample_scalar(float(t))
        t = as_float_array(t, "t")
        shape = t.shape
        tf = np.clip(t.reshape(-1), 0.0, self.duration_s)
        n_stages = len(self.grid_u)
        i = np.clip(np.searchsorted(self.grid_t, tf, side="right") - 1, 0, n_stages - 1)
        tau = tf - self.grid_t[i]
        u = self.grid_u[i]
        sd = np.maximum(self.grid_sd[i] + u * tau, 0.0)
        s = np.clip(
            self.grid_s[i] + self.grid_sd[i] * tau + 0.5 * u * tau**2,
            self.grid_s[i],
            self.grid_s[i + 1],
        )
        # Clamped outside [0, T]: the state at the nearest end, not accelerating
        # (before 0 a stop trajectory keeps its initial velocity; after T all
        # trajectories are at rest).
        t_flat = t.reshape(-1)
        sd = np.where(t_flat > self.duration_s, 0.0, sd)
        u = np.where((t_flat < 0.0) | (t_flat > self.duration_s), 0.0, u)
        q, qs, qss = self.path.eval3(s)
        qd = qs * sd[:, None]
        qdd = qss * (sd**2)[:, None] + qs * u[:, None]
        return (
            q.reshape(*shape, N_DOF),
            qd.reshape(*shape, N_DOF),
            qdd.reshape(*shape, N_DOF),
        )

    def _sample_scalar(self, t: float):
        """Fast path of :meth:`sample` for one time (the controller calls it every step)."""
        if not math.isfinite(t):
            raise InputError(f"t contains NaN/inf: {t!r}")
        duration = self.duration_s
        tc = min(max(t, 0.0), duration)
        n_stages = len(self.grid_u)
        lists = self._lists
        i = min(max(bisect.bisect_right(lists[0], tc) - 1, 0), n_stages - 1)
        tau = tc - lists[0][i]
        u = lists[3][i]
        sd0 = lists[2][i]
        s0 = lists[1][i]
        sd = max(sd0 + u * tau, 0.0)
        s = min(max(s0 + sd0 * tau + 0.5 * u * tau * tau, s0), lists[1][i + 1])
        if t > duration:
            sd = 0.0
        if t < 0.0 or t > duration:
            u = 0.0
        q, qs, qss = self.path.eval3_scalar(s)
        return q, qs * sd, qss * (sd * sd) + qs * u

    def sample_uniform(self, dt_s: float) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        """Times ``(M,)`` every ``dt_s`` from 0 up to and including the end, and ``q (M, 6)``."""
        dt_s = require_positive(dt_s, "dt_s")
        n = int(np.floor(self.duration_s / dt_s + 1e-9)) + 1
        ts = np.arange(n) * dt_s
        if ts[-1] < self.duration_s - 1e-12:
            ts = np.append(ts, self.duration_s)
        return ts, self.sample(ts)[0]

    def max_deviation_rad(self, samples_per_segment: int = 20) -> float:
        """Largest joint-space distance (rad) from the trajectory to the polyline of waypoints.

        Sampled at ``samples_per_segment`` points between each pair of
        waypoints; each sample between waypoints ``k`` and ``k+1`` is compared
        with the straight segment between them. Zero for hold and stop
        trajectories (their path is the straight line).
        """
        if self.kind != "toppra" or len(self.waypoints) < 3:
            return 0.0
        wt = self.waypoint_times
        worst = 0.0
        frac = np.linspace(0.0, 1.0, samples_per_segment + 2)[1:-1]
        for k in range(len(wt) - 1):
            if wt[k + 1] <= wt[k]:
                continue
            q = self.sample(wt[k] + frac * (wt[k + 1] - wt[k]))[0]
            a, b = self.waypoints[k], self.waypoints[k + 1]
            ab = b - a
            h = np.clip((q - a) @ ab / (ab @ ab), 0.0, 1.0)
            d = np.linalg.norm(q - (a + h[:, None] * ab), axis=1)
            worst = max(worst, float(d.max()))
        return worst


@functools.cache
def default_velocity_limits() -> NDArray[np.float64]:
    """The UR16e joint velocity limits ``(6,)`` rad/s, read from ``urdf/ur16e.urdf``.

    Falls back to :data:`UR16E_DATASHEET_VELOCITY_LIMITS` (with a warning) only
    when the robot model package is not importable.
    """
    try:
        from hrc_ompl.robot import UR16e
    except ImportError:
        logger.warning("hrc_ompl.robot unavailable: using UR16e data-sheet velocity limits")
        return UR16E_DATASHEET_VELOCITY_LIMITS.copy()
    v = np.asarray(UR16e().velocity_limits, dtype=np.float64)
    v.setflags(write=False)
    return v


def _check_limits(x: ArrayLike | None, name: str, default: NDArray) -> NDArray[np.float64]:
    if x is None:
        return np.asarray(default, dtype=np.float64)
    arr = as_float_array(x, name)
    if arr.ndim == 0:
        arr = np.full(N_DOF, float(arr))
    if arr.shape != (N_DOF,):
        raise InputError(f"{name} must have shape ({N_DOF},) or be a scalar, got {arr.shape}")
    if np.any(arr <= 0):
        raise InputError(f"{name} must be > 0 on every joint, got {arr.tolist()}")
    return arr


def _check_path(path: ArrayLike) -> NDArray[np.float64]:
    arr = as_float_array(path, "path", finite=False)
    if arr.ndim != 2 or arr.shape[1] != N_DOF:
        raise InputError(f"path must have shape (N, {N_DOF}), got {arr.shape}")
    if arr.shape[0] == 0:
        raise InputError("path must have at least one waypoint, got an empty (0, 6) array")
    if not np.all(np.isfinite(arr)):
        bad = np.unique(np.nonzero(~np.isfinite(arr))[0])
        raise InputError(f"path contains NaN/inf at waypoint(s) {bad.tolist()}")
    return arr


def _propose_grid(spline, knots: NDArray[np.float64], config: TimingConfig) -> NDArray[np.float64]:
    """Grid points ``(G,)`` covering ``[0, L]`` that include every knot.

    Each knot interval is split evenly into enough stages that a stage is at
    most ``max_grid_step_rad`` long and its second-order interpolation error
    ``0.5 max|q''| Δs²`` stays below ``max_interp_error_rad`` (the criterion
    of ``toppra.interpolator.propose_gridpoints``, evaluated once per
    interval instead of by repeated bisection in Python).
    """
    total = knots[-1]
    step = min(config.max_grid_step_rad, total / (config.min_grid_points - 1))
    probe = np.linspace(0.0, 1.0, 9)
    grid = [knots[:1]]
    for a, b in zip(knots[:-1], knots[1:], strict=True):
        length = b - a
        curv = float(np.max(np.abs(spline(a + probe * length, 2))))
        n_len = np.ceil(length / step)
        n_curv = np.ceil(length * np.sqrt(0.5 * curv / config.max_interp_error_rad))
        n = int(max(1, n_len, n_curv))
        grid.append(np.linspace(a, b, n + 1)[1:])
    return np.concatenate(grid)


def _densify(
    points: NDArray[np.float64], spacing: float | None
) -> tuple[NDArray[np.float64], NDArray[np.int64]]:
    """Insert collinear points so no segment exceeds ``spacing``.

    Returns the dense ``(M, 6)`` points and the index in them of each input point.
    """
    if spacing is None:
        return points, np.arange(len(points))
    lengths = np.linalg.norm(np.diff(points, axis=0), axis=1)
    pieces = np.maximum(1, np.ceil(lengths / spacing - 1e-9)).astype(np.int64)
    out = [points[:1]]
    for a, b, n in zip(points[:-1], points[1:], pieces, strict=True):
        out.append(a + (b - a) * (np.arange(1, n + 1) / n)[:, None])
    return np.concatenate(out), np.r_[0, np.cumsum(pieces)]


def _limit_excess(spline, grid, sd, u, dt, vlim, alim) -> float:
    """Time-scaling factor (>= 1) that makes the sampled trajectory respect the limits.

    TOPP-RA enforces the limits at the grid points; between them the path
    derivatives change and the limits can be exceeded slightly. This samples
    :data:`_CHECKS_PER_STAGE` interior points of every stage.
    """
    frac = (np.arange(1, _CHECKS_PER_STAGE + 1) / (_CHECKS_PER_STAGE + 1))[None, :]
    tau = dt[:, None] * frac
    sd_t = sd[:-1, None] + u[:, None] * tau
    s_t = grid[:-1, None] + sd[:-1, None] * tau + 0.5 * u[:, None] * tau**2
    s_t = np.r_[grid, s_t.ravel()]
    sd_t = np.r_[sd, sd_t.ravel()]
    u_t = np.r_[u, u[-1], np.repeat(u, _CHECKS_PER_STAGE)]
    qs, qss = spline(s_t, 1), spline(s_t, 2)
    v_ratio = np.max(np.abs(qs * sd_t[:, None]) / vlim)
    a_ratio = np.max(np.abs(qss * (sd_t**2)[:, None] + qs * u_t[:, None]) / alim)
    # at a grid point the acceleration jumps; check the left stage's value too
    a_left = np.max(
        np.abs(spline(grid[1:], 2) * (sd[1:] ** 2)[:, None] + spline(grid[1:], 1) * u[:, None])
        / alim
    )
    ratio = max(v_ratio, np.sqrt(max(a_ratio, a_left)))
    return float(ratio / _RESCALE_TARGET) if ratio > 1.0 else 1.0


def time_parameterize(
    path: ArrayLike,
    *,
    velocity_limits: ArrayLike | None = None,
    acceleration_limits: ArrayLike | None = None,
    config: TimingConfig | None = None,
) -> TimedTrajectory:
    """Time-optimal, rest-to-rest timing of a joint path under velocity and acceleration limits.

    Parameters
    ----------
    path : (N, 6) array
        Waypoints (rad), N >= 1. Consecutive duplicates are merged; a path
        that collapses to one point becomes a zero-duration hold at it.
    velocity_limits : (6,) array or scalar, optional
        Symmetric joint speed limits (rad/s), > 0. Default: the UR16e URDF
        limits (:func:`default_velocity_limits`).
    acceleration_limits : (6,) array or scalar, optional
        Symmetric joint acceleration limits (rad/s²), > 0. Default
        :data:`DEFAULT_ACCELERATION_LIMITS`.
    config : TimingConfig, optional
        Speed/acceleration overrides and grid resolution.

    Returns
    -------
    TimedTrajectory
        Passes through every waypoint at ``waypoint_times``, at rest at both ends.

    Raises
    ------
    InputError
        Bad shapes, NaN/inf, or limits <= 0.
    TimingError
        TOPP-RA could not parameterise the path (it never returns a partial
        or unchecked result).
    """
    import toppra
    import toppra.algorithm
    import toppra.constraint
    from scipy.interpolate import CubicSpline

    config = config or TimingConfig()
    waypoints = _check_path(path)
    vlim = _check_limits(velocity_limits, "velocity_limits", default_velocity_limits())
    alim = _check_limits(acceleration_limits, "acceleration_limits", DEFAULT_ACCELERATION_LIMITS)

    steps = np.linalg.norm(np.diff(waypoints, axis=0), axis=1)
    keep = np.r_[True, steps > DUPLICATE_TOL_RAD]
    unique_index = np.cumsum(keep) - 1  # original waypoint -> unique waypoint
    unique = waypoints[keep]
    knots = np.r_[0.0, np.cumsum(np.linalg.norm(np.diff(unique, axis=0), axis=1))]
    if len(unique) == 1 or knots[-1] < MIN_PATH_LENGTH_RAD:
        logger.debug("path collapses to one point: zero-duration hold")
        hold = hold_trajectory(unique[0], 0.0)
        return TimedTrajectory(
            waypoints=waypoints,
            waypoint_times=np.zeros(len(waypoints)),
            grid_s=hold.grid_s,
            grid_t=hold.grid_t,
            grid_sd=hold.grid_sd,
            grid_u=hold.grid_u,
            path=hold.path,
            kind="hold",
        )

    dense, unique_pos = _densify(unique, config.max_waypoint_spacing_rad)
    knots = np.r_[0.0, np.cumsum(np.linalg.norm(np.diff(dense, axis=0), axis=1))]
    spline = CubicSpline(knots, dense, bc_type="natural", axis=0)
    grid = _propose_grid(spline, knots, config)
    margin = 1.0 - LIMIT_MARGIN
    v_used = vlim * config.velocity_scale * margin
    a_used = alim * config.acceleration_scale * margin
    geometric = toppra.SplineInterpolator(knots, dense, bc_type="natural")
    constraints = [
        toppra.constraint.JointVelocityConstraint(v_used),
        toppra.constraint.JointAccelerationConstraint(
            a_used, discretization_scheme=toppra.constraint.DiscretizationType.Interpolation
        ),
    ]
    try:
        instance = toppra.algorithm.TOPPRA(
            constraints, geometric, gridpoints=grid, solver_wrapper="seidel"
        )
        instance.compute_parameterization(0.0, 0.0)
    except Exception as exc:  # toppra raises assorted errors on degenerate input
        raise TimingError(f"TOPP-RA failed on a {len(unique)}-waypoint path: {exc}") from exc
    data = instance.problem_data
    code = data.return_code
    if code != toppra.algorithm.ParameterizationReturnCode.Ok:
        raise TimingError(
            f"TOPP-RA could not parameterise the {len(unique)}-waypoint path "
            f"(length {knots[-1]:.3f} rad): {code.value}"
        )
    sd = np.asarray(data.sd_vec, dtype=np.float64)
    sd = np.maximum(sd, 0.0)
    if sd.shape != grid.shape or not np.all(np.isfinite(sd)):
        raise TimingError("TOPP-RA returned a non-finite path velocity profile")
    ds = np.diff(grid)
    sd_sum = sd[1:] + sd[:-1]
    if np.any(sd_sum <= 0.0):
        stuck = int(np.argmax(sd_sum <= 0.0))
        raise TimingError(
            f"TOPP-RA profile stops inside the path (stage {stuck} at s={grid[stuck]:.4f} rad)"
        )
    dt = 2.0 * ds / sd_sum
    grid_t = np.r_[0.0, np.cumsum(dt)]
    grid_u = (sd[1:] ** 2 - sd[:-1] ** 2) / (2.0 * ds)
    scale = _limit_excess(
        spline, grid, sd, grid_u, dt, vlim * config.velocity_scale, alim * config.acceleration_scale
    )
    if scale > 1.0:
        # Uniform time scaling t -> scale * t divides velocities by ``scale``
        # and accelerations by ``scale**2``: the limits then hold everywhere
        # we checked, at the price of a slightly longer trajectory.
        logger.debug("limits exceeded between grid points by %.4f: time-scaling", scale)
        sd, grid_u, dt = sd / scale, grid_u / scale**2, dt * scale
        grid_t = np.r_[0.0, np.cumsum(dt)]
    knot_index = np.searchsorted(grid, knots)
    knot_times = grid_t[knot_index]
    knot_times[-1] = grid_t[-1]
    logger.debug(
        "TOPP-RA: %d waypoints, %d grid points, duration %.3f s",
        len(unique),
        len(grid),
        grid_t[-1],
    )
    return TimedTrajectory(
        waypoints=waypoints,
        waypoint_times=knot_times[unique_pos][unique_index],
        grid_s=grid,
        grid_t=grid_t,
        grid_sd=sd,
        grid_u=grid_u,
        path=_CubicPath(spline),
        kind="toppra",
    )


def hold_trajectory(q: ArrayLike, duration_s: float) -> TimedTrajectory:
    """Stay at ``q`` (6,) rad for ``duration_s`` >= 0 seconds, at rest."""
    q0 = as_float_array(q, "q")
    if q0.shape != (N_DOF,):
        raise InputError(f"q must have shape ({N_DOF},), got {q0.shape}")
    duration_s = require_positive(duration_s, "duration_s", allow_zero=True)
    return TimedTrajectory(
        waypoints=q0[None, :].copy(),
        waypoint_times=np.zeros(1),
        grid_s=np.zeros(2),
        grid_t=np.array([0.0, duration_s]),
        grid_sd=np.zeros(2),
        grid_u=np.zeros(1),
        path=_ConstantPath(q0.copy()),
        kind="hold",
    )


def stop_trajectory(
    q: ArrayLike,
    qd: ArrayLike,
    acceleration_limits: ArrayLike | None = None,
) -> TimedTrajectory:
    """Decelerate from ``(q, qd)`` to rest as fast as the acceleration limits allow.

    All joints decelerate together along the current velocity direction (a
    straight joint-space line tangent to the motion), so the arm keeps its
    heading and every joint stops at the same time
    ``T = max_j |qd_j| / a_j``; the arm travels ``qd · T / 2``.

    Parameters
    ----------
    q, qd : (6,) array
        Current position (rad) and velocity (rad/s).
    acceleration_limits : (6,) array or scalar, optional
        Deceleration limits (rad/s²), default :data:`DEFAULT_ACCELERATION_LIMITS`.

    Returns
    -------
    TimedTrajectory
        ``kind == "stop"``; a zero-duration hold when ``qd`` is zero.
    """
    q0 = as_float_array(q, "q")
    v0 = as_float_array(qd, "qd")
    for name, arr in (("q", q0), ("qd", v0)):
        if arr.shape != (N_DOF,):
            raise InputError(f"{name} must have shape ({N_DOF},), got {arr.shape}")
    alim = _check_limits(acceleration_limits, "acceleration_limits", DEFAULT_ACCELERATION_LIMITS)
    speed = float(np.linalg.norm(v0))
    if speed <= 0.0:
        return hold_trajectory(q0, 0.0)
    stop_time = float(np.max(np.abs(v0) / alim))
    length = 0.5 * speed * stop_time
    direction = v0 / speed
    end = q0 + length * direction
    return TimedTrajectory(
        waypoints=np.stack([q0, end]),
        waypoint_times=np.array([0.0, stop_time]),
        grid_s=np.array([0.0, length]),
        grid_t=np.array([0.0, stop_time]),
        grid_sd=np.array([speed, 0.0]),
        grid_u=np.array([-speed / stop_time]),
        path=_LinePath(q0.copy(), direction),
        kind="stop",
    )
