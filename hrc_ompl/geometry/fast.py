"""Fast distance kernels (numba): the hot loops of collision and risk checks.

Same signatures and results (to ~1e-12 m) as :mod:`hrc_ompl.geometry.reference`,
plus the batched forms the planner and the risk field need:

- :func:`segment_segment_distance_matrix` -- every segment of ``A`` against
  every segment of ``B`` (robot capsules x human capsules);
- :func:`capsule_distance_matrix` -- the same with radii subtracted;
- :func:`segment_segment_distance_pairs` -- ``P[i]`` against ``Q[i]``.

Algorithm (Ericson, *Real-Time Collision Detection*, 2005, sec. 5.1.9), written
without data-dependent branches so LLVM vectorises the inner loop: take the
stationary point ``s`` of the two infinite lines (0 when they are parallel),
clamp it to [0, 1]; project ``P(s)`` onto the second segment and clamp to get
``t``; project ``Q(t)`` back onto the first segment and clamp to get the final
``s``. For a convex quadratic on the unit square this clamp-project-clamp
sequence reaches the minimum (the KKT conditions hold at the result; the
tests check it against the enumeration in the reference and against dense
sampling). The line stationary point is ``s = (b f - c e) / |d1 x d2|^2``:
the cross-product denominator (instead of the textbook ``a e - b^2``) keeps
nearly parallel segments accurate. Zero-length segments use
``1 / |d|^2 := 0``, which turns them into points with parameter 0.

Threads: the matrix kernels can split rows over numba's threads (``parallel``
argument; same numbers either way). GNU OpenMP does not survive ``fork()``,
so in a process forked after threads were started the kernels run serially.
"""

from __future__ import annotations

import logging
import math
import os
import time

import numba
import numpy as np
from numba import njit, prange
from numpy.typing import ArrayLike, NDArray

from hrc_ompl.errors import InputError
from hrc_ompl.geometry import _validate as v
from hrc_ompl.geometry.reference import _scalar_or_array

log = logging.getLogger(__name__)

__all__ = [
    "benchmark_segseg",
    "capsule_distance",
    "capsule_distance_matrix",
    "point_segment_distance",
    "segment_segment_closest",
    "segment_segment_distance",
    "segment_segment_distance_matrix",
    "segment_segment_distance_pairs",
]

#: numba options of every kernel. ``error_model="numpy"`` drops the
#: ZeroDivisionError check of float division (the divisors are guarded), which
#: is what lets LLVM vectorise the loops; ``contract`` allows fused
#: multiply-add, the only fast-math freedom taken (results stay within 1e-12
#: of the reference; no reassociation, NaN/inf semantics kept).
_JIT = {"cache": True, "error_model": "numpy", "fastmath": {"contract"}}

_POINT_EPS = v.POINT_EPS_M2
_PARALLEL_EPS = v.PARALLEL_EPS

#: Output size (pairs) above which the matrix kernels use all numba threads.
#: Below it the thread start-up (~20 us) costs more than it saves.
PARALLEL_MIN_PAIRS = 200_000


# --------------------------------------------------------------------------
# Scalar cores (inlined into the loops below)
# --------------------------------------------------------------------------


@njit(**_JIT, inline="always")
def _inv_len2(dx, dy, dz):
    """``1 / |d|^2``, or 0 for a zero-length segment (which makes it a point)."""
    dd = dx * dx + dy * dy + dz * dz
    return 1.0 / dd if dd > _POINT_EPS else 0.0


@njit(**_JIT, inline="always")
def _clamp01(x):
    x = 0.0 if x < 0.0 else x
    return 1.0 if x > 1.0 else x


