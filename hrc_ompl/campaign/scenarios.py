"""Scenarios as data: who moves how, seen by which camera, around which task.

A :class:`ScenarioSpec` is a frozen dataclass that a TOML or JSON file
describes one to one (the format is documented in ``scenarios/README.md``
and by :data:`FORMAT_DOC`). Any numeric field may be a distribution
(:mod:`hrc_ompl.campaign.params`): each *seed* draws every random field once,
so a seed fixes the person's path, speed, height and timing, and every
method of a campaign sees the same person for the same seed.

The person's motion is one of :data:`MOTION_KINDS`:

- ``stand``: standing with postural sway (:func:`hrc_ompl.forecast.procedural`);
- ``walk_by``: walking from one floor point to another;
- ``reach``: standing, reaching toward a world point and back;
- ``script``: any sequence of the procedural generator's activities
  (stand, walk_to, walk_path, reach, turn, bend);
- ``bvh``: a BVH motion-capture clip (:func:`hrc_ompl.forecast.bvh.load_bvh`)
  placed and turned on the floor.

Perception is ground truth plus Gaussian joint noise, or the perception
front end's synthetic RGB-D camera (:class:`~hrc_ompl.perception.SyntheticRGBDCamera`)
with box occluders, which makes joints go missing and come back.

The built-in scenarios S1-S4 (:func:`builtin_scenarios`) are also written
to ``scenarios/*.toml`` at the repository root as examples.
"""

from __future__ import annotations

import copy
import hashlib
import json
import math
import tomllib
from dataclasses import dataclass, field, fields, replace
from pathlib import Path
from typing import Any, ClassVar

import numpy as np
from numpy.typing import NDArray

from hrc_ompl.campaign.params import (
    Choice,
    Uniform,
    check_number,
    check_vector,
    draw,
    param_to_data,
    parse_param,
)
from hrc_ompl.errors import InputError

__all__ = [
    "FORMAT_VERSION",
    "MOTION_KINDS",
    "SCRIPT_ACTIONS",
    "BvhMotion",
    "CameraSpec",
    "OccluderSpec",
    "PerceptionSpec",
    "ReachMotion",
    "ScenarioInstance",
    "ScenarioSpec",
    "ScriptMotion",
    "ScriptStep",
    "StandMotion",
    "WalkByMotion",
    "builtin_scenarios",
    "dump_scenario",
    "load_scenario",
    "resolve_scenarios",
    "scenario_from_dict",
    "scenario_to_dict",
]

#: Version of the scenario file format (the optional ``format_version`` key).
FORMAT_VERSION = 1


# ------------------------------------------------------------------- helpers


def _face(src_xy: NDArray, dst_xy: NDArray) -> float:
    d = np.asarray(dst_xy, dtype=float)[:2] - np.asarray(src_xy, dtype=float)[:2]
    return float(math.atan2(d[1], d[0])) if np.hypot(*d) > 1e-9 else 0.0


def _body(height_m: float, rng: np.random.Generator):
    from hrc_ompl.forecast.procedural import Body

    return Body.random(rng, height_m=float(height_m))


def _check_keys(data: dict, allowed: set[str], where: str) -> None:
    extra = sorted(set(data) - allowed)
    if extra:
        raise InputError(f"{where}: unknown key(s) {extra}; allowed: {sorted(allowed)}")


def _translate(clip: Any, offset_xy: tuple[float, float]) -> Any:
    if offset_xy == (0.0, 0.0):
        return clip
    pos = clip.positions.copy()
    pos[..., 0] += offset_xy[0]
    pos[..., 1] += offset_xy[1]
    return replace(clip, positions=pos)


# ------------------------------------------------------------------- motions


@dataclass(frozen=True)
class _Motion:
    """Fields every motion kind has: the person's height and a floor offset of the whole clip."""

    kind: ClassVar[str] = ""
    #: fields holding a 2-vector / 3-vector (validated and drawn element-wise)
    _vec2: ClassVar[tuple[str, ...]] = ("offset_m",)
    _vec3: ClassVar[tuple[str, ...]] = ()
    _num: ClassVar[tuple[str, ...]] = ("height_m",)
    _pos: ClassVar[tuple[str, ...]] = ("height_m",)

    def validate(self) -> None:
        for name in self._vec2:
            v = getattr(self, name)
            if v is not None:
                check_vector(v, name, 2)
        for name in self._vec3:
            v = getattr(self, name)
            if v is not None:
                check_vector(v, name, 3)
        for name in self._num:
            v = getattr(self, name)
            if v is not None:
                check_number(v, name, positive=name in self._pos)
        h = self.height_m
        if isinstance(h, Uniform):
            hs: tuple = (h.low, h.high)
        else:
            hs = h.values if isinstance(h, Choice) else (h,)
        for v in hs:
            if not 0.8 <= v <= 2.5:
                raise InputError(f"height_m must be within [0.8, 2.5] m, got {v}")

    def drawn(self, rng: np.random.Generator) -> _Motion:
        """A copy with every distribution drawn (fields in declaration order)."""
        vals = {f.name: draw(getattr(self, f.name), rng) for f in fields(self)}
        return replace(self, **vals)

    def build(self, rng: np.random.Generator, base_dir: Path | None) -> Any:
        """The person's :class:`~hrc_ompl.forecast.motion.MotionClip` (call on a drawn copy)."""
        raise NotImplementedError


def _freeze_fields(obj: Any) -> None:
    """Parse every field of a motion/step into the params form (lists -> tuples etc.)."""
    for f in fields(obj):
        object.__setattr__(obj, f.name, parse_param(getattr(obj, f.name), f.name))


