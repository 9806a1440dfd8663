"""Procedural human motion for a collaborative workcell: a seeded, reusable motion source.

A small kinematic body (15 joints, :mod:`hrc_ompl.human` order) is driven by
joint-angle tracks: a trunk that yaws, bends and leans about L3, legs with
hip flexion/abduction and knee flexion, arms with shoulder flexion/abduction
and elbow flexion. The pelvis height follows from ground contact (the lower
heel stays on the floor), which gives walking its vertical bob for free.
Bone lengths are constant by construction.

Activities (chain them with :class:`MotionBuilder`, or call the one-shot
helpers): :meth:`~MotionBuilder.stand` with postural sway,
:meth:`~MotionBuilder.walk_to` / :meth:`~MotionBuilder.walk_path` (gait with
speed-dependent cadence and stride, arm swing, pelvic rotation),
:meth:`~MotionBuilder.reach` toward a world point and back (arm IK + trunk
lean), :meth:`~MotionBuilder.turn` in place with stepping, and
:meth:`~MotionBuilder.bend` (trunk flexion with knee bend, arms hanging).
Consecutive activities are blended with minimum-jerk ramps.

Everything random takes ``seed`` (an int or a ``numpy.random.Generator``).
:func:`add_sensor_noise` adds Gaussian joint noise and dropped joints
(NaN + mask). :func:`random_workcell_clip` strings random activities into a
clip (the forecaster's training source); :func:`walk_by`, :func:`reach`,
:func:`stand` are one-shot scenario helpers for the digital twin.

World frame: metres, Z up, floor at z = 0 (heel joint = ankle centre on the floor).
"""

from __future__ import annotations

from dataclasses import dataclass, replace

import numpy as np
from numpy.typing import ArrayLike, NDArray
from scipy.optimize import least_squares

from hrc_ompl._checks import require_positive
from hrc_ompl.errors import InputError
from hrc_ompl.forecast.motion import MotionClip
from hrc_ompl.human import JOINT_INDEX, N_JOINTS

# Parameter layout of a pose track (N, P).
_P = (
    "x", "y", "yaw", "pitch", "roll", "twist", "pelvis_yaw",
    "hipf_L", "hipa_L", "knee_L", "hipf_R", "hipa_R", "knee_R",
    "shf_L", "sha_L", "elb_L", "shf_R", "sha_R", "elb_R",
)  # fmt: skip
P = {n: i for i, n in enumerate(_P)}
N_PARAMS = len(_P)
_BLENDED = [i for n, i in P.items() if n not in ("x", "y", "yaw")]

_NEUTRAL = np.zeros(N_PARAMS)
for _n, _v in {
    "hipa_L": 0.03, "hipa_R": 0.03, "knee_L": 0.05, "knee_R": 0.05,
    "shf_L": 0.05, "shf_R": 0.05, "sha_L": 0.08, "sha_R": 0.08, "elb_L": 0.25, "elb_R": 0.25,
}.items():  # fmt: skip
    _NEUTRAL[P[_n]] = _v


def _rng(seed: int | np.random.Generator | None) -> np.random.Generator:
    return seed if isinstance(seed, np.random.Generator) else np.random.default_rng(seed)


def _minjerk(s: NDArray) -> NDArray:
    s = np.clip(s, 0.0, 1.0)
    return s**3 * (10 - 15 * s + 6 * s**2)