@njit(**_JIT, inline="always")
def _segseg_core(p0x, p0y, p0z, d1x, d1y, d1z, a, inv_a, q0x, q0y, q0z, d2x, d2y, d2z, e, inv_e):
    """Squared distance and (s, t) between ``p0 + s d1`` and ``q0 + t d2``.

    ``a = |d1|^2``, ``inv_a = 1/a`` (0 for a point), likewise ``e``, ``inv_e``.
    """
    wx = q0x - p0x
    wy = q0y - p0y
    wz = q0z - p0z
    b = d1x * d2x + d1y * d2y + d1z * d2z
    d1w = d1x * wx + d1y * wy + d1z * wz
    d2w = d2x * wx + d2y * wy + d2z * wz
    # Line stationary point s = (b f - c e) / |d1 x d2|^2 (see module docstring).
    nx = d1y * d2z - d1z * d2y
    ny = d1z * d2x - d1x * d2z
    nz = d1x * d2y - d1y * d2x
    nn = nx * nx + ny * ny + nz * nz
    ok = nn > _PARALLEL_EPS * a * e
    s = (d1w * e - b * d2w) / (nn if ok else 1.0)
    s = _clamp01(s) if ok else 0.0
    t = _clamp01((b * s - d2w) * inv_e)
    s = _clamp01((b * t + d1w) * inv_a)
    gx = s * d1x - t * d2x - wx
    gy = s * d1y - t * d2y - wy
    gz = s * d1z - t * d2z - wz
    return gx * gx + gy * gy + gz * gz, s, t


@njit(**_JIT, inline="always")
def _segseg_dist_rows(p0, p1, q0, q1, i):
    """Distance, s, t for row ``i`` of four ``(n, 3)`` endpoint arrays."""
    d1x = p1[i, 0] - p0[i, 0]
    d1y = p1[i, 1] - p0[i, 1]
    d1z = p1[i, 2] - p0[i, 2]
    d2x = q1[i, 0] - q0[i, 0]
    d2y = q1[i, 1] - q0[i, 1]
    d2z = q1[i, 2] - q0[i, 2]
    a = d1x * d1x + d1y * d1y + d1z * d1z
    e = d2x * d2x + d2y * d2y + d2z * d2z
    d2, s, t = _segseg_core(
        p0[i, 0], p0[i, 1], p0[i, 2], d1x, d1y, d1z, a, _inv_len2(d1x, d1y, d1z),
        q0[i, 0], q0[i, 1], q0[i, 2], d2x, d2y, d2z, e, _inv_len2(d2x, d2y, d2z),
    )  # fmt: skip
    return math.sqrt(d2), s, t


# --------------------------------------------------------------------------
# Loop kernels (flat inputs, preallocated outputs)
# --------------------------------------------------------------------------


@njit(**_JIT)
def _point_segment_flat(p, a, b, out):
    for i in range(p.shape[0]):
        dx = b[i, 0] - a[i, 0]
        dy = b[i, 1] - a[i, 1]
        dz = b[i, 2] - a[i, 2]
        wx = p[i, 0] - a[i, 0]
        wy = p[i, 1] - a[i, 1]
        wz = p[i, 2] - a[i, 2]
        t = _clamp01((wx * dx + wy * dy + wz * dz) * _inv_len2(dx, dy, dz))
        gx = wx - t * dx
        gy = wy - t * dy
        gz = wz - t * dz
        out[i] = math.sqrt(gx * gx + gy * gy + gz * gz)


@njit(**_JIT)
def _segseg_closest_flat(p0, p1, q0, q1, dist, s, t):
    for i in range(p0.shape[0]):
        dist[i], s[i], t[i] = _segseg_dist_rows(p0, p1, q0, q1, i)


@njit(**_JIT)
def _segseg_dist_flat(p0, p1, q0, q1, dist):
    for i in range(p0.shape[0]):
        dist[i] = _segseg_dist_rows(p0, p1, q0, q1, i)[0]


@njit(**_JIT)
def _segseg_pairs(P, Q, dist):
    for i in range(P.shape[0]):
        p0x, p0y, p0z = P[i, 0, 0], P[i, 0, 1], P[i, 0, 2]
        q0x, q0y, q0z = Q[i, 0, 0], Q[i, 0, 1], Q[i, 0, 2]
        d1x, d1y, d1z = P[i, 1, 0] - p0x, P[i, 1, 1] - p0y, P[i, 1, 2] - p0z
        d2x, d2y, d2z = Q[i, 1, 0] - q0x, Q[i, 1, 1] - q0y, Q[i, 1, 2] - q0z
        a = d1x * d1x + d1y * d1y + d1z * d1z
        e = d2x * d2x + d2y * d2y + d2z * d2z
        d2 = _segseg_core(
            p0x, p0y, p0z, d1x, d1y, d1z, a, _inv_len2(d1x, d1y, d1z),
            q0x, q0y, q0z, d2x, d2y, d2z, e, _inv_len2(d2x, d2y, d2z),
        )[0]  # fmt: skip
        dist[i] = math.sqrt(d2)


