"""The numba kernels (``hrc_ompl.geometry``) against the reference and dense sampling."""

from __future__ import annotations

import multiprocessing as mp

import numpy as np
import pytest
from geometry_cases import brute_force_distance, random_batch, random_rotation, segment_pairs
from hypothesis import given, settings

import hrc_ompl.geometry as G
from hrc_ompl.errors import InputError
from hrc_ompl.geometry import fast
from hrc_ompl.geometry import reference as R

ATOL = 1e-9


def _segs(p0, p1):
    return np.stack([p0, p1], axis=1)


@settings(max_examples=150, deadline=None)
@given(segment_pairs())
def test_matches_dense_sampling(case):
    kind, (p0, p1, q0, q1) = case
    dist, s, t = G.segment_segment_closest(p0, p1, q0, q1)
    brute, tol = brute_force_distance(p0, p1, q0, q1)
    assert brute - tol - 1e-12 <= dist <= brute + 1e-12, kind
    assert 0.0 <= s <= 1.0, kind
    assert 0.0 <= t <= 1.0, kind
    gap = (p0 + s * (p1 - p0)) - (q0 + t * (q1 - q0))
    np.testing.assert_allclose(np.linalg.norm(gap), dist, atol=1e-12, err_msg=kind)
    assert G.segment_segment_distance(p0, p1, q0, q1) == dist


def test_matches_reference_on_mixed_batches(rng):
    for scale in (1.0, 1e-3, 100.0):
        p0, p1, q0, q1 = random_batch(rng, 3000, scale)
        d_ref = R.segment_segment_distance(p0, p1, q0, q1)
        dist, s, t = G.segment_segment_closest(p0, p1, q0, q1)
        np.testing.assert_allclose(dist, d_ref, rtol=0, atol=ATOL * scale)
        # (s, t) need not equal the reference's where the pair is not unique,
        # but they must lie on the segments and realise the distance.
        assert ((s >= 0) & (s <= 1) & (t >= 0) & (t <= 1)).all()
        gap = p0 + s[:, None] * (p1 - p0) - q0 - t[:, None] * (q1 - q0)
        np.testing.assert_allclose(np.linalg.norm(gap, axis=1), dist, atol=1e-12 * scale)
        np.testing.assert_allclose(
            G.point_segment_distance(p0, q0, q1), R.point_segment_distance(p0, q0, q1), atol=ATOL
        )


def test_nearly_parallel_segments_stay_accurate(rng):
    # Crossing segments at tiny angles: the distance is 0 and the kernel must
    # see it even where the textbook (ae - b^2) denominator is pure rounding.
    angles = 10.0 ** -np.arange(1, 13)
    p0 = np.zeros((angles.size, 3))
    p1 = np.tile([1.0, 0.0, 0.0], (angles.size, 1))
    half = 0.5 * np.stack([np.cos(angles), np.sin(angles), np.zeros_like(angles)], axis=1)
    centre = np.array([0.5, 0.0, 0.0])
    q0, q1 = centre - half, centre + half
    dist = G.segment_segment_distance(p0, p1, q0, q1)
    assert (dist <= 1e-12).all(), dist
    # lifted by 0.1 out of the plane: the distance is exactly the lift
    lift = np.array([0.0, 0.0, 0.1])
    np.testing.assert_allclose(
        G.segment_segment_distance(p0, p1, q0 + lift, q1 + lift), 0.1, atol=1e-12
    )


def test_no_nan_at_the_edges_of_the_accepted_range(rng):
    for scale in (1e-14, 1e55):
        p0, p1, q0, q1 = random_batch(rng, 500, scale)
        dist, s, t = G.segment_segment_closest(p0, p1, q0, q1)
        assert np.isfinite(dist).all(), scale
        assert np.isfinite(s).all(), scale
        assert np.isfinite(t).all(), scale
        d_ref = R.segment_segment_distance(p0, p1, q0, q1)
        # below 1e-15 m a segment counts as a point, hence the 1e-14 m floor
        np.testing.assert_allclose(dist, d_ref, rtol=1e-9, atol=1e-9 * scale + 1e-14)