@dataclass(frozen=True)
class Body:
    """Body dimensions and movement style of one procedural person.

    Lengths are fractions of ``height_m`` (anthropometric tables, adjusted
    to the 15-joint convention of the BVH mapping). ``style_*`` scale the
    gait: stride amplitude, arm swing, cadence.
    """

    height_m: float = 1.75
    upper_arm: float = 0.160
    forearm: float = 0.145
    thigh: float = 0.255
    shank: float = 0.270
    spine: float = 0.225
    hip_half_width: float = 0.055
    hip_drop: float = 0.085
    shoulder_half_width: float = 0.100
    style_stride: float = 1.0
    style_arm_swing: float = 1.0
    style_cadence: float = 1.0

    def __post_init__(self) -> None:
        require_positive(self.height_m, "height_m")
        if not 0.8 <= self.height_m <= 2.5:
            raise InputError(f"height_m must be within [0.8, 2.5] m, got {self.height_m}")
        for name in ("upper_arm", "forearm", "thigh", "shank", "spine", "hip_half_width",
                     "hip_drop", "shoulder_half_width", "style_stride", "style_arm_swing",
                     "style_cadence"):  # fmt: skip
            require_positive(getattr(self, name), name)

    @classmethod
    def random(cls, seed: int | np.random.Generator | None = None, height_m: float | None = None):
        """A random adult (height 1.55-1.95 m unless given, proportions +-5 %, varied style)."""
        rng = _rng(seed)
        h = float(rng.uniform(1.55, 1.95)) if height_m is None else float(height_m)
        j = lambda v: v * float(rng.uniform(0.95, 1.05))  # noqa: E731
        return cls(
            height_m=h, upper_arm=j(0.160), forearm=j(0.145), thigh=j(0.255), shank=j(0.270),
            spine=j(0.225), hip_half_width=j(0.055), hip_drop=j(0.085),
            shoulder_half_width=j(0.100), style_stride=float(rng.uniform(0.8, 1.2)),
            style_arm_swing=float(rng.uniform(0.4, 1.6)),
            style_cadence=float(rng.uniform(0.9, 1.1)),
        )  # fmt: skip

    @property
    def arm_length_m(self) -> float:
        return (self.upper_arm + self.forearm) * self.height_m

    @property
    def leg_length_m(self) -> float:
        return (self.thigh + self.shank) * self.height_m


def _rz(a: NDArray) -> NDArray:
    c, s = np.cos(a), np.sin(a)
    R = np.zeros((*np.shape(a), 3, 3))
    R[..., 0, 0], R[..., 0, 1], R[..., 1, 0], R[..., 1, 1], R[..., 2, 2] = c, -s, s, c, 1
    return R


def _ry(a: NDArray) -> NDArray:
    c, s = np.cos(a), np.sin(a)
    R = np.zeros((*np.shape(a), 3, 3))
    R[..., 0, 0], R[..., 0, 2], R[..., 2, 0], R[..., 2, 2], R[..., 1, 1] = c, s, -s, c, 1
    return R


def _rx(a: NDArray) -> NDArray:
    c, s = np.cos(a), np.sin(a)
    R = np.zeros((*np.shape(a), 3, 3))
    R[..., 1, 1], R[..., 1, 2], R[..., 2, 1], R[..., 2, 2], R[..., 0, 0] = c, -s, s, c, 1
    return R


def _limb(flex: NDArray, abd: NDArray, bend: NDArray, side: float, backward: bool):
    """Unit directions ``(N, 3)`` of the proximal and distal segments in the parent frame."""
    d = np.stack([np.sin(flex) * np.cos(abd), side * np.sin(abd), -np.cos(flex) * np.cos(abd)], -1)
    h = np.stack([np.cos(flex), np.zeros_like(flex), np.sin(flex)], -1)
    h = h - np.sum(h * d, -1, keepdims=True) * d
    h /= np.maximum(np.linalg.norm(h, axis=-1, keepdims=True), 1e-9)
    if backward:
        h = -h
    e = np.cos(bend)[:, None] * d + np.sin(bend)[:, None] * h
    return d, e