@njit(**_JIT, inline="always")
def _soa(B):
    """Structure-of-arrays view of segments ``(M, 2, 3)``: 8 rows of length M."""
    m = B.shape[0]
    soa = np.empty((8, m))
    for j in range(m):
        dx = B[j, 1, 0] - B[j, 0, 0]
        dy = B[j, 1, 1] - B[j, 0, 1]
        dz = B[j, 1, 2] - B[j, 0, 2]
        soa[0, j] = B[j, 0, 0]
        soa[1, j] = B[j, 0, 1]
        soa[2, j] = B[j, 0, 2]
        soa[3, j] = dx
        soa[4, j] = dy
        soa[5, j] = dz
        soa[6, j] = dx * dx + dy * dy + dz * dz
        soa[7, j] = _inv_len2(dx, dy, dz)
    return soa


@njit(**_JIT, inline="always")
def _matrix_row(A, i, soa, ra_i, rb, out_row):
    """Row ``i`` of the distance matrix: ``A[i]`` against every column segment.

    Writes ``dist - ra_i - rb[j]``; pass zeros for plain segment distances.
    """
    p0x = A[i, 0, 0]
    p0y = A[i, 0, 1]
    p0z = A[i, 0, 2]
    d1x = A[i, 1, 0] - p0x
    d1y = A[i, 1, 1] - p0y
    d1z = A[i, 1, 2] - p0z
    a = d1x * d1x + d1y * d1y + d1z * d1z
    inv_a = _inv_len2(d1x, d1y, d1z)
    q0x, q0y, q0z = soa[0], soa[1], soa[2]
    d2x, d2y, d2z = soa[3], soa[4], soa[5]
    e, inv_e = soa[6], soa[7]
    for j in range(out_row.shape[0]):
        d2 = _segseg_core(
            p0x, p0y, p0z, d1x, d1y, d1z, a, inv_a,
            q0x[j], q0y[j], q0z[j], d2x[j], d2y[j], d2z[j], e[j], inv_e[j],
        )[0]  # fmt: skip
        out_row[j] = math.sqrt(d2) - ra_i - rb[j]


@njit(**_JIT)
def _matrix_serial(A, ra, B, rb, out):
    soa = _soa(B)
    for i in range(A.shape[0]):
        _matrix_row(A, i, soa, ra[i], rb, out[i])


@njit(**_JIT, parallel=True)
def _matrix_parallel(A, ra, B, rb, out):
    soa = _soa(B)
    for i in prange(A.shape[0]):
        _matrix_row(A, i, soa, ra[i], rb, out[i])


# --------------------------------------------------------------------------
# Public API (validates, broadcasts, dispatches)
# --------------------------------------------------------------------------


def _flat(arrays: list[NDArray[np.float64]], shape: tuple[int, ...]) -> list[NDArray[np.float64]]:
    """Broadcast ``(..., 3)`` arrays to ``shape + (3,)`` and flatten to C-contiguous ``(n, 3)``."""
    return [np.ascontiguousarray(np.broadcast_to(x, (*shape, 3)).reshape(-1, 3)) for x in arrays]


def _points(names_values: dict[str, ArrayLike]) -> tuple[list[NDArray[np.float64]], tuple]:
    arrs = {k: v.points(x, k) for k, x in names_values.items()}
    shape = v.leading_shape({k: a.shape[:-1] for k, a in arrs.items()})
    return _flat(list(arrs.values()), shape), shape


def point_segment_distance(p: ArrayLike, a: ArrayLike, b: ArrayLike) -> NDArray[np.float64]:
    """Euclidean distance (m) from points ``p`` to segments ``[a, b]``.

    Parameters
    ----------
    p, a, b : (..., 3) array
        Points and segment endpoints (m); leading shapes broadcast.

    Returns
    -------
    (...) array
        Distances (m), the broadcast leading shape.
    """
    (pf, af, bf), shape = _points({"p": p, "a": a, "b": b})
    out = np.empty(pf.shape[0])
    _point_segment_flat(pf, af, bf, out)
    return _scalar_or_array(out.reshape(shape))