@dataclass(frozen=True)
class StandMotion(_Motion):
    """A person standing at ``position_m`` (floor, m) with postural sway.

    ``heading_rad`` None faces the robot base.
    """

    kind: ClassVar[str] = "stand"
    _vec2: ClassVar[tuple[str, ...]] = ("position_m", "offset_m")
    _num: ClassVar[tuple[str, ...]] = ("height_m", "duration_s", "sway_m", "arm_motion",
                                       "heading_rad")  # fmt: skip
    _pos: ClassVar[tuple[str, ...]] = ("height_m", "duration_s")

    position_m: Any = (1.2, 0.0)
    heading_rad: Any = None
    duration_s: Any = 60.0
    sway_m: Any = 0.015
    arm_motion: Any = 1.0
    height_m: Any = 1.75
    offset_m: Any = (0.0, 0.0)

    def __post_init__(self) -> None:
        _freeze_fields(self)
        self.validate()

    def build(self, rng, base_dir):
        from hrc_ompl.forecast.procedural import MotionBuilder

        pos = np.add(self.position_m, self.offset_m)
        heading = _face(pos, (0.0, 0.0)) if self.heading_rad is None else self.heading_rad
        mb = MotionBuilder(_body(self.height_m, rng), start=pos, heading_rad=heading, seed=rng)
        return mb.stand(self.duration_s, sway_m=self.sway_m, arm_motion=self.arm_motion).build(
            name="stand"
        )


@dataclass(frozen=True)
class WalkByMotion(_Motion):
    """A person walking from ``start_m`` to ``end_m`` (floor, m) at ``speed_mps``.

    Stands ``pause_s`` before and after; ``reverse`` swaps the ends (use
    ``{choice = [true, false]}`` for either direction).
    """

    kind: ClassVar[str] = "walk_by"
    _vec2: ClassVar[tuple[str, ...]] = ("start_m", "end_m", "offset_m")
    _num: ClassVar[tuple[str, ...]] = ("height_m", "speed_mps", "pause_s")
    _pos: ClassVar[tuple[str, ...]] = ("height_m", "speed_mps")

    start_m: Any = (1.2, -2.5)
    end_m: Any = (1.2, 2.5)
    speed_mps: Any = 1.2
    pause_s: Any = 0.5
    reverse: Any = False
    height_m: Any = 1.75
    offset_m: Any = (0.0, 0.0)

    def __post_init__(self) -> None:
        _freeze_fields(self)
        self.validate()
        check_number(self.pause_s, "pause_s", low=0.0)
        r = self.reverse
        for v in r.values if isinstance(r, Choice) else (r,):
            if not isinstance(v, bool):
                raise InputError(f"reverse must be true or false, got {v!r}")

    def build(self, rng, base_dir):
        from hrc_ompl.forecast.procedural import MotionBuilder

        s = np.add(self.start_m, self.offset_m)
        e = np.add(self.end_m, self.offset_m)
        if self.reverse:
            s, e = e, s
        if np.linalg.norm(e - s) < 0.05:
            raise InputError(f"walk_by: start_m and end_m must differ, got {s} and {e}")
        mb = MotionBuilder(_body(self.height_m, rng), start=s, heading_rad=_face(s, e), seed=rng)
        if self.pause_s > 0:
            mb.stand(self.pause_s)
        mb.walk_to(e, speed_mps=self.speed_mps)
        mb.stand(max(self.pause_s, 0.1))
        return mb.build(name="walk_by")


_HANDS = ("left", "right", "both")


def _check_hand(hand: Any) -> None:
    for v in hand.values if isinstance(hand, Choice) else (hand,):
        if v not in _HANDS:
            raise InputError(f"hand must be one of {_HANDS}, got {v!r}")


@dataclass(frozen=True)
class ReachMotion(_Motion):
    """A person standing at ``start_m`` reaches toward ``target_m`` (world, m) and back.

    Stands ``stand_s`` first (this times the reach), then out / hold / back,
    then stands ``after_s``. ``heading_rad`` None faces the target.
    """

    kind: ClassVar[str] = "reach"
    _vec2: ClassVar[tuple[str, ...]] = ("start_m", "offset_m")
    _vec3: ClassVar[tuple[str, ...]] = ("target_m",)
    _num: ClassVar[tuple[str, ...]] = ("height_m", "stand_s", "out_s", "hold_s", "back_s",
                                       "after_s", "heading_rad")  # fmt: skip
    _pos: ClassVar[tuple[str, ...]] = ("height_m", "out_s", "hold_s", "back_s", "after_s")

    start_m: Any = (1.3, 0.0)
    target_m: Any = (0.7, 0.0, 0.6)
    hand: Any = "right"
    stand_s: Any = 1.0
    out_s: Any = 0.9
    hold_s: Any = 0.6
    back_s: Any = 0.9
    after_s: Any = 30.0
    heading_rad: Any = None
    height_m: Any = 1.75
    offset_m: Any = (0.0, 0.0)

    def __post_init__(self) -> None:
        _freeze_fields(self)
        self.validate()
        check_number(self.stand_s, "stand_s", low=0.0)
        _check_hand(self.hand)

    def build(self, rng, base_dir):
        from hrc_ompl.forecast.procedural import MotionBuilder

        s = np.asarray(self.start_m, dtype=float)
        tgt = np.asarray(self.target_m, dtype=float)
        heading = _face(s, tgt) if self.heading_rad is None else self.heading_rad
        mb = MotionBuilder(_body(self.height_m, rng), start=s, heading_rad=heading, seed=rng)
        if self.stand_s > 0:
            mb.stand(self.stand_s)
        mb.reach(tgt, hand=self.hand, out_s=self.out_s, hold_s=self.hold_s, back_s=self.back_s)
        mb.stand(self.after_s)
        return _translate(mb.build(name="reach"), tuple(map(float, self.offset_m)))


