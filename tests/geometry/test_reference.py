"""The plain-numpy reference kernels against dense sampling and known answers."""

from __future__ import annotations

import numpy as np
import pytest
from geometry_cases import (
    brute_force_distance,
    points3,
    random_batch,
    random_rotation,
    segment_pairs,
)
from hypothesis import given, settings

from hrc_ompl.errors import InputError
from hrc_ompl.geometry import reference as R

PROPERTY = settings(max_examples=150, deadline=None)


@PROPERTY
@given(segment_pairs())
def test_segment_distance_matches_dense_sampling(case):
    kind, (p0, p1, q0, q1) = case
    dist, s, t = R.segment_segment_closest(p0, p1, q0, q1)
    brute, tol = brute_force_distance(p0, p1, q0, q1)
    assert np.isfinite(dist), kind
    assert dist <= brute + 1e-12, f"{kind}: {dist} above a sampled pair {brute}"
    assert dist >= brute - tol - 1e-12, f"{kind}: {dist} below sampled min {brute} - {tol}"
    assert 0.0 <= s <= 1.0, kind
    assert 0.0 <= t <= 1.0, kind
    gap = (p0 + s * (p1 - p0)) - (q0 + t * (q1 - q0))
    np.testing.assert_allclose(np.linalg.norm(gap), dist, atol=1e-12, err_msg=kind)
    if kind == "crossing":
        assert dist <= 1e-12


@PROPERTY
@given(points3, points3, points3)
def test_point_segment_matches_dense_sampling(p, a, b):
    p, a, b = (np.asarray(x) for x in (p, a, b))
    dist, t = R.point_segment_closest(p, a, b)
    samples = a + np.linspace(0, 1, 2001)[:, None] * (b - a)
    brute = np.linalg.norm(samples - p, axis=1).min()
    tol = np.linalg.norm(b - a) / 4000
    assert brute - tol - 1e-12 <= dist <= brute + 1e-12
    np.testing.assert_allclose(np.linalg.norm(a + t * (b - a) - p), dist, atol=1e-12)
    # A point-segment distance is a segment-segment distance with a point.
    np.testing.assert_allclose(R.segment_segment_distance(p, p, a, b), dist, atol=1e-12)


@pytest.mark.parametrize(
    ("p0", "p1", "q0", "q1", "expected"),
    [
        # skew lines crossing above each other
        ([0, 0, 0], [1, 0, 0], [0.5, -1, 1], [0.5, 1, 1], 1.0),
        # parallel, overlapping in x, 2 apart
        ([0, 0, 0], [2, 0, 0], [1, 2, 0], [3, 2, 0], 2.0),
        # anti-parallel, disjoint in x: closest endpoints (2,0,0)-(3,1,0)
        ([0, 0, 0], [2, 0, 0], [5, 1, 0], [3, 1, 0], np.sqrt(2.0)),
        # collinear, overlapping
        ([0, 0, 0], [2, 0, 0], [1, 0, 0], [3, 0, 0], 0.0),
        # collinear with a gap of 0.5
        ([0, 0, 0], [1, 0, 0], [1.5, 0, 0], [3, 0, 0], 0.5),
        # crossing in a plane
        ([-1, 0, 0], [1, 0, 0], [0, -1, 0], [0, 1, 0], 0.0),
        # touching at an endpoint (T shape)
        ([0, 0, 0], [1, 0, 0], [0.5, 0, 0], [0.5, 1, 0], 0.0),
        # two points
        ([0, 0, 0], [0, 0, 0], [3, 4, 0], [3, 4, 0], 5.0),
        # a point against a segment, beyond its end
        ([0, 0, 0], [0, 0, 0], [3, 4, 0], [6, 8, 0], 5.0),
    ],
)
def test_known_distances(p0, p1, q0, q1, expected):
    assert R.segment_segment_distance(p0, p1, q0, q1) == pytest.approx(expected, abs=1e-12)
    assert R.segment_segment_distance(q0, q1, p0, p1) == pytest.approx(expected, abs=1e-12)


def test_symmetric_and_orientation_free(rng):
    p0, p1, q0, q1 = random_batch(rng, 400)
    d = R.segment_segment_distance(p0, p1, q0, q1)
    np.testing.assert_allclose(R.segment_segment_distance(q0, q1, p0, p1), d, atol=1e-12)
    np.testing.assert_allclose(R.segment_segment_distance(p1, p0, q1, q0), d, atol=1e-12)


def test_rigid_motion_invariance(rng):
    p0, p1, q0, q1 = random_batch(rng, 400)
    d = R.segment_segment_distance(p0, p1, q0, q1)
    rot, shift = random_rotation(rng), rng.uniform(-50, 50, 3)
    moved = [x @ rot.T + shift for x in (p0, p1, q0, q1)]
    np.testing.assert_allclose(R.segment_segment_distance(*moved), d, atol=1e-9)


