"""Batched state and edge checks in numpy (no OMPL): the engine under the OMPL adapters.

A configuration is **valid** when it is inside the joint bounds, free of
collision with the static workcell and with itself
(:meth:`hrc_ompl.robot.CollisionChecker.in_collision`), and its APF risk is
below the threshold, ``U(q) < τ`` (:meth:`hrc_ompl.risk.RiskField.total`).

Edge resolution (DESIGN.md, "Lessons from peers")
-------------------------------------------------
A straight joint-space segment ``q(s) = q1 + s·Δq`` is checked at ``m + 1``
evenly spaced configurations. Every point ``x`` of the robot's surface moves
at speed ``|ẋ| <= Σ_j L_j |q̇_j|``, where the *lever arm* ``L_j`` bounds how
fast any capsule surface point moves per rad/s of joint ``j``
(:func:`lever_arms`). So between two consecutive checks no point of the arm
moves more than ``Σ_j L_j |Δq_j| / m``, and

    m = ceil( Σ_j L_j |Δq_j| / step_m ),    step_m = fraction × r_min

keeps that Cartesian motion below ``fraction`` (default 0.5) of the smallest
capsule radius ``r_min`` (UR16e: 55 mm → 27.5 mm per check). With the
UR16e's lever arms (about 1.3 m for the base and shoulder joints down to
0.2 m for the last wrist) this is one check every ~0.02 rad of shoulder
motion and every ~0.13 rad of wrist-3 motion — instead of OMPL's default of
1 % of the space extent (~0.19 rad on any joint here).

Collision margin
----------------
Because no surface point moves more than ``step_m`` between two checks, a
signed distance to the workcell above ``step_m / 2`` at every check of a
segment proves the whole continuous segment clear of the workcell
(``collision_margin_m`` of :class:`StateEvaluator`; A-RRT* uses
``step_m``). Robot self pairs are checked for a positive distance only
(some UR16e link pairs are a constant 15–25 mm apart by construction).

Escape and approach ramps (U at or above the threshold)
------------------------------------------------------
When the person has come close, the robot's current configuration may
already be unsafe. Replanning must still start there, so a path may begin
with an **escape ramp**: along the path's checked configurations (in path
order) a configuration with ``U >= τ`` is admissible only if its risk is
*strictly lower* than that of the configuration before it. Once a checked
configuration is below τ, every later one stays below τ — except on an
**approach ramp** at the very end of the path, where the risk may rise
strictly toward a goal that is itself above the (planning) threshold:
A-RRT* plans with a margin, ``τ_p = (1 − risk_margin) τ``, and a goal with
``τ_p <= U(goal) < τ`` is still valid. Collisions are never admissible.
:func:`admissible_prefix` implements the rule (``escape``: allow the escape
ramp, ``rise``: allow the approach ramp); with neither, ``U < τ`` is
required everywhere after the first point. Every subsequence of an
admissible sequence is admissible, which is what lets
:func:`check_segments` reject a segment from a few coarse points.
"""

from __future__ import annotations

import logging
import math
import weakref
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray

from hrc_ompl._checks import as_batch, require_positive
from hrc_ompl.errors import InputError
from hrc_ompl.validity import _fused
from hrc_ompl.validity import _segment_kernels as _sk

__all__ = [
    "EdgeResolution",
    "SegmentCheck",
    "StateEvaluator",
    "admissible_prefix",
    "check_segments",
    "check_segments_reference",
    "is_admissible_path",
    "lever_arms",
    "segment_points",
    "segment_points_reference",
]

logger = logging.getLogger(__name__)

TWO_PI = 2.0 * math.pi

#: checker -> {margin: checker of the same robot in the grown workcell}
_MARGIN_CHECKERS: weakref.WeakKeyDictionary = weakref.WeakKeyDictionary()


# --------------------------------------------------------------------------- lever arms
def lever_arms(
    robot,
    *,
    n_samples: int = 512,
    seed: int = 0,
    margin: float = 1.15,
) -> NDArray[np.float64]:
    """Per-joint bound ``L_j`` (m/rad) on the speed of any capsule surface point.

    For joint ``j``, the capsule end points move at ``|∂p/∂q_j|`` (finite
    differences of :meth:`robot.capsules`), an interior point of a capsule
    axis no faster than its faster end (the axis moves rigidly), and a
    surface point at most ``r`` (the capsule radius) faster than its axis
    point, because a link turns at ``|q̇_j|`` about joint ``j``'s axis. The
    bound is the maximum of ``max_end_speed + r`` over the capsules that move
    and over sampled configurations — uniform in ``[-π, π)`` plus the
    stretched-out home pose, where lever arms are longest — times ``margin``
    for configurations between the samples. A joint that moves no capsule
    shape (it spins a capsule about its own axis, like the UR16e's wrist 3)
    still gets ``r_min`` so that the risk field's surface samples, which do
    turn, are covered.

    Parameters
    ----------
    robot : RobotModel
        Anything with ``capsules(q) -> (B, L, 2, 3)``, ``capsule_radii (L,)``
        and ``dof``/``joint_names``.
    n_samples : int
        Random configurations (besides home).
    seed : int
        Seed of the samples (the result is deterministic).
    margin : float
        Safety factor >= 1 on the sampled maximum.

    Returns
    -------
    (n,) ndarray
        Metres of surface motion per radian of each joint.
    """
    require_positive(margin, "margin")
    if margin < 1.0:
        raise InputError(f"margin must be >= 1, got {margin!r}")
    n = len(robot.joint_names)
    rng = np.random.default_rng(seed)
    q = np.vstack([np.zeros((1, n)), rng.uniform(-math.pi, math.pi, (int(n_samples), n))])
    radii = np.asarray(robot.capsule_radii, dtype=np.float64)
    base = robot.capsules(q)  # (B, L, 2, 3)
    h = 1e-6
    out = np.empty(n)
    for j in range(n):
        qj = q.copy()
        qj[:, j] += h
        v = np.linalg.norm(robot.capsules(qj) - base, axis=-1) / h  # (B, L, 2)
        vmax = v.max(axis=2)  # (B, L)
        moving = vmax > 1e-9
        speed = np.where(moving, vmax + radii[None, :], 0.0)
        # floor: a joint that only spins symmetric capsules about their axes
        # (UR16e wrist 3) still moves the risk field's surface samples
        out[j] = margin * max(float(speed.max()), float(radii.min()))
    return out