#: Script actions -> (MotionBuilder method, {argument: kind}); kind is "num", "vec2", "vec3",
#: "path" (list of 2-vectors) or "hand".
SCRIPT_ACTIONS: dict[str, tuple[str, dict[str, str]]] = {
    "stand": ("stand", {"duration_s": "num", "sway_m": "num", "arm_motion": "num"}),
    "walk_to": ("walk_to", {"target_m": "vec2", "speed_mps": "num"}),
    "walk_path": ("walk_path", {"waypoints_m": "path", "speed_mps": "num"}),
    "reach": (
        "reach",
        {"target_m": "vec3", "hand": "hand", "out_s": "num", "hold_s": "num", "back_s": "num"},
    ),
    "turn": ("turn", {"angle_rad": "num", "duration_s": "num"}),
    "bend": (
        "bend",
        {"depth_rad": "num", "down_s": "num", "hold_s": "num", "up_s": "num", "knee_rad": "num"},
    ),
}
#: Arguments each action cannot do without.
_REQUIRED = {
    "stand": ("duration_s",),
    "walk_to": ("target_m",),
    "walk_path": ("waypoints_m",),
    "reach": ("target_m",),
    "turn": ("angle_rad",),
    "bend": (),
}


@dataclass(frozen=True)
class ScriptStep:
    """One activity of a :class:`ScriptMotion`: ``action`` and its arguments (may be random)."""

    action: str
    args: tuple[tuple[str, Any], ...] = ()

    def __post_init__(self) -> None:
        if self.action not in SCRIPT_ACTIONS:
            raise InputError(
                f"script step action must be one of {sorted(SCRIPT_ACTIONS)}, got {self.action!r}"
            )
        items = self.args.items() if isinstance(self.args, dict) else self.args
        spec = SCRIPT_ACTIONS[self.action][1]
        parsed = []
        for key, value in items:
            if key not in spec:
                raise InputError(
                    f"script step {self.action!r}: unknown argument {key!r}; "
                    f"allowed: {sorted(spec)}"
                )
            v = parse_param(value, key)
            kind = spec[key]
            where = f"{self.action}.{key}"
            if kind == "num":
                check_number(v, where)
            elif kind == "vec2":
                check_vector(v, where, 2)
            elif kind == "vec3":
                check_vector(v, where, 3)
            elif kind == "path":
                if not isinstance(v, tuple) or not v:
                    raise InputError(f"{where} must be a list of [x, y] points")
                for i, p in enumerate(v):
                    check_vector(p, f"{where}[{i}]", 2)
            elif kind == "hand":
                _check_hand(v)
            parsed.append((key, v))
        missing = [k for k in _REQUIRED[self.action] if k not in dict(parsed)]
        if missing:
            raise InputError(f"script step {self.action!r} needs {missing}")
        object.__setattr__(self, "args", tuple(parsed))

    def drawn(self, rng: np.random.Generator) -> ScriptStep:
        return ScriptStep(self.action, tuple((k, draw(v, rng)) for k, v in self.args))


@dataclass(frozen=True)
class ScriptMotion(_Motion):
    """A person doing ``steps`` in order, starting at ``start_m`` facing ``heading_rad``."""

    kind: ClassVar[str] = "script"
    _vec2: ClassVar[tuple[str, ...]] = ("start_m", "offset_m")
    _num: ClassVar[tuple[str, ...]] = ("height_m", "heading_rad")

    start_m: Any = (1.5, 0.0)
    heading_rad: Any = math.pi
    steps: tuple[ScriptStep, ...] = ()
    height_m: Any = 1.75
    offset_m: Any = (0.0, 0.0)

    def __post_init__(self) -> None:
        for f in fields(self):
            if f.name != "steps":
                object.__setattr__(self, f.name, parse_param(getattr(self, f.name), f.name))
        steps = []
        for i, s in enumerate(self.steps):
            if isinstance(s, ScriptStep):
                steps.append(s)
            elif isinstance(s, dict):
                d = dict(s)
                action = d.pop("action", None)
                if action is None:
                    raise InputError(f"steps[{i}] needs an 'action'")
                steps.append(ScriptStep(action, tuple(d.items())))
            else:
                raise InputError(f"steps[{i}] must be a table, got {type(s).__name__}")
        if not steps:
            raise InputError("a script motion needs at least one step")
        object.__setattr__(self, "steps", tuple(steps))
        self.validate()

    def drawn(self, rng):
        vals = {f.name: draw(getattr(self, f.name), rng) for f in fields(self) if f.name != "steps"}
        return replace(self, steps=tuple(s.drawn(rng) for s in self.steps), **vals)

    def build(self, rng, base_dir):
        from hrc_ompl.forecast.procedural import MotionBuilder

        mb = MotionBuilder(
            _body(self.height_m, rng), start=self.start_m, heading_rad=self.heading_rad, seed=rng
        )
        for step in self.steps:
            method = getattr(mb, SCRIPT_ACTIONS[step.action][0])
            kwargs = dict(step.args)
            if step.action == "stand":
                method(kwargs.pop("duration_s"), **kwargs)
            elif step.action in ("walk_to", "reach"):
                method(kwargs.pop("target_m"), **kwargs)
            elif step.action == "walk_path":
                method(kwargs.pop("waypoints_m"), **kwargs)
            elif step.action == "turn":
                method(kwargs.pop("angle_rad"), **kwargs)
            else:
                method(**kwargs)
        return _translate(mb.build(name="script"), tuple(map(float, self.offset_m)))


