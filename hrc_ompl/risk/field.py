"""The batched capsule-APF risk field ``U(q)`` (DESIGN.md, "APF")."""

from __future__ import annotations

import logging
import math
from dataclasses import dataclass
from typing import Any, NamedTuple

import numpy as np
from numpy.typing import ArrayLike, NDArray

from hrc_ompl._checks import as_batch
from hrc_ompl.errors import InputError
from hrc_ompl.human import N_CAPSULES, N_JOINTS, HumanModel, check_skeleton, fill_missing
from hrc_ompl.risk.config import RiskConfig

logger = logging.getLogger(__name__)


class ClosestPairs(NamedTuple):
    """Closest robot/human capsule pair per configuration (``(B,)`` arrays).

    ``capsule`` indexes the field's concatenated human capsules
    (``person * 15 + k``, ``k`` as in :data:`hrc_ompl.human.CAPSULE_NAMES`).
    Points are on the capsule surfaces (m, world frame). When the person is
    unknown the distance is ``-inf`` and the indices are ``-1``.
    """

    link: NDArray[np.int64]
    capsule: NDArray[np.int64]
    person: NDArray[np.int64]
    step: NDArray[np.int64]
    distance: NDArray[np.float64]
    robot_point: NDArray[np.float64]
    human_point: NDArray[np.float64]


@dataclass(frozen=True)
class _HumanData:
    """Human capsules over the horizon, laid out for the kernels."""

    a: NDArray[np.float64]  # (S, K, 3) axis start
    b: NDArray[np.float64]  # (S, K, 3) axis end
    r: NDArray[np.float64]  # (S, K) radius (inflated)
    w: NDArray[np.float64]  # (S,) horizon weights
    sc: NDArray[np.float64]  # (S, K, 3) per-step bounding-sphere centre
    sr: NDArray[np.float64]  # (S, K) per-step bounding-sphere radius (incl. r)
    hc: NDArray[np.float64]  # (K, 3) horizon bounding-sphere centre
    hr: NDArray[np.float64]  # (K,) horizon bounding-sphere radius (incl. max r)


def _as_list(x: Any, n: int, name: str) -> list:
    if x is None:
        return [None] * n
    if isinstance(x, (list, tuple)):
        if len(x) != n:
            raise InputError(f"{name} must be a list of {n} entries (one per person), got {len(x)}")
        return list(x)
    if n != 1:
        raise InputError(f"{name} must be a list of {n} entries (one per person) for {n} people")
    return [x]


def _human_data(segs: NDArray, radii: NDArray, w: NDArray) -> _HumanData:
    a = np.ascontiguousarray(segs[:, :, 0, :])
    b = np.ascontiguousarray(segs[:, :, 1, :])
    sc = 0.5 * (a + b)
    sr = 0.5 * np.linalg.norm(b - a, axis=-1) + radii
    ends = np.concatenate([a, b], axis=0)  # (2S, K, 3)
    hc = 0.5 * (ends.min(axis=0) + ends.max(axis=0))
    hr = np.linalg.norm(ends - hc[None], axis=-1).max(axis=0) + radii.max(axis=0)
    return _HumanData(a, b, np.ascontiguousarray(radii), w, sc, sr, hc, hr)


