"""Risk-field settings, the potential Φ and the robot surface-sample pattern."""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray

from hrc_ompl._checks import require_positive
from hrc_ompl.errors import InputError

#: Backends of :class:`~hrc_ompl.risk.RiskField`.
BACKENDS = ("numba", "numpy", "torch", "reference", "numba_v1")

#: Φ inside a human capsule (d < 0), DESIGN.md.
PHI_OVERLAP = 2.0


def phi(d: ArrayLike, d_th: float) -> NDArray[np.float64]:
    """The capsule-APF potential of a signed distance, exactly as in DESIGN.md.

    ``Φ(d) = 2`` for ``d < 0``; ``cos(π d / (2 d_th))`` for ``0 <= d <= d_th``;
    ``0`` beyond. Φ is 1 at contact, falls continuously and monotonically to
    0 at ``d_th`` (returned as exactly 0 at and beyond ``d_th``; cos(π/2) is
    6e-17 in floating point) and jumps to 2 inside a capsule.
    NaN maps to NaN (never to a "safe" 0).

    Parameters
    ----------
    d : array-like
        Signed distances (m); negative = inside.
    d_th : float
        Influence distance (m), > 0.
    """
    d_th = require_positive(d_th, "d_th")
    d = np.asarray(d, dtype=np.float64)
    out = np.where(d < 0.0, PHI_OVERLAP, np.cos((0.5 * np.pi / d_th) * np.clip(d, 0.0, d_th)))
    out = np.where(d >= d_th, 0.0, out)
    return np.where(np.isnan(d), np.nan, out)


def default_weights(n_steps: int, decay: float = 0.8) -> NDArray[np.float64]:
    """Default horizon weights ``w_i = decay**i / Σ_k decay**k``, i = 0..n_steps-1.

    Strictly decreasing and summing to 1, so for a person standing still
    ``U`` equals the one-step sum ``Σ_j Σ_k Φ(d_jk)`` and τ keeps its meaning
    whatever the horizon length. With ``decay=0.8`` and 11 steps the current
    pose weighs 0.219 and the 1 s forecast 0.023.
    """
    if n_steps < 1:
        raise InputError(
            f"n_steps must be >= 1 (horizon steps incl. the current pose), got {n_steps}"
        )
    if not 0.0 < decay <= 1.0:
        raise InputError(f"decay must be in (0, 1], got {decay!r}")
    w = decay ** np.arange(n_steps, dtype=np.float64)
    return w / w.sum()


