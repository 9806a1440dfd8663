"""The torch kernels against the reference and dense sampling."""

from __future__ import annotations

import numpy as np
import pytest
import torch
from geometry_cases import brute_force_distance, random_batch, random_rotation, segment_pairs
from hypothesis import given, settings

from hrc_ompl.errors import InputError
from hrc_ompl.geometry import reference as R
from hrc_ompl.geometry import torch_kernels as T

ATOL = 1e-9


def _t(*xs):
    return [torch.from_numpy(np.asarray(x, dtype=np.float64)) for x in xs]


@settings(max_examples=80, deadline=None)
@given(segment_pairs())
def test_matches_dense_sampling(case):
    kind, ends = case
    dist, s, t = T.segment_segment_closest(*_t(*ends))
    brute, tol = brute_force_distance(*ends)
    assert brute - tol - 1e-12 <= float(dist) <= brute + 1e-12, kind
    assert 0.0 <= float(s) <= 1.0, kind
    assert 0.0 <= float(t) <= 1.0, kind


def test_matches_reference_float64(rng):
    p0, p1, q0, q1 = random_batch(rng, 3000)
    dist, s, t = T.segment_segment_closest(*_t(p0, p1, q0, q1))
    assert dist.dtype == torch.float64
    assert dist.shape == (3000,)
    np.testing.assert_allclose(dist.numpy(), R.segment_segment_distance(p0, p1, q0, q1), atol=ATOL)
    gap = p0 + s.numpy()[:, None] * (p1 - p0) - q0 - t.numpy()[:, None] * (q1 - q0)
    np.testing.assert_allclose(np.linalg.norm(gap, axis=1), dist.numpy(), atol=1e-12)
    np.testing.assert_allclose(
        T.point_segment_distance(*_t(p0, q0, q1)).numpy(),
        R.point_segment_distance(p0, q0, q1),
        atol=ATOL,
    )
    ra, rb = rng.uniform(0, 0.2, 3000), rng.uniform(0, 0.2, 3000)
    caps = T.capsule_distance(*_t(p0, p1, ra, q0, q1, rb))
    np.testing.assert_allclose(caps.numpy(), dist.numpy() - ra - rb, atol=1e-15)


def test_array_like_inputs_become_float64():
    d = T.segment_segment_distance([0, 0, 0], [1, 0, 0], [0.5, -1, 1], [0.5, 1, 1])
    assert d.dtype == torch.float64
    assert d.ndim == 0
    assert float(d) == pytest.approx(1.0)


def test_float32_keeps_dtype(rng):
    p0, p1, q0, q1 = random_batch(rng, 500)
    d32 = T.segment_segment_distance(*(x.float() for x in _t(p0, p1, q0, q1)))
    assert d32.dtype == torch.float32
    np.testing.assert_allclose(d32.numpy(), R.segment_segment_distance(p0, p1, q0, q1), atol=1e-5)


def test_broadcasting_matrix_and_symmetry(rng):
    A = rng.uniform(-1, 1, (50, 2, 3))
    B = rng.uniform(-1, 1, (30, 2, 3))
    d_ref = R.segment_segment_distance(A[:, None, 0], A[:, None, 1], B[None, :, 0], B[None, :, 1])
    At, Bt = _t(A, B)
    d = T.segment_segment_distance(At[:, None, 0], At[:, None, 1], Bt[None, :, 0], Bt[None, :, 1])
    assert d.shape == (50, 30)
    np.testing.assert_allclose(d.numpy(), d_ref, atol=ATOL)
    np.testing.assert_allclose(T.segment_segment_distance_matrix(At, Bt).numpy(), d_ref, atol=ATOL)
    np.testing.assert_allclose(
        T.segment_segment_distance_matrix(Bt, At).numpy(), d_ref.T, atol=1e-12
    )
    ra, rb = rng.uniform(0, 0.1, 50), rng.uniform(0, 0.1, 30)
    caps = T.capsule_distance_matrix(At, torch.from_numpy(ra), Bt, torch.from_numpy(rb))
    np.testing.assert_allclose(caps.numpy(), d_ref - ra[:, None] - rb[None, :], atol=ATOL)
    rot, shift = random_rotation(rng), rng.uniform(-10, 10, 3)
    moved = T.segment_segment_distance_matrix(*_t(A @ rot.T + shift, B @ rot.T + shift))
    np.testing.assert_allclose(moved.numpy(), d_ref, atol=ATOL)