class RiskField:
    """Capsule APF ``U = Σ_i Σ_j Σ_k w_i Φ(d_ijk)`` for batches of configurations.

    ``i`` runs over the pose steps (current pose + forecast at ``dt_s``),
    ``j`` over robot surface samples (:meth:`RiskConfig.sample_pattern` on
    every link capsule), ``k`` over the 15 human capsules of every person,
    and ``d_ijk`` is the signed distance from sample ``j`` to human capsule
    ``k`` at step ``i`` (negative inside the capsule).

    Parameters
    ----------
    robot : object
        Anything with ``capsules(q) -> (B, L, 2, 3)`` (world-frame capsule
        axes, m) and ``capsule_radii`` ``(L,)`` (m), e.g.
        :class:`hrc_ompl.robot.UR16e`.
    poses : (H+1, 15, 3) array, or a list of them (one per person)
        Current pose then ``H`` forecast steps (m, world frame), or
        ``(P, H+1, 15, 3)``.
    config : RiskConfig, optional
    human : HumanModel, optional
        Capsule radii (default anthropometric model).
    mask : (H+1, 15) bool array, or a list (one per person), optional
        True = observed. Missing joints are filled by
        :func:`hrc_ompl.human.fill_missing` with ``direction="nearest"``
        over the horizon (worst-case speed x time to the nearest step where
        the joint is known, or the bone chain to a known joint). Without a
        mask every value must be finite: NaN/inf in the poses is a fault and
        the field is ``+inf`` everywhere (the robot holds).
    spread : (H+1, 15) array, or a list, optional
        Per-joint standard deviation (m); radii grow by ``k_sigma * spread``.
        NaN/inf spread -> ``+inf`` risk.
    extra_m : (15,) or (H+1, 15) array, or a list, optional
        Extra per-joint uncertainty radius (m), e.g. the ``extra_m`` of a
        causal :func:`~hrc_ompl.human.fill_missing` over the perception
        history (time since each joint was last seen).

    Notes
    -----
    **Unknown person.** If, for any person, some step has no observed joint
    and nothing to fill from, or any value is NaN/inf where no mask marks it
    missing, the person could be anywhere: :meth:`total`, :meth:`per_step`
    and :meth:`at_steps` return ``+inf`` and :meth:`clearance` ``-inf``.
    A NaN never becomes a finite "safe" number.

    **Time-indexed rescoring.** ``at_steps(q, steps)`` scores waypoint ``b``
    against pose step ``steps[b]`` only, with that step's weight. For a
    trajectory sampled at the pose steps (``q[i]`` at time ``i * dt_s``),
    ``at_steps(q, arange(H+1)).sum()`` is the trajectory's ``U``, on the
    same scale as :meth:`total` and τ (for an arm standing still it equals
    ``total(q[0])``).
    """

    def __init__(
        self,
        robot: Any,
        poses: ArrayLike | list,
        config: RiskConfig | None = None,
        human: HumanModel | None = None,
        mask: ArrayLike | list | None = None,
        spread: ArrayLike | list | None = None,
        *,
        extra_m: ArrayLike | list | None = None,
    ) -> None:
        self.config = config = config or RiskConfig()
        self.human = human = human or HumanModel()
        if not callable(getattr(robot, "capsules", None)) or not hasattr(robot, "capsule_radii"):
            raise InputError(
                "robot must provide capsules(q) -> (B, L, 2, 3) and capsule_radii (L,)"
            )
        rrad = np.asarray(robot.capsule_radii, dtype=np.float64)
        if rrad.ndim != 1 or rrad.size == 0:
            raise InputError(f"robot.capsule_radii must have shape (L,), got {rrad.shape}")
        if not np.all(np.isfinite(rrad)) or np.any(rrad < 0):
            raise InputError(f"robot.capsule_radii must be finite and >= 0 (m), got {rrad}")
        self.robot = robot
        self._rrad = np.ascontiguousarray(rrad)

        people = self._people(poses)
        n_p, n_s = len(people), people[0].shape[0]
        masks = _as_list(mask, n_p, "mask")
        spreads = _as_list(spread, n_p, "spread")
        extras = _as_list(extra_m, n_p, "extra_m")
        w = config.weights_for(n_s)
        self.unknown = False
        segs, radii = [], []
        for p, (pose, m, sp, ex) in enumerate(zip(people, masks, spreads, extras, strict=True)):
            seg, rad, why = self._person(pose, m, sp, ex)
            if why:
                logger.warning("person %d: %s -> risk is +inf (hold)", p, why)
                self.unknown = True
            segs.append(seg)
            radii.append(rad)
        seg = np.concatenate(segs, axis=1)
        rad = np.concatenate(radii, axis=1)
        if not self.unknown and not (np.all(np.isfinite(seg)) and np.all(np.isfinite(rad))):
            logger.warning("non-finite human capsules -> risk is +inf (hold)")
            self.unknown = True
        if self.unknown:
            seg = np.nan_to_num(seg, nan=0.0, posinf=0.0, neginf=0.0)
            rad = np.nan_to_num(rad, nan=0.0, posinf=0.0, neginf=0.0)
        self.n_people = n_p
        self.n_steps = n_s
        self._h = _human_data(seg, rad, w)
        self._pattern = np.ascontiguousarray(config.sample_pattern())
        self._torch = None

    # -- construction helpers ------------------------------------------------

    @staticmethod
    def _people(poses: Any) -> list[NDArray[np.float64]]:
        if isinstance(poses, (list, tuple)):
            if len(poses) == 0:
                raise InputError("poses must hold at least one person, got an empty list")
            people = [check_skeleton(p, "poses") for p in poses]
        else:
            arr = check_skeleton(poses, "poses")
            people = list(arr) if arr.ndim == 4 else [arr]
        for p in people:
            if p.ndim != 3:
                raise InputError(f"each person's poses must be (H+1, 15, 3), got {p.shape}")
            if p.shape[0] == 0:
                raise InputError(
                    "poses must have at least one step (H+1 >= 1), got an empty horizon"
                )
        n_s = {p.shape[0] for p in people}
        if len(n_s) != 1:
            raise InputError(f"every person needs the same number of steps, got {sorted(n_s)}")
        return people

    def _person(self, pose, mask, spread, extra):
        """Capsules ``(S, 15, 2, 3)``, radii ``(S, 15)`` and a reason if unknown."""
        n_s = pose.shape[0]
        why = ""
        if mask is None:
            if not np.all(np.isfinite(pose)):
                why = "NaN/inf in the poses without a mask"
            pos = np.nan_to_num(pose, nan=0.0, posinf=0.0, neginf=0.0)
            ex = np.zeros((n_s, N_JOINTS))
        else:
            m = np.asarray(mask)
            if m.shape != (n_s, N_JOINTS):
                raise InputError(f"mask must have shape ({n_s}, {N_JOINTS}), got {m.shape}")
            filled = fill_missing(
                pose, m, model=self.human, direction="nearest", dt_s=self.config.dt_s
            )
            if not np.all(filled.known):
                why = f"no joint known at step(s) {np.flatnonzero(~filled.known).tolist()}"
            pos = np.nan_to_num(filled.positions, nan=0.0, posinf=0.0, neginf=0.0)
            ex = np.where(np.isfinite(filled.extra_m), filled.extra_m, 0.0)
        if spread is not None:
            sp = np.asarray(spread, dtype=np.float64)
            if sp.shape != (n_s, N_JOINTS):
                raise InputError(f"spread must have shape ({n_s}, {N_JOINTS}), got {sp.shape}")
            if np.any(sp < 0):
                raise InputError(f"spread must be >= 0 (m), got min {np.nanmin(sp)!r}")
            if not np.all(np.isfinite(sp)):
                why = why or "NaN/inf in the spread"
                sp = np.nan_to_num(sp, nan=0.0, posinf=0.0)
        else:
            sp = None
        if extra is not None:
            e = np.asarray(extra, dtype=np.float64)
            if e.shape not in ((N_JOINTS,), (n_s, N_JOINTS)):
                raise InputError(f"extra_m must be (15,) or ({n_s}, 15), got {e.shape}")
            if np.any(e < 0):
                raise InputError(f"extra_m must be >= 0 (m), got min {np.nanmin(e)!r}")
            if not np.all(np.isfinite(e)):
                why = why or "NaN/inf in extra_m"
                e = np.nan_to_num(e, nan=0.0, posinf=0.0)
            ex = ex + e
        seg, rad = self.human.capsules(pos, sp, self.config.k_sigma, extra_m=ex)
        return seg, rad, why

    # -- properties ----------------------------------------------------------

    @property
    def tau(self) -> float:
        """Threshold τ: a configuration is unsafe when ``total(q) >= tau``."""
        return self.config.tau

    @property
    def weights(self) -> NDArray[np.float64]:
        """``(H+1,)`` horizon weights in use."""
        return self._h.w.copy()

    @property
    def human_segments(self) -> NDArray[np.float64]:
        """``(H+1, 15 P, 2, 3)`` human capsule axes (after filling/inflation)."""
        return np.stack([self._h.a, self._h.b], axis=2)

    @property
    def human_radii(self) -> NDArray[np.float64]:
        """``(H+1, 15 P)`` human capsule radii (m, after inflation)."""
        return self._h.r.copy()

    @property
    def n_samples(self) -> int:
        """Robot surface samples per configuration (links x samples_per_capsule)."""
        return self._rrad.size * self._pattern.shape[0]

    # -- evaluation ----------------------------------------------------------

    def robot_capsules(self, q: ArrayLike) -> NDArray[np.float64]:
        """``(B, L, 2, 3)`` robot capsules for ``q`` ``(B, 6)`` or ``(6,)``."""
        if (
            type(q) is np.ndarray
            and q.dtype == np.float64
            and q.ndim == 2
            and q.shape[1] == 6
            and math.isfinite(q.sum())
        ):
            qb = q  # already a finite (B, 6) float64 batch (the planner's hot path)
        else:
            qb, _ = as_batch(q, "q", 6)
        return self._check_caps(self.robot.capsules(qb))

    def _check_caps(self, caps: ArrayLike) -> NDArray[np.float64]:
        c = np.asarray(caps, dtype=np.float64)
        n_l = self._rrad.size
        if c.ndim != 4 or c.shape[1:] != (n_l, 2, 3):
            raise InputError(f"robot capsules must have shape (B, {n_l}, 2, 3), got {c.shape}")
        # a finite sum proves every entry finite (NaN/inf propagate): one pass, no temporary
        if not math.isfinite(c.sum()):
            if not np.all(np.isfinite(c)):
                raise InputError("robot capsules contain NaN/inf")
            raise InputError("robot capsules are too large to be metres (their sum overflows)")
        return np.ascontiguousarray(c)

    def _caps(self, q, capsules):
        if (q is None) == (capsules is None):
            raise InputError("give exactly one of q (B, 6) and capsules (B, L, 2, 3)")
        return self.robot_capsules(q) if capsules is None else self._check_caps(capsules)

    def _steps(self, steps: ArrayLike, n_b: int) -> NDArray[np.int64]:
        s = np.asarray(steps)
        if s.ndim == 0:
            s = np.full(n_b, s)
        if s.shape != (n_b,) or not np.issubdtype(s.dtype, np.integer):
            raise InputError(f"steps must be ({n_b},) integers, got {s.shape} {s.dtype}")
        if np.any((s < 0) | (s >= self.n_steps)):
            raise InputError(f"steps must be in [0, {self.n_steps - 1}], got {s.min()}..{s.max()}")
        return np.ascontiguousarray(s, dtype=np.int64)

    def _per_step(self, caps, steps=None) -> NDArray[np.float64]:
        cfg = self.config
        if cfg.backend == "numba":
            from hrc_ompl.risk import _numba

            return _numba.per_step(
                caps,
                self._rrad,
                self._pattern,
                self._h,
                cfg.d_th_m,
                steps,
                cfg.broad_phase,
                cfg.parallel,
            )
        if cfg.backend == "numba_v1":
            from hrc_ompl.risk import _numba, _numba_v1

            return _numba_v1.per_step(
                caps,
                self._rrad,
                self._pattern,
                self._h,
                cfg.d_th_m,
                steps,
                cfg.broad_phase,
                _numba.use_threads(cfg.parallel, caps.shape[0]),
            )
        if cfg.backend == "numpy":
            from hrc_ompl.risk import _numpy

            fn = _numpy.per_step
        elif cfg.backend == "torch":
            from hrc_ompl.risk import _torch

            if self._torch is None:
                self._torch = _torch.TorchField(self, cfg.device)
            return self._torch.per_step(caps, steps)
        else:
            from hrc_ompl.risk import _reference

            fn = _reference.per_step
        return fn(caps, self._rrad, self._pattern, self._h, cfg.d_th_m, steps, cfg.broad_phase)

    def per_step(self, q: ArrayLike | None = None, *, capsules: ArrayLike | None = None):
        """Weighted per-step risk ``U_i = w_i Σ_j Σ_k Φ(d_ijk)``.

        q: ``(B, 6)`` or ``(6,)`` rad (or ``capsules`` ``(B, L, 2, 3)`` when
        the caller already ran forward kinematics). Returns ``(B, H+1)``;
        its sum over axis 1 is :meth:`total`.
        """
        caps = self._caps(q, capsules)
        if self.unknown:
            return np.full((caps.shape[0], self.n_steps), np.inf)
        return self._per_step(caps)

    def total(self, q: ArrayLike | None = None, *, capsules: ArrayLike | None = None):
        """``U(q)`` ``(B,)``: the weighted sum over all steps; ``+inf`` if the person is unknown.

        Equals ``per_step(q).sum(axis=1)`` up to rounding (the numba backend
        adds the terms in pair order, ~1e-15 relative).
        """
        cfg = self.config
        if cfg.backend != "numba":
            return self.per_step(q, capsules=capsules).sum(axis=1)
        caps = self._caps(q, capsules)
        if self.unknown:
            return np.full(caps.shape[0], np.inf)
        from hrc_ompl.risk import _numba

        return _numba.total(
            caps, self._rrad, self._pattern, self._h, cfg.d_th_m, cfg.broad_phase, cfg.parallel
        )

    def at_steps(
        self, q: ArrayLike | None, steps: ArrayLike, *, capsules: ArrayLike | None = None
    ) -> NDArray[np.float64]:
        """``(B,)``: config ``b`` scored only against pose step ``steps[b]`` (weighted).

        ``steps`` is ``(B,)`` ints in ``[0, H]`` (or one int for all).
        """
        caps = self._caps(q, capsules)
        st = self._steps(steps, caps.shape[0])
        if self.unknown:
            return np.full(caps.shape[0], np.inf)
        out = self._per_step(caps, st)
        return out[np.arange(caps.shape[0]), st]

    def exceeds(
        self,
        q: ArrayLike | None = None,
        *,
        capsules: ArrayLike | None = None,
        threshold: float | None = None,
    ) -> NDArray[np.bool_]:
        """``(B,)`` bool: ``total(q) >= threshold`` (default τ), with early exit.

        Every term of U is >= 0, so the numba kernels stop summing a
        configuration as soon as its partial sum proves the threshold is
        reached: much cheaper when the person is close. The decision is the
        same as ``total(q) >= threshold`` (the numba kernel stops only once
        the partial sum beats the threshold by a 1e-9 relative margin,
        far above rounding, and otherwise compares the very sum
        :meth:`total` returns). True when the person is unknown.
        """
        caps = self._caps(q, capsules)
        limit = self.tau if threshold is None else float(threshold)
        if self.unknown:
            return np.ones(caps.shape[0], dtype=bool)
        cfg = self.config
        if cfg.backend == "numba":
            from hrc_ompl.risk import _numba

            return _numba.exceeds(
                caps,
                self._rrad,
                self._pattern,
                self._h,
                cfg.d_th_m,
                limit,
                cfg.broad_phase,
                cfg.parallel,
            )
        if cfg.backend == "numba_v1":
            from hrc_ompl.risk import _numba, _numba_v1

            return _numba_v1.exceeds(
                caps,
                self._rrad,
                self._pattern,
                self._h,
                cfg.d_th_m,
                limit,
                cfg.broad_phase,
                _numba.use_threads(cfg.parallel, caps.shape[0]),
            )
        return self._per_step(caps).sum(axis=1) >= limit

    def is_safe(self, q: ArrayLike | None = None, *, capsules: ArrayLike | None = None):
        """``(B,)`` bool: ``total(q) < tau`` (False when the person is unknown).

        Computed with :meth:`exceeds` (early exit).
        """
        return ~self.exceeds(q, capsules=capsules)

    def closest_pairs(
        self,
        q: ArrayLike | None = None,
        steps: ArrayLike | None = None,
        *,
        capsules: ArrayLike | None = None,
    ) -> ClosestPairs:
        """The closest robot-capsule / human-capsule pair per config (for visualisation).

        Over all steps, or step ``steps[b]`` for config ``b``. Distances are
        signed capsule-capsule distances (m) with the field's inflated radii.
        """
        caps = self._caps(q, capsules)
        n_b = caps.shape[0]
        st = None if steps is None else self._steps(steps, n_b)
        if self.unknown:
            neg = np.full(n_b, -1, np.int64)
            nan3 = np.full((n_b, 3), np.nan)
            return ClosestPairs(neg, neg, neg, neg, np.full(n_b, -np.inf), nan3, nan3.copy())
        from hrc_ompl.risk import _numpy

        d, li, ki, si, pr, ph = _numpy.closest(caps, self._rrad, self._h, st)
        return ClosestPairs(li, ki, ki // N_CAPSULES, si, d, pr, ph)

    def clearance(
        self,
        q: ArrayLike | None = None,
        steps: ArrayLike | None = None,
        *,
        capsules: ArrayLike | None = None,
    ) -> NDArray[np.float64]:
        """``(B,)`` minimum signed robot-capsule to human-capsule distance (m).

        Over all steps, or only step ``steps[b]`` for config ``b``; human
        capsules as the field sees them (spread and missing-joint inflation
        included), negative when overlapping, ``-inf`` when the person is
        unknown.
        """
        caps = self._caps(q, capsules)
        n_b = caps.shape[0]
        st = None if steps is None else self._steps(steps, n_b)
        if self.unknown:
            return np.full(n_b, -np.inf)
        if self.config.backend in ("numba", "numba_v1"):
            from hrc_ompl.risk import _numba

            return _numba.clearance(caps, self._rrad, self._h, st)
        from hrc_ompl.risk import _numpy

        return _numpy.closest(caps, self._rrad, self._h, st)[0]
