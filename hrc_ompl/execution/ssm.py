"""Speed and separation monitoring (ISO/TS 15066:2016, clause 5.5.4) math.

The protective separation distance is

.. math::

    S_p = S_h + S_r + S_s + C + Z_d + Z_r

with (constant speeds over the short intervals, as the specification allows)

- ``S_h = v_h (T_r + T_s)``: the person's travel while the robot reacts and stops,
- ``S_r = v_r T_r``: the robot's travel during its reaction time,
- ``S_s``: the robot's stopping distance (given, or ``v_r T_s / 2`` for a
  constant deceleration),
- ``C``: the intrusion distance (ISO 13855: how far a body part can reach
  into the sensing zone before it is detected),
- ``Z_d``, ``Z_r``: position uncertainty of the person (sensor) and of the
  robot (measurement and model).

``v_h`` is the person's speed toward the robot: by default ISO 13855's
approach speeds (2.0 m/s when the resulting distance is at most 0.5 m,
otherwise 1.6 m/s with 0.5 m as the floor), or a measured speed.
``v_r`` is the robot's speed toward the person (:func:`robot_speed_toward`).
The margin ``separation − S_p`` is negative when the robot is too close for
its current speed: a protective stop is due. :func:`max_safe_robot_speed`
inverts the formula for the "slow down instead of stop" variant.

Every function broadcasts over array arguments. Units: m, m/s, s.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray

from hrc_ompl._checks import as_float_array, require_positive
from hrc_ompl.errors import InputError

__all__ = [
    "HUMAN_SPEED_SOURCES",
    "SsmConfig",
    "SsmResult",
    "capsule_endpoint_velocities",
    "iso13855_intrusion_distance",
    "max_safe_robot_speed",
    "protective_separation",
    "robot_speed_toward",
]

#: Where the person's speed comes from.
HUMAN_SPEED_SOURCES: tuple[str, ...] = ("iso13855", "measured", "fixed")


def iso13855_intrusion_distance(detection_capability_mm: float) -> float:
    """Intrusion distance C (m) of a presence-sensing device (ISO 13855).

    ``C = 8 (d − 14)`` mm for a detection capability ``d <= 40`` mm (never
    negative), and 850 mm (a whole arm reaching through) beyond 40 mm.
    """
    d = require_positive(detection_capability_mm, "detection_capability_mm")
    if d <= 40.0:
        return max(0.0, 8.0 * (d - 14.0)) / 1000.0
    return 0.850


@dataclass(frozen=True)
class SsmConfig:
    """Settings of speed and separation monitoring (defaults documented per field).

    Attributes
    ----------
    human_speed_source : {"iso13855", "measured", "fixed"}
        ``"iso13855"``: 2.0 m/s if that gives ``S_p <= near_threshold_m``,
        else 1.6 m/s with ``S_p >= near_threshold_m`` (ISO 13855 §6.2).
        ``"measured"``: the measured speed toward the robot passed to
        :func:`protective_separation`, but never below
        ``min_measured_human_speed_mps``. ``"fixed"``: ``human_speed_far_mps``.
    human_speed_near_mps : float
        2.0 m/s (ISO 13855 K = 2000 mm/s, hand/arm approach).
    human_speed_far_mps : float
        1.6 m/s (ISO 13855 K = 1600 mm/s, walking).
    near_threshold_m : float
        0.5 m: the distance up to which the near speed applies.
    min_measured_human_speed_mps : float
        Floor on a measured approach speed (a tracker can under-estimate): 0.5 m/s.
    reaction_time_s : float
        T_r: detection to the start of braking: one 100 ms monitor tick, plus
        50 ms of perception and command latency.
    stopping_time_s : float
        T_s used when the caller gives none. 0.3 s: a UR16e category-2 stop
        from nominal pick-and-place speed at this package's deceleration
        limits (``hrc_ompl.timing.stop_trajectory``); pass the actual value
        per tick where it is known.
    intrusion_distance_m : float
        C. 0 m by default because the separation is measured to the person's
        body capsules, which already cover the hands
        (``hrc_ompl.human.HumanModel.hand_length_m``); for a presence sensor
        use :func:`iso13855_intrusion_distance`.
    human_uncertainty_m : float
        Z_d: 0.05 m, skeleton position error of an RGB-D tracker.
    robot_uncertainty_m : float
        Z_r: 0.01 m, robot position measurement and capsule-model tolerance
        (the UR16e's repeatability is 0.05 mm; the rest is model error).
    enforce : bool
        When True the execution monitor makes a protective stop whenever the
        margin is negative (plain SSM is then a method of its own); when
        False the terms are computed and logged only.
    """

    human_speed_source: str = "iso13855"
    human_speed_near_mps: float = 2.0
    human_speed_far_mps: float = 1.6
    near_threshold_m: float = 0.5
    min_measured_human_speed_mps: float = 0.5
    reaction_time_s: float = 0.15
    stopping_time_s: float = 0.3
    intrusion_distance_m: float = 0.0
    human_uncertainty_m: float = 0.05
    robot_uncertainty_m: float = 0.01
    enforce: bool = False

    def __post_init__(self) -> None:
        if self.human_speed_source not in HUMAN_SPEED_SOURCES:
            raise InputError(
                f"human_speed_source must be one of {HUMAN_SPEED_SOURCES}, "
                f"got {self.human_speed_source!r}"
            )
        for name in ("human_speed_near_mps", "human_speed_far_mps", "near_threshold_m"):
            require_positive(getattr(self, name), name)
        for name in (
            "min_measured_human_speed_mps",
            "reaction_time_s",
            "stopping_time_s",
            "intrusion_distance_m",
            "human_uncertainty_m",
            "robot_uncertainty_m",
        ):
            require_positive(getattr(self, name), name, allow_zero=True)


@dataclass(frozen=True)
class SsmResult:
    """Every term of one protective-separation evaluation (floats, or arrays when batched).

    Attributes
    ----------
    separation_m : current minimum robot-person distance (m).
    human_speed_mps, robot_speed_mps : v_h and v_r used (m/s, toward each other).
    reaction_time_s, stopping_time_s : T_r and T_s used (s).
    s_h_m, s_r_m, s_s_m : the person's travel, the robot's reaction travel
        and its stopping distance (m).
    c_m, z_d_m, z_r_m : intrusion distance and the two uncertainties (m).
    protective_m : S_p, the sum (m).
    margin_m : separation − S_p (m); negative means a protective stop is due.
    """

    separation_m: float | NDArray[np.float64]
    human_speed_mps: float | NDArray[np.float64]
    robot_speed_mps: float | NDArray[np.float64]
    reaction_time_s: float | NDArray[np.float64]
    stopping_time_s: float | NDArray[np.float64]
    s_h_m: float | NDArray[np.float64]
    s_r_m: float | NDArray[np.float64]
    s_s_m: float | NDArray[np.float64]
    c_m: float
    z_d_m: float
    z_r_m: float
    protective_m: float | NDArray[np.float64]
    margin_m: float | NDArray[np.float64]

    @property
    def violated(self) -> bool | NDArray[np.bool_]:
        """True where the margin is negative."""
        out = np.asarray(self.margin_m) < 0.0
        return bool(out) if out.ndim == 0 else out

    def as_dict(self) -> dict[str, float]:
        """Scalar result as a flat ``{name: float}`` dict (for logs and tables)."""
        return {k: float(v) for k, v in self.__dict__.items() if np.ndim(v) == 0} | {
            "violated": float(np.any(self.violated))
        }


def _nonneg(x: ArrayLike | None, name: str) -> NDArray[np.float64] | None:
    if x is None:
        return None
    arr = as_float_array(x, name)
    if np.any(arr < 0):
        raise InputError(f"{name} must be >= 0, got min {float(np.min(arr))!r}")
    return arr


def _out(x: NDArray[np.float64]) -> float | NDArray[np.float64]:
    return float(x) if np.ndim(x) == 0 else x


def protective_separation(
    separation_m: ArrayLike,
    robot_speed_mps: ArrayLike,
    *,
    config: SsmConfig | None = None,
    human_speed_mps: ArrayLike | None = None,
    stopping_time_s: ArrayLike | None = None,
    stopping_distance_m: ArrayLike | None = None,
) -> SsmResult:
    """Protective separation distance S_p, its terms, and the margin.

    Parameters
    ----------
    separation_m : float or array
        Current minimum distance between robot and person surfaces (m);
        negative values (overlap) are allowed and give a negative margin.
    robot_speed_mps : float or array, >= 0
        The robot's speed toward the person (m/s), e.g. from
        :func:`robot_speed_toward`.
    config : SsmConfig, optional
    human_speed_mps : float or array, optional
        The person's measured speed toward the robot (m/s); used only when
        ``config.human_speed_source == "measured"`` (required then).
    stopping_time_s : float or array, optional
        T_s; default ``config.stopping_time_s``.
    stopping_distance_m : float or array, optional
        S_s; default ``v_r T_s / 2`` (constant deceleration from ``v_r``).

    Returns
    -------
    SsmResult
    """
    cfg = config or SsmConfig()
    sep = as_float_array(separation_m, "separation_m")
    v_r = _nonneg(robot_speed_mps, "robot_speed_mps")
    t_r = np.float64(cfg.reaction_time_s)
    t_s = _nonneg(stopping_time_s, "stopping_time_s")
    if t_s is None:
        t_s = np.float64(cfg.stopping_time_s)
    s_s = _nonneg(stopping_distance_m, "stopping_distance_m")
    if s_s is None:
        s_s = 0.5 * v_r * t_s
    s_r = v_r * t_r
    fixed = cfg.intrusion_distance_m + cfg.human_uncertainty_m + cfg.robot_uncertainty_m
    robot_part = s_r + s_s + fixed

    if cfg.human_speed_source == "measured":
        v_meas = _nonneg(human_speed_mps, "human_speed_mps")
        if v_meas is None:
            raise InputError("human_speed_mps is required when human_speed_source='measured'")
        v_h = np.maximum(v_meas, cfg.min_measured_human_speed_mps)
        s_p = v_h * (t_r + t_s) + robot_part
    elif cfg.human_speed_source == "fixed":
        v_h = np.float64(cfg.human_speed_far_mps)
        s_p = v_h * (t_r + t_s) + robot_part
    else:
        # ISO 13855 §6.2: first with K = 2000 mm/s; if that exceeds 500 mm,
        # use K = 1600 mm/s, but not less than 500 mm.
        near = cfg.human_speed_near_mps * (t_r + t_s) + robot_part
        far = np.maximum(cfg.human_speed_far_mps * (t_r + t_s) + robot_part, cfg.near_threshold_m)
        use_near = near <= cfg.near_threshold_m
        s_p = np.where(use_near, near, far)
        v_h = np.where(use_near, cfg.human_speed_near_mps, cfg.human_speed_far_mps)
    s_h = s_p - robot_part  # includes the 0.5 m floor when it applies
    v_h, s_h, s_p, s_r, s_s, t_s = np.broadcast_arrays(v_h, s_h, s_p, s_r, s_s, t_s)
    return SsmResult(
        separation_m=_out(sep),
        human_speed_mps=_out(v_h),
        robot_speed_mps=_out(v_r),
        reaction_time_s=float(t_r),
        stopping_time_s=_out(t_s),
        s_h_m=_out(s_h),
        s_r_m=_out(s_r),
        s_s_m=_out(s_s),
        c_m=cfg.intrusion_distance_m,
        z_d_m=cfg.human_uncertainty_m,
        z_r_m=cfg.robot_uncertainty_m,
        protective_m=_out(s_p),
        margin_m=_out(sep - s_p),
    )


def max_safe_robot_speed(
    separation_m: ArrayLike,
    *,
    config: SsmConfig | None = None,
    human_speed_mps: ArrayLike | None = None,
    stopping_time_s: ArrayLike | None = None,
) -> float | NDArray[np.float64]:
    """Largest robot speed toward the person (m/s) that keeps the margin >= 0.

    Solves ``separation = S_p(v_r)`` with ``S_s = v_r T_s / 2`` for ``v_r``
    (zero when even a standing robot is too close). With the ISO 13855 rule
    the person's speed is taken as 2.0 m/s when the separation is at most
    ``near_threshold_m`` and 1.6 m/s beyond (then ``S_p >= 0.5 m`` holds by
    construction, since the separation exceeds 0.5 m).
    """
    cfg = config or SsmConfig()
    sep = as_float_array(separation_m, "separation_m")
    t_r = cfg.reaction_time_s
    t_s = _nonneg(stopping_time_s, "stopping_time_s")
    if t_s is None:
        t_s = np.float64(cfg.stopping_time_s)
    if cfg.human_speed_source == "measured":
        v_meas = _nonneg(human_speed_mps, "human_speed_mps")
        if v_meas is None:
            raise InputError("human_speed_mps is required when human_speed_source='measured'")
        v_h = np.maximum(v_meas, cfg.min_measured_human_speed_mps)
    elif cfg.human_speed_source == "fixed":
        v_h = np.float64(cfg.human_speed_far_mps)
    else:
        v_h = np.where(
            sep <= cfg.near_threshold_m, cfg.human_speed_near_mps, cfg.human_speed_far_mps
        )
    fixed = cfg.intrusion_distance_m + cfg.human_uncertainty_m + cfg.robot_uncertainty_m
    budget = sep - v_h * (t_r + t_s) - fixed
    denom = t_r + 0.5 * t_s
    with np.errstate(divide="ignore", invalid="ignore"):
        v = np.where(denom > 0, budget / np.where(denom > 0, denom, 1.0), np.inf)
    v = np.where(budget <= 0, 0.0, v)
    return _out(np.maximum(v, 0.0))


def robot_speed_toward(
    points: ArrayLike, velocities: ArrayLike, targets: ArrayLike
) -> float | NDArray[np.float64]:
    """Largest speed of robot points toward person points (m/s, >= 0).

    Parameters
    ----------
    points : (..., P, 3)
        Robot points (m), e.g. the closest point of each robot capsule to the
        person, or capsule endpoints.
    velocities : (..., P, 3)
        Their linear velocities (m/s).
    targets : (..., P, 3) or (..., 3)
        The person point each robot point is measured toward (m), e.g. its
        closest point on the person.

    Returns
    -------
    float or (...,) array
        ``max_p max(0, v_p · (t_p − p_p) / |t_p − p_p|)``: the conservative
        directed speed of ISO/TS 15066 (motion away from the person counts
        as zero). Points that coincide with their target contribute their
        full speed.
    """
    p = as_float_array(points, "points", shape_tail=(3,))
    v = as_float_array(velocities, "velocities", shape_tail=(3,))
    t = as_float_array(targets, "targets", shape_tail=(3,))
    if p.shape != v.shape:
        raise InputError(f"points and velocities must match, got {p.shape} and {v.shape}")
    if p.ndim < 2:
        raise InputError(f"points must have shape (..., P, 3), got {p.shape}")
    if t.ndim == p.ndim - 1:
        t = t[..., None, :]
    d = t - p
    n = np.linalg.norm(d, axis=-1)
    speed = np.linalg.norm(v, axis=-1)
    with np.errstate(divide="ignore", invalid="ignore"):
        directed = np.where(n > 1e-12, np.sum(v * d, axis=-1) / np.where(n > 0, n, 1.0), speed)
    return _out(np.max(np.maximum(directed, 0.0), axis=-1))


def capsule_endpoint_velocities(
    robot, q: ArrayLike, qd: ArrayLike, *, h_s: float = 1e-3
) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """World positions and velocities of the robot's capsule end points.

    Central finite difference of the forward kinematics along ``qd``:
    ``v = (caps(q + h qd) − caps(q − h qd)) / 2h``. For a fixed direction the
    speed of the points of a rigid segment is linear along it, so its largest
    value is at an end point: these ``2L`` points are enough for
    :func:`robot_speed_toward`.

    Parameters
    ----------
    robot : hrc_ompl.robot.RobotModel
        Anything with ``capsules(q (B, 6)) -> (B, L, 2, 3)``.
    q, qd : (6,) array
        Joint positions (rad) and velocities (rad/s).
    h_s : float
        Finite-difference time step (s).

    Returns
    -------
    points, velocities : (2L, 3) ndarray
        m and m/s, world frame.
    """
    qq = as_float_array(q, "q", shape_tail=(6,)).reshape(6)
    vv = as_float_array(qd, "qd", shape_tail=(6,)).reshape(6)
    h = require_positive(h_s, "h_s")
    caps = robot.capsules(np.stack([qq, qq + h * vv, qq - h * vv]))  # (3, L, 2, 3)
    points = caps[0].reshape(-1, 3)
    velocities = ((caps[1] - caps[2]) / (2.0 * h)).reshape(-1, 3)
    return points, velocities
