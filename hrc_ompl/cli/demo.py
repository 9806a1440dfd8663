"""``hrc-ompl demo``: the main job -- one walk-by trial in the SAPIEN twin, end to end.

A person walks across in front of the UR16e while it does pick-and-place;
every 100 ms the person is perceived, forecast 1 s ahead, the arm's next
second is rescored against the forecast, and A-RRT* replans around them when
the risk crosses τ. CPU only, no display, no network.

Writes to ``--out`` (default ``runs/demo/``): ``demo.rrd`` (Rerun recording),
``demo.png`` (clearance and APF over time, replans marked) and
``metrics.json`` (every metric, the event log and the time series). Prints
the metrics (``--json``: one JSON object). Exit code 0, or 1 when the arm
touched the person.
"""

from __future__ import annotations

import argparse
import json
import logging
import math
import time
from pathlib import Path

logger = logging.getLogger(__name__)

#: Metrics printed in the text summary, with units.
_SHOWN = (
    ("completed", ""),
    ("contact", ""),
    ("min_clearance_m", "m"),
    ("replans", ""),
    ("replans_committed", ""),
    ("holds", ""),
    ("plan_latency_p50_s", "s"),
    ("plan_latency_p95_s", "s"),
    ("plan_latency_max_s", "s"),
    ("pred_to_act_p95_s", "s"),
    ("replan_pred_to_act_p95_s", "s"),
    ("nodes_explored_mean", ""),
    ("nodes_used_mean", ""),
    ("ssm_margin_min_m", "m"),
    ("ssm_time_below_zero_s", "s"),
    ("task_time_s", "s"),
    ("nominal_task_time_s", "s"),
    ("task_time_overhead", ""),
    ("tool_path_length_m", "m"),
    ("loop_rate_hz", "Hz"),
    ("tick_misses", ""),
    ("max_tracking_error_deg", "deg"),
    ("wall_time_s", "s"),
)


def add_parser(subparsers) -> argparse.ArgumentParser:
    p = subparsers.add_parser(
        "demo",
        help="run the main demo: a walk-by trial in the SAPIEN twin (writes runs/demo/)",
        description=__doc__,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    p.add_argument("--out", type=Path, default=Path("runs/demo"), help="output folder")
    p.add_argument("--seed", type=int, default=0, help="trial seed (person, noise, planner)")
    p.add_argument(
        "--method",
        default="ours",
        help="method: ours, constant_velocity, no_prediction, static_person, rrtconnect, ssm",
    )
    p.add_argument(
        "--plant",
        choices=("twin", "kinematic"),
        default="twin",
        help="SAPIEN twin (default) or the ideal kinematic arm",
    )
    p.add_argument("--speed", type=float, default=1.0, help="walking speed (m/s)")
    p.add_argument(
        "--lane",
        type=float,
        default=1.15,
        help="the person's walking line x = LANE (m, in front of the robot)",
    )
    p.add_argument("--tau", type=float, default=None, help="APF threshold (default 20)")
    p.add_argument(
        "--latency",
        choices=("measured", "fixed"),
        default="measured",
        help="charge measured wall time (default) or fixed latencies",
    )
    p.add_argument("--json", action="store_true", help="print one JSON object of the metrics")
    p.add_argument("--no-rrd", action="store_true", help="skip the Rerun recording")
    p.add_argument("--spawn", action="store_true", help="also open a Rerun viewer if installed")
    p.set_defaults(func=run)
    return p


def _fmt(v) -> str:
    if isinstance(v, bool):
        return "yes" if v else "no"
    if isinstance(v, float):
        if math.isnan(v):
            return "n/a"
        return f"{v:.4g}"
    return str(v)


def run(args: argparse.Namespace) -> int:
    from hrc_ompl.execution.config import LatencyModel
    from hrc_ompl.execution.methods import method_config
    from hrc_ompl.execution.metrics import _jsonable
    from hrc_ompl.execution.plots import plot_trial
    from hrc_ompl.execution.trial import run_trial, walk_by_trial

    t0 = time.perf_counter()
    out: Path = args.out
    out.mkdir(parents=True, exist_ok=True)
    overrides = {"latency": LatencyModel(mode=args.latency)}
    if args.tau is not None:
        overrides["tau"] = args.tau
    monitor = method_config(args.method, **overrides)
    config = walk_by_trial(
        seed=args.seed,
        lane_x_m=args.lane,
        speed_mps=args.speed,
        method=args.method,
        monitor=monitor,
        plant=args.plant,
    )
    recorder = None
    if not args.no_rrd or args.spawn:
        from hrc_ompl.viz import RunRecorder

        recorder = RunRecorder(
            None if args.no_rrd else out / "demo.rrd",
            spawn=args.spawn,
            recording_id=f"demo-{args.seed}",
        )
    try:
        result = run_trial(config, seed=args.seed, recorder=recorder)
    finally:
        if recorder is not None:
            recorder.close()
    tau = args.tau if args.tau is not None else 20.0
    png = plot_trial(
        result,
        out / "demo.png",
        tau=tau,
        title=f"hrc-ompl demo: walk-by, {args.method}, seed {args.seed}",
    )
    (out / "metrics.json").write_text(result.to_json(indent=1))
    summary = _jsonable(result.summary())
    summary["contact_links"] = list(result.contact_links)
    summary["total_wall_time_s"] = time.perf_counter() - t0
    summary["outputs"] = {"png": str(png), "metrics": str(out / "metrics.json")}
    if recorder is not None and not args.no_rrd:
        summary["outputs"]["rrd"] = str(out / "demo.rrd")
    if args.json:
        print(json.dumps(summary))
    else:
        print(f"hrc-ompl demo: walk-by, method {args.method}, seed {args.seed}, plant {args.plant}")
        for key, unit in _SHOWN:
            v = getattr(result, key)
            print(f"  {key:<26} {_fmt(v)} {unit}".rstrip())
        if result.contact_links:
            print(f"  {'contact_links':<26} {', '.join(result.contact_links)}")
        for note in result.notes:
            print(f"  note: {note}")
        print(f"  total wall time            {summary['total_wall_time_s']:.1f} s")
        for name, path in summary["outputs"].items():
            print(f"  wrote {name:<8} {path}")
    return 1 if result.contact else 0