def test_matrix_keeps_leading_axes(rng):
    rob, hum = rng.uniform(-1, 1, (5, 7, 2, 3)), rng.uniform(-1, 1, (3, 4, 2, 3))
    r_rob, r_hum = rng.uniform(0, 0.1, (5, 7)), rng.uniform(0, 0.1, (3, 4))
    caps = T.capsule_distance_matrix(*_t(rob, r_rob, hum, r_hum))
    assert caps.shape == (5, 7, 3, 4)
    flat = T.capsule_distance_matrix(
        *_t(rob.reshape(-1, 2, 3), r_rob.ravel(), hum.reshape(-1, 2, 3), r_hum.ravel())
    )
    np.testing.assert_allclose(caps.reshape(35, 12).numpy(), flat.numpy(), atol=1e-15)


def test_gradient_is_the_unit_gap_direction():
    # Away from clamping boundaries d(dist)/d(q0) is the unit vector from P to Q.
    p0, p1 = (
        torch.tensor([0.0, 0, 0], dtype=torch.float64),
        torch.tensor([1.0, 0, 0], dtype=torch.float64),
    )
    q0 = torch.tensor([0.5, -1, 1], dtype=torch.float64, requires_grad=True)
    q1 = torch.tensor([0.5, 1, 1], dtype=torch.float64)
    T.segment_segment_distance(p0, p1, q0, q1).backward()
    np.testing.assert_allclose(q0.grad.numpy(), [0, 0, 0.5], atol=1e-12)


def _z(*shape):
    return torch.zeros(*shape, dtype=torch.float64)


NAN3 = torch.full((3,), float("nan"))
BAD_CALLS = {
    "p0 not (...,3)": (T.segment_segment_distance, (_z(2), _z(3), _z(3), _z(3)), r"p0 must have"),
    "NaN in q0": (T.segment_segment_distance, (_z(3), _z(3), NAN3, _z(3)), "q0 contains 3 NaN"),
    "no broadcast": (T.segment_segment_distance, (_z(2, 3), _z(4, 3), _z(3), _z(3)), "broadcast"),
    "negative ra": (T.capsule_distance, (_z(3), _z(3), -0.1, _z(3), _z(3), 0.0), "ra must be >= 0"),
    "A not (N,2,3)": (T.segment_segment_distance_matrix, (_z(4, 3), _z(2, 2, 3)), "A must have"),
    "ra length": (
        T.capsule_distance_matrix,
        (_z(4, 2, 3), _z(3), _z(2, 2, 3), 0.1),
        r"ra .*\(4,\)",
    ),
    "not numeric": (
        T.point_segment_distance,
        (["x", 0, 0], [0, 0, 0], [1, 0, 0]),
        "p must be numeric",
    ),
}


@pytest.mark.parametrize("case", BAD_CALLS.values(), ids=BAD_CALLS.keys())
def test_bad_input_names_the_argument(case):
    func, args, match = case
    with pytest.raises(InputError, match=match):
        func(*args)


@pytest.mark.gpu
def test_cuda_matches_reference(rng):
    p0, p1, q0, q1 = random_batch(rng, 2000)
    dev = torch.device("cuda")
    dist = T.segment_segment_distance(*(x.to(dev) for x in _t(p0, p1, q0, q1)))
    assert dist.device.type == "cuda"
    np.testing.assert_allclose(
        dist.cpu().numpy(), R.segment_segment_distance(p0, p1, q0, q1), atol=ATOL
    )