def test_symmetry_and_rigid_motion(rng):
    A = rng.uniform(-1, 1, (60, 2, 3))
    B = rng.uniform(-1, 1, (40, 2, 3))
    d = G.segment_segment_distance_matrix(A, B)
    np.testing.assert_allclose(G.segment_segment_distance_matrix(B, A), d.T, atol=1e-12)
    np.testing.assert_allclose(G.segment_segment_distance_matrix(A[:, ::-1], B), d, atol=1e-12)
    rot, shift = random_rotation(rng), rng.uniform(-20, 20, 3)
    d_moved = G.segment_segment_distance_matrix(A @ rot.T + shift, B @ rot.T + shift)
    np.testing.assert_allclose(d_moved, d, atol=ATOL)


def test_matrix_forms_match_reference(rng):
    p0, p1, q0, q1 = random_batch(rng, 300)
    A, B = _segs(p0, p1)[:120], _segs(q0, q1)[:70]
    ra, rb = rng.uniform(0, 0.2, 120), rng.uniform(0, 0.2, 70)
    d_ref = R.segment_segment_distance(A[:, None, 0], A[:, None, 1], B[None, :, 0], B[None, :, 1])
    d = G.segment_segment_distance_matrix(A, B)
    assert d.shape == (120, 70)
    np.testing.assert_allclose(d, d_ref, atol=ATOL)
    caps = G.capsule_distance_matrix(A, ra, B, rb)
    np.testing.assert_allclose(caps, d_ref - ra[:, None] - rb[None, :], atol=ATOL)
    np.testing.assert_allclose(G.capsule_distance_matrix(A, 0.1, B, 0.05), d - 0.15, atol=1e-15)
    # flat pairs and the broadcasting form agree too
    P, Q = _segs(p0, p1), _segs(q0, q1)
    np.testing.assert_allclose(
        G.segment_segment_distance_pairs(P, Q),
        R.segment_segment_distance(p0, p1, q0, q1),
        atol=ATOL,
    )
    d_bc = G.segment_segment_distance(A[:, None, 0], A[:, None, 1], B[None, :, 0], B[None, :, 1])
    np.testing.assert_array_equal(d_bc, d)


def test_matrix_keeps_leading_axes(rng):
    # robot capsules (B, L, 2, 3) against human capsules (H+1, K, 2, 3)
    rob, hum = rng.uniform(-1, 1, (5, 7, 2, 3)), rng.uniform(-1, 1, (3, 4, 2, 3))
    r_rob, r_hum = rng.uniform(0, 0.1, (5, 7)), rng.uniform(0, 0.1, (3, 4))
    flat = G.capsule_distance_matrix(
        rob.reshape(-1, 2, 3), r_rob.ravel(), hum.reshape(-1, 2, 3), r_hum.ravel()
    )
    caps = G.capsule_distance_matrix(rob, r_rob, hum, r_hum)
    assert caps.shape == (5, 7, 3, 4)
    np.testing.assert_array_equal(caps.reshape(35, 12), flat)
    assert G.segment_segment_distance_matrix(rob, hum[0]).shape == (5, 7, 4)
    pairs = G.segment_segment_distance_pairs(rob, rob[::-1])
    assert pairs.shape == (5, 7)
    with pytest.raises(InputError, match=r"rb must have shape \(3, 4\)"):
        G.capsule_distance_matrix(rob, r_rob, hum, r_hum.ravel())


def test_capsule_distance_is_segment_distance_minus_radii(rng):
    p0, p1, q0, q1 = random_batch(rng, 500)
    ra, rb = rng.uniform(0, 0.3, 500), rng.uniform(0, 0.3, 500)
    d = G.segment_segment_distance(p0, p1, q0, q1)
    np.testing.assert_allclose(G.capsule_distance(p0, p1, ra, q0, q1, rb), d - ra - rb, atol=1e-15)
    np.testing.assert_allclose(
        G.capsule_distance(p0, p1, ra, q0, q1, rb),
        R.capsule_distance(p0, p1, ra, q0, q1, rb),
        atol=ATOL,
    )


