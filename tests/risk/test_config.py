"""RiskConfig validation, horizon weights and the surface-sample pattern."""

from __future__ import annotations

import numpy as np
import pytest

from hrc_ompl.errors import InputError
from hrc_ompl.risk import BACKENDS, RiskConfig, default_weights
from hrc_ompl.risk._geom import point_segment_distance
from hrc_ompl.risk.config import surface_samples


def test_defaults():
    cfg = RiskConfig()
    assert cfg.tau == 20.0
    assert cfg.backend == "numba"
    assert cfg.broad_phase
    assert cfg.samples_per_capsule == 2 + cfg.rings_per_capsule * cfg.points_per_ring


def test_default_weights_decrease_and_sum_to_one():
    w = default_weights(11)
    assert w.shape == (11,)
    assert np.all(np.diff(w) < 0)
    assert w.sum() == pytest.approx(1.0)
    np.testing.assert_allclose(w[1:] / w[:-1], 0.8)
    np.testing.assert_allclose(default_weights(3, decay=1.0), 1 / 3)
    np.testing.assert_allclose(RiskConfig().weights_for(11), w)


def test_custom_weights_are_used_as_given():
    cfg = RiskConfig(weights=(1.0, 0.5, 0.0))
    np.testing.assert_array_equal(cfg.weights_for(3), [1.0, 0.5, 0.0])
    with pytest.raises(InputError, match="3 entries but the poses have 11"):
        cfg.weights_for(11)


@pytest.mark.parametrize(
    ("kwargs", "match"),
    [
        ({"tau": 0.0}, "tau"),
        ({"d_th_m": 0.0}, "d_th_m"),
        ({"d_th_m": -0.3}, "d_th_m"),
        ({"weights": ()}, "weights"),
        ({"weights": (1.0, -0.1)}, "weights"),
        ({"weights": (1.0, np.nan)}, "weights"),
        ({"backend": "cuda"}, "backend"),
        ({"samples_per_capsule": 7}, "samples_per_capsule"),
        ({"samples_per_capsule": 2}, "samples_per_capsule"),
        ({"points_per_ring": 0}, "points_per_ring"),
        ({"k_sigma": -1.0}, "k_sigma"),
        ({"weight_decay": 1.5}, "weight_decay"),
        ({"parallel": "yes"}, "parallel"),
    ],
)
def test_validation(kwargs, match):
    with pytest.raises(ValueError, match=match):
        RiskConfig(**kwargs)


def test_backends_listed():
    assert set(BACKENDS) == {"numba", "numpy", "torch", "reference", "numba_v1"}


@pytest.mark.parametrize(("n", "ppr"), [(14, 4), (6, 4), (8, 3), (26, 6)])
def test_samples_lie_on_the_capsule_surfaces(rng, n, ppr):
    cfg = RiskConfig(samples_per_capsule=n, points_per_ring=ppr)
    pattern = cfg.sample_pattern()
    assert pattern.shape == (n, 4)
    segs = rng.normal(size=(5, 3, 2, 3))
    segs[0, 2, 1] = segs[0, 2, 0]  # a degenerate (sphere) capsule
    radii = np.array([0.1, 0.05, 0.07])
    pts = surface_samples(segs, radii, pattern)
    assert pts.shape == (5, 3, n, 3)
    d = point_segment_distance(pts, segs[:, :, None, 0], segs[:, :, None, 1])
    np.testing.assert_allclose(d, np.broadcast_to(radii[None, :, None], d.shape), atol=1e-12)
    # the two cap tips are the extreme points along the axis
    u = segs[:, :, 1] - segs[:, :, 0]
    along = np.einsum("blsk,blk->bls", pts - segs[:, :, None, 0], u)
    assert np.all(along[1:, :, 0] <= along[1:, :, 1:].min(-1) + 1e-12)
