"""Distance kernels on torch tensors (CPU or GPU), same math as the numba ones.

Arguments are tensors of shape ``(..., 3)`` (metres) whose leading shapes
broadcast, or anything :func:`torch.as_tensor` takes. Floating tensors keep
their dtype and device (float32 on a GPU is fine, with float32 accuracy);
everything else becomes float64 on the device of the first tensor argument
(CPU when there is none). The algorithm is the branch-free clamp-project-clamp
of :mod:`hrc_ompl.geometry.fast`, expressed with ``torch.where`` so it runs as
a handful of fused element-wise kernels and supports autograd away from the
clamping boundaries.

This module imports torch; ``hrc_ompl.geometry`` does not import it.
"""

from __future__ import annotations

from collections.abc import Sequence

import torch

from hrc_ompl.errors import InputError
from hrc_ompl.geometry import _validate as v

__all__ = [
    "capsule_distance",
    "capsule_distance_matrix",
    "point_segment_distance",
    "segment_segment_closest",
    "segment_segment_distance",
    "segment_segment_distance_matrix",
]


def _device_of(values: Sequence[object]) -> torch.device:
    for x in values:
        if isinstance(x, torch.Tensor):
            return x.device
    return torch.device("cpu")


def _as_tensor(x: object, name: str, device: torch.device) -> torch.Tensor:
    if isinstance(x, torch.Tensor) and x.is_floating_point():
        return x
    try:
        return torch.as_tensor(x, dtype=torch.float64, device=device)
    except (TypeError, ValueError, RuntimeError) as exc:
        raise InputError(f"{name} must be numeric, got {type(x).__name__}: {exc}") from exc


def _check_finite(t: torch.Tensor, name: str) -> None:
    """Raise unless ``t`` is finite and within the dtype's safe coordinate range."""
    limit = v.MAX_COORD_M if t.dtype == torch.float64 else 1e8
    if bool((t.abs() <= limit).all()):
        return
    bad = int((~torch.isfinite(t)).sum())
    if bad:
        raise InputError(f"{name} contains {bad} NaN/inf value(s)")
    raise InputError(f"{name} has coordinates beyond +-{limit:g} m for {t.dtype}")


def _points(named: dict[str, object]) -> list[torch.Tensor]:
    """Validate ``(..., 3)`` point tensors and check their leading shapes broadcast."""
    device = _device_of(list(named.values()))
    out = []
    for name, x in named.items():
        t = _as_tensor(x, name, device)
        if t.ndim < 1 or t.shape[-1] != 3:
            raise InputError(f"{name} must have shape (..., 3), got {tuple(t.shape)}")
        _check_finite(t, name)
        out.append(t)
    _broadcast_shapes({k: tuple(t.shape[:-1]) for k, t in zip(named, out, strict=True)})
    return out


def _radii(x: object, name: str, device: torch.device) -> torch.Tensor:
    t = _as_tensor(x, name, device)
    _check_finite(t, name)
    if bool((t < 0).any()):
        raise InputError(
            f"{name} must be >= 0 (capsule radius in metres), got min {float(t.min())!r}"
        )
    return t


def _broadcast_shapes(named: dict[str, tuple[int, ...]]) -> tuple[int, ...]:
    try:
        return tuple(torch.broadcast_shapes(*named.values()))
    except RuntimeError:
        desc = ", ".join(f"{k} {v_}" for k, v_ in named.items())
        raise InputError(f"leading shapes do not broadcast: {desc}") from None


def _dot(x: torch.Tensor, y: torch.Tensor) -> torch.Tensor:
    return (x * y).sum(-1)