@dataclass(frozen=True)
class BvhMotion(_Motion):
    """A BVH clip as the person's motion.

    ``path`` is absolute or relative to the scenario file's folder.
    ``position_m`` (floor, m) is where the clip's first root (L3) is put
    (None keeps the file's coordinates); ``heading_rad`` turns the clip about
    the vertical through its first root (counter-clockwise, rad);
    ``speed`` and ``phase_s`` are the playback speed and start time in the
    clip; ``unit_m`` the file's length unit (None: detected). ``height_m``
    rescales the clip to that standing height (None: as recorded).
    """

    kind: ClassVar[str] = "bvh"
    _vec2: ClassVar[tuple[str, ...]] = ("position_m", "offset_m")
    _num: ClassVar[tuple[str, ...]] = ("heading_rad", "speed", "phase_s")
    _pos: ClassVar[tuple[str, ...]] = ("speed",)

    path: str = ""
    position_m: Any = None
    heading_rad: Any = 0.0
    speed: Any = 1.0
    phase_s: Any = 0.0
    unit_m: float | None = None
    height_m: Any = None
    offset_m: Any = (0.0, 0.0)

    def __post_init__(self) -> None:
        _freeze_fields(self)
        if not isinstance(self.path, str) or not self.path:
            raise InputError(f"bvh motion needs a 'path' to a .bvh file, got {self.path!r}")
        if self.unit_m is not None and not (
            isinstance(self.unit_m, int | float) and self.unit_m > 0
        ):
            raise InputError(f"unit_m must be > 0 or absent, got {self.unit_m!r}")
        check_number(self.phase_s, "phase_s", low=0.0)
        if self.height_m is not None:
            super().validate()
        else:
            for name in self._vec2:
                if getattr(self, name) is not None:
                    check_vector(getattr(self, name), name, 2)
            for name in self._num:
                check_number(getattr(self, name), name, positive=name in self._pos)

    def resolved_path(self, base_dir: Path | None) -> Path:
        p = Path(self.path).expanduser()
        if not p.is_absolute() and base_dir is not None:
            p = base_dir / p
        return p

    def build(self, rng, base_dir):
        from hrc_ompl.forecast.bvh import load_bvh
        from hrc_ompl.human import ROOT

        path = self.resolved_path(base_dir)
        if not path.is_file():
            raise InputError(f"bvh motion: file {path} not found")
        clip = load_bvh(path, rate_hz=10.0, unit_m=self.unit_m, speed=self.speed,
                        phase_s=self.phase_s)  # fmt: skip
        pos = clip.positions.copy()
        root0 = pos[0, ROOT].copy()
        if self.height_m is not None:
            h0 = float(clip.meta.get("height_m") or np.nanmax(pos[0, :, 2]))
            s = float(self.height_m) / h0
            pos[..., :2] = root0[:2] + (pos[..., :2] - root0[:2]) * s
            pos[..., 2] *= s
        c, sn = math.cos(self.heading_rad), math.sin(self.heading_rad)
        rel = pos[..., :2] - root0[:2]
        pos[..., 0] = root0[0] + c * rel[..., 0] - sn * rel[..., 1]
        pos[..., 1] = root0[1] + sn * rel[..., 0] + c * rel[..., 1]
        if self.position_m is not None:
            pos[..., :2] += np.asarray(self.position_m, dtype=float) - root0[:2]
        pos[..., :2] += np.asarray(self.offset_m, dtype=float)
        if not np.all(np.isfinite(pos)):
            raise InputError(f"bvh motion: {path} has non-finite joint positions")
        return replace(clip, positions=pos, mask=None)


#: Motion kinds by their file name.
MOTION_KINDS: dict[str, type[_Motion]] = {
    cls.kind: cls for cls in (StandMotion, WalkByMotion, ReachMotion, ScriptMotion, BvhMotion)
}


# ---------------------------------------------------------------- perception


@dataclass(frozen=True)
class CameraSpec:
    """The synthetic RGB-D camera: where it is, where it looks, its image.

    ``realistic`` adds the perception front end's realistic depth and
    detector noise (:meth:`~hrc_ompl.perception.SyntheticCameraConfig.realistic`).
    """

    position_m: tuple[float, float, float] = (-1.5, 0.0, 2.6)
    target_m: tuple[float, float, float] = (1.3, 0.0, 0.8)
    hfov_deg: float = 90.0
    width: int = 320
    height: int = 240
    realistic: bool = True

    def __post_init__(self) -> None:
        for name in ("position_m", "target_m"):
            v = tuple(float(x) for x in getattr(self, name))
            if len(v) != 3 or not all(math.isfinite(x) for x in v):
                raise InputError(f"camera {name} must be 3 finite numbers, got {v!r}")
            object.__setattr__(self, name, v)
        if not 10.0 <= float(self.hfov_deg) <= 170.0:
            raise InputError(f"camera hfov_deg must be in [10, 170], got {self.hfov_deg!r}")
        for name in ("width", "height"):
            v = getattr(self, name)
            if isinstance(v, bool) or int(v) != v or not 16 <= v <= 4096:
                raise InputError(f"camera {name} must be an integer in [16, 4096], got {v!r}")


@dataclass(frozen=True)
class OccluderSpec:
    """A box that hides the person from the camera (purely visual; not in the workcell)."""

    center_m: tuple[float, float, float]
    size_m: tuple[float, float, float]
    yaw_rad: float = 0.0

    def __post_init__(self) -> None:
        c = tuple(float(x) for x in self.center_m)
        s = tuple(float(x) for x in self.size_m)
        if len(c) != 3 or len(s) != 3 or not all(math.isfinite(x) for x in c + s):
            raise InputError(f"occluder center_m and size_m must be 3 finite numbers each, "
                             f"got {self.center_m!r}, {self.size_m!r}")  # fmt: skip
        if min(s) <= 0:
            raise InputError(f"occluder size_m must be > 0, got {s}")
        object.__setattr__(self, "center_m", c)
        object.__setattr__(self, "size_m", s)
        object.__setattr__(self, "yaw_rad", float(self.yaw_rad))