def segment_segment_closest(
    p0: ArrayLike, p1: ArrayLike, q0: ArrayLike, q1: ArrayLike
) -> tuple[NDArray[np.float64], NDArray[np.float64], NDArray[np.float64]]:
    """Closest distance between segments ``[p0, p1]`` and ``[q0, q1]``.

    Parameters
    ----------
    p0, p1, q0, q1 : (..., 3) array
        Segment endpoints (m); leading shapes broadcast.

    Returns
    -------
    dist : (...) array
        Minimum distance (m); 0 where the segments cross or touch.
    s, t : (...) array
        Parameters in ``[0, 1]`` of a closest pair of points
        ``p0 + s (p1 - p0)`` and ``q0 + t (q1 - q0)`` (one of them when the
        pair is not unique).
    """
    flat, shape = _points({"p0": p0, "p1": p1, "q0": q0, "q1": q1})
    n = flat[0].shape[0]
    dist, s, t = np.empty(n), np.empty(n), np.empty(n)
    _segseg_closest_flat(*flat, dist, s, t)
    return tuple(_scalar_or_array(x.reshape(shape)) for x in (dist, s, t))


def segment_segment_distance(
    p0: ArrayLike, p1: ArrayLike, q0: ArrayLike, q1: ArrayLike
) -> NDArray[np.float64]:
    """Minimum distance (m) between segments ``[p0, p1]`` and ``[q0, q1]``.

    Parameters
    ----------
    p0, p1, q0, q1 : (..., 3) array
        Segment endpoints (m); leading shapes broadcast. For all-pairs
        distances between two sets use :func:`segment_segment_distance_matrix`,
        which is several times faster than broadcasting.

    Returns
    -------
    (...) array
        Distances (m), 0 where the segments cross or touch.
    """
    flat, shape = _points({"p0": p0, "p1": p1, "q0": q0, "q1": q1})
    dist = np.empty(flat[0].shape[0])
    _segseg_dist_flat(*flat, dist)
    return _scalar_or_array(dist.reshape(shape))


def capsule_distance(
    a0: ArrayLike, a1: ArrayLike, ra: ArrayLike, b0: ArrayLike, b1: ArrayLike, rb: ArrayLike
) -> NDArray[np.float64]:
    """Signed distance (m) between capsules; negative means they overlap.

    Parameters
    ----------
    a0, a1 : (..., 3) array
        Axis endpoints of the first capsules (m).
    ra : (...) array or float
        Their radii (m, >= 0).
    b0, b1 : (..., 3) array
        Axis endpoints of the second capsules (m).
    rb : (...) array or float
        Their radii (m, >= 0). All leading and radius shapes broadcast.

    Returns
    -------
    (...) array
        Segment distance minus ``ra + rb`` (m).
    """
    ra_, rb_ = v.radii(ra, "ra"), v.radii(rb, "rb")
    flat, seg_shape = _points({"a0": a0, "a1": a1, "b0": b0, "b1": b1})
    v.leading_shape({"segments": seg_shape, "ra": ra_.shape, "rb": rb_.shape})
    dist = np.empty(flat[0].shape[0])
    _segseg_dist_flat(*flat, dist)
    out = dist.reshape(seg_shape) - ra_ - rb_
    return _scalar_or_array(np.asarray(out))


def segment_segment_distance_pairs(P: ArrayLike, Q: ArrayLike) -> NDArray[np.float64]:
    """Distance (m) between ``P[i]`` and ``Q[i]`` for paired segment lists.

    Reads 12 floats per pair, so it is memory-bound (tens of M pairs/s); for
    all pairs between two sets use :func:`segment_segment_distance_matrix`.

    Parameters
    ----------
    P, Q : (N, 2, 3) or (..., 2, 3) array
        Segments as endpoint pairs (m), the same leading shape.

    Returns
    -------
    (N,) or (...) array
        Distances (m).
    """
    P_flat, lead_p = v.segments(P, "P")
    Q_flat, lead_q = v.segments(Q, "Q")
    if lead_p != lead_q:
        raise InputError(
            f"P and Q must hold the same number of segments, got {lead_p} and {lead_q} "
            "(leading shapes)"
        )
    out = np.empty(P_flat.shape[0])
    _segseg_pairs(P_flat, Q_flat, out)
    return out.reshape(lead_p)


