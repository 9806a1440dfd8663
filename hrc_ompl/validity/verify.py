"""Independent dense re-verification of a joint path (numpy, no OMPL).

Every path a planner returns is re-checked here at a fixed joint resolution
(default 1° on every joint), independent of the planner's own edge
resolution: each straight segment between waypoints is split so that no
joint moves more than ``max_step_rad`` between checks, and at every point

- the arm is inside its joint limits and clear of the workcell and itself,
  by *exact* capsule distances (:meth:`CollisionChecker.distance` > 0);
- the robot–human clearance (exact capsule–capsule distances to every
  forecast step, :meth:`RiskField.clearance`) is > 0;
- the APF risk is below τ.

A path whose start is already unsafe (``U >= τ``, the escape case) passes
when the unsafe points form a prefix of the path that never gets riskier
than the start, and everything after it is below τ.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray

from hrc_ompl._checks import as_float_array, require_positive
from hrc_ompl.errors import InputError

__all__ = ["PathCheck", "densify_path", "verify_path"]

TWO_PI = 2.0 * math.pi


@dataclass(frozen=True)
class PathCheck:
    """Result of :func:`verify_path`.

    Attributes
    ----------
    ok : bool
        The path passed every check.
    reason : str
        Empty when ``ok``, else the first failure (with the point index).
    n_points : int
        Configurations checked.
    min_workcell_distance_m : float
        Smallest distance to the workcell / between checked robot parts (m).
    min_clearance_m : float
        Smallest robot–human distance over all points and forecast steps (m);
        inf without a person.
    max_risk : float
        Largest APF risk along the path (after the escape prefix).
    escape_points : int
        Leading points with ``U >= τ`` (the escape prefix; 0 normally).
    """

    ok: bool
    reason: str
    n_points: int
    min_workcell_distance_m: float
    min_clearance_m: float
    max_risk: float
    escape_points: int = 0


def densify_path(
    path: ArrayLike, max_step_rad: float = math.radians(1.0), periodic: ArrayLike | bool = True
) -> NDArray[np.float64]:
    """``(M, n)`` points along ``path (N, n)`` with no joint step above ``max_step_rad``.

    Periodic joints interpolate the short way round (as the planners do);
    the waypoints themselves are included.
    """
    p = as_float_array(path, "path")
    if p.ndim != 2 or len(p) == 0:
        raise InputError(f"path must have shape (N, n) with N >= 1, got {p.shape}")
    step = require_positive(max_step_rad, "max_step_rad")
    per = np.broadcast_to(np.asarray(periodic, dtype=bool), (p.shape[1],))
    out = [p[:1]]
    for a, b in zip(p[:-1], p[1:], strict=True):
        d = b - a
        d = np.where(per, d - TWO_PI * np.round(d / TWO_PI), d)
        m = max(1, int(np.ceil(np.max(np.abs(d)) / step - 1e-12)))
        t = np.arange(1, m + 1)[:, None] / m
        out.append(a + t * d)
    return np.vstack(out)


def verify_path(
    path: ArrayLike,
    checker,
    field=None,
    *,
    max_step_rad: float = math.radians(1.0),
    periodic: ArrayLike | bool = True,
    lower: ArrayLike | None = None,
    upper: ArrayLike | None = None,
    tau: float | None = None,
    allow_escape: bool = True,
    chunk: int = 512,
) -> PathCheck:
    """Dense check of ``path (N, n)`` (see the module notes).

    Parameters
    ----------
    path : (N, n) array
        Waypoints (rad), as executed (periodic joints may be unwrapped).
    checker : CollisionChecker
        ``distance(q) -> (B,)`` exact signed distances (m).
    field : RiskField, optional
        The person's risk field (``total``, ``clearance``); None = no person.
    max_step_rad : float
        Largest joint step between checked points (default 1°).
    periodic : bool or (n,) bool
        Joints interpolated modulo 2π.
    lower, upper : (n,) array, optional
        Joint limits to check (rad), e.g. the URDF's.
    tau : float, optional
        Threshold (default ``field.tau``).
    allow_escape : bool
        Accept an escape prefix when the start itself is unsafe.
    chunk : int
        Configurations per batched call.
    """
    q = densify_path(path, max_step_rad, periodic)
    n = len(q)
    if lower is not None and np.any(q < np.asarray(lower) - 1e-9):
        i = int(np.flatnonzero(np.any(q < np.asarray(lower) - 1e-9, axis=1))[0])
        return PathCheck(
            False, f"point {i} below the joint limits", n, math.nan, math.nan, math.nan
        )
    if upper is not None and np.any(q > np.asarray(upper) + 1e-9):
        i = int(np.flatnonzero(np.any(q > np.asarray(upper) + 1e-9, axis=1))[0])
        return PathCheck(
            False, f"point {i} above the joint limits", n, math.nan, math.nan, math.nan
        )
    dist = np.concatenate([checker.distance(q[i : i + chunk]) for i in range(0, n, chunk)])
    if field is None:
        clear = np.full(n, math.inf)
        risk = np.zeros(n)
        thr = math.inf if tau is None else float(tau)
    else:
        clear = np.concatenate([field.clearance(q[i : i + chunk]) for i in range(0, n, chunk)])
        risk = np.concatenate([field.total(q[i : i + chunk]) for i in range(0, n, chunk)])
        thr = float(field.tau if tau is None else tau)
    min_d, min_c = float(dist.min()), float(clear.min())
    hit = np.flatnonzero(dist <= 0.0)
    if len(hit):
        return PathCheck(
            False,
            f"point {hit[0]} of {n} collides with the workcell or itself "
            f"(distance {dist[hit[0]] * 1e3:.1f} mm)",
            n,
            min_d,
            min_c,
            float(risk.max()),
        )
    touch = np.flatnonzero(clear <= 0.0)
    if len(touch):
        return PathCheck(
            False,
            f"point {touch[0]} of {n} touches the person "
            f"(clearance {clear[touch[0]] * 1e3:.1f} mm)",
            n,
            min_d,
            min_c,
            float(risk.max()),
        )
    unsafe = risk >= thr
    k = 0
    if allow_escape and unsafe[0]:
        k = int(np.argmin(unsafe)) if not unsafe.all() else n
        if k == n:
            return PathCheck(
                False, "the whole path has U >= tau", n, min_d, min_c, float(risk.max())
            )
        if risk[:k].max() > risk[0] + 1e-9:
            return PathCheck(
                False,
                f"escape prefix gets riskier than the start ({risk[:k].max():.2f} > {risk[0]:.2f})",
                n,
                min_d,
                min_c,
                float(risk.max()),
                k,
            )
    bad = np.flatnonzero(unsafe[k:])
    rest_max = float(risk[k:].max())
    if len(bad):
        i = int(bad[0]) + k
        return PathCheck(
            False,
            f"point {i} of {n} has U = {risk[i]:.2f} >= tau = {thr:g}",
            n,
            min_d,
            min_c,
            rest_max,
            k,
        )
    return PathCheck(True, "", n, min_d, min_c, rest_max, k)