def pose_from_params(body: Body, params: NDArray) -> NDArray[np.float64]:
    """Joint positions ``(N, 15, 3)`` from a parameter track ``(N, P)`` (angles in rad).

    The root height is chosen so the lower heel touches the floor (z = 0).
    """
    q = np.atleast_2d(np.asarray(params, dtype=np.float64))
    n = q.shape[0]
    H = body.height_m
    J = JOINT_INDEX
    out = np.zeros((n, N_JOINTS, 3))
    R_pelvis = _rz(q[:, P["yaw"]] + q[:, P["pelvis_yaw"]])
    R_upper = (
        _rz(q[:, P["yaw"]] + q[:, P["pelvis_yaw"]] + q[:, P["twist"]])
        @ _ry(q[:, P["pitch"]])
        @ _rx(q[:, P["roll"]])
    )
    up = lambda v: np.einsum("nab,b->na", R_upper, np.asarray(v) * H)  # noqa: E731
    c7 = up([-0.01, 0.0, body.spine])
    clav = c7 + up([0.04, 0.0, -0.03])
    out[:, J["C7"]] = c7
    out[:, J["CLAV"]] = clav
    for side, s in (("L", 1.0), ("R", -1.0)):
        sho = clav + up([-0.05, s * body.shoulder_half_width, -0.015])
        d, e = _limb(q[:, P[f"shf_{side}"]], q[:, P[f"sha_{side}"]], q[:, P[f"elb_{side}"]],
                     s, backward=False)  # fmt: skip
        elb = sho + np.einsum("nab,nb->na", R_upper, d) * body.upper_arm * H
        wri = elb + np.einsum("nab,nb->na", R_upper, e) * body.forearm * H
        out[:, J[f"{side}SHO"]], out[:, J[f"{side}AEL"]], out[:, J[f"{side}WPS"]] = sho, elb, wri
        hip = np.einsum("nab,b->na", R_pelvis, [0.0, s * body.hip_half_width * H,
                                                -body.hip_drop * H])  # fmt: skip
        d, e = _limb(q[:, P[f"hipf_{side}"]], q[:, P[f"hipa_{side}"]], q[:, P[f"knee_{side}"]],
                     s, backward=True)  # fmt: skip
        kne = hip + np.einsum("nab,nb->na", R_pelvis, d) * body.thigh * H
        hee = kne + np.einsum("nab,nb->na", R_pelvis, e) * body.shank * H
        out[:, J[f"{side}HIP"]], out[:, J[f"{side}KNE"]], out[:, J[f"{side}HEE"]] = hip, kne, hee
    lowest = np.minimum(out[:, J["LHEE"], 2], out[:, J["RHEE"], 2])
    out[..., 2] -= lowest[:, None]
    out[..., 0] += q[:, P["x"], None]
    out[..., 1] += q[:, P["y"], None]
    return out


