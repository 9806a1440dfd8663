"""Shared cases for the geometry tests: a dense-sampling reference and generators.

Not a test module (no ``test_`` prefix); the test files import it by name,
pytest puts this folder on ``sys.path``.
"""

from __future__ import annotations

import numpy as np
from hypothesis import strategies as st

#: Samples per segment in :func:`brute_force_distance`.
N_SAMPLES = 201

KINDS = ("generic", "p_point", "q_point", "both_points", "parallel", "collinear", "crossing")


def brute_force_distance(p0, p1, q0, q1, n: int = N_SAMPLES) -> tuple[float, float]:
    """Minimum over ``n x n`` sample pairs, and its error bound.

    Every sample pair is a pair of points on the segments, so the sampled
    minimum is >= the true distance; the true closest pair is within half a
    sampling step of a sample on each segment, so the sampled minimum exceeds
    the truth by at most ``(|d1| + |d2|) / (2 (n - 1))``.
    """
    p0, p1, q0, q1 = (np.asarray(x, dtype=float) for x in (p0, p1, q0, q1))
    u = np.linspace(0.0, 1.0, n)[:, None]
    P = p0 + u * (p1 - p0)
    Q = q0 + u * (q1 - q0)
    d = np.sqrt(((P[:, None, :] - Q[None, :, :]) ** 2).sum(-1)).min()
    tol = (np.linalg.norm(p1 - p0) + np.linalg.norm(q1 - q0)) / (2 * (n - 1))
    return float(d), float(tol)


def make_case(kind: str, p0, p1, q0, q1, u: float, v: float, k: float):
    """Turn free endpoints into a segment pair of the given kind.

    ``u, v`` in [0, 1] pick points along segments, ``k`` in [-2, 2] scales a
    direction (negative gives anti-parallel segments).
    """
    p0, p1, q0, q1 = (np.asarray(x, dtype=float) for x in (p0, p1, q0, q1))
    d1 = p1 - p0
    if kind == "p_point":
        p1 = p0.copy()
    elif kind == "q_point":
        q1 = q0.copy()
    elif kind == "both_points":
        p1, q1 = p0.copy(), q0.copy()
    elif kind == "parallel":
        q1 = q0 + k * d1
    elif kind == "collinear":
        q0, q1 = p0 + (2 * u - 0.5) * d1, p0 + (2 * u - 0.5 + k) * d1
    elif kind == "crossing":
        x = p0 + u * d1  # a point of P; Q passes through it
        d2 = q1 - q0
        q0, q1 = x - v * d2, x + (1 - v) * d2
    return p0, p1, q0, q1


coords = st.floats(-2.0, 2.0, allow_nan=False, allow_infinity=False)
points3 = st.tuples(coords, coords, coords)
unit = st.floats(0.0, 1.0)


@st.composite
def segment_pairs(draw):
    """A segment pair (p0, p1, q0, q1) and its kind, degenerate kinds included."""
    kind = draw(st.sampled_from(KINDS))
    ends = [draw(points3) for _ in range(4)]
    k = draw(st.floats(-2.0, 2.0))
    return kind, make_case(kind, *ends, draw(unit), draw(unit), k)


def random_batch(rng: np.random.Generator, n: int, scale: float = 1.0):
    """``n`` segment pairs ``(n, 3)`` x 4, each of a random kind from :data:`KINDS`."""
    out = np.empty((4, n, 3))
    ends = rng.uniform(-scale, scale, (4, n, 3))
    kinds = rng.integers(0, len(KINDS), n)
    uvk = rng.uniform(0, 1, (n, 3))
    for i in range(n):
        out[:, i] = make_case(KINDS[kinds[i]], *ends[:, i], uvk[i, 0], uvk[i, 1], 4 * uvk[i, 2] - 2)
    return tuple(out)


def random_rotation(rng: np.random.Generator) -> np.ndarray:
    """A uniformly random 3x3 rotation matrix."""
    q, r = np.linalg.qr(rng.normal(size=(3, 3)))
    q = q * np.sign(np.diag(r))
    if np.linalg.det(q) < 0:
        q[:, 0] = -q[:, 0]
    return q
