"""Ray-cast depth images of capsules, boxes and planes, and sensor noise.

Everything here works in the **camera frame** (X right, Y forward, Z up);
the pixel ray of ``(u, v)`` is ``((u - cx)/fx, 1, (cy - v)/fy)``, so a hit at
ray parameter ``t`` has planar depth ``t`` (what depth cameras report).

The kernels are numba (``cache=True``): each primitive only visits the
pixels of its projected bounding rectangle, so a 320x240 image of a person
(15 capsules) and a few occluders takes about a millisecond.
:func:`ray_capsule_depth_reference` is the plain numpy ground truth the
kernels are tested against.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numba
import numpy as np
from numpy.typing import ArrayLike, NDArray

from hrc_ompl._checks import as_float_array, require_positive
from hrc_ompl.errors import InputError
from hrc_ompl.perception.camera import CameraIntrinsics

__all__ = [
    "DepthNoise",
    "apply_depth_noise",
    "ray_capsule_depth_reference",
    "rays_capsules_min_depth",
    "render_depth",
]

_EPS = 1e-12


@numba.njit(cache=True, inline="always")
def _sphere_t(rx, ry, rz, cx, cy, cz, r):
    # Unit ray from the origin; returns the entry distance or -1.
    ocx, ocy, ocz = -cx, -cy, -cz
    b = rx * ocx + ry * ocy + rz * ocz
    c = ocx * ocx + ocy * ocy + ocz * ocz - r * r
    h = b * b - c
    if h < 0.0 or c <= 0.0:  # miss, or the camera is inside the sphere
        return -1.0
    t = -b - math.sqrt(h)
    return t if t > 0.0 else -1.0


@numba.njit(cache=True)
def _capsule_t(rx, ry, rz, ax, ay, az, bx, by, bz, r):
    """Entry distance of the unit ray (origin 0) into capsule a-b radius r, or -1."""
    bax, bay, baz = bx - ax, by - ay, bz - az
    baba = bax * bax + bay * bay + baz * baz
    if baba < _EPS:
        return _sphere_t(rx, ry, rz, ax, ay, az, r)
    oax, oay, oaz = -ax, -ay, -az
    bard = bax * rx + bay * ry + baz * rz
    baoa = bax * oax + bay * oay + baz * oaz
    rdoa = rx * oax + ry * oay + rz * oaz
    oaoa = oax * oax + oay * oay + oaz * oaz
    a = baba - bard * bard
    if a < 1e-9 * baba:  # ray parallel to the axis: only the caps can be hit first
        t1 = _sphere_t(rx, ry, rz, ax, ay, az, r)
        t2 = _sphere_t(rx, ry, rz, bx, by, bz, r)
        if t1 < 0.0:
            return t2
        if t2 < 0.0:
            return t1
        return min(t1, t2)
    b = baba * rdoa - baoa * bard
    c = baba * oaoa - baoa * baoa - r * r * baba
    h = b * b - a * c
    if h < 0.0:
        return -1.0
    t = (-b - math.sqrt(h)) / a
    y = baoa + t * bard
    if 0.0 < y < baba:
        return t if t > 0.0 else -1.0
    if y <= 0.0:
        return _sphere_t(rx, ry, rz, ax, ay, az, r)
    return _sphere_t(rx, ry, rz, bx, by, bz, r)


@numba.njit(cache=True)
def _rect(pts, fx, fy, cx, cy, w, h):
    """Pixel rectangle [u0, u1) x [v0, v1) containing the projection of points (N, 3)."""
    umin, umax, vmin, vmax = 1e30, -1e30, 1e30, -1e30
    for i in range(pts.shape[0]):
        y = pts[i, 1]
        if y <= 1e-6:
            return 0, w, 0, h
        u = cx + fx * pts[i, 0] / y
        v = cy - fy * pts[i, 2] / y
        umin, umax = min(umin, u), max(umax, u)
        vmin, vmax = min(vmin, v), max(vmax, v)
    u0 = max(0, int(math.floor(umin)) - 1)
    u1 = min(w, int(math.ceil(umax)) + 2)
    v0 = max(0, int(math.floor(vmin)) - 1)
    v1 = min(h, int(math.ceil(vmax)) + 2)
    return u0, u1, v0, v1


@numba.njit(cache=True)
def _render_kernel(
    fx, fy, cx, cy, seg, rad, lab_c, box_c, box_r, box_e, lab_b, pl_n, pl_h, lab_p, depth, label
):
    h, w = depth.shape
    corners = np.empty((16, 3))
    for k in range(seg.shape[0]):
        r = rad[k]
        ok = r > 0.0
        for e in range(2):
            for q in range(3):
                ok = ok and math.isfinite(seg[k, e, q])
        if not ok:
            continue
        n = 0
        for e in range(2):
            for sx in (-1.0, 1.0):
                for sy in (-1.0, 1.0):
                    for sz in (-1.0, 1.0):
                        corners[n, 0] = seg[k, e, 0] + sx * r
                        corners[n, 1] = seg[k, e, 1] + sy * r
                        corners[n, 2] = seg[k, e, 2] + sz * r
                        n += 1
        u0, u1, v0, v1 = _rect(corners, fx, fy, cx, cy, w, h)
        ax, ay, az = seg[k, 0, 0], seg[k, 0, 1], seg[k, 0, 2]
        bx, by, bz = seg[k, 1, 0], seg[k, 1, 1], seg[k, 1, 2]
        for v in range(v0, v1):
            dz = (cy - v) / fy
            for u in range(u0, u1):
                dx = (u - cx) / fx
                nrm = math.sqrt(dx * dx + 1.0 + dz * dz)
                t = _capsule_t(dx / nrm, 1.0 / nrm, dz / nrm, ax, ay, az, bx, by, bz, r)
                if t > 0.0:
                    d = t / nrm
                    if d < depth[v, u]:
                        depth[v, u] = d
                        label[v, u] = lab_c[k]
    bc = np.empty((8, 3))
    for k in range(box_c.shape[0]):
        n = 0
        for sx in (-1.0, 1.0):
            for sy in (-1.0, 1.0):
                for sz in (-1.0, 1.0):
                    for q in range(3):
                        bc[n, q] = (
                            box_c[k, q]
                            + sx * box_e[k, 0] * box_r[k, q, 0]
                            + sy * box_e[k, 1] * box_r[k, q, 1]
                            + sz * box_e[k, 2] * box_r[k, q, 2]
                        )
                    n += 1
        u0, u1, v0, v1 = _rect(bc, fx, fy, cx, cy, w, h)
        # Ray origin and direction in box coordinates: o' = R^T (0 - c), d' = R^T d.
        o0 = -(
            box_r[k, 0, 0] * box_c[k, 0]
            + box_r[k, 1, 0] * box_c[k, 1]
            + box_r[k, 2, 0] * box_c[k, 2]
        )
        o1 = -(
            box_r[k, 0, 1] * box_c[k, 0]
            + box_r[k, 1, 1] * box_c[k, 1]
            + box_r[k, 2, 1] * box_c[k, 2]
        )
        o2 = -(
            box_r[k, 0, 2] * box_c[k, 0]
            + box_r[k, 1, 2] * box_c[k, 1]
            + box_r[k, 2, 2] * box_c[k, 2]
        )
        for v in range(v0, v1):
            dz = (cy - v) / fy
            for u in range(u0, u1):
                dx = (u - cx) / fx
                tmin, tmax = 0.0, 1e30
                hit = True
                for q in range(3):
                    o = o0 if q == 0 else (o1 if q == 1 else o2)
                    dq = box_r[k, 0, q] * dx + box_r[k, 1, q] * 1.0 + box_r[k, 2, q] * dz
                    e = box_e[k, q]
                    if abs(dq) < 1e-12:
                        if abs(o) > e:
                            hit = False
                            break
                    else:
                        t1 = (-e - o) / dq
                        t2 = (e - o) / dq
                        if t1 > t2:
                            t1, t2 = t2, t1
                        tmin = max(tmin, t1)
                        tmax = min(tmax, t2)
                        if tmin > tmax:
                            hit = False
                            break
                if hit and tmin > 0.0 and tmin < depth[v, u]:
                    depth[v, u] = tmin
                    label[v, u] = lab_b[k]
    for k in range(pl_n.shape[0]):
        for v in range(h):
            dz = (cy - v) / fy
            for u in range(w):
                dx = (u - cx) / fx
                den = pl_n[k, 0] * dx + pl_n[k, 1] + pl_n[k, 2] * dz
                if abs(den) < 1e-12:
                    continue
                t = pl_h[k] / den
                if t > 0.0 and t < depth[v, u]:
                    depth[v, u] = t
                    label[v, u] = lab_p[k]


@numba.njit(cache=True)
def _rays_capsules_kernel(dirs, seg, rad, out):
    nf, nr = dirs.shape[0], dirs.shape[1]
    nk = seg.shape[1]
    for f in range(nf):
        for i in range(nr):
            dx, dy, dz = dirs[f, i, 0], dirs[f, i, 1], dirs[f, i, 2]
            best = np.inf
            if math.isfinite(dx) and math.isfinite(dz) and dy > 0.0:
                nrm = math.sqrt(dx * dx + dy * dy + dz * dz)
                rx, ry, rz = dx / nrm, dy / nrm, dz / nrm
                for k in range(nk):
                    r = rad[f, k]
                    ok = r > 0.0
                    for e in range(2):
                        for q in range(3):
                            ok = ok and math.isfinite(seg[f, k, e, q])
                    if not ok:
                        continue
                    t = _capsule_t(
                        rx, ry, rz,
                        seg[f, k, 0, 0], seg[f, k, 0, 1], seg[f, k, 0, 2],
                        seg[f, k, 1, 0], seg[f, k, 1, 1], seg[f, k, 1, 2], r,
                    )  # fmt: skip
                    if t > 0.0:
                        d = t * ry
                        if d < best:
                            best = d
            out[f, i] = best


def rays_capsules_min_depth(
    dirs: ArrayLike, segments: ArrayLike, radii: ArrayLike
) -> NDArray[np.float64]:
    """Planar depth of the first capsule hit along each ray (inf on a miss).

    Parameters
    ----------
    dirs : (F, R, 3) array
        Ray directions from the camera centre (camera frame); any length,
        ``Y > 0``. Non-finite rays return inf.
    segments : (F, K, 2, 3) array
        Capsule axis endpoints (camera frame, m); capsules with a NaN
        endpoint or radius <= 0 are skipped.
    radii : (F, K) array
        Capsule radii (m).

    Returns
    -------
    (F, R) array of planar depths (m).
    """
    d = np.ascontiguousarray(as_float_array(dirs, "dirs", shape_tail=(3,), finite=False))
    s = np.ascontiguousarray(as_float_array(segments, "segments", shape_tail=(2, 3), finite=False))
    r = np.ascontiguousarray(as_float_array(radii, "radii", finite=False))
    if d.ndim != 3 or s.ndim != 4 or r.shape != s.shape[:2] or s.shape[0] != d.shape[0]:
        raise InputError(
            f"need dirs (F, R, 3), segments (F, K, 2, 3), radii (F, K); got {d.shape}, "
            f"{s.shape}, {r.shape}"
        )
    out = np.empty(d.shape[:2])
    _rays_capsules_kernel(d, s, np.nan_to_num(r, nan=-1.0), out)
    return out


def ray_capsule_depth_reference(
    dirs: ArrayLike, a: ArrayLike, b: ArrayLike, r: float
) -> NDArray[np.float64]:
    """Plain numpy planar depth of rays ``dirs (..., 3)`` into one capsule (inf = miss).

    Brute force: the smallest ``t > 0`` with ``dist(t * d, segment) = r``,
    from the closed-form roots of the cylinder and both end spheres.
    """
    d = as_float_array(dirs, "dirs", shape_tail=(3,))
    a = as_float_array(a, "a", shape_tail=(3,))
    b = as_float_array(b, "b", shape_tail=(3,))
    best = np.full(d.shape[:-1], np.inf)

    def sphere(c):
        # |t d - c|^2 = r^2
        A = np.sum(d * d, -1)
        B = -2.0 * np.sum(d * c, -1)
        C = np.sum(c * c) - r * r
        disc = B * B - 4 * A * C
        with np.errstate(invalid="ignore"):
            t = (-B - np.sqrt(disc)) / (2 * A)
        return np.where((disc >= 0) & (t > 0) & (C > 0), t, np.inf)

    best = np.minimum(best, sphere(a))
    best = np.minimum(best, sphere(b))
    ax = b - a
    L2 = float(ax @ ax)
    if L2 > _EPS:
        u = ax / math.sqrt(L2)
        # Perpendicular parts: |(t d - a)_perp|^2 = r^2
        dp = d - np.sum(d * u, -1, keepdims=True) * u
        ap = -a - float(-a @ u) * u
        A = np.sum(dp * dp, -1)
        B = 2.0 * np.sum(dp * ap, -1)
        C = float(ap @ ap) - r * r
        disc = B * B - 4 * A * C
        with np.errstate(invalid="ignore", divide="ignore"):
            t = (-B - np.sqrt(disc)) / (2 * A)
            s = np.sum((t[..., None] * d - a) * u, -1)
        ok = (disc >= 0) & (A > _EPS) & (t > 0) & (s > 0) & (s < math.sqrt(L2))
        best = np.minimum(best, np.where(ok, t, np.inf))
    return best * d[..., 1]


def render_depth(
    intrinsics: CameraIntrinsics,
    *,
    capsules: tuple[ArrayLike, ArrayLike] | None = None,
    capsule_labels: ArrayLike | None = None,
    boxes: tuple[ArrayLike, ArrayLike, ArrayLike] | None = None,
    box_labels: ArrayLike | None = None,
    planes: tuple[ArrayLike, ArrayLike] | None = None,
    plane_labels: ArrayLike | None = None,
) -> tuple[NDArray[np.float64], NDArray[np.int32]]:
    """Noise-free planar depth and primitive labels of a scene (camera frame).

    Parameters
    ----------
    intrinsics : CameraIntrinsics
    capsules : (segments (K, 2, 3), radii (K,)), optional
        Capsule axes and radii (m). NaN capsules are skipped.
    boxes : (centres (B, 3), rotations (B, 3, 3), half_extents (B, 3)), optional
        Oriented boxes; ``rotations[k]`` has the box axes as columns.
    planes : (normals (P, 3), offsets (P,)), optional
        Planes ``n . X = h``.
    capsule_labels, box_labels, plane_labels : int arrays, optional
        Label written where each primitive is the nearest surface
        (defaults: capsules 0..K-1, boxes 1000+k, planes 2000+k).

    Returns
    -------
    depth : (H, W) array
        Planar depth (m), ``inf`` where no surface is hit.
    label : (H, W) int32 array
        Label of the nearest primitive, -1 where nothing is hit.
    """
    depth = np.full(intrinsics.shape, np.inf)
    label = np.full(intrinsics.shape, -1, dtype=np.int32)
    seg, rad = np.zeros((0, 2, 3)), np.zeros(0)
    if capsules is not None:
        seg = as_float_array(capsules[0], "capsule segments", shape_tail=(2, 3), finite=False)
        rad = as_float_array(capsules[1], "capsule radii", finite=False).reshape(-1)
        seg = seg.reshape(-1, 2, 3)
        if rad.shape[0] != seg.shape[0]:
            raise InputError(f"capsule radii must have shape ({seg.shape[0]},), got {rad.shape}")
    lc = _labels(capsule_labels, seg.shape[0], 0, "capsule_labels")
    bc, br, be = np.zeros((0, 3)), np.zeros((0, 3, 3)), np.zeros((0, 3))
    if boxes is not None:
        bc = as_float_array(boxes[0], "box centres", shape_tail=(3,)).reshape(-1, 3)
        br = as_float_array(boxes[1], "box rotations", shape_tail=(3, 3)).reshape(-1, 3, 3)
        be = as_float_array(boxes[2], "box half extents", shape_tail=(3,)).reshape(-1, 3)
        if not (bc.shape[0] == br.shape[0] == be.shape[0]):
            raise InputError("box centres, rotations and half extents must have the same count")
        if np.any(be <= 0):
            raise InputError("box half extents must be > 0 (m)")
    lb = _labels(box_labels, bc.shape[0], 1000, "box_labels")
    pn, ph = np.zeros((0, 3)), np.zeros(0)
    if planes is not None:
        pn = as_float_array(planes[0], "plane normals", shape_tail=(3,)).reshape(-1, 3)
        ph = as_float_array(planes[1], "plane offsets").reshape(-1)
        if ph.shape[0] != pn.shape[0]:
            raise InputError("plane normals and offsets must have the same count")
    lp = _labels(plane_labels, pn.shape[0], 2000, "plane_labels")
    f = intrinsics
    _render_kernel(
        f.fx, f.fy, f.cx, f.cy,
        np.ascontiguousarray(seg), np.nan_to_num(np.ascontiguousarray(rad), nan=-1.0), lc,
        np.ascontiguousarray(bc), np.ascontiguousarray(br), np.ascontiguousarray(be), lb,
        np.ascontiguousarray(pn), np.ascontiguousarray(ph), lp,
        depth, label,
    )  # fmt: skip
    return depth, label


def _labels(x: ArrayLike | None, n: int, base: int, name: str) -> NDArray[np.int32]:
    if x is None:
        return np.arange(base, base + n, dtype=np.int32)
    arr = np.asarray(x, dtype=np.int32).reshape(-1)
    if arr.shape[0] != n:
        raise InputError(f"{name} must have shape ({n},), got {arr.shape}")
    return arr


@dataclass(frozen=True)
class DepthNoise:
    """Depth-sensor faults applied to a rendered image by :func:`apply_depth_noise`.

    Defaults are a perfect sensor; :meth:`realistic` is a structured-light or
    active-stereo camera (RealSense D4xx / Azure Kinect class) at 2-4 m.

    Attributes
    ----------
    sigma_m : float
        Constant part of the per-pixel Gaussian depth noise (m).
    sigma_per_m2 : float
        Quadratic part: ``sigma(D) = sigma_m + sigma_per_m2 * D^2`` (1/m).
    quantization_m : float
        Depth step (m), 0 for none (1 mm for uint16 millimetre images).
    dropout_fraction : float
        Fraction of pixels that return no depth (0), in [0, 1).
    holes_per_frame : float
        Mean number (Poisson) of round holes (no return) per image.
    hole_radius_px : float
        Radius of those holes (pixels).
    flying_pixel_fraction : float
        Fraction of silhouette pixels (depth jump > ``edge_jump_m`` to a
        4-neighbour) replaced by a value between the near and far side.
    edge_jump_m : float
        Depth jump that makes a silhouette (m).
    max_range_m : float
        No return beyond this depth (m).
    """

    sigma_m: float = 0.0
    sigma_per_m2: float = 0.0
    quantization_m: float = 0.0
    dropout_fraction: float = 0.0
    holes_per_frame: float = 0.0
    hole_radius_px: float = 3.0
    flying_pixel_fraction: float = 0.0
    edge_jump_m: float = 0.1
    max_range_m: float = 8.0

    def __post_init__(self) -> None:
        for name in (
            "sigma_m", "sigma_per_m2", "quantization_m", "holes_per_frame",
            "hole_radius_px", "edge_jump_m",
        ):  # fmt: skip
            require_positive(getattr(self, name), name, allow_zero=True)
        require_positive(self.max_range_m, "max_range_m")
        if not 0.0 <= float(self.dropout_fraction) < 1.0:
            raise InputError(f"dropout_fraction must be in [0, 1), got {self.dropout_fraction!r}")
        if not 0.0 <= float(self.flying_pixel_fraction) <= 1.0:
            raise InputError(
                f"flying_pixel_fraction must be in [0, 1], got {self.flying_pixel_fraction!r}"
            )

    @classmethod
    def realistic(cls) -> DepthNoise:
        """About 1 % of depth at 2-3 m, mm quantisation, dropouts, holes, flying pixels."""
        return cls(
            sigma_m=0.002, sigma_per_m2=0.0012, quantization_m=0.001, dropout_fraction=0.02,
            holes_per_frame=3.0, hole_radius_px=3.0, flying_pixel_fraction=0.5,
        )  # fmt: skip

    @property
    def is_perfect(self) -> bool:
        """True when no noise or fault is configured."""
        return (
            self.sigma_m == 0 and self.sigma_per_m2 == 0 and self.quantization_m == 0
            and self.dropout_fraction == 0 and self.holes_per_frame == 0
            and self.flying_pixel_fraction == 0
        )  # fmt: skip


def apply_depth_noise(
    depth: ArrayLike, noise: DepthNoise, rng: np.random.Generator | None = None
) -> NDArray[np.float64]:
    """A sensor image from a noise-free render.

    Parameters
    ----------
    depth : (H, W) array
        Planar depth (m), ``inf`` or 0 where nothing is hit.
    noise : DepthNoise
    rng : numpy.random.Generator
        Required unless ``noise`` is perfect.

    Returns
    -------
    (H, W) array: depth in metres, **0 = no return** (like a real sensor).
    """
    d = np.array(depth, dtype=np.float64)
    if d.ndim != 2:
        raise InputError(f"depth must have shape (H, W), got {d.shape}")
    d[~np.isfinite(d) | (d <= 0) | (d > noise.max_range_m)] = np.inf
    if noise.is_perfect:
        d[~np.isfinite(d)] = 0.0
        return d
    if rng is None:
        raise InputError("apply_depth_noise needs rng (a numpy Generator) for a noisy sensor")
    h, w = d.shape
    if noise.flying_pixel_fraction > 0:
        d = _flying_pixels(d, noise, rng)
    fin = np.isfinite(d)
    if noise.sigma_m > 0 or noise.sigma_per_m2 > 0:
        sig = noise.sigma_m + noise.sigma_per_m2 * np.where(fin, d, 0.0) ** 2
        d = np.where(fin, d + sig * rng.standard_normal(d.shape), d)
    if noise.quantization_m > 0:
        d = np.where(fin, np.round(d / noise.quantization_m) * noise.quantization_m, d)
    if noise.dropout_fraction > 0:
        d[rng.random(d.shape) < noise.dropout_fraction] = np.inf
    if noise.holes_per_frame > 0:
        n = int(rng.poisson(noise.holes_per_frame))
        if n:
            vv, uu = np.mgrid[0:h, 0:w]
            for cu, cv in zip(rng.uniform(0, w, n), rng.uniform(0, h, n), strict=True):
                d[(uu - cu) ** 2 + (vv - cv) ** 2 <= noise.hole_radius_px**2] = np.inf
    d[~np.isfinite(d) | (d <= 0) | (d > noise.max_range_m)] = 0.0
    return d


def _flying_pixels(d: NDArray, noise: DepthNoise, rng: np.random.Generator) -> NDArray:
    """Replace silhouette pixels by mixtures of the near and far side."""
    far = np.where(np.isfinite(d), d, noise.max_range_m)
    pad = np.pad(far, 1, mode="edge")
    nb = np.stack([pad[:-2, 1:-1], pad[2:, 1:-1], pad[1:-1, :-2], pad[1:-1, 2:]])
    lo = np.minimum(far, nb.min(axis=0))
    hi = np.maximum(far, nb.max(axis=0))
    edge = (hi - lo) > noise.edge_jump_m
    pick = edge & (rng.random(d.shape) < noise.flying_pixel_fraction)
    mix = rng.uniform(0.1, 0.9, size=d.shape)
    out = d.copy()
    out[pick] = (lo + mix * (hi - lo))[pick]
    return out
