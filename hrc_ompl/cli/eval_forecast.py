"""``hrc-ompl eval-forecast``: MPJPE per horizon for every predictor, calibration, figure.

Test sets: the held-out procedural clips (seed 2 of the default recipe) and,
when the shared CMU clips are present, the held-out real clips (CMU subjects
06 and 01, the latter in the MotionBuilder convention); or the BVH files
given with ``--bvh``. With ``--json`` prints one object keyed by predictor
name (``mpjpe_world_mm``, ``mpjpe_root_mm``: horizon ms -> mm;
``coverage_2sigma`` for predictors with a spread); with several test sets,
each predictor's entry also holds the per-set results under ``"sets"`` and the
top-level numbers are those of the first set.
"""

from __future__ import annotations

import argparse


def add_parser(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("eval-forecast", help="evaluate skeleton forecasters (MPJPE, calibration)")
    p.add_argument("--model", default=None, help="checkpoint (default: the shipped model)")
    p.add_argument("--bvh", default=None, help="BVH file or folder to evaluate on instead")
    p.add_argument("--set", dest="sets", action="append", default=None,
                   choices=("procedural", "real"), help="test set(s) (default: both)")  # fmt: skip
    p.add_argument("--n-procedural", type=int, default=24, help="procedural test clips")
    p.add_argument("--phases", type=int, default=3, help="resampling phases per real clip")
    p.add_argument("--seed", type=int, default=0, help="data recipe seed (test = seed + 2)")
    p.add_argument("--figure", default="runs/forecast/forecast_test.png",
                   help="PNG of measured vs 1 s forecast ('' = none)")  # fmt: skip
    p.add_argument("--no-model", action="store_true", help="baselines only")
    p.add_argument("--json", action="store_true", help="print one JSON object")
    p.set_defaults(func=run)


def _test_sets(args) -> dict:
    from hrc_ompl.forecast.data import (
        REAL_TEST,
        bvh_variants,
        make_windows,
        shared_mocap_dir,
    )
    from hrc_ompl.forecast.procedural import procedural_dataset

    out = {}
    if args.bvh:
        from pathlib import Path

        from hrc_ompl.errors import InputError

        p = Path(args.bvh)
        files = [p] if p.is_file() else sorted(p.rglob("*.bvh")) if p.is_dir() else []
        if not files:
            raise InputError(f"--bvh {p}: no BVH file there")
        clips = [c for f in files for c in bvh_variants(f, n_phases=args.phases)]
        out["bvh"] = make_windows(clips)
        return out
    sets = args.sets or ["procedural", "real"]
    if "procedural" in sets:
        out["test_procedural"] = make_windows(
            procedural_dataset(args.n_procedural, seed=args.seed + 2)
        )
    if "real" in sets:
        mdir = shared_mocap_dir()
        if mdir is not None:
            clips = [c for n in REAL_TEST if (mdir / f"{n}.bvh").is_file()
                     for c in bvh_variants(mdir / f"{n}.bvh", n_phases=args.phases)]  # fmt: skip
            if clips:
                out["test_real"] = make_windows(clips)
    return out


def run(args: argparse.Namespace) -> int:
    import json

    from hrc_ompl.forecast.base import baseline_predictors
    from hrc_ompl.forecast.evaluate import evaluate, forecast_figure, render_report

    preds = dict(baseline_predictors())
    if not args.no_model:
        from hrc_ompl.forecast.neural import CnnBiLstmPredictor, load_default_predictor

        model = (
            load_default_predictor() if args.model is None else CnnBiLstmPredictor.load(args.model)
        )
        preds = {model.name: model, **preds}
    sets = _test_sets(args)
    if not sets:
        from hrc_ompl.errors import InputError

        raise InputError("no test data: the shared mocap folder is absent; use --set procedural")
    reports = {k: evaluate(preds, ws) for k, ws in sets.items()}
    if args.figure:
        first = next(iter(sets))
        # zero velocity is the grey "now" pose already
        fig_preds = {
            n: p for n, p in preds.items() if n not in ("constant_acceleration", "zero_velocity")
        }
        for k, ws in sets.items():
            path = args.figure if k == first else args.figure.replace(".png", f"_{k}.png")
            forecast_figure(ws, fig_preds, path)
    if args.json:
        first = next(iter(reports))
        out = {}
        for name in preds:
            entry = dict(reports[first][name].to_json())
            if len(reports) > 1:
                entry["sets"] = {k: r[name].to_json() for k, r in reports.items()}
            out[name] = entry
        print(json.dumps(out, sort_keys=True))
        return 0
    for k, rep in reports.items():
        print(render_report(rep, title=k))
    if args.figure:
        print(f"figure: {args.figure}")
    return 0