def test_capsule_distance_is_segment_distance_minus_radii(rng):
    p0, p1, q0, q1 = random_batch(rng, 200)
    ra, rb = rng.uniform(0, 0.3, 200), rng.uniform(0, 0.3, 200)
    d = R.segment_segment_distance(p0, p1, q0, q1)
    np.testing.assert_allclose(R.capsule_distance(p0, p1, ra, q0, q1, rb), d - ra - rb)
    # scalar radii broadcast; overlap gives a negative value (the depth)
    assert R.capsule_distance([0, 0, 0], [1, 0, 0], 0.2, [0, 0.3, 0], [1, 0.3, 0], 0.2) == (
        pytest.approx(-0.1)
    )


def test_broadcasting_over_leading_axes(rng):
    a = rng.uniform(-1, 1, (5, 1, 2, 3))
    b = rng.uniform(-1, 1, (1, 4, 2, 3))
    d = R.segment_segment_distance(a[..., 0, :], a[..., 1, :], b[..., 0, :], b[..., 1, :])
    assert d.shape == (5, 4)
    loop = [
        [
            R.segment_segment_distance(a[i, 0, 0], a[i, 0, 1], b[0, j, 0], b[0, j, 1])
            for j in range(4)
        ]
        for i in range(5)
    ]
    np.testing.assert_allclose(d, loop, atol=1e-15)
    assert np.ndim(R.point_segment_distance([0, 0, 1], [0, 0, 0], [1, 0, 0])) == 0


def test_no_nan_on_extreme_but_finite_input():
    tiny = 1e-20
    cases = [
        ([0, 0, 0], [tiny, 0, 0], [0, 1, 0], [tiny, 1, 0]),  # tiny parallel segments
        ([1e6, 1e6, 1e6], [1e6 + 1, 1e6, 1e6], [1e6, 1e6 + 1, 1e6], [1e6 + 1, 1e6 + 1, 1e6 + 1e-9]),
        ([0, 0, 0], [1, 0, 0], [0, 1e-300, 0], [1, 1e-300, 0]),
        ([0, 0, 0], [1, 0, 0], [0.5, 0, 0], [0.5, 0, 1e-310]),
    ]
    for p0, p1, q0, q1 in cases:
        dist, s, t = R.segment_segment_closest(p0, p1, q0, q1)
        assert np.isfinite([dist, s, t]).all(), (p0, p1, q0, q1)
        brute, tol = brute_force_distance(p0, p1, q0, q1)
        assert abs(dist - brute) <= tol + 1e-9


@pytest.mark.parametrize(
    ("args", "match"),
    [
        (([0, 0], [1, 0, 0], [0, 1, 0], [1, 1, 0]), r"p0 must have shape \(\.\.\., 3\)"),
        (([0, 0, 0], [1, 0, 0], [0, 1, 0], [[1, 1, 0, 0]]), r"q1 must have shape"),
        (([0, 0, 0], [1, 0, np.nan], [0, 1, 0], [1, 1, 0]), r"p1 contains 1 NaN"),
        (([0, 0, 0], [1, 0, 0], [0, np.inf, 0], [1, 1, 0]), r"q0 contains 1 NaN/inf"),
        ((np.zeros((2, 3)), np.zeros((3, 3)), np.zeros(3), np.zeros(3)), r"p0 \(2,\), p1 \(3,\)"),
        ((["a", 0, 0], [1, 0, 0], [0, 1, 0], [1, 1, 0]), r"p0 must be numeric"),
        (([0, 0, 0], [1, 0, 0], [0, 1, 0], [1, 2e60, 0]), r"q1 has coordinates beyond"),
    ],
)
def test_bad_input_names_the_argument(args, match):
    with pytest.raises(InputError, match=match):
        R.segment_segment_distance(*args)


def test_bad_capsule_radius():
    with pytest.raises(InputError, match="rb must be >= 0"):
        R.capsule_distance([0, 0, 0], [1, 0, 0], 0.1, [0, 1, 0], [1, 1, 0], -0.1)
    with pytest.raises(InputError, match="ra contains"):
        R.capsule_distance([0, 0, 0], [1, 0, 0], np.nan, [0, 1, 0], [1, 1, 0], 0.1)
    with pytest.raises(InputError, match="ra"):
        R.capsule_distance(
            np.zeros((4, 3)), np.ones((4, 3)), np.ones(5), np.zeros(3), np.ones(3), 0
        )
    with pytest.raises(InputError, match="a must have shape"):
        R.point_segment_distance([0, 0, 0], [0, 0], [1, 0, 0])
