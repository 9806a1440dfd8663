"""``hrc-ompl demo``: the main job -- one trial in the SAPIEN twin, end to end.

The scenario: the UR16e moves an object across the table, from the pick
(left, 45 deg, y = +0.42 m) to the place (right, y = -0.42 m), and back
home. A person walks along the far side of the table (the line
x = ``--lane``, 1.15 m from the robot base, toward -y), stops at its middle
(y = 0) for ``--pause`` seconds, and walks on. The person arrives while the
arm goes to the pick, so they stand right where the loaded arm will pass.

Every 100 ms the person is perceived (ground truth + noise), forecast 1 s
ahead (the shipped CNN-BiLSTM; ``--method`` for the baselines), and the arm's
next second is rescored against the forecast. While the arm carries the
object toward the person, the risk of its next second crosses tau = 20: it
holds, A-RRT* plans a detour from where it stops to the place (typically
pulled in toward the robot base), the commit rule checks the detour against
the newest forecast, and the arm follows it, then goes back to its nominal
motion (the next leg, or the nominal path where rejoining is quicker). A
plan that fails the commit rule is refused with its reason (printed per
replan): the arm holds, or backs away, and replans or resumes when the
person has moved. CPU only, no display, no network.

Writes to ``--out`` (default ``runs/demo/``): ``demo.rrd`` (Rerun recording),
``demo.png`` (clearance and APF over time, replans marked) and
``metrics.json`` (every metric, the event log and the time series). Prints
the metrics (``--json``: one JSON object, with ``replan_outcomes`` and
``detours``). Exit code 0, or 1 when the arm touched the person.
"""

from __future__ import annotations

import argparse
import json
import logging
import math
import time
from pathlib import Path

from hrc_ompl.errors import InputError

logger = logging.getLogger(__name__)