_threads_started = False  # this process has launched numba worker threads
_forked_child = False  # ... and then forked: OpenMP threads are unusable here


def _after_fork_in_child() -> None:
    global _forked_child
    # Threads started by any numba parallel code count, not only ours (numba
    # keeps that in a private flag; fall back to our own if it moves).
    from numba.np.ufunc import parallel as nb_parallel

    started = getattr(nb_parallel, "_is_initialized", False)
    _forked_child = _forked_child or _threads_started or bool(started)


os.register_at_fork(after_in_child=_after_fork_in_child)


def _use_threads(parallel: bool | None, n_pairs: int) -> bool:
    """Decide whether a matrix call runs on numba's thread pool."""
    if parallel is None:
        parallel = n_pairs >= PARALLEL_MIN_PAIRS and numba.get_num_threads() > 1
    if parallel and _forked_child:
        log.warning("forked after numba threads started: running the distance kernel serially")
        return False
    return bool(parallel)


def _matrix(A, ra, B, rb, out, parallel):
    global _threads_started
    if _use_threads(parallel, out.size):
        _threads_started = True
        _matrix_parallel(A, ra, B, rb, out)
    else:
        _matrix_serial(A, ra, B, rb, out)
    return out


def segment_segment_distance_matrix(
    A: ArrayLike, B: ArrayLike, *, parallel: bool | None = None
) -> NDArray[np.float64]:
    """All-pairs segment distances (m) between two sets of segments.

    Parameters
    ----------
    A : (N, 2, 3) array
        Segments as endpoint pairs (m), e.g. the robot capsule axes of all
        configurations. Extra leading axes are allowed: ``(..., 2, 3)``,
        e.g. ``(B, L, 2, 3)`` from ``robot.capsules(q)``.
    B : (M, 2, 3) array
        Second set (m), e.g. human capsule axes ``(H+1, K, 2, 3)`` or
        flattened to ``(M, 2, 3)``.
    parallel : bool, optional
        Use all numba threads over the rows of ``A``. Default: only when the
        output has at least :data:`PARALLEL_MIN_PAIRS` entries. The result is
        identical either way.

    Returns
    -------
    (N, M) array
        ``out[i, j]`` is the distance between ``A[i]`` and ``B[j]``; with
        leading axes the shape is ``A.shape[:-2] + B.shape[:-2]``.
    """
    A_flat, lead_a = v.segments(A, "A")
    B_flat, lead_b = v.segments(B, "B")
    out = np.empty((A_flat.shape[0], B_flat.shape[0]))
    za, zb = np.zeros(A_flat.shape[0]), np.zeros(B_flat.shape[0])
    return _matrix(A_flat, za, B_flat, zb, out, parallel).reshape(lead_a + lead_b)


def capsule_distance_matrix(
    A: ArrayLike,
    ra: ArrayLike,
    B: ArrayLike,
    rb: ArrayLike,
    *,
    parallel: bool | None = None,
) -> NDArray[np.float64]:
    """All-pairs signed capsule distances (m); negative means overlap.

    Parameters
    ----------
    A : (N, 2, 3) or (..., 2, 3) array
        Axis segments of the first capsules (m).
    ra : (N,) array or float
        Their radii (m, >= 0): ``A.shape[:-2]``, or one value for all.
    B : (M, 2, 3) or (..., 2, 3) array
        Axis segments of the second capsules (m).
    rb : (M,) array or float
        Their radii (m, >= 0): ``B.shape[:-2]``, or one value for all.
    parallel : bool, optional
        As in :func:`segment_segment_distance_matrix`.

    Returns
    -------
    (N, M) array
        ``out[i, j] = dist(A[i], B[j]) - ra[i] - rb[j]``; shape
        ``A.shape[:-2] + B.shape[:-2]``.
    """
    A_flat, lead_a = v.segments(A, "A")
    B_flat, lead_b = v.segments(B, "B")
    ra_ = v.radius_vector(ra, "ra", lead_a, "A")
    rb_ = v.radius_vector(rb, "rb", lead_b, "B")
    out = np.empty((A_flat.shape[0], B_flat.shape[0]))
    return _matrix(A_flat, ra_, B_flat, rb_, out, parallel).reshape(lead_a + lead_b)


