"""Baselines, the Forecast type, imputation of missing joints."""

from __future__ import annotations

import numpy as np
import pytest

from hrc_ompl.errors import InputError
from hrc_ompl.forecast import (
    ConstantAccelerationPredictor,
    ConstantVelocityPredictor,
    EnsemblePredictor,
    Forecast,
    Predictor,
    ZeroVelocityPredictor,
    impute_history,
)
from hrc_ompl.forecast.procedural import add_sensor_noise, stand, walk_by
from hrc_ompl.human import JOINT_INDEX as J

BASELINES = [ZeroVelocityPredictor, ConstantVelocityPredictor, ConstantAccelerationPredictor]


def moving_person(rng, accel=0.0, T=30):
    pose = stand(seed=1).positions[0]
    v = rng.normal(0, 0.05, size=(15, 3))
    a = accel * rng.normal(0, 0.01, size=(15, 3))
    t = np.arange(T + 10, dtype=float)[:, None, None]
    return pose + v * t + 0.5 * a * t**2


@pytest.mark.parametrize("cls", BASELINES)
def test_baselines_follow_the_protocol(cls, rng):
    p = cls()
    assert isinstance(p, Predictor)
    f = p.predict(moving_person(rng)[:30])
    assert isinstance(f, Forecast)
    assert f.mean.shape == (10, 15, 3)
    assert f.spread is None
    batch = p.predict_batch(np.stack([moving_person(rng)[:30]] * 3))
    assert len(batch) == 3


def test_defining_answers(rng):
    cv_path = moving_person(rng)
    f = ConstantVelocityPredictor().predict(cv_path[:30])
    np.testing.assert_allclose(f.mean, cv_path[30:], atol=1e-12)
    f = ZeroVelocityPredictor().predict(cv_path[:30])
    np.testing.assert_allclose(f.mean, np.repeat(cv_path[29:30], 10, axis=0))
    ca_path = moving_person(rng, accel=1.0)
    f = ConstantAccelerationPredictor().predict(ca_path[:30])
    np.testing.assert_allclose(f.mean, ca_path[30:], atol=1e-12)
    # constant velocity is not exact under acceleration
    assert (
        np.abs(ConstantVelocityPredictor().predict(ca_path[:30]).mean - ca_path[30:]).max() > 1e-3
    )


def test_forecast_validation_and_with_current(rng):
    mean = rng.normal(size=(10, 15, 3))
    f = Forecast(mean, spread=np.full((10, 15), 0.1))
    now = rng.normal(size=(15, 3))
    now[3] = np.nan
    stacked = f.with_current(now)
    assert stacked.shape == (11, 15, 3)
    assert np.all(np.isfinite(stacked))
    np.testing.assert_allclose(stacked[0, 3], mean[0, 3])
    assert f.spread_with_current().shape == (11, 15)
    with pytest.raises(InputError, match="spread must have shape"):
        Forecast(mean, spread=np.zeros((9, 15)))
    with pytest.raises(InputError, match="NaN"):
        Forecast(np.full((10, 15, 3), np.nan))


def test_bad_history_shape_is_rejected():
    with pytest.raises(InputError, match=r"\(\.\.\., 15, 3\)"):
        ConstantVelocityPredictor().predict(np.zeros((30, 14, 3)))
    with pytest.raises(InputError, match="mask must have shape"):
        ConstantVelocityPredictor().predict(np.zeros((30, 15, 3)), np.ones((30, 14), bool))


@pytest.mark.parametrize("cls", BASELINES)
def test_masked_history_never_gives_nan(cls):
    clip = add_sensor_noise(walk_by(seed=2), drop_rate=0.3, seed=4)
    h, m = clip.positions[20:50], clip.mask[20:50]
    assert not m.all()
    assert np.isnan(h).any()
    m = m.copy()
    m[-5:, J["RWPS"]] = False  # occluded right now
    m[:, J["LKNE"]] = False  # never seen
    f = cls().predict(h, m)
    assert np.all(np.isfinite(f.mean))


def test_imputation_rules():
    clip = walk_by(seed=5)
    h = clip.positions[10:40].copy()
    truth = h.copy()
    m = np.ones(h.shape[:2], bool)
    m[10:15, J["LWPS"]] = False  # gap: linear interpolation
    m[25:, J["RAEL"]] = False  # trailing: carried with the root
    m[:, J["LKNE"]] = False  # never seen: mirror of the right knee
    h[~m] = np.nan
    out = impute_history(h, m)
    assert np.all(np.isfinite(out))
    np.testing.assert_array_equal(out[m], truth[m])
    lin = truth[9, J["LWPS"]] + (truth[15, J["LWPS"]] - truth[9, J["LWPS"]]) * 3 / 6
    np.testing.assert_allclose(out[12, J["LWPS"]], lin)
    rel = truth[24, J["RAEL"]] - truth[24, J["L3"]]
    np.testing.assert_allclose(out[29, J["RAEL"]], truth[29, J["L3"]] + rel)
    assert np.linalg.norm(out[:, J["LKNE"]] - truth[:, J["LKNE"]], axis=-1).max() < 0.35
    with pytest.raises(InputError, match="no observed joint"):
        impute_history(np.full((30, 15, 3), np.nan))


def test_ensemble_of_baselines_has_spread(rng):
    ens = EnsemblePredictor([ZeroVelocityPredictor(), ConstantVelocityPredictor()])
    path = moving_person(rng)
    f = ens.predict(path[:30])
    assert f.spread.shape == (10, 15)
    assert np.all(f.spread > 0)
    np.testing.assert_allclose(f.mean, 0.5 * (path[30:] + np.repeat(path[29:30], 10, 0)))
    # spread grows with the horizon as the members disagree more
    assert np.all(np.diff(f.spread.mean(axis=1)) > 0)
