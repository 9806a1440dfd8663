"""10 Hz joint filters: added lag, noise, masked frames, jumps, time order."""

from __future__ import annotations

import numpy as np
import pytest

from hrc_ompl.errors import InputError
from hrc_ompl.human import N_JOINTS
from hrc_ompl.perception import (
    KalmanFilterConfig,
    KalmanJointFilter,
    OneEuroFilterConfig,
    OneEuroJointFilter,
    measure_lag,
)

ALL = np.ones(N_JOINTS, dtype=bool)


def test_kalman_adds_no_lag_on_constant_velocity_and_little_on_a_reach():
    ramp = measure_lag(KalmanJointFilter, motion="ramp", speed_mps=1.5, noise_m=0.0)
    assert abs(ramp.lag_s) <= 0.002
    assert ramp.rms_error_m < 1e-3
    sine = measure_lag(KalmanJointFilter, motion="sine", frequency_hz=1.0, noise_m=0.0)
    assert abs(sine.lag_s) <= 0.01  # 0.3 m at 1 Hz: peak 1.9 m/s, 12 m/s^2
    noisy = measure_lag(KalmanJointFilter, motion="sine", noise_m=0.015, seed=1)
    assert noisy.rms_error_m < noisy.raw_rms_error_m


def test_one_euro_lags_more_but_bounded():
    r = measure_lag(OneEuroJointFilter, motion="ramp", speed_mps=1.0)
    assert 0.005 < r.lag_s < 0.06


def test_missing_joints_stay_missing_unless_coasting():
    f = KalmanJointFilter()
    z = np.zeros((N_JOINTS, 3))
    m = ALL.copy()
    f.update(0.0, z, m)
    m[3] = False
    z2 = z.copy()
    z2[3] = np.nan
    out, mask, spread = f.update(0.1, z2, m)
    assert not mask[3]
    assert np.isnan(out[3]).all()
    assert np.isnan(spread[3])
    assert mask[[0, 1, 2, 4]].all()
    coast = KalmanJointFilter(KalmanFilterConfig(max_coast_s=0.25))
    for k in range(5):
        coast.update(0.1 * k, z + [0.1 * k, 0.0, 0.0], ALL)
    out, mask, spread = coast.update(0.5, z2 + [0.5, 0, 0], m)
    assert mask[3]
    assert out[3, 0] == pytest.approx(0.5, abs=0.02)
    assert spread[3] > spread[0]  # a coasted joint is less certain
    for t in (0.6, 0.7, 0.8):
        out, mask, _ = coast.update(t, z2, m)
    assert not mask[3]  # past max_coast_s


def test_a_jump_is_gated_then_accepted_if_it_persists():
    f = KalmanJointFilter(KalmanFilterConfig(reinit_after=3))
    z = np.zeros((N_JOINTS, 3))
    for k in range(5):
        f.update(0.1 * k, z, ALL)
    jump = z.copy()
    jump[5] = [1.0, 0.0, 0.0]  # an ID swap / phantom: 1 m in 0.1 s
    out, mask, _ = f.update(0.5, jump, ALL)
    assert not mask[5]
    assert mask[4]
    out, mask, _ = f.update(0.6, jump, ALL)
    assert not mask[5]
    out, mask, _ = f.update(0.7, jump, ALL)  # third in a row: the person really is there
    assert mask[5]
    assert out[5, 0] == pytest.approx(1.0, abs=0.02)


@pytest.mark.parametrize("make", [KalmanJointFilter, OneEuroJointFilter])
def test_time_order_and_shapes_are_checked(make):
    f = make()
    z = np.zeros((N_JOINTS, 3))
    f.update(1.0, z, ALL)
    with pytest.raises(InputError, match="increase"):
        f.update(1.0, z, ALL)
    with pytest.raises(InputError, match="shape"):
        f.update(2.0, np.zeros((14, 3)), ALL)
    with pytest.raises(InputError, match="finite"):
        f.update(np.nan, z, ALL)
    f.reset()
    out, mask, _ = f.update(0.5, z, ALL)  # after reset any time is fine
    assert mask.all()


def test_nan_marked_observed_is_not_trusted():
    f = KalmanJointFilter()
    z = np.zeros((N_JOINTS, 3))
    z[2] = np.inf
    out, mask, _ = f.update(0.0, z, ALL)
    assert not mask[2]
    assert np.isnan(out[2]).all()


def test_config_validation():
    with pytest.raises(InputError):
        KalmanFilterConfig(measurement_noise_m=0.0)
    with pytest.raises(InputError):
        KalmanFilterConfig(reinit_after=0)
    with pytest.raises(InputError):
        OneEuroFilterConfig(min_cutoff_hz=-1.0)
