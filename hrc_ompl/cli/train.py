"""``hrc-ompl train``: train the CNN-BiLSTM forecaster ensemble and write a checkpoint.

The shipped model is rebuilt by::

    hrc-ompl train --out hrc_ompl/forecast/models/default.pt

(defaults: seed 0, CPU, procedural clips + the shared CMU clips of
:mod:`hrc_ompl.forecast.data`, CMU subjects 06 and 01 held out).
"""

from __future__ import annotations

import argparse


def add_parser(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("train", help="train the CNN-BiLSTM skeleton forecaster")
    p.add_argument("--out", default="runs/forecast/model.pt", help="checkpoint path to write")
    p.add_argument("--seed", type=int, default=0, help="seed of data generation and training")
    p.add_argument("--members", type=int, default=None, help="ensemble size (default 2)")
    p.add_argument("--epochs", type=int, default=None, help="epochs per member")
    p.add_argument("--batch-size", type=int, default=None)
    p.add_argument("--lr", type=float, default=None)
    p.add_argument("--hidden", type=int, default=None, help="LSTM hidden size")
    p.add_argument("--n-procedural", type=int, default=None, help="procedural training clips")
    p.add_argument(
        "--mocap-dir",
        default=None,
        help="folder of real BVH clips (default ../shared/mocap if present; '' = none)",
    )
    p.add_argument("--device", default="cpu", help="cpu (default), cuda, or auto")
    p.add_argument(
        "--threads",
        type=int,
        default=1,
        help="torch CPU threads (default 1: reproducible, robust on a shared CPU)",
    )
    p.add_argument("--max-minutes", type=float, default=0.0, help="wall-time budget (0 = none)")
    p.add_argument("--quiet", action="store_true", help="no progress bar")
    p.add_argument("--recalibrate", metavar="CKPT", default=None,
                   help="no training: refit only the calibration (blend, spread) of CKPT on "
                   "the recipe's validation sets and write it to --out")  # fmt: skip
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    import json
    from dataclasses import asdict, replace

    from hrc_ompl.forecast.data import DataRecipe, default_datasets
    from hrc_ompl.forecast.evaluate import evaluate
    from hrc_ompl.forecast.model import ModelConfig
    from hrc_ompl.forecast.training import TrainConfig, train

    recipe = DataRecipe(seed=args.seed, mocap_dir=args.mocap_dir)
    if args.n_procedural is not None:
        recipe = replace(recipe, n_train_procedural=args.n_procedural)
    cfg = TrainConfig(seed=args.seed, device=args.device, threads=args.threads,
                      max_minutes=args.max_minutes)  # fmt: skip
    for name in ("members", "epochs", "batch_size", "lr"):
        v = getattr(args, name)
        if v is not None:
            cfg = replace(cfg, **{name: v})
    mcfg = ModelConfig() if args.hidden is None else ModelConfig(hidden=args.hidden)
    print(f"building data sets (seed {args.seed}) ...", flush=True)
    sets = default_datasets(recipe, include_train=args.recalibrate is None)
    print("windows: " + ", ".join(f"{k} {len(v)}" for k, v in sets.items()), flush=True)
    cal_sets = {k: sets[k] for k in ("val_procedural", "val_real") if k in sets}
    if args.recalibrate is not None:
        return _recalibrate(args, sets, cal_sets)
    predictor, hist = train(sets["train"], sets["val"], config=cfg, model_config=mcfg,
                            progress=not args.quiet, calibration_sets=cal_sets)  # fmt: skip
    metrics = {}
    for key in ("test_procedural", "test_real"):
        if key in sets:
            rep = evaluate({predictor.name: predictor}, sets[key])[predictor.name]
            metrics[key] = rep.to_json()
    command = "hrc-ompl train " + " ".join(
        f"--{k.replace('_', '-')} {v}" for k, v in vars(args).items()
        if k in ("out", "seed", "members", "epochs", "hidden", "n_procedural", "device")
        and v is not None
    )  # fmt: skip
    path = predictor.save(args.out, meta={
        "command": command, "recipe": asdict(recipe), "train": hist, "test_metrics": metrics,
    })  # fmt: skip
    print(f"wrote {path} ({path.stat().st_size / 1e6:.2f} MB) in {hist['train_minutes']:.1f} min")
    cal = hist["calibration"]
    print("blend with constant velocity per step:", ", ".join(f"{b:.2f}" for b in cal["blend"]))
    print(json.dumps(metrics, indent=1))
    return 0


def _recalibrate(args: argparse.Namespace, sets: dict, cal_sets: dict) -> int:
    """Refit the calibration of an existing checkpoint; training meta is kept."""
    import json

    from hrc_ompl.forecast.evaluate import evaluate
    from hrc_ompl.forecast.neural import CnnBiLstmPredictor, fit_calibration

    predictor = CnnBiLstmPredictor.load(args.recalibrate)
    cal = fit_calibration(predictor, cal_sets)
    predictor.calibration = cal
    metrics = {}
    for key in ("test_procedural", "test_real"):
        if key in sets:
            metrics[key] = evaluate({predictor.name: predictor}, sets[key])[
                predictor.name
            ].to_json()
    meta = dict(predictor.meta)
    train_hist = dict(meta.get("train", {}))
    train_hist["calibration"] = cal.to_dict()
    meta.update(train=train_hist, test_metrics=metrics, recalibrated_from=str(args.recalibrate))
    if "command" in meta:  # the training command that rebuilds this file in one go
        words = meta["command"].split()
        if "--out" in words:
            words[words.index("--out") + 1] = str(args.out)
        meta["command"] = " ".join(words)
    predictor.meta = meta
    path = predictor.save(args.out)
    print(f"wrote {path} ({path.stat().st_size / 1e6:.2f} MB), calibration refitted")
    print(json.dumps(metrics, indent=1))
    return 0