@dataclass(frozen=True)
class EdgeResolution:
    """How densely a straight joint-space segment is checked (see the module notes).

    Attributes
    ----------
    lever_arms_m : tuple of float
        ``L_j`` per joint (m/rad), from :func:`lever_arms`.
    min_radius_m : float
        Smallest robot capsule radius (m).
    fraction : float
        Largest Cartesian motion of any surface point between two checks, as
        a fraction of ``min_radius_m`` (default 0.5).
    """

    lever_arms_m: tuple[float, ...]
    min_radius_m: float
    fraction: float = 0.5

    def __post_init__(self) -> None:
        arms = tuple(float(x) for x in self.lever_arms_m)
        if not arms or not all(np.isfinite(a) and a >= 0 for a in arms):
            raise InputError(f"lever_arms_m must be finite and >= 0, got {self.lever_arms_m!r}")
        object.__setattr__(self, "lever_arms_m", arms)
        require_positive(self.min_radius_m, "min_radius_m")
        require_positive(self.fraction, "fraction")

    @classmethod
    def for_robot(cls, robot, *, fraction: float = 0.5, seed: int = 0) -> EdgeResolution:
        """The resolution of ``robot`` (lever arms sampled once, deterministic)."""
        arms = lever_arms(robot, seed=seed)
        rmin = float(np.min(np.asarray(robot.capsule_radii, dtype=np.float64)))
        return cls(tuple(arms), rmin, fraction)

    @property
    def step_m(self) -> float:
        """Largest surface-point motion between checks (m)."""
        return self.fraction * self.min_radius_m

    @property
    def joint_steps_rad(self) -> NDArray[np.float64]:
        """``(n,)`` the largest single-joint step between checks (rad)."""
        arms = np.asarray(self.lever_arms_m)
        return np.where(arms > 0, self.step_m / np.maximum(arms, 1e-300), np.inf)

    def _kernel_args(self) -> tuple[NDArray[np.float64], float]:
        """``(lever_arms (n,), step_m)`` for the compiled :func:`segment_points`."""
        arr = self.__dict__.get("_lever")
        if arr is None:
            arr = np.array(self.lever_arms_m, dtype=np.float64)
            object.__setattr__(self, "_lever", arr)
        return arr, float(self.step_m)

    def segments(self, dq: ArrayLike) -> NDArray[np.int64]:
        """Number of sub-segments ``m >= 1`` for joint steps ``dq (E, n)`` (rad)."""
        d = np.abs(np.asarray(dq, dtype=np.float64))
        motion = d @ np.asarray(self.lever_arms_m)
        return np.maximum(1, np.ceil(motion / self.step_m - 1e-12)).astype(np.int64)

    def ompl_segment_fraction(self, extent: float) -> float:
        """``longest_valid_segment_fraction`` for OMPL's discrete motion validator.

        OMPL's compound joint space measures distance as the sum of the joint
        differences, so a segment of that length ``ℓ`` moves no surface point
        more than ``max_j L_j · ℓ``; this fraction of the space's extent
        keeps OMPL's per-state checking at least as fine as :meth:`segments`.
        """
        lmax = max(self.lever_arms_m)
        return float(self.step_m / lmax / float(extent))