# --------------------------------------------------------------------------
# Benchmark
# --------------------------------------------------------------------------


BENCH_BACKENDS = ("numba", "torch", "numpy")

#: Pairs per call for the torch and numpy benchmark backends, which
#: materialise several ``(rows, cols, 3)`` temporaries: chunking keeps their
#: memory bounded, as a caller of those backends would.
_BENCH_CHUNK_PAIRS = 250_000


def _bench_call(backend: str, A, B, parallel, device):
    """Return a zero-argument function computing the full distance matrix once."""
    if backend == "numba":
        return lambda: segment_segment_distance_matrix(A, B, parallel=parallel)
    rows = max(1, _BENCH_CHUNK_PAIRS // B.shape[0])
    chunks = [A[i : i + rows] for i in range(0, A.shape[0], rows)]
    if backend == "numpy":
        from hrc_ompl.geometry import reference

        def run_numpy():
            for c in chunks:
                reference.segment_segment_distance(
                    c[:, None, 0], c[:, None, 1], B[None, :, 0], B[None, :, 1]
                )

        return run_numpy
    import torch

    from hrc_ompl.geometry import torch_kernels

    dev = torch.device(device or "cpu")
    Bt = torch.as_tensor(B, device=dev)
    chunks_t = [torch.as_tensor(c, device=dev) for c in chunks]
    sync = torch.cuda.synchronize if dev.type == "cuda" else (lambda: None)

    def run_torch():
        for c in chunks_t:
            torch_kernels.segment_segment_distance_matrix(c, Bt)
        sync()

    return run_torch


def benchmark_segseg(
    n_pairs: int = 11_550_000,
    repeats: int = 5,
    *,
    n_cols: int = 165,
    backend: str = "numba",
    parallel: bool | None = None,
    device: str | None = None,
    seed: int = 0,
) -> float:
    """Measure segment-segment distance throughput (pairs per second).

    Computes the all-pairs distance matrix of random segments shaped like the
    planner's workload: ``n_pairs // n_cols`` rows (robot capsules x
    configurations, e.g. 7 x 10 000) against ``n_cols`` columns (human
    capsules x forecast steps, 15 x 11 = 165). Compilation (or loading the
    numba cache) happens in an untimed warm-up call.

    Parameters
    ----------
    n_pairs : int
        Approximate number of pairs per call (rounded down to a multiple of
        ``n_cols``, at least one row).
    repeats : int
        Timed calls; the best (least disturbed) one is reported.
    n_cols : int
        Columns of the matrix.
    backend : {"numba", "torch", "numpy"}
        ``"numba"``: :func:`segment_segment_distance_matrix`; ``"torch"``:
        :func:`hrc_ompl.geometry.torch_kernels.segment_segment_distance_matrix`;
        ``"numpy"``: the reference by broadcasting. The last two run in
        chunks of about 250 000 pairs to bound memory.
    parallel : bool, optional
        numba only: passed to :func:`segment_segment_distance_matrix`.
    device : str, optional
        torch only: device such as ``"cuda"`` (default CPU).
    seed : int
        Seed for the random segments.

    Returns
    -------
    float
        Pairs per second of the fastest repeat.
    """
    if n_pairs < 1 or repeats < 1 or n_cols < 1:
        raise InputError(
            f"n_pairs, repeats and n_cols must be >= 1, got {n_pairs}, {repeats}, {n_cols}"
        )
    if backend not in BENCH_BACKENDS:
        raise InputError(f"backend must be one of {BENCH_BACKENDS}, got {backend!r}")
    rng = np.random.default_rng(seed)
    n_rows = max(1, n_pairs // n_cols)
    A = rng.uniform(-1.0, 1.0, (n_rows, 2, 3))
    B = rng.uniform(-1.0, 1.0, (n_cols, 2, 3))
    _bench_call(backend, A[:2], B, parallel, device)()  # compile / load cache / warm up
    call = _bench_call(backend, A, B, parallel, device)
    best = math.inf
    for _ in range(repeats):
        t0 = time.perf_counter()
        call()
        best = min(best, time.perf_counter() - t0)
    rate = n_rows * n_cols / best
    log.debug(
        "%s segseg: %d x %d pairs, best %.4f s: %.3g pairs/s", backend, n_rows, n_cols, best, rate
    )
    return rate