@dataclass(frozen=True)
class PerceptionSpec:
    """How the monitor sees the person.

    Without ``camera``: ground truth plus Gaussian joint noise ``noise_m``
    (m, per coordinate). With a camera: the synthetic RGB-D front end (its
    own noise model), seen past ``occluders``. ``latency_s`` is capture to
    arrival at the monitor (s).
    """

    noise_m: float = 0.01
    latency_s: float = 0.03
    camera: CameraSpec | None = None
    occluders: tuple[OccluderSpec, ...] = ()

    def __post_init__(self) -> None:
        check_number(self.noise_m, "noise_m", low=0.0)
        check_number(self.latency_s, "latency_s", low=0.0)
        if self.occluders and self.camera is None:
            raise InputError("perception occluders need a camera (add [perception.camera])")
        object.__setattr__(self, "occluders", tuple(self.occluders))

    def estimator(self, seed: int) -> Any:
        """A ``(t, true_pose) -> (pose, mask)`` estimator for the camera (None without one)."""
        if self.camera is None:
            return None
        from hrc_ompl.perception import (
            BoxOccluder,
            CameraIntrinsics,
            CameraMount,
            SyntheticCameraConfig,
            SyntheticRGBDCamera,
        )

        cam = self.camera
        cfg = SyntheticCameraConfig.realistic() if cam.realistic else SyntheticCameraConfig()
        camera = SyntheticRGBDCamera(
            CameraIntrinsics.from_fov(cam.width, cam.height, cam.hfov_deg),
            CameraMount.looking_at(cam.position_m, cam.target_m),
            config=cfg,
            seed=np.random.default_rng([int(seed), 11]),
        )
        occ = [BoxOccluder(o.center_m, o.size_m, o.yaw_rad) for o in self.occluders]
        return camera.pose_estimator(occ)


# ------------------------------------------------------------------ scenario


@dataclass(frozen=True)
class ScenarioInstance:
    """One seed of a scenario: the concrete person motion and timing.

    Attributes
    ----------
    spec : ScenarioSpec
    seed : int
    clip : MotionClip
        The person's motion ``(T, 15, 3)`` at 10 Hz, world frame.
    person_start_s : float
        Sim time at which the clip's frame 0 plays (the person holds frame 0 before).
    params : dict
        The drawn values of the random fields (``motion.speed_mps``, ...), for the report.
    """

    spec: ScenarioSpec
    seed: int
    clip: Any
    person_start_s: float
    params: dict

    def estimator(self) -> Any:
        """The synthetic-camera pose estimator of this trial, or None (ground truth + noise)."""
        return self.spec.perception.estimator(self.seed)

    def closest_approach_s(self, point_xy: tuple[float, float] = (0.45, 0.0)) -> float:
        """Sim time (s) at which the person's root is closest to ``point_xy`` (the work area)."""
        from hrc_ompl.human import ROOT

        root = self.clip.positions[:, ROOT, :2]
        d = np.linalg.norm(root - np.asarray(point_xy), axis=1)
        return self.person_start_s + float(np.argmin(d)) / self.clip.rate_hz


@dataclass(frozen=True)
class ScenarioSpec:
    """A scenario: the person (motion and start time), perception, task and limits.

    Attributes
    ----------
    name : str
        Short label (``S1``); used in file names and tables.
    description : str
    motion : one of :data:`MOTION_KINDS`
    start_delay_s : float or distribution
        Sim time (s) at which the motion starts (the person holds its first
        pose before).
    t_max_s : float
        Sim-time limit of a trial (s); an unfinished task counts as not completed.
    task : TaskSpec
        Pick-and-place poses and speeds (:class:`hrc_ompl.execution.trial.TaskSpec`).
    perception : PerceptionSpec
    faults : tuple of Fault
        Faults always injected in this scenario (absolute sim times); the
        campaign's ``--faults`` adds its own.
    seed_offset : int
        Added to the trial seed before drawing (decorrelates two scenarios
        that would otherwise draw the same person for the same seed).
    source : str
        The file it was loaded from ("" for built-ins); relative BVH paths
        resolve against its folder. Not part of the file.
    """

    name: str
    motion: Any
    description: str = ""
    start_delay_s: Any = 0.0
    t_max_s: float = 40.0
    task: Any = None
    perception: PerceptionSpec = field(default_factory=PerceptionSpec)
    faults: tuple = ()
    seed_offset: int = 0
    source: str = field(default="", compare=False)

    def __post_init__(self) -> None:
        from hrc_ompl.execution.sensing import Fault
        from hrc_ompl.execution.trial import TaskSpec

        if not isinstance(self.name, str) or not self.name.strip():
            raise InputError(f"scenario name must be a non-empty string, got {self.name!r}")
        if any(c in self.name for c in "/\\|,\n"):
            raise InputError(f"scenario name must not contain / \\ | , or newlines: {self.name!r}")
        if not isinstance(self.motion, _Motion):
            raise InputError(f"motion must be one of {sorted(MOTION_KINDS)}, "
                             f"got {type(self.motion).__name__}")  # fmt: skip
        object.__setattr__(self, "start_delay_s", parse_param(self.start_delay_s, "start_delay_s"))
        check_number(self.start_delay_s, "start_delay_s", low=0.0)
        check_number(self.t_max_s, "t_max_s", positive=True)
        if self.task is None:
            object.__setattr__(self, "task", TaskSpec())
        elif not isinstance(self.task, TaskSpec):
            raise InputError(f"task must be a TaskSpec, got {type(self.task).__name__}")
        if not isinstance(self.perception, PerceptionSpec):
            raise InputError("perception must be a PerceptionSpec")
        for f in self.faults:
            if not isinstance(f, Fault):
                raise InputError(f"faults must hold Fault objects, got {type(f).__name__}")
        object.__setattr__(self, "faults", tuple(self.faults))
        if isinstance(self.seed_offset, bool) or int(self.seed_offset) != self.seed_offset:
            raise InputError(f"seed_offset must be an integer, got {self.seed_offset!r}")

    @property
    def base_dir(self) -> Path | None:
        return Path(self.source).parent if self.source else None

    def digest(self) -> str:
        """Short hash of the definition (8 hex digits): trials of an edited scenario rerun."""
        text = json.dumps(_jsonable(scenario_to_dict(self)), sort_keys=True)
        return hashlib.sha1(text.encode()).hexdigest()[:8]

    def instance(self, seed: int) -> ScenarioInstance:
        """Draw seed ``seed``: every random field, then the person's motion clip."""
        s = int(seed) + int(self.seed_offset)
        rng = np.random.default_rng([s, 0x5CE])
        motion = self.motion.drawn(rng)
        delay = float(draw(self.start_delay_s, rng))
        clip = motion.build(np.random.default_rng([s, 0x307]), self.base_dir)
        params = {"start_delay_s": delay}
        drawn = _leaves(scenario_motion_dict(motion))
        for key, value in _leaves(scenario_motion_dict(self.motion)).items():
            if _has_dist(value):
                params[f"motion.{key}"] = drawn.get(key)
        return ScenarioInstance(self, int(seed), clip, delay, params)