# --------------------------------------------------------------------------- state checks
class StateEvaluator:
    """Batched ``(free, U)`` of configurations: bounds + collision + APF risk.

    Parameters
    ----------
    checker : CollisionChecker
        ``in_collision(q (B, 6)) -> (B,) bool`` (workcell and self).
    field : RiskField or None
        ``total(q) -> (B,)`` APF risk and ``clearance(q)``; None = no person.
    tau : float, optional
        Threshold (default ``field.tau``, or inf without a field).
    lower, upper : (n,) array, optional
        Bounds for non-periodic joints (rad); periodic joints are unbounded.
    periodic : (n,) bool, optional
        Periodic joints (default: all).
    collision_margin_m : float
        A configuration is *free* only with a signed distance above this to
        the workcell (m; 0: plain collision test). Robot self pairs only need
        a positive distance: several UR16e link pairs sit a constant 15–25 mm
        apart by construction.

    Attributes
    ----------
    n_states : int
        Configurations evaluated so far (for statistics).
    n_calls : int
        Batched calls so far.
    """

    def __init__(
        self,
        checker,
        field=None,
        *,
        tau: float | None = None,
        lower: ArrayLike | None = None,
        upper: ArrayLike | None = None,
        periodic: ArrayLike | None = None,
        collision_margin_m: float = 0.0,
    ) -> None:
        if not callable(getattr(checker, "in_collision", None)):
            raise InputError("checker must provide in_collision(q) -> (B,) bool")
        self.checker = checker
        self.dim = len(checker.robot.joint_names) if hasattr(checker, "robot") else 6
        self.periodic = (
            np.ones(self.dim, dtype=bool) if periodic is None else np.asarray(periodic, bool)
        )
        self.lower = None if lower is None else np.asarray(lower, dtype=np.float64)
        self.upper = None if upper is None else np.asarray(upper, dtype=np.float64)
        self._tau_override = None if tau is None else require_positive(tau, "tau")
        self.collision_margin_m = require_positive(
            collision_margin_m, "collision_margin_m", allow_zero=True
        )
        self.field = None
        self._grown: dict[float, object] = {}  # margin -> grown-workcell checker (memo)
        self._bounds = None  # (bounded, lower, upper) arrays of the compiled path
        self._ctx_cache = None  # (key, field, kernel arrays) of the compiled path
        self.set_field(field)
        self.n_states = 0
        self.n_calls = 0
        _sk.warm_up()  # compile here, never inside a planner's time limit
        if self._shared_fk:
            _fused.warm_up(self)

    def set_field(self, field) -> None:
        """Swap the risk field (a new forecast) without rebuilding anything else."""
        if field is not None and not callable(getattr(field, "total", None)):
            raise InputError("field must provide total(q) -> (B,)")
        self.field = field
        self._shared_fk = self._can_share_fk()

    def _can_share_fk(self) -> bool:
        """Collision and risk can be checked from one set of robot capsules.

        True when the checker is the numba one (it takes capsules) and the
        field, if any, takes ``capsules=`` of the same robot model, or of one
        whose capsule list extends the checker's (a payload,
        :meth:`~hrc_ompl.robot.RobotModel.with_payload`: the collision test
        reads only the first ``L`` capsules), so :meth:`point_capsules` —
        computed with :attr:`fk_robot` — feeds both.
        """
        self.fk_robot = None
        ck = self.checker
        if getattr(ck, "backend", None) != "numba" or not hasattr(ck, "in_collision_capsules"):
            return False
        robot = getattr(ck, "robot", None)
        if robot is None or not callable(getattr(robot, "capsules", None)):
            return False
        f = self.field
        fr = None if f is None else getattr(f, "robot", None)
        if f is None or fr is robot:
            self.fk_robot = robot
            return True
        memo = getattr(self, "_fk_memo", None)  # a new field per tick, the same two robots
        if memo is not None and memo[0] is fr and memo[1] is robot:
            same = memo[2]
        else:
            try:
                n_l = len(robot.capsule_links)
                home = robot.home
                same = bool(
                    fr.capsule_links[:n_l] == robot.capsule_links
                    and np.array_equal(fr.capsule_radii[:n_l], robot.capsule_radii)
                    and np.array_equal(fr.capsules(home)[:, :n_l], robot.capsules(home))
                )
            except Exception:  # a field of another kind: no shared FK
                same = False
            self._fk_memo = (fr, robot, same)
        if same:
            self.fk_robot = fr
        return bool(same)

    def fused_context(self, margins: NDArray[np.float64]):
        """Kernel arrays for one compiled :func:`check_segments` call, or None.

        None when this evaluator cannot be reproduced exactly by the compiled
        path (:mod:`hrc_ompl.validity._fused`); ``margins`` ``(E,)`` are the
        segments' collision margins.
        """
        if not self._shared_fk:
            return None
        pos = margins[margins > 0.0]
        m_pos = float(pos[0]) if len(pos) else 0.0
        if len(pos) > 1 and not np.all(pos == m_pos):
            return None  # two positive margins: no single grown workcell
        key = (id(self.field), m_pos)
        cached = self._ctx_cache
        if cached is not None and cached[0] == key and cached[1] is self.field:
            arrays = cached[2]
        else:
            arrays = _fused.context(self, m_pos)
            self._ctx_cache = (key, self.field, arrays)
        if arrays is None:
            return None
        ctx = ((margins > 0.0).astype(np.int64),) + arrays
        if self._bounds is None:
            bounded = np.array(~self.periodic)
            lower = np.full(self.dim, -np.inf) if self.lower is None else self.lower.copy()
            upper = np.full(self.dim, np.inf) if self.upper is None else self.upper.copy()
            self._bounds = (bounded, np.ascontiguousarray(lower, dtype=np.float64),
                            np.ascontiguousarray(upper, dtype=np.float64))  # fmt: skip
        return ctx + self._bounds

    def point_capsules(self, q: NDArray[np.float64]) -> NDArray[np.float64] | None:
        """``(B, L, 2, 3)`` robot capsules of ``q (B, n)`` for :meth:`free_margins` and
        :meth:`risk` (``caps=``), or None when this evaluator cannot share them.

        One forward-kinematics pass then serves both the collision and the
        risk check of the same points (:func:`check_segments`).
        """
        if not self._shared_fk or len(q) == 0:
            return None
        return self.fk_robot.capsules(q)

    @property
    def tau(self) -> float:
        """The threshold in use (inf without a person)."""
        if self._tau_override is not None:
            return self._tau_override
        return float(self.field.tau) if self.field is not None else math.inf

    def _in_bounds(self, q: NDArray) -> NDArray[np.bool_]:
        # a finite sum proves every entry finite (one pass, the planner's hot path)
        ok = np.ones(len(q), bool) if math.isfinite(q.sum()) else np.all(np.isfinite(q), axis=1)
        bounded = ~self.periodic
        if not bounded.any():
            return ok
        qb = q[:, bounded]
        if self.lower is not None:
            ok &= np.all(qb >= self.lower[bounded] - 1e-12, axis=1)
        if self.upper is not None:
            ok &= np.all(qb <= self.upper[bounded] + 1e-12, axis=1)
        return ok

    def evaluate(
        self, q: ArrayLike, *, risk_where_colliding: bool = False
    ) -> tuple[NDArray[np.bool_], NDArray[np.float64]]:
        """``free (B,)`` (in bounds, no collision) and ``U (B,)`` for ``q (B, n)``.

        Risk is computed only where ``free`` (elsewhere ``inf``) unless
        ``risk_where_colliding``.
        """
        qb, _ = as_batch(q, "q", self.dim, finite=False)
        n_b = len(qb)
        self.n_calls += 1
        self.n_states += n_b
        free = self.free(qb, count=False)
        risk = np.full(n_b, math.inf)
        if self.field is None:
            risk[:] = 0.0
            return free, risk
        want = np.ones(n_b, bool) if risk_where_colliding else free
        if want.any():
            idx = np.flatnonzero(want)
            risk[idx] = self.field.total(qb if len(idx) == n_b else qb[idx])
        return free, risk

    def _margin_checker(self, margin: float):
        """A checker of the same robot in a workcell grown by ``margin`` (cached per checker).

        Every obstacle box grows by ``margin`` on each side (a box that
        contains all points within ``margin`` of the original), the floor
        rises by ``margin``; robot self pairs are unchanged. So one early-exit
        ``in_collision`` call tests "workcell clearance > margin and no self
        collision". None when the checker cannot be rebuilt that way.
        """
        m = float(margin)
        if m in self._grown:  # this evaluator's own memo (the hot path of every check)
            return self._grown[m]
        key = round(m, 12)
        try:
            cache = _MARGIN_CHECKERS.setdefault(self.checker, {})
        except TypeError:  # not weak-referenceable
            cache = self.__dict__.setdefault("_margin_checkers", {})
        if key not in cache:
            ck = self.checker
            try:
                cache[key] = type(ck)(ck.robot, _grown_workcell(ck.workcell, key))
            except Exception as exc:  # a checker we cannot rebuild: exact distances instead
                logger.debug("no grown-workcell checker (%s); using pair distances", exc)
                cache[key] = None
        self._grown[m] = cache[key]
        return cache[key]

    def _margin_clear(
        self, q: NDArray, margin: NDArray | float, caps: NDArray | None = None
    ) -> NDArray[np.bool_]:
        """Workcell clear by more than ``margin`` (per configuration), self pairs by > 0.

        ``caps`` (optional) are ``q``'s robot capsules (:meth:`point_capsules`).
        """
        ok = np.zeros(len(q), dtype=bool)
        if len(q) == 0:
            return ok
        if np.ndim(margin) == 0:
            margins = np.full(len(q), float(margin))
        else:
            margins = np.broadcast_to(np.asarray(margin, dtype=np.float64), (len(q),))
        m_first = margins[0]
        groups = [m_first] if np.all(margins == m_first) else np.unique(margins)
        for m in groups:
            idx = slice(None) if len(groups) == 1 else np.flatnonzero(margins == m)
            sub = q[idx]
            grown = self._margin_checker(float(m)) if m > 0.0 else None
            if caps is not None and (m <= 0.0 or grown is not None):
                # the grown checker shares the robot: the same capsules serve it
                ck = self.checker if m <= 0.0 else grown
                ok[idx] = ~ck.in_collision_capsules(caps[idx])
            elif m <= 0.0:
                ok[idx] = ~np.asarray(self.checker.in_collision(sub))
            elif grown is not None:
                ok[idx] = ~np.asarray(grown.in_collision(sub))
            else:
                d = np.asarray(self.checker.pair_distances(sub))
                n_env = len(self.checker.env_pairs)
                good = d[:, :n_env].min(axis=1) > m if n_env else np.ones(len(sub), bool)
                if d.shape[1] > n_env:
                    good &= d[:, n_env:].min(axis=1) > 0.0
                ok[idx] = good
        return ok

    def _clear(self, q: NDArray, margin: float) -> NDArray[np.bool_]:
        if margin > 0.0:
            return self._margin_clear(q, margin)
        return ~np.asarray(self.checker.in_collision(q))

    def free(
        self, q: NDArray[np.float64], margin: float | None = None, *, count: bool = True
    ) -> NDArray[np.bool_]:
        """``(B,)`` in bounds and clear by ``margin`` (default ``collision_margin_m``)."""
        if count:
            self.n_calls += 1
        m = self.collision_margin_m if margin is None else float(margin)
        free = self._in_bounds(q)
        if free.all():
            return self._clear(q, m)
        if free.any():
            idx = np.flatnonzero(free)
            free[idx] = self._clear(q[idx], m)
        return free

    def free_margins(
        self,
        q: NDArray[np.float64],
        margins: NDArray[np.float64],
        caps: NDArray[np.float64] | None = None,
    ):
        """``(B,)`` like :meth:`free` with one margin per configuration (one distance call).

        ``caps`` (optional): ``q``'s robot capsules from :meth:`point_capsules`.
        """
        self.n_calls += 1
        free = self._in_bounds(q)
        if free.all():
            return self._margin_clear(q, margins, caps)
        if free.any():
            idx = np.flatnonzero(free)
            sub_caps = None if caps is None else caps[idx]
            free[idx] = self._margin_clear(q[idx], margins[idx], sub_caps)
        return free

    def risk(
        self, q: NDArray[np.float64], caps: NDArray[np.float64] | None = None
    ) -> NDArray[np.float64]:
        """``(B,)`` APF risk of a ``(B, n)`` float array (0 without a person).

        ``caps`` (optional): ``q``'s robot capsules from :meth:`point_capsules`.
        """
        self.n_states += len(q)
        if self.field is None or len(q) == 0:
            return np.zeros(len(q))
        self.n_calls += 1
        if caps is not None:
            return np.asarray(self.field.total(capsules=caps), dtype=np.float64)
        return np.asarray(self.field.total(q), dtype=np.float64)

    def is_valid(self, q: ArrayLike) -> NDArray[np.bool_]:
        """``(B,)`` True where free and ``U < τ``."""
        free, risk = self.evaluate(q)
        return free & (risk < self.tau)

    def clearance(self, q: ArrayLike) -> NDArray[np.float64]:
        """``(B,)`` robot–human distance (m) over the forecast; inf without a person."""
        qb, _ = as_batch(q, "q", self.dim)
        if self.field is None:
            return np.full(len(qb), math.inf)
        return np.asarray(self.field.clearance(qb), dtype=np.float64)


