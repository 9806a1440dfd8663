"""Evaluation metrics, calibration, figure, and the eval-forecast CLI."""

from __future__ import annotations

import json

import numpy as np

from hrc_ompl.forecast.base import ConstantVelocityPredictor, Forecast, ZeroVelocityPredictor
from hrc_ompl.forecast.data import make_windows
from hrc_ompl.forecast.evaluate import (
    HORIZONS_MS,
    evaluate,
    evaluate_predictor,
    forecast_figure,
    render_report,
)
from hrc_ompl.forecast.procedural import procedural_dataset


class Oracle:
    """Knows the future (for the test) and claims a fixed spread."""

    name = "oracle"
    horizon = 10
    dt_s = 0.1

    def __init__(self, ws, offset=0.0, spread=0.01):
        self.lookup = {h.tobytes(): f for h, f in zip(ws.histories, ws.futures, strict=True)}
        self.offset, self.spread = offset, spread

    def predict(self, history, mask=None):
        f = self.lookup[np.asarray(history).tobytes()] + self.offset
        return Forecast(f, spread=np.full((10, 15), self.spread))

    def predict_batch(self, histories, masks=None):
        return [self.predict(h) for h in histories]


def windows():
    return make_windows(procedural_dataset(2, duration_s=8.0, seed=5))


def test_mpjpe_and_coverage_are_exact_for_a_known_error():
    ws = windows()
    rep = evaluate_predictor(Oracle(ws, offset=np.array([0.0, 0.03, 0.04]), spread=0.02), ws)
    np.testing.assert_allclose(rep.mpjpe_world_mm, 50.0)
    np.testing.assert_allclose(rep.mpjpe_root_mm, 0.0, atol=1e-9)  # a pure shift
    np.testing.assert_allclose(
        rep.coverage, [[0.0] * 10, [0.0] * 10, [1.0] * 10]
    )  # 5 cm vs 2/4/6 cm
    js = rep.to_json()
    assert set(js["mpjpe_world_mm"]) == {str(ms) for ms in HORIZONS_MS}
    assert js["coverage_2sigma"]["1000"] == 0.0


def test_report_tables_and_figure(tmp_path):
    ws = windows()
    reps = evaluate({"zero": ZeroVelocityPredictor(), "cv": ConstantVelocityPredictor()}, ws)
    assert reps["zero"].mpjpe_world_mm[-1] > reps["zero"].mpjpe_world_mm[0] > 0
    text = render_report(reps, title="t")
    assert "world-frame MPJPE" in text
    assert "LWPS" in text
    png = forecast_figure(ws, {"cv": ConstantVelocityPredictor()}, tmp_path / "f.png", n_examples=2)
    assert png.stat().st_size > 10_000
    assert png.read_bytes()[:4] == b"\x89PNG"


def test_eval_forecast_cli_json(capsys, tmp_path):
    from hrc_ompl.cli.main import main

    rc = main(["eval-forecast", "--set", "procedural", "--n-procedural", "2", "--json",
               "--figure", str(tmp_path / "fig.png")])  # fmt: skip
    assert rc == 0
    out = json.loads(capsys.readouterr().out)
    assert {"zero_velocity", "constant_velocity", "constant_acceleration"} <= set(out)
    model = next(k for k in out if k.startswith("cnn_bilstm"))
    for key in ("mpjpe_world_mm", "mpjpe_root_mm", "coverage_2sigma"):
        assert set(out[model][key]) == {str(ms) for ms in HORIZONS_MS}
    assert "coverage_2sigma" not in out["zero_velocity"]
    assert (tmp_path / "fig.png").is_file()