def scenario_motion_dict(motion: Any) -> dict:
    d: dict[str, Any] = {"kind": motion.kind}
    for f in fields(motion):
        v = getattr(motion, f.name)
        if f.name == "steps":
            d["steps"] = [
                {"action": s.action, **{k: param_to_data(a) for k, a in s.args}} for s in v
            ]
        elif v is not None:
            d[f.name] = param_to_data(v)
    return d


def _is_dist(v: Any) -> bool:
    return isinstance(v, dict) and bool(set(v) & {"uniform", "choice"})


def _has_dist(v: Any) -> bool:
    if _is_dist(v):
        return True
    return isinstance(v, list) and any(_has_dist(x) for x in v)


def _leaves(d: dict, prefix: str = "") -> dict:
    """Flatten tables and lists of tables to ``{"a.b.0.c": leaf}`` (distributions are leaves)."""
    out = {}
    for k, v in d.items():
        key = f"{prefix}{k}"
        if isinstance(v, dict) and not _is_dist(v):
            out.update(_leaves(v, key + "."))
        elif isinstance(v, list) and v and all(isinstance(x, dict) and not _is_dist(x) for x in v):
            for i, x in enumerate(v):
                out.update(_leaves(x, f"{key}.{i}."))
        else:
            out[key] = v
    return out


# ------------------------------------------------------------------ file I/O

#: The file format, documented (also in ``scenarios/README.md``).
FORMAT_DOC = """\
Scenario files (TOML or JSON, one scenario per file; keys as below, units in the names):

  format_version = 1                  # optional
  name = "S2"                         # required; used in tables and file names
  description = "..."
  start_delay_s = 0.0                 # or { uniform = [0.0, 2.0] }
  t_max_s = 40.0
  seed_offset = 0

  [motion]                            # required; kind = stand | walk_by | reach | script | bvh
  kind = "walk_by"
  start_m = [1.2, -2.5]               # any number may be { uniform = [lo, hi] }
  end_m = [1.2, 2.5]                  #   or { choice = [a, b, ...] }
  speed_mps = { uniform = [0.8, 1.6] }
  height_m = { uniform = [1.55, 1.95] }

  [[motion.steps]]                    # kind = "script" only: one table per activity
  action = "walk_to"                  # stand | walk_to | walk_path | reach | turn | bend
  target_m = [1.2, 0.3]

  [task]                              # hrc_ompl.execution.trial.TaskSpec fields
  pick_m = [0.55, 0.25, 0.35]

  [perception]
  noise_m = 0.01                      # ground-truth noise (no camera)
  latency_s = 0.03
  [perception.camera]                 # the synthetic RGB-D camera (optional)
  position_m = [-1.5, 0.0, 2.6]
  target_m = [1.3, 0.0, 0.8]
  [[perception.occluders]]            # boxes between the camera and the person
  center_m = [1.0, 0.0, 0.55]
  size_m = [0.04, 1.2, 1.1]

  [[faults]]                          # optional, absolute sim times
  type = "dropout"                    # see hrc_ompl.execution.sensing.FAULT_TYPES
  t_start_s = 2.0
  duration_s = 0.5
"""

_TOP_KEYS = {
    "format_version", "name", "description", "start_delay_s", "t_max_s", "seed_offset",
    "motion", "task", "perception", "faults",
}  # fmt: skip


def _jsonable(x: Any) -> Any:
    if isinstance(x, dict):
        return {k: _jsonable(v) for k, v in x.items()}
    if isinstance(x, list | tuple):
        return [_jsonable(v) for v in x]
    if isinstance(x, float) and not math.isfinite(x):
        return repr(x)
    if isinstance(x, np.generic):
        return x.item()
    return x


def scenario_to_dict(spec: ScenarioSpec) -> dict:
    """The file form of ``spec`` (plain dicts, lists and scalars; no None values)."""
    from hrc_ompl.execution.sensing import FAULT_TYPES

    d: dict[str, Any] = {
        "format_version": FORMAT_VERSION,
        "name": spec.name,
        "description": spec.description,
        "start_delay_s": param_to_data(spec.start_delay_s),
        "t_max_s": float(spec.t_max_s),
        "seed_offset": int(spec.seed_offset),
        "motion": scenario_motion_dict(spec.motion),
    }
    d["task"] = {f.name: param_to_data(_tuple(getattr(spec.task, f.name)))
                 for f in fields(spec.task)}  # fmt: skip
    p = spec.perception
    perc: dict[str, Any] = {"noise_m": p.noise_m, "latency_s": p.latency_s}
    if p.camera is not None:
        perc["camera"] = {f.name: param_to_data(_tuple(getattr(p.camera, f.name)))
                          for f in fields(p.camera)}  # fmt: skip
    if p.occluders:
        perc["occluders"] = [
            {"center_m": list(o.center_m), "size_m": list(o.size_m), "yaw_rad": o.yaw_rad}
            for o in p.occluders
        ]
    d["perception"] = perc
    if spec.faults:
        names = {cls: name for name, cls in FAULT_TYPES.items()}
        d["faults"] = [
            {
                "type": names[type(f)],
                **{k.name: param_to_data(_tuple(getattr(f, k.name))) for k in fields(f)},
            }  # fmt: skip
            for f in spec.faults
        ]
    return d


def _tuple(v: Any) -> Any:
    return tuple(v) if isinstance(v, list | np.ndarray) else v