def _grown_workcell(workcell, margin: float):
    """``workcell`` with each box ``margin`` larger on every side, the floor ``margin`` higher."""
    from dataclasses import replace

    def grow(box):
        if box is None:
            return None
        return replace(box, size=tuple(float(x) + 2.0 * margin for x in box.size))

    return replace(
        workcell,
        floor_z_m=workcell.floor_z_m + margin,
        floor_half_extent_m=workcell.floor_half_extent_m + margin,
        table=grow(workcell.table),
        task_object=grow(workcell.task_object),
        walls=tuple(grow(w) for w in workcell.walls),
    )


def admissible_prefix(
    free: NDArray[np.bool_],
    risk: NDArray[np.float64],
    u0: float,
    tau: float,
    *,
    escape: bool = True,
    rise: bool = False,
) -> int:
    """How many leading points of a checked sequence are admissible (module notes).

    Parameters
    ----------
    free : (m,) bool
        Collision-free (and in bounds) flags of the points after the first.
    risk : (m,) float
        Their risk ``U`` (NaN counts as a violation).
    u0 : float
        Risk of the point before them (already admitted).
    tau : float
        Threshold.
    escape : bool
        Allow the escape ramp: strictly decreasing risk at or above τ from
        the start of the sequence.
    rise : bool
        Allow the approach ramp: strictly increasing risk at or above τ,
        to the end of the sequence.

    Returns
    -------
    int
        ``k`` such that points ``0 .. k-1`` are admissible and point ``k``
        (if ``k < m``) is not.
    """
    m = len(risk)
    if m == 0:
        return 0
    u = np.asarray(risk, dtype=np.float64)
    prev = np.empty(m)
    prev[0] = u0
    prev[1:] = u[:-1]
    bad_free = np.flatnonzero(~np.asarray(free, dtype=bool))
    stop = int(bad_free[0]) if len(bad_free) else m
    below = u < tau
    k = 0
    if not u0 < tau:
        if not escape:
            return 0
        # escape ramp: strictly decreasing while at or above tau
        down = below | (u < prev)
        bad = np.flatnonzero(~down[:stop])
        first_below = np.flatnonzero(below[:stop])
        end = int(first_below[0]) if len(first_below) else stop
        if len(bad) and bad[0] < end:
            k = int(bad[0])
            # a V without dipping below tau: the approach ramp starts here
            if not (rise and u[k] > prev[k]):
                return k
            return _rise(u, prev, k, stop)
        k = end
    # below tau
    up = np.flatnonzero(~below[k:stop])
    if not len(up):
        return stop
    k += int(up[0])
    return _rise(u, prev, k, stop) if rise else k


