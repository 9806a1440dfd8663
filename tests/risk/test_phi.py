"""Φ, the potential of DESIGN.md: breakpoints, continuity, monotonicity."""

from __future__ import annotations

import numpy as np
import pytest

from hrc_ompl.risk import phi


@pytest.mark.parametrize("d_th", [0.1, 0.45, 1.0])
def test_breakpoints(d_th):
    assert phi(-1e-12, d_th) == 2.0
    assert phi(-5.0, d_th) == 2.0
    assert phi(0.0, d_th) == 1.0
    assert phi(d_th, d_th) == 0.0
    assert phi(d_th * (1 + 1e-12), d_th) == 0.0
    assert phi(10.0, d_th) == 0.0
    assert phi(0.5 * d_th, d_th) == pytest.approx(np.cos(np.pi / 4))
    assert phi(1e-9, d_th) == pytest.approx(1.0, abs=1e-8)
    assert phi(d_th * (1 - 1e-9), d_th) == pytest.approx(0.0, abs=1e-8)


def test_continuous_on_the_closed_interval_and_monotone():
    d_th = 0.4
    d = np.linspace(-0.2, 0.8, 200_001)
    v = phi(d, d_th)
    assert np.all(np.diff(v) <= 0.0)  # non-increasing everywhere (2 -> 1 jump included)
    pos = d >= 0
    # continuity on [0, inf): no jump larger than the slope bound times the step
    step = d[1] - d[0]
    assert np.max(np.abs(np.diff(v[pos]))) <= np.pi / (2 * d_th) * step + 1e-12
    assert np.all(np.diff(v[(d > 0) & (d < d_th)]) < 0.0)  # strictly inside the band


def test_vectorised_and_nan_is_never_safe():
    v = phi(np.array([[-1.0, 0.0], [np.nan, 2.0]]), 0.5)
    assert v.shape == (2, 2)
    assert np.isnan(v[1, 0])


@pytest.mark.parametrize("bad", [0.0, -0.1, np.nan, np.inf])
def test_bad_threshold(bad):
    with pytest.raises(ValueError, match="d_th"):
        phi(0.1, bad)