class MotionBuilder:
    """Chain activities into one clip; every method returns ``self``.

    Parameters
    ----------
    body : the person (default: a 1.75 m adult).
    start : ``(2,)`` floor position (m) of the root, world frame.
    heading_rad : initial facing direction (0 = +X, counter-clockwise about Z).
    rate_hz : sampling rate of the clip.
    seed : int or Generator for sway and stepping variation.
    blend_s : minimum-jerk blend time between activities.
    """

    def __init__(
        self,
        body: Body | None = None,
        *,
        start: ArrayLike = (0.0, 0.0),
        heading_rad: float = 0.0,
        rate_hz: float = 10.0,
        seed: int | np.random.Generator | None = 0,
        blend_s: float = 0.4,
    ) -> None:
        self.body = body or Body()
        self.rate_hz = require_positive(rate_hz, "rate_hz")
        self.dt = 1.0 / self.rate_hz
        self.rng = _rng(seed)
        self.blend_s = require_positive(blend_s, "blend_s", allow_zero=True)
        xy = np.asarray(start, dtype=float)
        if xy.shape != (2,):
            raise InputError(f"start must have shape (2,), got {xy.shape}")
        first = _NEUTRAL.copy()
        first[P["x"]], first[P["y"]], first[P["yaw"]] = xy[0], xy[1], float(heading_rad)
        self._tracks: list[NDArray] = [first[None]]
        self._phase = 0.0
        self.labels: list[tuple[str, int]] = []

    # ------------------------------------------------------------------ internals
    @property
    def state(self) -> NDArray:
        return self._tracks[-1][-1].copy()

    def _n(self, duration_s: float) -> int:
        return max(1, int(round(require_positive(duration_s, "duration_s") * self.rate_hz)))

    def _push(self, track: NDArray, label: str, blend: bool = True) -> MotionBuilder:
        prev = self.state
        if blend and self.blend_s > 0:
            t = np.arange(1, len(track) + 1) * self.dt
            w = 1.0 - _minjerk(t / self.blend_s)
            delta = prev[_BLENDED] - track[0, _BLENDED]
            track = track.copy()
            track[:, _BLENDED] += w[:, None] * delta[None]
        self.labels.append((label, sum(len(t) for t in self._tracks)))
        self._tracks.append(track)
        return self

    def _base(self, n: int) -> NDArray:
        s = self.state
        track = np.repeat(_NEUTRAL[None], n, axis=0)
        track[:, P["x"]], track[:, P["y"]], track[:, P["yaw"]] = s[P["x"]], s[P["y"]], s[P["yaw"]]
        return track

    def _ou(self, n: int, sigma: float, tau_s: float) -> NDArray:
        """Ornstein-Uhlenbeck noise ``(n,)`` with stationary std ``sigma``."""
        a = np.exp(-self.dt / tau_s)
        x = np.empty(n)
        x[0] = self.rng.normal(0.0, sigma)
        e = self.rng.normal(0.0, sigma * np.sqrt(1 - a * a), n)
        for k in range(1, n):
            x[k] = a * x[k - 1] + e[k]
        return x

    def _gait(self, track: NDArray, speed: NDArray, turn_rate: NDArray | None = None) -> None:
        """Write gait angles into ``track`` for instantaneous walking speed ``speed (N,)`` m/s."""
        b = self.body
        v = np.maximum(speed, 0.0)
        scale = b.height_m / 1.75
        activity = np.clip(v / 0.6, 0.0, 1.0)
        if turn_rate is not None:  # stepping in place while turning
            activity = np.maximum(activity, np.clip(np.abs(turn_rate) / 1.0, 0.0, 0.7))
        f_step = b.style_cadence * (1.0 + 0.55 * v) / np.sqrt(scale)  # steps/s
        f_stride = 0.5 * f_step
        phase = self._phase + np.cumsum(2 * np.pi * f_stride * self.dt)
        self._phase = float(phase[-1])
        step_len = np.where(v > 1e-3, v / np.maximum(f_step, 1e-3), 0.0)
        # hip swing for the step length (x0.85: pelvic rotation and the foot add the rest)
        amp = 0.85 * np.arcsin(np.clip(step_len / (2 * b.leg_length_m), 0, 0.6)) * b.style_stride
        amp = np.maximum(amp, 0.12 * activity)
        for side, off in (("L", 0.0), ("R", np.pi)):
            ph = phase + off
            track[:, P[f"hipf_{side}"]] = 0.05 * activity + amp * np.sin(ph)
            swing = ((1 + np.cos(ph - 0.35 * np.pi)) / 2) ** 3
            loading = np.maximum(0.0, np.cos(ph - 0.5 * np.pi - 0.6)) ** 4  # after heel strike
            track[:, P[f"knee_{side}"]] = 0.08 + activity * (
                (0.25 + 0.8 * amp / 0.35) * swing + 0.3 * loading
            )
            track[:, P[f"shf_{side}"]] = 0.05 - b.style_arm_swing * 0.9 * amp * np.sin(ph)
            track[:, P[f"elb_{side}"]] = (
                0.3 + 0.2 * activity + 0.25 * b.style_arm_swing * amp * (1 - np.sin(ph))
            )
        track[:, P["pelvis_yaw"]] = 0.5 * amp * np.sin(phase)
        track[:, P["twist"]] = -0.8 * track[:, P["pelvis_yaw"]]
        track[:, P["roll"]] = 0.02 * activity * np.sin(2 * phase)
        track[:, P["pitch"]] = 0.04 * np.minimum(v, 2.0)

    # ------------------------------------------------------------------ activities
    def stand(self, duration_s: float, *, sway_m: float = 0.015, arm_motion: float = 1.0):
        """Stand with postural sway (root, trunk) and slow idle arm motion."""
        n = self._n(duration_s)
        tr = self._base(n)
        yaw = tr[0, P["yaw"]]
        fwd, lat = self._ou(n, sway_m, 1.5), self._ou(n, sway_m, 1.5)
        tr[:, P["x"]] += np.cos(yaw) * fwd - np.sin(yaw) * lat
        tr[:, P["y"]] += np.sin(yaw) * fwd + np.cos(yaw) * lat
        tr[:, P["yaw"]] += self._ou(n, 0.04, 2.0)
        tr[:, P["pitch"]] += self._ou(n, 0.03, 1.5)
        tr[:, P["roll"]] += self._ou(n, 0.02, 1.5)
        shift = self._ou(n, 0.04, 2.5)
        tr[:, P["hipa_L"]] += shift
        tr[:, P["hipa_R"]] -= shift
        for k in ("shf_L", "shf_R", "sha_L", "sha_R"):
            tr[:, P[k]] += arm_motion * self._ou(n, 0.08, 1.2)
        for k in ("elb_L", "elb_R"):
            tr[:, P[k]] = np.abs(tr[:, P[k]] + arm_motion * self._ou(n, 0.2, 1.2))
        return self._push(tr, "stand")

    def walk_path(self, waypoints: ArrayLike, *, speed_mps: float = 1.2, accel_s: float = 0.7):
        """Walk through ``waypoints (K, 2)`` (floor, m), starting and ending at rest.

        The heading follows the (corner-smoothed) path; a large initial heading
        change is first done as a turn in place.
        """
        require_positive(speed_mps, "speed_mps")
        wp = np.asarray(waypoints, dtype=float).reshape(-1, 2)
        s0 = self.state
        pts = np.vstack([s0[[P["x"], P["y"]]], wp])
        for _ in range(2):  # Chaikin corner cutting, keeping the end points
            if len(pts) > 2:
                q = 0.75 * pts[:-1] + 0.25 * pts[1:]
                r = 0.25 * pts[:-1] + 0.75 * pts[1:]
                pts = np.vstack([pts[:1], np.column_stack([q, r]).reshape(-1, 2)[1:-1], pts[-1:]])
        seg = np.linalg.norm(np.diff(pts, axis=0), axis=1)
        keep = np.concatenate([[True], seg > 1e-6])
        pts = pts[keep]
        if len(pts) < 2:
            return self
        seg = np.linalg.norm(np.diff(pts, axis=0), axis=1)
        cum = np.concatenate([[0.0], np.cumsum(seg)])
        length = cum[-1]
        d0 = pts[1] - pts[0]
        want = np.arctan2(d0[1], d0[0])
        dyaw = (want - s0[P["yaw"]] + np.pi) % (2 * np.pi) - np.pi
        if abs(dyaw) > np.deg2rad(45):
            self.turn(dyaw, duration_s=0.5 + 0.5 * abs(dyaw) / np.pi)
        # speed profile: trapezoid with smooth ramps
        ta = min(accel_s, length / speed_mps)
        cruise = max(0.0, (length - speed_mps * ta) / speed_mps)
        total = 2 * ta + cruise
        n = self._n(total)
        t = np.arange(1, n + 1) * self.dt
        ramp_up = np.clip(t / ta, 0, 1)
        ramp_dn = np.clip((total - t) / ta, 0, 1)
        vel = speed_mps * _minjerk(np.minimum(ramp_up, ramp_dn))
        dist = np.cumsum(vel) * self.dt
        dist *= length / max(dist[-1], 1e-9)
        x = np.interp(dist, cum, pts[:, 0])
        y = np.interp(dist, cum, pts[:, 1])
        tr = self._base(n)
        tr[:, P["x"]], tr[:, P["y"]] = x, y
        dx = np.gradient(np.concatenate([[self.state[P["x"]]], x]))[1:]
        dy = np.gradient(np.concatenate([[self.state[P["y"]]], y]))[1:]
        heading = np.unwrap(np.arctan2(dy, dx))
        moving = np.hypot(dx, dy) > 1e-4
        if not moving.any():
            return self
        heading = np.interp(np.arange(n), np.flatnonzero(moving), heading[moving])
        y0 = self.state[P["yaw"]]
        heading += np.round((y0 - heading[0]) / (2 * np.pi)) * 2 * np.pi
        a = np.exp(-self.dt / 0.25)
        yaw = np.empty(n)
        prev = y0
        for k in range(n):
            prev = a * prev + (1 - a) * heading[k]
            yaw[k] = prev
        tr[:, P["yaw"]] = yaw
        self._gait(tr, vel)
        return self._push(tr, "walk")

    def walk_to(self, target: ArrayLike, *, speed_mps: float = 1.2):
        """Walk in a straight line to the floor point ``target (2,)``."""
        return self.walk_path([np.asarray(target, dtype=float)], speed_mps=speed_mps)

    def turn(self, angle_rad: float, *, duration_s: float = 1.0):
        """Turn in place by ``angle_rad`` (counter-clockwise), stepping while turning."""
        n = self._n(duration_s)
        tr = self._base(n)
        s = _minjerk(np.arange(1, n + 1) / n)
        tr[:, P["yaw"]] += float(angle_rad) * s
        rate = np.gradient(tr[:, P["yaw"]]) * self.rate_hz
        self._gait(tr, np.zeros(n), turn_rate=rate)
        return self._push(tr, "turn")

    def bend(self, *, depth_rad: float = 1.0, down_s: float = 1.2, hold_s: float = 0.8,
             up_s: float = 1.2, knee_rad: float = 0.35):  # fmt: skip
        """Bend the trunk forward by ``depth_rad`` at L3 (knees flex), arms hanging, and back."""
        n1, n2, n3 = self._n(down_s), self._n(hold_s), self._n(up_s)
        s = np.concatenate([_minjerk(np.arange(1, n1 + 1) / n1), np.ones(n2),
                            1 - _minjerk(np.arange(1, n3 + 1) / n3)])  # fmt: skip
        n = len(s)
        tr = self._base(n)
        pitch = depth_rad * s
        tr[:, P["pitch"]] = pitch + self._ou(n, 0.02, 1.0)
        for side in ("L", "R"):
            tr[:, P[f"knee_{side}"]] += knee_rad * s
            tr[:, P[f"hipf_{side}"]] += 0.5 * knee_rad * s
            tr[:, P[f"shf_{side}"]] = pitch + 0.1 * s + self._ou(n, 0.05, 1.0)
            tr[:, P[f"elb_{side}"]] += 0.2 * s
        yaw = tr[0, P["yaw"]]
        back = -0.08 * self.body.height_m * np.sin(np.clip(pitch, 0, None)) * 0.5
        tr[:, P["x"]] += np.cos(yaw) * back
        tr[:, P["y"]] += np.sin(yaw) * back
        return self._push(tr, "bend")

    def reach(self, target: ArrayLike, *, hand: str = "right", out_s: float = 0.9,
              hold_s: float = 0.6, back_s: float = 0.9):  # fmt: skip
        """Reach toward the world point ``target (3,)`` and back (arm IK with trunk lean).

        ``hand``: "left", "right" or "both". The person first turns to face the
        target if it is more than 60 degrees off their heading.
        """
        tgt = np.asarray(target, dtype=float)
        if tgt.shape != (3,):
            raise InputError(f"target must have shape (3,), got {tgt.shape}")
        if hand not in ("left", "right", "both"):
            raise InputError(f"hand must be 'left', 'right' or 'both', got {hand!r}")
        s0 = self.state
        want = np.arctan2(tgt[1] - s0[P["y"]], tgt[0] - s0[P["x"]])
        dyaw = (want - s0[P["yaw"]] + np.pi) % (2 * np.pi) - np.pi
        if abs(dyaw) > np.deg2rad(60):
            self.turn(
                dyaw - np.sign(dyaw) * np.deg2rad(20), duration_s=0.6 + 0.4 * abs(dyaw) / np.pi
            )
        goal = self._solve_reach(tgt, hand)
        n1, n2, n3 = self._n(out_s), self._n(hold_s), self._n(back_s)
        s = np.concatenate([_minjerk(np.arange(1, n1 + 1) / n1), np.ones(n2),
                            1 - _minjerk(np.arange(1, n3 + 1) / n3)])  # fmt: skip
        n = len(s)
        tr = self._base(n)
        start = tr[0].copy()
        idx = _BLENDED
        tr[:, idx] = start[idx][None] + s[:, None] * (goal[idx] - start[idx])[None]
        tr[:, P["pitch"]] += self._ou(n, 0.01, 1.0)
        return self._push(tr, "reach")

    def _solve_reach(self, tgt: NDArray, hand: str) -> NDArray:
        base = self._base(1)[0]
        sides = ("L", "R") if hand == "both" else (("L",) if hand == "left" else ("R",))
        names = ["pitch", "twist"] + [f"{k}_{s}" for s in sides for k in ("shf", "sha", "elb")]
        idx = [P[k] for k in names]
        lo = np.array([-0.1, -0.5] + [-0.5, -0.2, 0.0] * len(sides))
        hi = np.array([1.2, 0.5] + [2.6, 1.4, 2.2] * len(sides))
        x0 = np.clip(base[idx] + np.array([0.1, 0.0] + [1.0, 0.1, 0.3] * len(sides)), lo, hi)

        def resid(x):
            q = base.copy()
            q[idx] = x
            p = pose_from_params(self.body, q)[0]
            r = [p[JOINT_INDEX[f"{s}WPS"]] - tgt for s in sides]
            reg = 0.05 * (x - x0) * np.array([2.0, 1.0] + [0.3, 0.5, 0.3] * len(sides))
            return np.concatenate([*r, reg])

        sol = least_squares(resid, x0, bounds=(lo, hi), max_nfev=200)
        out = base.copy()
        out[idx] = sol.x
        return out

    # ------------------------------------------------------------------ output
    def params(self) -> NDArray[np.float64]:
        """The parameter track ``(T, P)`` built so far (the first frame is the start pose)."""
        return np.concatenate(self._tracks, axis=0)

    def build(self, *, name: str = "procedural", group: str = "procedural") -> MotionClip:
        """The clip ``(T, 15, 3)`` at ``rate_hz``."""
        pos = pose_from_params(self.body, self.params())
        return MotionClip(pos, self.rate_hz, name=name, group=group, meta={
            "source": "procedural", "height_m": self.body.height_m,
            "activities": list(self.labels),
        })  # fmt: skip