def _rise(u: NDArray, prev: NDArray, k: int, stop: int) -> int:
    """Admissible points of an approach ramp that starts at ``k`` (to the end)."""
    ok = (u[k:stop] > prev[k:stop]) & ~np.isnan(u[k:stop])
    bad = np.flatnonzero(~ok)
    return k + int(bad[0]) if len(bad) else stop


def is_admissible_path(risk: NDArray[np.float64], tau: float) -> bool:
    """Whether a whole path's risk sequence ``(M,)`` obeys the escape and approach ramps."""
    u = np.asarray(risk, dtype=np.float64)
    if len(u) < 2:
        return bool(len(u) == 0 or np.isfinite(u[0]))
    n = admissible_prefix(np.ones(len(u) - 1, bool), u[1:], float(u[0]), tau, rise=True)
    return n == len(u) - 1


@dataclass
class SegmentCheck:
    """Result of :func:`check_segments` (points concatenated over the segments).

    Attributes
    ----------
    points : (P, n) ndarray
        Segment ``e``'s checked points after its first end are
        ``points[offsets[e]:offsets[e+1]]`` (the last is the far end unless
        the segment was truncated to ``max_points``).
    offsets : (E+1,) int
    m : (E,) int
        Full sub-segment count of each segment (``> count`` when truncated).
    free : (P,) bool
    risk : (P,) float
        APF risk; NaN where it was not needed (past the first violation).
    prefix : (E,) int
        Admissible leading points of each segment.
    """

    points: NDArray[np.float64]
    offsets: NDArray[np.int64]
    m: NDArray[np.int64]
    free: NDArray[np.bool_]
    risk: NDArray[np.float64]
    prefix: NDArray[np.int64]

    def count(self, e: int) -> int:
        """Checked points of segment ``e``."""
        return int(self.offsets[e + 1] - self.offsets[e])

    def complete(self, e: int) -> bool:
        """Segment ``e`` is admissible end to end (and was not truncated)."""
        c = self.count(e)
        return bool(self.prefix[e] == c and self.m[e] == c)

    def slice(self, e: int) -> tuple[NDArray, NDArray, NDArray]:
        """``(points, free, risk)`` of segment ``e``."""
        a, b = self.offsets[e], self.offsets[e + 1]
        return self.points[a:b], self.free[a:b], self.risk[a:b]


