"""Fault sets for ``hrc-ompl scenarios --faults``: what goes wrong, when, for how long.

The monitor's fault types (:mod:`hrc_ompl.execution.sensing`) are data with
a time window; this module picks, per trial seed, *when* a fault hits and
how bad it is, anchored on the moment it hurts most: the person's closest
approach to the work area (or a random moment of the task when the person
stands still). Each named set in :data:`FAULT_SETS` injects one fault
kind; ``combined`` injects all of them at staggered times.

=====================  ===================================================
``dropout``            frames missing for 0.1-1 s
``frozen``             the same skeleton repeated (fresh stamps) for 0.5-1.5 s
``nan``                1-5 joints read NaN for 0.2-1 s
``inf``                1-5 joints read +-inf for 0.2-1 s
``id_swap``            the track jumps 1-2 m to another person for 0.5-1.5 s
``phantom``            a phantom second person flickers in (every other
                       frame reports them instead) for 0.5-1.5 s
``latency``            frames arrive 0.1-0.5 s late for 0.3-1 s
``out_of_order``       every other frame arrives after its successor for 0.5-1.5 s
``planner_timeout``    every planner call times out for 1-3 s
``combined``           all of the above, staggered around the same moment
=====================  ===================================================

:class:`Phantom` is injected by :class:`PhantomInjector`, a pose-estimator
wrapper (the monitor's perception stream takes an estimator callable), so
no monitor code changes.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import NDArray

from hrc_ompl.errors import InputError
from hrc_ompl.execution.sensing import (
    CorruptJoints,
    Dropout,
    Fault,
    FrozenStream,
    JointJump,
    LatencySpike,
    OutOfOrder,
    PlannerTimeout,
)
from hrc_ompl.human import N_JOINTS

__all__ = [
    "FAULT_SETS",
    "Phantom",
    "PhantomInjector",
    "fault_windows",
    "make_faults",
    "parse_fault_sets",
]

#: The named fault sets, in report order ("none" = no fault, the reference).
FAULT_SETS: tuple[str, ...] = (
    "dropout",
    "frozen",
    "nan",
    "inf",
    "id_swap",
    "phantom",
    "latency",
    "out_of_order",
    "planner_timeout",
    "combined",
)


@dataclass(frozen=True)
class Phantom(Fault):
    """A phantom second person at ``position_m`` (floor, m) reported in the window.

    ``alternate`` True: every other frame reports the phantom instead of the
    real person (a tracker flickering between two detections); False: every
    frame in the window reports the phantom (the real person is lost).
    """

    position_m: tuple[float, float] = (0.9, 0.9)
    heading_rad: float = math.pi
    alternate: bool = True

    def __post_init__(self) -> None:
        super().__post_init__()
        p = tuple(float(x) for x in self.position_m)
        if len(p) != 2 or not all(math.isfinite(x) for x in p):
            raise InputError(f"position_m must be 2 finite numbers, got {self.position_m!r}")
        object.__setattr__(self, "position_m", p)


class PhantomInjector:
    """Pose estimator that reports a phantom person during :class:`Phantom` windows.

    Parameters
    ----------
    base : callable or None
        The estimator it wraps, ``(t, true_pose (15,3)) -> (pose, mask (15,))``;
        None = ground truth plus Gaussian noise ``noise_m``.
    faults : sequence of Fault
        Only the :class:`Phantom` entries are used.
    noise_m : float
        Joint noise (m) of the ground-truth estimate and of the phantom.
    seed : int or Generator
    """

    def __init__(
        self,
        base: Callable[[float, NDArray], tuple[NDArray, NDArray]] | None,
        faults: Sequence[Fault],
        *,
        noise_m: float = 0.01,
        seed: int | np.random.Generator = 0,
    ) -> None:
        from hrc_ompl.human import neutral_pose

        self.base = base
        self.windows = [f for f in faults if isinstance(f, Phantom)]
        self.noise_m = float(noise_m)
        self.rng = seed if isinstance(seed, np.random.Generator) else np.random.default_rng(seed)
        self.poses = [neutral_pose(w.position_m, yaw=w.heading_rad) for w in self.windows]
        self.frames = 0
        self.injected = 0

    def _noisy(self, pose: NDArray) -> NDArray:
        if self.noise_m <= 0:
            return pose.copy()
        return pose + self.rng.normal(0.0, self.noise_m, pose.shape)

    def __call__(self, t: float, true_pose: NDArray) -> tuple[NDArray, NDArray]:
        k = self.frames
        self.frames += 1
        if self.base is not None:
            pose, mask = self.base(t, true_pose)
            pose, mask = np.array(pose, dtype=np.float64), np.asarray(mask, dtype=bool)
        else:
            pose, mask = self._noisy(np.asarray(true_pose)), np.ones(N_JOINTS, dtype=bool)
        for w, ph in zip(self.windows, self.poses, strict=True):
            if w.active(t) and (not w.alternate or k % 2 == 0):
                self.injected += 1
                return self._noisy(ph), np.ones(N_JOINTS, dtype=bool)
        return pose, mask


def parse_fault_sets(text: str | Sequence[str] | None) -> list[str]:
    """``"all"`` / ``"dropout,nan"`` / a list -> validated fault-set names (report order)."""
    if text is None:
        return []
    items = text.split(",") if isinstance(text, str) else list(text)
    items = [s.strip() for s in items if s.strip()]
    if not items or items == ["all"]:
        return list(FAULT_SETS)
    bad = [s for s in items if s not in FAULT_SETS]
    if bad:
        raise InputError(f"unknown fault set(s) {bad}; choose from {', '.join(FAULT_SETS)} or all")
    return [s for s in FAULT_SETS if s in items]


def _anchor(instance: Any, rng: np.random.Generator, task_end_s: float) -> float:
    """Moment the fault should hurt: closest approach of a moving person, else a task moment."""
    from hrc_ompl.human import ROOT

    root = instance.clip.positions[:, ROOT, :2]
    travel = float(np.max(np.linalg.norm(root - root[0], axis=1)))
    if travel < 0.3:
        return float(rng.uniform(0.8, max(1.0, 0.75 * task_end_s)))
    return float(np.clip(instance.closest_approach_s(), 0.5, max(0.6, task_end_s)))


def make_faults(
    name: str, instance: Any, seed: int, *, task_end_s: float = 4.5
) -> tuple[Fault, ...]:
    """The faults of set ``name`` for one trial (deterministic in ``seed``).

    Windows start 0.3-1.5 s before the anchor (see the module docstring);
    ``task_end_s`` bounds the anchor of a standing person (s).
    """
    if name in ("none", ""):
        return ()
    if name not in FAULT_SETS:
        raise InputError(f"fault set must be one of {FAULT_SETS} or 'none', got {name!r}")
    rng = np.random.default_rng([int(seed), 0xFA17, FAULT_SETS.index(name)])
    t_c = _anchor(instance, rng, task_end_s)
    kinds = [k for k in FAULT_SETS if k != "combined"] if name == "combined" else [name]
    out: list[Fault] = []
    for kind in kinds:
        t0 = max(0.2, t_c - float(rng.uniform(0.3, 1.5)))
        u = lambda a, b: float(rng.uniform(a, b))  # noqa: E731
        if kind == "dropout":
            out.append(Dropout(t0, u(0.1, 1.0)))
        elif kind == "frozen":
            out.append(FrozenStream(t0, u(0.5, 1.5)))
        elif kind in ("nan", "inf"):
            n = int(rng.integers(1, 6))
            joints = tuple(int(j) for j in np.sort(rng.choice(N_JOINTS, size=n, replace=False)))
            value = math.nan if kind == "nan" else float(rng.choice([math.inf, -math.inf]))
            out.append(CorruptJoints(t0, u(0.2, 1.0), joints=joints, value=value))
        elif kind == "id_swap":
            ang = u(-math.pi, math.pi)
            r = u(1.0, 2.0)
            off = (r * math.cos(ang), r * math.sin(ang), 0.0)
            out.append(JointJump(t0, u(0.5, 1.5), offset_m=off))
        elif kind == "phantom":
            ang = u(-math.pi, math.pi)
            r = u(1.0, 2.0)
            pos = (r * math.cos(ang), r * math.sin(ang))
            out.append(Phantom(t0, u(0.5, 1.5), position_m=pos, heading_rad=ang + math.pi))
        elif kind == "latency":
            out.append(LatencySpike(t0, u(0.3, 1.0), extra_s=u(0.1, 0.5)))
        elif kind == "out_of_order":
            out.append(OutOfOrder(t0, u(0.5, 1.5), delay_s=0.15))
        elif kind == "planner_timeout":
            out.append(PlannerTimeout(max(0.0, t0 - 0.5), u(1.0, 3.0)))
    return tuple(out)


def fault_windows(faults: Sequence[Fault]) -> list[tuple[str, float, float]]:
    """``(type, t_start, t_effective_end)`` per fault: a late frame's effect ends when it lands."""
    out = []
    for f in faults:
        end = f.t_start_s + f.duration_s
        if isinstance(f, LatencySpike):
            end += f.extra_s
        elif isinstance(f, OutOfOrder):
            end += f.delay_s
        out.append((type(f).__name__, float(f.t_start_s), float(end)))
    return out