def add_sensor_noise(
    clip: MotionClip,
    *,
    noise_m: float = 0.0,
    drop_rate: float = 0.0,
    drop_len_s: float = 0.5,
    seed: int | np.random.Generator | None = 0,
) -> MotionClip:
    """Gaussian joint noise (std ``noise_m`` per axis) and dropped joints.

    Each joint goes missing in bursts: per frame a burst starts with
    probability ``drop_rate / (drop_len_s * rate_hz)`` and lasts about
    ``drop_len_s``, so about ``drop_rate`` of the samples are missing.
    Missing samples are NaN with ``mask`` False.
    """
    rng = _rng(seed)
    require_positive(noise_m, "noise_m", allow_zero=True)
    if not 0.0 <= drop_rate < 1.0:
        raise InputError(f"drop_rate must be in [0, 1), got {drop_rate}")
    pos = clip.positions + rng.normal(0.0, noise_m, clip.positions.shape) if noise_m else (
        clip.positions.copy())  # fmt: skip
    mask = clip.observed.copy()
    if drop_rate > 0:
        burst = max(1, int(round(drop_len_s * clip.rate_hz)))
        p_start = drop_rate / burst
        starts = rng.random(mask.shape) < p_start
        drop = np.zeros_like(mask)
        for k in range(burst):
            drop[k:] |= starts[: len(starts) - k]
        mask &= ~drop
    pos[~mask] = np.nan
    return replace(clip, positions=pos, mask=mask)