@dataclass(frozen=True)
class RiskConfig:
    """Settings of the capsule APF risk field (DESIGN.md, "APF").

    Attributes
    ----------
    tau : float
        Threshold: a configuration is *unsafe* when ``U >= tau`` (paper: 20).
    d_th_m : float
        Influence distance of Φ (m); beyond it a sample/capsule pair adds 0.
    weights : tuple of float, optional
        Horizon weights ``w_0 .. w_H`` (one per pose step, current pose
        first), non-negative and finite. ``None`` uses
        :func:`default_weights` with ``weight_decay`` for the field's
        horizon. When given, the field's horizon must have ``len(weights)``
        steps.
    weight_decay : float
        Decay of the default weights (ignored when ``weights`` is given).
    samples_per_capsule : int
        Robot surface samples on each link capsule: the two cap tips
        (``a - r u`` and ``b + r u``, u the axis) plus
        ``(samples_per_capsule - 2) / points_per_ring`` rings of
        ``points_per_ring`` points on the cylinder, at evenly spaced axial
        positions including both ends (a single ring sits mid-axis),
        alternate rings rotated by half the angular step. Must be
        ``2 + m * points_per_ring`` with ``m >= 1``.
    points_per_ring : int
        Points per ring (>= 1).
    k_sigma : float
        Robust inflation: capsule radii grow by ``k_sigma * spread`` (m).
    backend : {"numba", "numpy", "torch", "reference", "numba_v1"}
        ``numba`` (fused kernel, default, fastest on CPU), ``numpy``
        (vectorised), ``torch`` (CPU or GPU, see ``device``), ``reference``
        (literal triple loop, for tests only), ``numba_v1`` (the first
        fused kernel, kept as the benchmark baseline). All agree to 1e-6.
    broad_phase : bool
        Skip robot-link / human-capsule pairs that are provably farther
        apart than ``d_th_m``: each human capsule's bounding sphere and swept
        capsule over the whole horizon against each link's bounding sphere,
        then per step the link's axis against the capsule's sphere and the
        exact capsule-capsule distance (see :mod:`hrc_ompl.risk._numba`;
        the numpy backend uses spheres only). Exact (a skipped pair has Φ = 0
        for every sample): results are identical with it off. The numba and
        numpy backends use it; torch computes densely.
    parallel : bool or None
        Numba backend only: run batches of at least
        ``hrc_ompl.risk._numba.PARALLEL_MIN_BATCH`` (512) configurations on
        numba's threads; smaller batches (a planner's 10-200) always run
        serially, since waking threads costs more than they save. ``None``
        (default) = on when numba has more than one thread; ``False`` = never
        (choose it when other processes already keep every core busy, e.g.
        one campaign worker per core: threads then only compete -- on the
        shared 2-core box at load 4-6, two threads ran at 0.6-0.9x the wall
        speed of one). Never in a process forked after the threads started
        (GNU OpenMP cannot). Results are bit-identical either way.
    device : str, optional
        Torch device for ``backend="torch"`` (default: CUDA when available).
    dt_s : float
        Time between pose steps (s); used by the missing-joint policy.
    """

    tau: float = 20.0
    d_th_m: float = 0.6
    weights: tuple[float, ...] | None = None
    weight_decay: float = 0.8
    samples_per_capsule: int = 14
    points_per_ring: int = 4
    k_sigma: float = 2.0
    backend: str = "numba"
    broad_phase: bool = True
    parallel: bool | None = None
    device: str | None = None
    dt_s: float = 0.1

    def __post_init__(self) -> None:
        require_positive(self.tau, "tau")
        require_positive(self.d_th_m, "d_th_m")
        require_positive(self.k_sigma, "k_sigma", allow_zero=True)
        require_positive(self.dt_s, "dt_s")
        if not 0.0 < self.weight_decay <= 1.0:
            raise InputError(f"weight_decay must be in (0, 1], got {self.weight_decay!r}")
        if self.weights is not None:
            w = np.asarray(self.weights, dtype=np.float64)
            if w.ndim != 1 or w.size == 0:
                raise InputError(f"weights must be a non-empty 1-D sequence, got shape {w.shape}")
            if not np.all(np.isfinite(w)) or np.any(w < 0):
                raise InputError(f"weights must be finite and >= 0, got {self.weights!r}")
            object.__setattr__(self, "weights", tuple(float(x) for x in w))
        if self.parallel is not None and not isinstance(self.parallel, (bool, np.bool_)):
            raise InputError(f"parallel must be True, False or None (auto), got {self.parallel!r}")
        if self.backend not in BACKENDS:
            raise InputError(f"backend must be one of {BACKENDS}, got {self.backend!r}")
        for name in ("samples_per_capsule", "points_per_ring"):
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, (int, np.integer)) or v < 1:
                raise InputError(f"{name} must be a positive int, got {v!r}")
        m, rem = divmod(self.samples_per_capsule - 2, self.points_per_ring)
        if m < 1 or rem:
            raise InputError(
                "samples_per_capsule must be 2 + m * points_per_ring with m >= 1 rings "
                f"(points_per_ring={self.points_per_ring}), got {self.samples_per_capsule}"
            )

    @property
    def rings_per_capsule(self) -> int:
        """Number of rings on each capsule (see ``samples_per_capsule``)."""
        return (self.samples_per_capsule - 2) // self.points_per_ring

    def weights_for(self, n_steps: int) -> NDArray[np.float64]:
        """``(n_steps,)`` horizon weights for a horizon of ``n_steps`` pose steps."""
        if self.weights is None:
            return default_weights(n_steps, self.weight_decay)
        if len(self.weights) != n_steps:
            raise InputError(
                f"config.weights has {len(self.weights)} entries but the poses have "
                f"{n_steps} steps (current pose + forecast)"
            )
        return np.asarray(self.weights, dtype=np.float64)

    def sample_pattern(self) -> NDArray[np.float64]:
        """``(S, 4)`` surface-sample pattern ``(t, c, s, w)`` for one capsule.

        A sample on a capsule with axis ``a -> b``, radius ``r``, unit axis
        ``u`` and unit normals ``e1, e2`` (see :func:`axis_frame`) is
        ``a + t (b - a) + r (c e1 + s e2 + w u)``.
        """
        n_rings, ppr = self.rings_per_capsule, self.points_per_ring
        rows = [(0.0, 0.0, 0.0, -1.0), (1.0, 0.0, 0.0, 1.0)]
        ts = [0.5] if n_rings == 1 else list(np.linspace(0.0, 1.0, n_rings))
        for i, t in enumerate(ts):
            off = (math.pi / ppr) * (i % 2)
            for k in range(ppr):
                ang = off + 2.0 * math.pi * k / ppr
                rows.append((float(t), math.cos(ang), math.sin(ang), 0.0))
        return np.array(rows, dtype=np.float64)