def _section(data: dict, key: str, where: str) -> dict:
    v = data.get(key, {})
    if not isinstance(v, dict):
        raise InputError(f"{where}: [{key}] must be a table, got {type(v).__name__}")
    return v


def _build(cls: type, table: dict, where: str, **extra) -> Any:
    allowed = {f.name for f in fields(cls)}
    _check_keys(table, allowed, where)
    try:
        return cls(**table, **extra)
    except InputError as exc:
        raise InputError(f"{where}: {exc}") from exc
    except TypeError as exc:
        raise InputError(f"{where}: {exc}") from exc


def scenario_from_dict(data: dict, *, source: str = "") -> ScenarioSpec:
    """Build and validate a :class:`ScenarioSpec` from its file form.

    Raises :class:`InputError` naming ``source`` and the offending key.
    """
    from hrc_ompl.execution.sensing import fault_from_dict
    from hrc_ompl.execution.trial import TaskSpec

    where = source or "scenario"
    if not isinstance(data, dict):
        raise InputError(f"{where}: a scenario must be a table, got {type(data).__name__}")
    data = copy.deepcopy(data)
    _check_keys(data, _TOP_KEYS, where)
    version = data.pop("format_version", FORMAT_VERSION)
    if version != FORMAT_VERSION:
        raise InputError(f"{where}: format_version {version!r} is not supported "
                         f"(this version reads {FORMAT_VERSION})")  # fmt: skip
    if "name" not in data:
        raise InputError(f"{where}: missing required key 'name'")
    if "motion" not in data:
        raise InputError(f"{where}: missing required table [motion]")
    mt = _section(data, "motion", where)
    kind = mt.pop("kind", None)
    if kind not in MOTION_KINDS:
        raise InputError(
            f"{where}: motion kind must be one of {sorted(MOTION_KINDS)}, got {kind!r}"
        )
    motion = _build(MOTION_KINDS[kind], mt, f"{where} [motion]")
    task = _build(TaskSpec, {k: tuple(v) if isinstance(v, list) else v
                             for k, v in _section(data, "task", where).items()},
                  f"{where} [task]")  # fmt: skip
    pt = _section(data, "perception", where)
    cam = pt.pop("camera", None)
    occ = pt.pop("occluders", [])
    if cam is not None:
        if not isinstance(cam, dict):
            raise InputError(f"{where}: [perception.camera] must be a table")
        cam = _build(CameraSpec, cam, f"{where} [perception.camera]")
    if not isinstance(occ, list):
        raise InputError(f"{where}: perception.occluders must be a list of tables")
    occluders = tuple(
        _build(OccluderSpec, o, f"{where} [[perception.occluders]] #{i}")
        if isinstance(o, dict)
        else _fail(f"{where}: perception.occluders[{i}] must be a table")
        for i, o in enumerate(occ)
    )
    perception = _build(PerceptionSpec, pt, f"{where} [perception]", camera=cam,
                        occluders=occluders)  # fmt: skip
    faults = []
    for i, f in enumerate(data.get("faults", [])):
        if not isinstance(f, dict):
            raise InputError(f"{where}: faults[{i}] must be a table")
        f = {k: (float(v) if isinstance(v, str) and v in ("nan", "inf", "-inf") else v)
             for k, v in f.items()}  # fmt: skip
        try:
            faults.append(fault_from_dict(f))
        except (InputError, TypeError) as exc:
            raise InputError(f"{where}: faults[{i}]: {exc}") from exc
    top = {k: data[k] for k in ("name", "description", "start_delay_s", "t_max_s", "seed_offset")
           if k in data}  # fmt: skip
    try:
        return ScenarioSpec(
            motion=motion, task=task, perception=perception, faults=tuple(faults),
            source=source, **top,
        )  # fmt: skip
    except (InputError, TypeError) as exc:
        raise InputError(f"{where}: {exc}") from exc


def _fail(msg: str):
    raise InputError(msg)


def load_scenario(path: str | Path) -> ScenarioSpec:
    """Read a scenario file (``.toml`` or ``.json``); errors name the file and key."""
    p = Path(path)
    if not p.is_file():
        raise InputError(f"scenario file {p} not found")
    text = p.read_text()
    try:
        if p.suffix.lower() == ".json":
            data = json.loads(text)
        elif p.suffix.lower() == ".toml":
            data = tomllib.loads(text)
        else:
            raise InputError(f"scenario file {p} must end in .toml or .json")
    except (tomllib.TOMLDecodeError, json.JSONDecodeError) as exc:
        raise InputError(f"scenario file {p}: not valid {p.suffix[1:].upper()}: {exc}") from exc
    return scenario_from_dict(data, source=str(p))


def dump_scenario(spec: ScenarioSpec, path: str | Path) -> Path:
    """Write ``spec`` as TOML or JSON (by the suffix of ``path``); returns the path."""
    p = Path(path)
    data = scenario_to_dict(spec)
    if p.suffix.lower() == ".json":
        text = json.dumps(_jsonable(data), indent=2) + "\n"
    elif p.suffix.lower() == ".toml":
        text = to_toml(data)
    else:
        raise InputError(f"scenario file {p} must end in .toml or .json")
    p.parent.mkdir(parents=True, exist_ok=True)
    p.write_text(text)
    return p


# ------------------------------------------------------------ a TOML writer


def _toml_key(k: str) -> str:
    return k if k.replace("_", "").replace("-", "").isalnum() else json.dumps(k)


def _toml_value(v: Any) -> str:
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, int):
        return str(v)
    if isinstance(v, float):
        if math.isnan(v):
            return "nan"
        if math.isinf(v):
            return "inf" if v > 0 else "-inf"
        return repr(v)
    if isinstance(v, str):
        return json.dumps(v)
    if isinstance(v, list | tuple):
        return "[" + ", ".join(_toml_value(x) for x in v) + "]"
    if isinstance(v, dict):
        return "{ " + ", ".join(f"{_toml_key(k)} = {_toml_value(x)}" for k, x in v.items()) + " }"
    raise InputError(f"cannot write {type(v).__name__} to TOML")