# ---------------------------------------------------------------------- one-shot helpers
def walk_by(
    start: ArrayLike = (2.0, -3.0),
    end: ArrayLike = (2.0, 3.0),
    *,
    speed_mps: float = 1.2,
    height_m: float = 1.75,
    rate_hz: float = 10.0,
    pause_s: float = 0.5,
    seed: int | np.random.Generator | None = 0,
    noise_m: float = 0.0,
    drop_rate: float = 0.0,
) -> MotionClip:
    """A person walks from ``start (2,)`` to ``end (2,)`` (floor, m) at ``speed_mps``.

    Stands ``pause_s`` before and after. Direction follows from the points.
    """
    rng = _rng(seed)
    s, e = np.asarray(start, float), np.asarray(end, float)
    heading = float(np.arctan2(*(e - s)[::-1]))
    mb = MotionBuilder(Body(height_m=height_m), start=s, heading_rad=heading, rate_hz=rate_hz,
                       seed=rng)  # fmt: skip
    if pause_s > 0:
        mb.stand(pause_s)
    mb.walk_to(e, speed_mps=speed_mps)
    if pause_s > 0:
        mb.stand(pause_s)
    clip = mb.build(name="walk_by")
    return add_sensor_noise(clip, noise_m=noise_m, drop_rate=drop_rate, seed=rng)