#: Helper direction for the capsule frame (see :func:`axis_frame`).
FRAME_HINT = np.array([1.0, 2.0, 3.0]) / math.sqrt(14.0)
#: Second helper when the axis is (almost) parallel to the first.
FRAME_HINT2 = np.array([3.0, -1.0, 2.0]) / math.sqrt(14.0)
#: ``|u x hint|`` below which the second hint is used.
FRAME_PARALLEL_EPS = 1e-6
#: Segment length (m) below which a capsule is a sphere with axis +Z.
AXIS_EPS_M = 1e-12


def axis_frame(a: NDArray, b: NDArray) -> tuple[NDArray, NDArray, NDArray]:
    """Unit axis ``u`` and normals ``e1, e2`` of capsules ``a -> b`` (``(..., 3)``).

    ``e1 = normalize(u x h)``, ``e2 = u x e1`` with a fixed oblique hint
    ``h = (1, 2, 3)/√14``. The frame turns continuously with the axis except
    where the axis passes (within 1e-6) through ±h, where a second hint is
    used: the ring samples then rotate about the axis, which moves U only a
    little. Every backend uses this same construction.
    """
    v = b - a
    n = np.linalg.norm(v, axis=-1, keepdims=True)
    u = np.where(n > AXIS_EPS_M, v / np.where(n > AXIS_EPS_M, n, 1.0), np.array([0.0, 0.0, 1.0]))
    c1 = np.cross(u, FRAME_HINT)
    n1 = np.linalg.norm(c1, axis=-1, keepdims=True)
    c2 = np.cross(u, FRAME_HINT2)
    n2 = np.linalg.norm(c2, axis=-1, keepdims=True)
    use1 = n1 > FRAME_PARALLEL_EPS
    e1 = np.where(use1, c1 / np.where(use1, n1, 1.0), c2 / n2)
    e2 = np.cross(u, e1)
    return u, e1, e2


def surface_samples(segments: NDArray, radii: NDArray, pattern: NDArray) -> NDArray[np.float64]:
    """Robot surface samples on link capsules.

    segments: ``(B, L, 2, 3)``; radii: ``(L,)``; pattern: ``(S, 4)`` from
    :meth:`RiskConfig.sample_pattern`. Returns ``(B, L, S, 3)`` world points.
    """
    a, b = segments[..., 0, :], segments[..., 1, :]
    u, e1, e2 = axis_frame(a, b)
    t, c, s, w = (pattern[:, i][None, None, :, None] for i in range(4))
    r = radii[None, :, None, None]
    return (
        a[:, :, None]
        + t * (b - a)[:, :, None]
        + r * (c * e1[:, :, None] + s * e2[:, :, None] + w * u[:, :, None])
    )
