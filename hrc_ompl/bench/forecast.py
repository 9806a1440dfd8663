"""Forecast inference latency: ms per forecast, one person, batch 1, single 30-frame window.

Times :meth:`Predictor.predict` end to end (validation, imputation, heading
frame, network, ensemble combination, Forecast construction) for the shipped
CNN-BiLSTM ensemble and the baselines. Target: <= 5 ms for the CNN-BiLSTM.
"""

from __future__ import annotations

import argparse
import time


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--repeats", type=int, default=200, help="timed forecasts per predictor")
    parser.add_argument("--warmup", type=int, default=20)
    parser.add_argument("--model", default=None, help="checkpoint (default: the shipped model)")
    parser.add_argument("--threads", type=int, default=1,
                        help="torch CPU threads for the timing (0 = torch default)")  # fmt: skip
    parser.add_argument("--masked", action="store_true", help="also time a history with occlusions")


def _time(fn, repeats: int, warmup: int) -> dict:
    import numpy as np

    for _ in range(warmup):
        fn()
    ts = np.empty(repeats)
    for i in range(repeats):
        t0 = time.perf_counter()
        fn()
        ts[i] = time.perf_counter() - t0
    return {"median_ms": float(np.median(ts) * 1e3), "p90_ms": float(np.percentile(ts, 90) * 1e3),
            "min_ms": float(ts.min() * 1e3)}  # fmt: skip


def run(args: argparse.Namespace) -> dict:
    import numpy as np
    import torch

    from hrc_ompl.forecast.base import baseline_predictors
    from hrc_ompl.forecast.neural import CnnBiLstmPredictor, load_default_predictor
    from hrc_ompl.forecast.procedural import add_sensor_noise, walk_by

    if args.threads > 0:
        torch.set_num_threads(args.threads)
    clip = walk_by(seed=0)
    hist = clip.positions[10:40]
    model = load_default_predictor() if args.model is None else CnnBiLstmPredictor.load(args.model)
    preds = {model.name: model, **baseline_predictors()}
    out: dict = {"threads": torch.get_num_threads(), "repeats": args.repeats, "target_ms": 5.0,
                 "predictors": {}}  # fmt: skip
    for name, p in preds.items():
        out["predictors"][name] = _time(lambda p=p: p.predict(hist), args.repeats, args.warmup)
    if args.masked:
        noisy = add_sensor_noise(clip, drop_rate=0.2, seed=1)
        h, m = noisy.positions[10:40], noisy.mask[10:40]
        out["predictors"][model.name + "_masked"] = _time(lambda: model.predict(h, m),
                                                           args.repeats, args.warmup)  # fmt: skip
    med = out["predictors"][model.name]["median_ms"]
    out["model"] = model.name
    out["model_ms"] = med
    out["meets_target"] = bool(med <= 5.0)
    out["finite"] = bool(np.all(np.isfinite(model.predict(hist).mean)))
    return out


def render(result: dict) -> str:
    lines = [f"forecast inference, batch 1, 30-frame window, {result['threads']} torch thread(s), "
             f"{result['repeats']} repeats"]  # fmt: skip
    lines.append(f"{'predictor':<28}{'median ms':>10}{'p90 ms':>10}{'min ms':>10}")
    for n, r in result["predictors"].items():
        lines.append(f"{n:<28}{r['median_ms']:>10.3f}{r['p90_ms']:>10.3f}{r['min_ms']:>10.3f}")
    ok = "meets" if result["meets_target"] else "MISSES"
    lines.append(f"{result['model']}: {result['model_ms']:.2f} ms per forecast ({ok} the "
                 f"{result['target_ms']:.0f} ms target)")  # fmt: skip
    return "\n".join(lines)