def reach(
    target: ArrayLike = (0.6, 0.0, 0.9),
    *,
    start: ArrayLike = (1.3, 0.0),
    hand: str = "right",
    height_m: float = 1.75,
    rate_hz: float = 10.0,
    stand_s: float = 1.0,
    seed: int | np.random.Generator | None = 0,
    noise_m: float = 0.0,
    drop_rate: float = 0.0,
) -> MotionClip:
    """A person standing at ``start`` reaches toward ``target (3,)`` and back, then stands."""
    rng = _rng(seed)
    s = np.asarray(start, float)
    tgt = np.asarray(target, float)
    heading = float(np.arctan2(tgt[1] - s[1], tgt[0] - s[0]))
    mb = MotionBuilder(Body(height_m=height_m), start=s, heading_rad=heading, rate_hz=rate_hz,
                       seed=rng)  # fmt: skip
    mb.stand(stand_s).reach(tgt, hand=hand).stand(stand_s)
    clip = mb.build(name="reach")
    return add_sensor_noise(clip, noise_m=noise_m, drop_rate=drop_rate, seed=rng)


def stand(
    duration_s: float = 5.0,
    *,
    position: ArrayLike = (1.5, 0.0),
    heading_rad: float = np.pi,
    height_m: float = 1.75,
    rate_hz: float = 10.0,
    sway_m: float = 0.015,
    seed: int | np.random.Generator | None = 0,
    noise_m: float = 0.0,
    drop_rate: float = 0.0,
) -> MotionClip:
    """A person standing at ``position`` facing ``heading_rad``, with postural sway."""
    rng = _rng(seed)
    mb = MotionBuilder(Body(height_m=height_m), start=position, heading_rad=heading_rad,
                       rate_hz=rate_hz, seed=rng)  # fmt: skip
    clip = mb.stand(duration_s, sway_m=sway_m).build(name="stand")
    return add_sensor_noise(clip, noise_m=noise_m, drop_rate=drop_rate, seed=rng)


