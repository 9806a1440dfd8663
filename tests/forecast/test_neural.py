"""CNN-BiLSTM predictor: shipped model, checkpoints, short/masked histories, training."""

from __future__ import annotations

import logging

import numpy as np
import pytest

from hrc_ompl.errors import InputError, ModelFileError
from hrc_ompl.forecast.data import make_windows
from hrc_ompl.forecast.procedural import add_sensor_noise, procedural_dataset, walk_by
from hrc_ompl.human import bone_lengths

torch = pytest.importorskip("torch")

from hrc_ompl.forecast import load_default_predictor  # noqa: E402
from hrc_ompl.forecast.model import Ensemble, ModelConfig  # noqa: E402
from hrc_ompl.forecast.neural import Calibration, CnnBiLstmPredictor, fit_calibration  # noqa: E402
from hrc_ompl.forecast.training import TrainConfig, train  # noqa: E402

TINY = ModelConfig(conv_channels=8, hidden=8, decoder=16)


@pytest.fixture(scope="module")
def shipped():
    return load_default_predictor()


@pytest.fixture(scope="module")
def tiny_sets():
    clips = procedural_dataset(6, duration_s=8.0, seed=11)
    return make_windows(clips[:5], stride=2), make_windows(clips[5:], stride=2)


def test_shipped_model_loads_and_predicts_finite(shipped):
    h = walk_by(seed=0).positions[10:40]
    f = shipped.predict(h)
    assert f.mean.shape == (10, 15, 3)
    assert f.spread.shape == (10, 15)
    assert np.all(np.isfinite(f.mean))
    assert np.all(f.spread > 0)
    # rebuilt from the root with the observed person's bone lengths
    np.testing.assert_allclose(bone_lengths(f.mean), np.broadcast_to(
        np.median(bone_lengths(h), axis=0), (10, 14)), atol=1e-6)  # fmt: skip
    # spread grows with the horizon on average
    assert f.spread[-1].mean() > f.spread[0].mean()
    assert shipped.meta.get("command", "").startswith("hrc-ompl train")


def test_shipped_model_beats_constant_velocity_on_a_walk(shipped):
    clip = walk_by((3, -3), (0, 3), speed_mps=1.3, seed=4)
    ws = make_windows([clip])
    mean, _ = shipped.predict_with_sigma(ws.histories)
    h = ws.histories
    cv = h[:, -1:] + np.arange(1, 11)[None, :, None, None] * (h[:, -1] - h[:, -2])[:, None]
    err = lambda p: np.linalg.norm(p[:, -1] - ws.futures[:, -1], axis=-1).mean()  # noqa: E731
    assert err(mean) < err(cv)


def test_short_history_falls_back_or_raises(shipped, caplog):
    h = walk_by(seed=0).positions[10:22]
    with caplog.at_level(logging.WARNING, logger="hrc_ompl.forecast.neural"):
        f = shipped.predict(h)
    assert "falling back" in caplog.text
    assert f.mean.shape == (10, 15, 3)
    np.testing.assert_allclose(f.mean[0], 2 * h[-1] - h[-2])  # constant velocity
    strict = CnnBiLstmPredictor(shipped.model, calibration=shipped.calibration, strict=True)
    with pytest.raises(InputError, match="needs 30"):
        strict.predict(h)


def test_masked_history_never_nan(shipped):
    clip = add_sensor_noise(walk_by(seed=1), noise_m=0.005, drop_rate=0.35, seed=2)
    h, m = clip.positions[5:35], clip.mask[5:35]
    assert np.isnan(h).any()
    fs = shipped.predict_batch(np.stack([h, h]), np.stack([m, m]))
    for f in fs:
        assert np.all(np.isfinite(f.mean))
        assert np.all(np.isfinite(f.spread))
    m2 = m.copy()
    m2[:, :7] = False  # the whole upper body hidden for 3 s
    assert np.all(np.isfinite(shipped.predict(h, m2).mean))


def test_longer_history_uses_the_last_frames(shipped):
    h = walk_by(seed=0).positions[:60]
    np.testing.assert_allclose(shipped.predict(h).mean, shipped.predict(h[-30:]).mean)


def test_checkpoint_round_trip_and_errors(tmp_path):
    torch.manual_seed(0)
    weights = tuple((1.0, 0.5, 0.1, 0.2) for _ in range(10))
    cal = Calibration(tuple(np.linspace(0.5, 1, 10)), weights)
    pred = CnnBiLstmPredictor(Ensemble(TINY, members=2), calibration=cal)
    h = walk_by(seed=0).positions[:30]
    path = pred.save(tmp_path / "m.pt", meta={"note": "tiny"})
    back = CnnBiLstmPredictor.load(path)
    np.testing.assert_allclose(back.predict(h).mean, pred.predict(h).mean, atol=1e-12)
    assert back.calibration == pred.calibration
    assert back.meta["note"] == "tiny"
    assert back.name == "cnn_bilstm_x2"
    (tmp_path / "junk.pt").write_bytes(b"not a checkpoint")
    with pytest.raises(ModelFileError, match="junk.pt"):
        CnnBiLstmPredictor.load(tmp_path / "junk.pt")
    torch.save({"format": "something else"}, tmp_path / "other.pt")
    with pytest.raises(ModelFileError, match="not an hrc-ompl forecaster"):
        CnnBiLstmPredictor.load(tmp_path / "other.pt")
    with pytest.raises(ModelFileError, match="not found"):
        CnnBiLstmPredictor.load(tmp_path / "missing.pt")


def test_short_training_lowers_the_loss(tiny_sets):
    tr, va = tiny_sets
    cfg = TrainConfig(members=1, epochs=3, batch_size=64, lr=5e-3, seed=0, calibrate=False)
    pred, hist = train(tr, va, config=cfg, model_config=TINY, progress=False)
    rec = hist["members"][0]["epochs"]
    assert rec[-1]["train"] < rec[0]["train"]
    assert hist["members"][0]["best_val"] <= rec[0]["val"]
    # calibration on two "domains" (a coarse grid keeps the test fast)
    half = len(va) // 2
    domains = {"a": va.subset(np.arange(half)), "b": va.subset(np.arange(half, len(va)))}
    cal = fit_calibration(pred, domains, grid=(0.0, 1.0))
    assert len(cal.blend) == 10
    pred.calibration = cal
    mean, spread = pred.predict_with_spread(va.histories)
    err = np.linalg.norm(mean - va.futures, axis=-1)
    cov = (err <= 2 * spread).mean(axis=(0, 2))
    assert np.all(np.abs(cov - 0.92) < 0.06), cov
    f = pred.predict(va.histories[0])
    assert np.all(np.isfinite(f.mean))
    assert f.spread is not None


def test_training_is_reproducible(tiny_sets):
    tr, va = tiny_sets
    cfg = TrainConfig(members=1, epochs=1, batch_size=64, seed=3, calibrate=False)
    a, _ = train(tr, va, config=cfg, model_config=TINY, progress=False)
    b, _ = train(tr, va, config=cfg, model_config=TINY, progress=False)
    np.testing.assert_array_equal(a.predict(va.histories[0]).mean, b.predict(va.histories[0]).mean)