def _is_table_list(v: Any) -> bool:
    return (
        isinstance(v, list)
        and bool(v)
        and all(isinstance(x, dict) and not (set(x) & {"uniform", "choice"}) for x in v)
    )


def _is_table(v: Any) -> bool:
    return isinstance(v, dict) and not (set(v) & {"uniform", "choice"})


def to_toml(data: dict, prefix: str = "") -> str:
    """A small TOML writer for scenario dicts (scalars, arrays, inline and nested tables)."""
    lines = []
    for k, v in data.items():
        if v is None or _is_table(v) or _is_table_list(v):
            continue
        lines.append(f"{_toml_key(k)} = {_toml_value(v)}")
    for k, v in data.items():
        name = f"{prefix}{_toml_key(k)}"
        if _is_table(v):
            lines.append(f"\n[{name}]")
            body = to_toml(v, name + ".")
            if body:
                lines.append(body)
        elif _is_table_list(v):
            for item in v:
                lines.append(f"\n[[{name}]]")
                body = to_toml(item, name + ".")
                if body:
                    lines.append(body)
    return "\n".join(line for line in lines if line != "") + ("\n" if not prefix else "")


# ----------------------------------------------------------------- built-ins

#: Person heights drawn per seed (m): adults.
_HEIGHT = Uniform(1.55, 1.95)


def builtin_scenarios() -> dict[str, ScenarioSpec]:
    """S1-S4 (the paper's three scenarios plus the replanning figure's reach).

    - **S1** standing near the robot, beside its base (one of three spots,
      jittered), with natural sway, for the whole task;
    - **S2** walking past the robot across the workspace in front of the
      table (either direction, lane, speed, height and start time random);
    - **S3** S2 seen by the synthetic RGB-D camera behind the robot with a
      partition at the far table edge: legs, hips and hands go missing while
      the person passes behind it (plus self-occlusion), and come back;
    - **S4** standing across the table, reaching into the region the arm
      is about to pass through, timed to the arm's motion.
    """
    from hrc_ompl.execution.trial import TaskSpec

    task = TaskSpec()
    s1 = ScenarioSpec(
        name="S1",
        description="a person standing near the robot base with natural sway",
        motion=StandMotion(
            position_m=Choice(((0.15, 0.95), (0.15, -0.95), (-0.75, 0.25))),
            offset_m=(Uniform(-0.1, 0.1), Uniform(-0.1, 0.1)),
            sway_m=Uniform(0.01, 0.03),
            height_m=_HEIGHT,
        ),
        t_max_s=40.0,
        task=task,
    )
    walk = WalkByMotion(
        start_m=(0.0, -2.5),
        end_m=(0.0, 2.5),
        offset_m=(Uniform(1.1, 1.4), 0.0),
        speed_mps=Uniform(0.8, 1.6),
        pause_s=0.3,
        reverse=Choice((False, True)),
        height_m=_HEIGHT,
    )
    s2 = ScenarioSpec(
        name="S2",
        description="a person walking past the robot across the workspace",
        motion=walk,
        start_delay_s=Uniform(0.0, 2.0),
        t_max_s=40.0,
        task=task,
    )
    s3 = ScenarioSpec(
        name="S3",
        description="S2 seen by the synthetic RGB-D camera with a partition occluding "
        "legs, hips and hands in front of the robot",
        motion=replace(walk, offset_m=(Uniform(1.2, 1.4), 0.0)),
        start_delay_s=Uniform(0.0, 2.0),
        t_max_s=40.0,
        task=task,
        perception=PerceptionSpec(
            camera=CameraSpec(position_m=(-1.5, 0.0, 2.6), target_m=(1.3, 0.0, 0.8)),
            occluders=(OccluderSpec(center_m=(1.0, 0.0, 0.55), size_m=(0.04, 1.2, 1.1)),),
        ),
    )
    s4 = ScenarioSpec(
        name="S4",
        description="a person across the table reaching into the robot's upcoming path",
        motion=ReachMotion(
            start_m=(Uniform(1.25, 1.4), Uniform(-0.35, 0.25)),
            target_m=(Uniform(0.7, 0.85), Uniform(-0.3, 0.25), Uniform(0.45, 0.7)),
            hand=Choice(("right", "left")),
            stand_s=Uniform(0.3, 2.5),
            out_s=Uniform(0.6, 1.1),
            hold_s=Uniform(0.5, 1.5),
            back_s=Uniform(0.7, 1.1),
            height_m=_HEIGHT,
        ),
        t_max_s=40.0,
        task=task,
    )
    return {s.name: s for s in (s1, s2, s3, s4)}


def resolve_scenarios(names: list[str] | tuple[str, ...]) -> list[ScenarioSpec]:
    """Scenario names (built-in ``S1``..``S4``), files (``.toml``/``.json``) or folders of files.

    Raises :class:`InputError` for an unknown name or a duplicate scenario name.
    """
    builtins = builtin_scenarios()
    out: list[ScenarioSpec] = []
    for item in names:
        if item in builtins:
            out.append(builtins[item])
            continue
        p = Path(item)
        if p.is_dir():
            files = sorted([*p.glob("*.toml"), *p.glob("*.json")])
            if not files:
                raise InputError(f"no .toml or .json scenario files in {p}")
            out.extend(load_scenario(f) for f in files)
        elif p.suffix.lower() in (".toml", ".json"):
            out.append(load_scenario(p))
        else:
            raise InputError(
                f"scenario {item!r} is neither a built-in ({', '.join(builtins)}) nor a "
                ".toml/.json file or folder"
            )
    seen: set[str] = set()
    for s in out:
        if s.name in seen:
            raise InputError(f"two scenarios are named {s.name!r}; names must be unique")
        seen.add(s.name)
    return out