def check_segments(
    evaluator: StateEvaluator,
    q1: NDArray[np.float64],
    q2: NDArray[np.float64],
    resolution: EdgeResolution,
    *,
    escape: NDArray[np.bool_] | bool = True,
    rise: NDArray[np.bool_] | bool = False,
    u0: NDArray[np.float64] | None = None,
    tau: float | None = None,
    margin: NDArray[np.float64] | float | None = None,
    max_points: int | None = None,
    stride: int = 4,
    fine: bool = True,
    complete_only: NDArray[np.bool_] | bool = False,
) -> SegmentCheck:
    """Admissible prefixes of segments ``q1 (E, n) -> q2 (E, n)``, lazily, in three batched calls.

    1. collision of every point (with the segment's margin); each segment
       is cut at its first collision;
    2. risk of every ``stride``-th point (and the last before the cut); a
       segment is cut at its first coarse point that breaks the rule
       (:func:`admissible_prefix` — it holds on every subsequence of an
       admissible sequence, so the cut is safe);
    3. risk of the remaining points before the cut.

    The result equals checking every point (the prefix is decided on full
    data); the risk beyond a violation is simply never computed.

    Parameters
    ----------
    escape, rise : bool or (E,) bool
        Per segment: allow the escape / approach ramps (module notes). A
        segment from ``u0 < τ`` without ``rise`` is *strict*.
    u0 : (E,) float, optional
        Risk at each segment's first end (default 0).
    tau : float, optional
        Threshold (default the evaluator's).
    margin : float or (E,) float, optional
        Collision margin per segment (m; default the evaluator's).
    max_points : int or (E,) int, optional
        Keep at most this many points per segment.
    stride : int
        Coarse risk stride of stage 2.
    fine : bool
        Run stage 3. With False a strict segment is judged on its coarse
        points only (collision is still checked at every point): its prefix
        ends at the last coarse point before the first violation, and the
        risk of the points in between stays NaN. A caller that does this
        must check those points before it trusts the result (A-RRT* checks
        its final path, :func:`hrc_ompl.planners.core.plan_arrtstar`).
    complete_only : bool or (E,) bool
        Per segment: only whether it is admissible end to end matters (a
        shortcut, a candidate parent edge). Such a segment is first probed
        at a few interior points (collision and risk, one call for all) and
        dropped at its first violation; its ``prefix`` is then 0.
    """
    a = np.ascontiguousarray(np.atleast_2d(q1), dtype=np.float64)
    b = np.ascontiguousarray(np.atleast_2d(q2), dtype=np.float64)
    n_e = len(a)

    def per_segment(x, dtype):
        if type(x) is np.ndarray and x.shape == (n_e,) and x.dtype == dtype:
            if x.flags.writeable and x.flags.c_contiguous:
                return x  # the kernels only read it
        elif np.ndim(x) == 0:
            return np.full(n_e, x, dtype=dtype)
        # a writable copy: numba compiles read-only arrays as another signature
        return np.array(np.broadcast_to(np.asarray(x, dtype=dtype), (n_e,)))

    esc = per_segment(escape, bool)
    ris = per_segment(rise, bool)
    u0a = np.zeros(n_e) if u0 is None else per_segment(u0, np.float64)
    thr = evaluator.tau if tau is None else float(tau)
    st = (u0a < thr) & ~ris
    mg = per_segment(evaluator.collision_margin_m if margin is None else margin, np.float64)
    co = per_segment(complete_only, bool)
    pts, off, m = segment_points(a, b, resolution, evaluator.periodic, max_points=max_points)
    n_p = len(pts)
    stride = max(1, int(stride))
    fused = getattr(evaluator, "fused_context", None)
    ctx = fused(mg) if fused is not None and n_p and math.isfinite(pts.sum()) else None
    if ctx is not None:
        # the whole staged check in one compiled call (same stages, same results)
        sel, fk, col0, col1, rk, bounded, lower, upper = ctx
        free, risk, prefix, n_risk = _fused.check(
            pts, off, u0a, thr, esc, ris, co, st, bool(fine), stride, sel, bounded, lower, upper,
            fk, col0, col1, rk, _fused.threads_allowed(),
        )  # fmt: skip
        evaluator.n_calls += 1
        evaluator.n_states += int(n_risk)
        return SegmentCheck(pts, off, m, free, risk, prefix)
    # one FK pass for every check of these points, where the evaluator can share it
    share = getattr(evaluator, "point_capsules", None)
    caps = share(pts) if share is not None and n_p and math.isfinite(pts.sum()) else None

    def free_of(idx, marg):
        if caps is None:
            return evaluator.free_margins(pts[idx], marg)
        return evaluator.free_margins(pts[idx], marg, caps=caps[idx])

    counts = np.diff(off)
    risk = np.full(n_p, np.nan)
    free = np.ones(n_p, dtype=bool)
    alive = np.ones(n_e, dtype=bool)
    cap = counts.astype(np.int64)
    # stage 0: probe every long segment at 1/4, 1/2, 3/4 (collision and risk in
    # one call each). A violation drops a complete-only segment and caps the
    # others: their admissible prefix cannot reach past the violating probe.
    # (a batch this small is cheaper to check outright than to probe first)
    if n_p >= _sk.PROBE_MIN_BATCH:
        idx0, pseg, pstart = _sk.probe_points(counts, off)
        if len(idx0):
            f0 = free_of(idx0, np.repeat(mg[pseg], np.diff(pstart)))
            free[idx0] = f0
            r0 = np.full(len(idx0), np.inf)
            if f0.any():
                r0[f0] = _risk(evaluator, pts, caps, idx0[f0])
            risk[idx0] = np.where(f0, r0, np.nan)
            _sk.apply_probes(f0, r0, idx0, pseg, pstart, off, u0a, thr, esc, ris, co, alive, cap)
    # stage 1: collision of every point of the live segments (up to the caps)
    idx1 = _sk.live_points(off, alive, cap)
    if len(idx1):
        free[idx1] = free_of(idx1, np.repeat(mg, counts)[idx1])
    lim = _sk.collision_limits(free, off, alive, cap, co, counts)
    # stage 2: coarse risk (every stride-th point and the last before the cut)
    coarse, coff, idx2 = _sk.coarse_points(lim, off, stride, risk)
    if len(idx2):
        risk[idx2] = _risk(evaluator, pts, caps, idx2)
    # stage 3: every point before each segment's first coarse violation
    idx3 = _sk.fine_points(risk, off, lim, coarse, coff, u0a, thr, esc, ris, co, st, bool(fine))
    if len(idx3):
        risk[idx3] = _risk(evaluator, pts, caps, idx3)
    prefix = _sk.prefixes(free, risk, off, lim, u0a, thr, esc, ris, st, bool(fine))
    return SegmentCheck(pts, off, m, free, risk, prefix)