def _inv_len2(d: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
    """``(|d|^2, 1/|d|^2)`` with ``1/|d|^2 := 0`` for zero-length segments."""
    dd = _dot(d, d)
    is_seg = dd > v.POINT_EPS_M2
    return dd, torch.where(is_seg, 1.0 / torch.where(is_seg, dd, 1.0), 0.0)


def _closest(p0, p1, q0, q1):
    """Unvalidated core: ``(dist, s, t)`` for broadcastable ``(..., 3)`` tensors."""
    d1, d2 = p1 - p0, q1 - q0
    w = q0 - p0
    d1, d2, w = torch.broadcast_tensors(d1, d2, w)
    a, inv_a = _inv_len2(d1)
    e, inv_e = _inv_len2(d2)
    b = _dot(d1, d2)
    d1w = _dot(d1, w)
    d2w = _dot(d2, w)
    n = torch.linalg.cross(d1, d2)
    nn = _dot(n, n)
    ok = nn > v.PARALLEL_EPS * a * e
    s = torch.where(ok, ((d1w * e - b * d2w) / torch.where(ok, nn, 1.0)).clamp(0.0, 1.0), 0.0)
    t = ((b * s - d2w) * inv_e).clamp(0.0, 1.0)
    s = ((b * t + d1w) * inv_a).clamp(0.0, 1.0)
    gap = s[..., None] * d1 - t[..., None] * d2 - w
    return torch.linalg.vector_norm(gap, dim=-1), s, t


def point_segment_distance(p, a, b) -> torch.Tensor:
    """Euclidean distance (m) from points ``p`` to segments ``[a, b]``.

    Parameters
    ----------
    p, a, b : (..., 3) tensor
        Points and segment endpoints (m); leading shapes broadcast.

    Returns
    -------
    (...) tensor
        Distances (m).
    """
    p, a, b = _points({"p": p, "a": a, "b": b})
    d = b - a
    _, inv = _inv_len2(d)
    t = (_dot(p - a, d) * inv).clamp(0.0, 1.0)
    return torch.linalg.vector_norm(p - a - t[..., None] * d, dim=-1)


def segment_segment_closest(p0, p1, q0, q1) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
    """Closest distance between segments and the closest-point parameters.

    Parameters
    ----------
    p0, p1, q0, q1 : (..., 3) tensor
        Segment endpoints (m); leading shapes broadcast.

    Returns
    -------
    dist : (...) tensor
        Minimum distance (m); 0 where the segments cross or touch.
    s, t : (...) tensor
        Parameters in ``[0, 1]`` of a closest pair ``p0 + s (p1 - p0)``,
        ``q0 + t (q1 - q0)``.
    """
    return _closest(*_points({"p0": p0, "p1": p1, "q0": q0, "q1": q1}))


def segment_segment_distance(p0, p1, q0, q1) -> torch.Tensor:
    """Minimum distance (m) between segments ``[p0, p1]`` and ``[q0, q1]``.

    Parameters
    ----------
    p0, p1, q0, q1 : (..., 3) tensor
        Segment endpoints (m); leading shapes broadcast.

    Returns
    -------
    (...) tensor
        Distances (m).
    """
    return segment_segment_closest(p0, p1, q0, q1)[0]


def capsule_distance(a0, a1, ra, b0, b1, rb) -> torch.Tensor:
    """Signed capsule distance (m): segment distance minus ``ra + rb``; < 0 overlaps.

    Parameters
    ----------
    a0, a1 : (..., 3) tensor
        First capsules' axis endpoints (m).
    ra : (...) tensor or float
        Their radii (m, >= 0).
    b0, b1 : (..., 3) tensor
        Second capsules' axis endpoints (m).
    rb : (...) tensor or float
        Their radii (m, >= 0). All leading and radius shapes broadcast.

    Returns
    -------
    (...) tensor
        Signed distances (m).
    """
    a0, a1, b0, b1 = _points({"a0": a0, "a1": a1, "b0": b0, "b1": b1})
    ra_t, rb_t = _radii(ra, "ra", a0.device), _radii(rb, "rb", a0.device)
    _broadcast_shapes(
        {
            "segments": torch.broadcast_shapes(*(x.shape[:-1] for x in (a0, a1, b0, b1))),
            "ra": tuple(ra_t.shape),
            "rb": tuple(rb_t.shape),
        }
    )
    return _closest(a0, a1, b0, b1)[0] - ra_t - rb_t


def _segments(x, name: str, device: torch.device) -> torch.Tensor:
    """Validate segments of shape ``(..., 2, 3)``."""
    t = _as_tensor(x, name, device)
    if t.ndim < 3 or tuple(t.shape[-2:]) != (2, 3):
        raise InputError(
            f"{name} must have shape (N, 2, 3) or (..., 2, 3) (segments x 2 ends x xyz), "
            f"got {tuple(t.shape)}"
        )
    _check_finite(t, name)
    return t


def _outer(A: torch.Tensor, B: torch.Tensor) -> tuple[torch.Tensor, ...]:
    """Endpoints of ``A`` and ``B`` shaped to broadcast to ``A.lead + B.lead``."""
    na, nb = A.ndim - 2, B.ndim - 2
    a = A.reshape(*A.shape[:-2], *([1] * nb), 2, 3)
    b = B.reshape(*([1] * na), *B.shape)
    return a[..., 0, :], a[..., 1, :], b[..., 0, :], b[..., 1, :]


def segment_segment_distance_matrix(A, B) -> torch.Tensor:
    """All-pairs segment distances (m).

    Parameters
    ----------
    A : (N, 2, 3) or (..., 2, 3) tensor
        Segments (m).
    B : (M, 2, 3) or (..., 2, 3) tensor
        Segments (m).

    Returns
    -------
    (N, M) tensor
        ``out[i, j]`` is the distance between ``A[i]`` and ``B[j]``; shape
        ``A.shape[:-2] + B.shape[:-2]`` in general.
    """
    device = _device_of([A, B])
    A, B = _segments(A, "A", device), _segments(B, "B", device)
    return _closest(*_outer(A, B))[0]


def capsule_distance_matrix(A, ra, B, rb) -> torch.Tensor:
    """All-pairs signed capsule distances (m); negative means overlap.

    Parameters
    ----------
    A : (N, 2, 3) or (..., 2, 3) tensor
        First capsules' axes (m).
    ra : (N,) tensor or float
        Their radii (m, >= 0), shape ``A.shape[:-2]`` or a scalar.
    B : (M, 2, 3) or (..., 2, 3) tensor
        Second capsules' axes (m).
    rb : (M,) tensor or float
        Their radii (m, >= 0), shape ``B.shape[:-2]`` or a scalar.

    Returns
    -------
    (N, M) tensor
        ``dist(A[i], B[j]) - ra[i] - rb[j]``; shape ``A.shape[:-2] + B.shape[:-2]``.
    """
    device = _device_of([A, B])
    A, B = _segments(A, "A", device), _segments(B, "B", device)
    ra_t, rb_t = _radii(ra, "ra", device), _radii(rb, "rb", device)
    lead_a, lead_b = tuple(A.shape[:-2]), tuple(B.shape[:-2])
    for r, name, lead, seg in ((ra_t, "ra", lead_a, "A"), (rb_t, "rb", lead_b, "B")):
        if r.ndim != 0 and tuple(r.shape) != lead:
            raise InputError(f"{name} must have shape {lead} to match {seg}, got {tuple(r.shape)}")
    ra_b = ra_t.reshape(*lead_a, *([1] * len(lead_b))) if ra_t.ndim else ra_t
    return _closest(*_outer(A, B))[0] - ra_b - rb_t