def random_workcell_clip(
    duration_s: float = 20.0,
    *,
    rate_hz: float = 10.0,
    seed: int | np.random.Generator | None = 0,
    area: tuple[float, float, float, float] = (-1.0, 4.0, -3.0, 3.0),
    name: str = "procedural",
) -> MotionClip:
    """A random person doing a random sequence of workcell activities for ~``duration_s``.

    ``area`` = (x_min, x_max, y_min, y_max) of the floor region (m) the person uses.
    """
    rng = _rng(seed)
    x0, x1, y0, y1 = area
    body = Body.random(rng)
    start = (rng.uniform(x0, x1), rng.uniform(y0, y1))
    heading = rng.uniform(-np.pi, np.pi)
    mb = MotionBuilder(body, start=start, heading_rad=heading, rate_hz=rate_hz, seed=rng)
    kinds = ["walk", "walk_path", "stand", "reach", "turn", "bend"]
    probs = np.array([0.25, 0.12, 0.15, 0.25, 0.1, 0.13])
    while mb.params().shape[0] / rate_hz < duration_s:
        kind = rng.choice(kinds, p=probs)
        st = mb.state
        here = np.array([st[P["x"]], st[P["y"]]])
        if kind == "walk":
            tgt = np.array([rng.uniform(x0, x1), rng.uniform(y0, y1)])
            if np.linalg.norm(tgt - here) > 0.5:
                mb.walk_to(tgt, speed_mps=rng.uniform(0.5, 1.8))
        elif kind == "walk_path":
            wps = np.column_stack([rng.uniform(x0, x1, 3), rng.uniform(y0, y1, 3)])
            mb.walk_path(wps, speed_mps=rng.uniform(0.6, 1.6))
        elif kind == "stand":
            mb.stand(rng.uniform(0.5, 3.0), sway_m=rng.uniform(0.005, 0.03),
                     arm_motion=rng.uniform(0.3, 1.5))  # fmt: skip
        elif kind == "reach":
            ang = st[P["yaw"]] + rng.uniform(-1.2, 1.2)
            dist = rng.uniform(0.3, 0.85) * body.arm_length_m + 0.15
            tgt = np.array([here[0] + dist * np.cos(ang), here[1] + dist * np.sin(ang),
                            rng.uniform(0.5, 1.6) * body.height_m / 1.75])  # fmt: skip
            mb.reach(tgt, hand=str(rng.choice(["left", "right", "both"], p=[0.35, 0.45, 0.2])),
                     out_s=rng.uniform(0.5, 1.3), hold_s=rng.uniform(0.1, 1.2),
                     back_s=rng.uniform(0.5, 1.3))  # fmt: skip
        elif kind == "turn":
            mb.turn(rng.uniform(-np.pi, np.pi), duration_s=rng.uniform(0.6, 1.6))
        else:
            mb.bend(depth_rad=rng.uniform(0.4, 1.4), down_s=rng.uniform(0.7, 1.6),
                    hold_s=rng.uniform(0.2, 1.5), up_s=rng.uniform(0.7, 1.6),
                    knee_rad=rng.uniform(0.0, 0.7))  # fmt: skip
    return mb.build(name=name)


def procedural_dataset(
    n_clips: int, *, duration_s: float = 20.0, rate_hz: float = 10.0, seed: int = 0,
    noise_m: float = 0.0, drop_rate: float = 0.0,
) -> list[MotionClip]:  # fmt: skip
    """``n_clips`` independent random workcell clips (clip ``i`` uses seed ``(seed, i)``)."""
    out = []
    for i in range(int(n_clips)):
        rng = np.random.default_rng([seed, i])
        clip = random_workcell_clip(duration_s, rate_hz=rate_hz, seed=rng, name=f"proc_{seed}_{i}")
        if noise_m or drop_rate:
            clip = add_sensor_noise(clip, noise_m=noise_m, drop_rate=drop_rate, seed=rng)
        out.append(clip)
    return out