def check_segments_reference(
    evaluator: StateEvaluator,
    q1: NDArray[np.float64],
    q2: NDArray[np.float64],
    resolution: EdgeResolution,
    *,
    escape: NDArray[np.bool_] | bool = True,
    rise: NDArray[np.bool_] | bool = False,
    u0: NDArray[np.float64] | None = None,
    tau: float | None = None,
    margin: NDArray[np.float64] | float | None = None,
    max_points: int | None = None,
    stride: int = 4,
    fine: bool = True,
    complete_only: NDArray[np.bool_] | bool = False,
) -> SegmentCheck:
    """The plain numpy :func:`check_segments` (same arguments and result).

    Kept as the reference the compiled bookkeeping is tested against: every
    stage here is a Python loop over the segments.
    """
    a = np.atleast_2d(q1)
    b = np.atleast_2d(q2)
    n_e = len(a)
    esc = np.broadcast_to(np.asarray(escape, dtype=bool), (n_e,))
    ris = np.broadcast_to(np.asarray(rise, dtype=bool), (n_e,))
    u0a = np.zeros(n_e) if u0 is None else np.broadcast_to(np.asarray(u0, float), (n_e,))
    thr = evaluator.tau if tau is None else float(tau)
    st = (u0a < thr) & ~ris
    mg = evaluator.collision_margin_m if margin is None else margin
    mg = np.broadcast_to(np.asarray(mg, dtype=np.float64), (n_e,))
    per = evaluator.periodic
    pts, off, m = segment_points_reference(a, b, resolution, per, max_points=max_points)
    n_p = len(pts)
    counts = np.diff(off)
    risk = np.full(n_p, np.nan)
    free = np.ones(n_p, dtype=bool)
    alive = np.ones(n_e, dtype=bool)
    # stage 0: probe every long segment at 1/4, 1/2, 3/4 (collision and risk in
    # one call each). A violation drops a complete-only segment and caps the
    # others: their admissible prefix cannot reach past the violating probe.
    co = np.broadcast_to(np.asarray(complete_only, dtype=bool), (n_e,))
    cap = counts.astype(np.int64).copy()
    # (a batch this small is cheaper to check outright than to probe first)
    probe_seg = [e for e in range(n_e) if counts[e] >= 8] if n_p >= 32 else []
    if probe_seg:
        frac = np.array([0.25, 0.5, 0.75])
        kk = [np.unique((frac * counts[e]).astype(np.int64)) for e in probe_seg]
        idx0 = np.concatenate([off[e] + k for e, k in zip(probe_seg, kk, strict=True)])
        marg0 = np.concatenate([np.full(len(k), mg[e]) for e, k in zip(probe_seg, kk, strict=True)])
        f0 = evaluator.free_margins(pts[idx0], marg0)
        free[idx0] = f0
        r0 = np.full(len(idx0), np.inf)
        if f0.any():
            r0[f0] = evaluator.risk(pts[idx0][f0])
        risk[idx0] = np.where(f0, r0, np.nan)
        pos = 0
        for e, k in zip(probe_seg, kk, strict=True):
            fr, rk = f0[pos : pos + len(k)], r0[pos : pos + len(k)]
            pos += len(k)
            j = admissible_prefix(fr, rk, float(u0a[e]), thr, escape=bool(esc[e]),
                                  rise=bool(ris[e]))  # fmt: skip
            if j < len(k):
                if co[e]:
                    alive[e] = False
                else:
                    cap[e] = int(k[j])  # points from the violating probe on are out
    # stage 1: collision of every point of the live segments (up to the caps)
    want = np.zeros(n_p, dtype=bool)
    for e in range(n_e):
        if alive[e]:
            want[off[e] : off[e] + cap[e]] = True
    if want.any():
        idx1 = np.flatnonzero(want)
        free[idx1] = evaluator.free_margins(pts[idx1], np.repeat(mg, counts)[idx1])
    lim = np.zeros(n_e, dtype=np.int64)
    for e in range(n_e):
        if not alive[e]:
            continue
        seg = free[off[e] : off[e] + cap[e]]
        bad = np.flatnonzero(~seg)
        lim[e] = bad[0] if len(bad) else cap[e]
        if co[e] and lim[e] < counts[e]:
            lim[e] = 0  # cannot be complete: stop here
    # stage 2: coarse risk (every stride-th point and the last before the cut)
    idx2, coarse = [], []
    stride = max(1, int(stride))
    for e in range(n_e):
        if lim[e] == 0:
            coarse.append(np.zeros(0, np.int64))
            continue
        k = np.arange(stride - 1, lim[e], stride)
        if len(k) == 0 or k[-1] != lim[e] - 1:
            k = np.append(k, lim[e] - 1)
        coarse.append(k)
        need = k[np.isnan(risk[off[e] + k])]  # probes may have evaluated some
        idx2.append(off[e] + need)
    if idx2:
        i2 = np.concatenate(idx2)
        risk[i2] = evaluator.risk(pts[i2])
    # stage 3: every point before each segment's first coarse violation
    idx3 = []
    for e in range(n_e):
        if lim[e] == 0 or (st[e] and not fine):
            continue
        k = coarse[e]
        ck = risk[off[e] + k]
        j = admissible_prefix(np.ones(len(k), bool), ck, float(u0a[e]), thr,
                              escape=bool(esc[e]), rise=bool(ris[e]))  # fmt: skip
        if co[e] and j < len(k):
            lim[e] = 0  # cannot be complete
            continue
        cut = int(k[j]) if j < len(k) else int(lim[e])
        seg = risk[off[e] : off[e] + cut]
        miss = np.flatnonzero(np.isnan(seg))
        if len(miss):
            idx3.append(off[e] + miss)
    if idx3:
        i3 = np.concatenate(idx3)
        risk[i3] = evaluator.risk(pts[i3])
    prefix = np.empty(n_e, dtype=np.int64)
    for e in range(n_e):
        lo = off[e]
        if lim[e] == 0:
            prefix[e] = 0
            continue
        seg = risk[lo : lo + lim[e]]
        if st[e] and not fine:
            known = np.flatnonzero(~np.isnan(seg))
            bad = known[seg[known] >= thr]
            if len(bad) == 0:
                prefix[e] = lim[e]  # lim - 1 is always a coarse point
            else:
                good = known[known < bad[0]]
                prefix[e] = good[-1] + 1 if len(good) else 0
        else:
            # NaN (past a coarse violation) fails the rule, which ends the prefix
            prefix[e] = admissible_prefix(free[lo : lo + lim[e]], seg, float(u0a[e]), thr,
                                          escape=bool(esc[e]), rise=bool(ris[e]))  # fmt: skip
    return SegmentCheck(pts, off, m, free, risk, prefix)