def test_threads_give_identical_results(rng):
    A = rng.uniform(-1, 1, (2000, 2, 3))
    B = rng.uniform(-1, 1, (165, 2, 3))
    ra, rb = rng.uniform(0, 0.1, 2000), rng.uniform(0, 0.1, 165)
    serial = G.capsule_distance_matrix(A, ra, B, rb, parallel=False)
    threaded = G.capsule_distance_matrix(A, ra, B, rb, parallel=True)
    np.testing.assert_array_equal(threaded, serial)


def _child_matrix(queue, A, B):
    queue.put(float(G.segment_segment_distance_matrix(A, B, parallel=True).sum()))


def test_forked_child_falls_back_to_serial(rng):
    # GNU OpenMP aborts a forked child that launches threads; the kernel must not.
    A, B = rng.uniform(-1, 1, (500, 2, 3)), rng.uniform(-1, 1, (50, 2, 3))
    expected = float(G.segment_segment_distance_matrix(A, B, parallel=True).sum())
    ctx = mp.get_context("fork")
    queue = ctx.Queue()
    proc = ctx.Process(target=_child_matrix, args=(queue, A, B))
    proc.start()
    proc.join(60)
    assert proc.exitcode == 0, f"forked child died (exit code {proc.exitcode})"
    assert queue.get(timeout=5) == expected


def test_empty_and_single_inputs():
    assert G.segment_segment_distance_matrix(np.zeros((0, 2, 3)), np.ones((4, 2, 3))).shape == (
        0,
        4,
    )
    assert G.segment_segment_distance_pairs(np.zeros((0, 2, 3)), np.zeros((0, 2, 3))).shape == (0,)
    d = G.segment_segment_distance([0, 0, 0], [1, 0, 0], [0.5, -1, 1], [0.5, 1, 1])
    assert np.ndim(d) == 0
    assert d == pytest.approx(1.0)


Z = np.zeros
SEG4, SEG2 = np.zeros((4, 2, 3)), np.zeros((2, 2, 3))
O3, Z3 = [1.0, 0.0, 0.0], [0.0, 0.0, 0.0]
BAD_CALLS = {
    "A not (N,2,3)": (G.segment_segment_distance_matrix, (Z((4, 3)), SEG2), r"A must have shape"),
    "B not (N,2,3)": (
        G.segment_segment_distance_matrix,
        (SEG4, Z((2, 3, 3))),
        r"B must have shape",
    ),
    "NaN in B": (
        G.segment_segment_distance_matrix,
        (SEG2, np.full((1, 2, 3), np.nan)),
        "B contains 6",
    ),
    "ra length": (
        G.capsule_distance_matrix,
        (SEG4, np.ones(3), SEG2, 0.1),
        r"ra must have shape \(4,\)",
    ),
    "negative rb": (G.capsule_distance_matrix, (SEG4, 0.1, SEG2, -1.0), "rb must be >= 0"),
    "pairs N": (G.segment_segment_distance_pairs, (SEG4, Z((3, 2, 3))), "same number of segments"),
    "q0 not (...,3)": (G.segment_segment_distance, (Z3, O3, [0, 1], O3), "q0 must have shape"),
    "NaN in p": (G.point_segment_distance, ([np.nan, 0, 0], Z3, O3), "p contains 1 NaN"),
    "ra shape": (G.capsule_distance, (Z((2, 3)), Z((2, 3)), np.ones(3), Z3, O3, 0.0), "ra"),
    "bench n": (G.benchmark_segseg, (0, 1), "n_pairs"),
}


@pytest.mark.parametrize("case", BAD_CALLS.values(), ids=BAD_CALLS.keys())
def test_bad_input_names_the_argument(case):
    func, args, match = case
    with pytest.raises(InputError, match=match):
        func(*args)


def test_benchmark_reports_a_rate():
    rate = fast.benchmark_segseg(n_pairs=20_000, repeats=2)
    assert np.isfinite(rate)
    assert rate > 1e5