#: The demo's pick and place flange positions (m, world): 45 deg either side of the
#: table's middle (0.6 m from the base, the object standing on the table), so that the
#: person at the middle stands in the way of the transfer and not at either end of it.
PICK_M = (0.42, 0.42, 0.28)
PLACE_M = (0.42, -0.42, 0.28)
#: Where the person walks from and to along the lane (m, world y).
PERSON_START_Y_M = 2.2
#: Sim time (s) at which the person's clip starts (perception runs before 0): with
#: the defaults the person stops at the table's middle about 0.5 s into the task.
PERSON_START_S = -3.0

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
        help="run the main demo: a person pauses in the arm's way, the arm replans "
        "(writes runs/demo/)",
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
        help="the person's walking line x = LANE (m from the robot base; the table ends at 0.95)",
    )
    p.add_argument(
        "--pause",
        type=float,
        default=4.5,
        help="how long the person stands at the table's middle (s)",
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


def demo_person(
    seed: int = 0,
    *,
    lane_x_m: float = 1.15,
    speed_mps: float = 1.0,
    pause_s: float = 4.5,
    start_y_m: float = PERSON_START_Y_M,
):
    """The demo's person: walks along ``x = lane_x_m`` from ``y = start_y_m`` toward
    ``-start_y_m``, stands ``pause_s`` at ``y = 0`` (facing along the lane), walks on.

    Returns a :class:`~hrc_ompl.forecast.motion.MotionClip` (10 Hz, world frame,
    frame 0 standing at the start for 0.5 s); ``seed`` varies the gait and sway.
    """
    from hrc_ompl._checks import require_positive
    from hrc_ompl.forecast.procedural import Body, MotionBuilder

    require_positive(speed_mps, "speed_mps")
    require_positive(pause_s, "pause_s", allow_zero=True)
    if start_y_m == 0.0:
        raise InputError("start_y_m must be non-zero (the person walks to y = 0 and on)")
    heading = -math.copysign(math.pi / 2.0, start_y_m)
    mb = MotionBuilder(Body(), start=(lane_x_m, start_y_m), heading_rad=heading, seed=seed)
    mb.stand(0.5).walk_to((lane_x_m, 0.0), speed_mps=speed_mps)
    if pause_s > 0.0:
        mb.stand(pause_s)
    mb.walk_to((lane_x_m, -start_y_m), speed_mps=speed_mps).stand(0.5)
    return mb.build(name="demo_person")


def demo_trial(
    *,
    seed: int = 0,
    method: str = "ours",
    monitor=None,
    lane_x_m: float = 1.15,
    speed_mps: float = 1.0,
    pause_s: float = 4.5,
    person_start_s: float = PERSON_START_S,
    **overrides,
):
    """The demo's :class:`~hrc_ompl.execution.trial.TrialConfig` (see the module docstring).

    ``monitor`` defaults to ``method_config(method)``; ``overrides`` go to
    ``TrialConfig`` (``plant``, ``t_max_s``, ...).
    """
    from hrc_ompl.execution.methods import method_config
    from hrc_ompl.execution.trial import TaskSpec, TrialConfig

    overrides.setdefault("task", TaskSpec(pick_m=PICK_M, place_m=PLACE_M))
    return TrialConfig(
        scenario="demo_crossing",
        method=method,
        monitor=monitor if monitor is not None else method_config(method),
        person=demo_person(seed, lane_x_m=lane_x_m, speed_mps=speed_mps, pause_s=pause_s),
        person_start_s=person_start_s,
        **overrides,
    )


def detour_events(result) -> list[dict]:
    """The committed A-RRT* detours of a trial result, in order.

    Each: ``t_commit_s``, the commit's ``detail`` and ``back_to_nominal_s``
    (when the monitor next entered NOMINAL: rejoined the nominal path or
    finished the leg; None if it never did).
    """
    tr = result.transitions
    out = []
    for i, t in enumerate(tr):
        if t["cause"] != "plan committed":
            continue
        back = next((u["t_s"] for u in tr[i + 1 :] if u["dst"] == "nominal"), None)
        out.append({"t_commit_s": t["t_s"], "detail": t["detail"], "back_to_nominal_s": back})
    return out


def run(args: argparse.Namespace) -> int:
    from hrc_ompl.execution.config import LatencyModel
    from hrc_ompl.execution.methods import method_config
    from hrc_ompl.execution.metrics import _jsonable
    from hrc_ompl.execution.plots import plot_trial
    from hrc_ompl.execution.trial import run_trial

    t0 = time.perf_counter()
    out: Path = args.out
    out.mkdir(parents=True, exist_ok=True)
    overrides = {"latency": LatencyModel(mode=args.latency)}
    if args.tau is not None:
        overrides["tau"] = args.tau
    monitor = method_config(args.method, **overrides)
    config = demo_trial(
        seed=args.seed,
        method=args.method,
        monitor=monitor,
        lane_x_m=args.lane,
        speed_mps=args.speed,
        pause_s=args.pause,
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
        title=f"hrc-ompl demo: person pauses in the arm's way, {args.method}, seed {args.seed}",
    )
    (out / "metrics.json").write_text(result.to_json(indent=1))
    summary = _jsonable(result.summary())
    summary["contact_links"] = list(result.contact_links)
    # Per replan: when it was triggered, whether it reached the drives, and the commit
    # rule's reason when it did not (failing tick, U against its threshold, holding's U).
    summary["replan_outcomes"] = [
        {
            "t_trigger_s": r.get("t_trigger_s"),
            "committed": bool(r.get("committed")),
            "reason": r.get("reason", ""),
        }
        for r in result.replan_records
    ]
    # The committed detours (not the escapes a held arm commits as retreats).
    summary["detours"] = detour_events(result)
    summary["total_wall_time_s"] = time.perf_counter() - t0
    summary["outputs"] = {"png": str(png), "metrics": str(out / "metrics.json")}
    if recorder is not None and not args.no_rrd:
        summary["outputs"]["rrd"] = str(out / "demo.rrd")
    if args.json:
        print(json.dumps(summary))
    else:
        print(
            f"hrc-ompl demo: person pauses in the arm's way, method {args.method}, "
            f"seed {args.seed}, plant {args.plant}"
        )
        for key, unit in _SHOWN:
            v = getattr(result, key)
            print(f"  {key:<26} {_fmt(v)} {unit}".rstrip())
        if result.contact_links:
            print(f"  {'contact_links':<26} {', '.join(result.contact_links)}")
        for r in summary["replan_outcomes"]:
            verdict = "committed" if r["committed"] else f"refused: {r['reason']}"
            print(f"  replan at {r['t_trigger_s']:.2f} s: {verdict}")
        for d in summary["detours"]:
            back = d["back_to_nominal_s"]
            back = "never" if back is None else f"at {back:.2f} s"
            print(f"  detour committed at {d['t_commit_s']:.2f} s ({d['detail']}); nominal {back}")
        for note in result.notes:
            print(f"  note: {note}")
        print(f"  total wall time            {summary['total_wall_time_s']:.1f} s")
        for name, path in summary["outputs"].items():
            print(f"  wrote {name:<8} {path}")
    return 1 if result.contact else 0