def _writable(x) -> NDArray[np.float64]:
    """C-contiguous, writable float64 (numba compiles read-only arrays separately)."""
    a = np.ascontiguousarray(x, dtype=np.float64)
    return a if a.flags.writeable else a.copy()


def _risk(evaluator, pts: NDArray, caps: NDArray | None, idx: NDArray) -> NDArray:
    """``evaluator.risk`` of ``pts[idx]``, from the shared capsules when there are some."""
    if caps is None:
        return evaluator.risk(pts[idx])
    return evaluator.risk(pts[idx], caps=caps[idx])


def segment_points(
    q1: NDArray, q2: NDArray, resolution: EdgeResolution, periodic: NDArray, *, max_points=None
) -> tuple[NDArray[np.float64], NDArray[np.int64], NDArray[np.int64]]:
    """Checked points of segments ``q1 (E, n) -> q2 (E, n)`` at ``resolution``.

    Returns ``points (P, n)`` (each segment's points after ``q1``, ending at
    ``q2`` unless truncated), ``offsets (E+1,)`` and ``m (E,)`` the full
    sub-segment count of each segment. With ``max_points`` (an int, or one
    per segment) a segment keeps only its first ``max_points`` points.
    """
    q1 = _writable(q1)
    q2 = _writable(q2)
    n_e, n = q1.shape
    # writable copies: numba compiles read-only arrays as another signature
    if type(periodic) is np.ndarray and periodic.dtype == np.bool_ and periodic.shape == (n,):
        per = periodic if periodic.flags.writeable else periodic.copy()
    else:
        per = np.array(np.broadcast_to(np.asarray(periodic, dtype=bool), (n,)))
    if max_points is None:
        cap = np.full(n_e, _sk.NO_CAP, dtype=np.int64)
    else:
        cap = np.array(np.broadcast_to(np.asarray(max_points, dtype=np.int64), (n_e,)))
    lever, step = resolution._kernel_args()
    d, m, keep = _sk.subdivide(q1, q2, per, lever, step, cap)
    pts, offsets = _sk.interpolate(q1, q2, d, m, keep, per)
    return pts, offsets, m


def segment_points_reference(
    q1: NDArray, q2: NDArray, resolution: EdgeResolution, periodic: NDArray, *, max_points=None
) -> tuple[NDArray[np.float64], NDArray[np.int64], NDArray[np.int64]]:
    """The plain numpy :func:`segment_points` (the reference its kernel is tested against)."""
    d = q2 - q1
    d = np.where(periodic, d - TWO_PI * np.round(d / TWO_PI), d)
    m = resolution.segments(d)
    keep = m if max_points is None else np.minimum(m, np.asarray(max_points, dtype=np.int64))
    offsets = np.zeros(len(m) + 1, dtype=np.int64)
    np.cumsum(keep, out=offsets[1:])
    total = int(offsets[-1])
    seg = np.repeat(np.arange(len(m)), keep)
    k = np.arange(total) - offsets[seg] + 1  # 1 .. keep_e
    t = (k / m[seg])[:, None]
    pts = q1[seg] + t * d[seg]
    pts = np.where(periodic, np.mod(pts + math.pi, TWO_PI) - math.pi, pts)
    # the far end exactly (no rounding drift), where it is kept
    full = keep == m
    ends = offsets[1:][full] - 1
    if len(ends):
        pts[ends] = np.where(periodic, np.mod(q2[full] + math.pi, TWO_PI) - math.pi, q2[full])
    return pts, offsets, m
