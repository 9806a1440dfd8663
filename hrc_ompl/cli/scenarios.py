"""``hrc-ompl scenarios``: the evaluation campaign (scenarios x methods x seeds), resumable.

Runs every (scenario, method, seed) trial in the SAPIEN twin, in parallel
local processes (or Ray tasks with ``--ray``), appends one CSV row per
finished trial to ``OUT/trials.csv``, and writes ``OUT/report.md``,
``OUT/summary.json`` and PNG figures. Rerun the same command with the same
``--out`` to resume: finished trials are skipped.

Examples::

    hrc-ompl scenarios                                   # ours, S1-S4 x 20 trials
    hrc-ompl scenarios --methods all --trials 20         # every baseline too
    hrc-ompl scenarios --sweep --tau-grid 10,20,40       # sensitivity curves
    hrc-ompl scenarios --faults                          # every fault set, ours
    hrc-ompl scenarios --scenarios scenarios/my_cell.toml --methods ours,ssm
    hrc-ompl scenarios --ray --ray-address auto          # on a Ray cluster
"""

from __future__ import annotations

import argparse
import json
import logging
import os
import shlex
import sys
import time
from pathlib import Path

logger = logging.getLogger(__name__)


def _floats(text: str) -> list[float]:
    try:
        vals = [float(x) for x in text.split(",") if x.strip()]
    except ValueError as exc:
        raise argparse.ArgumentTypeError(f"expected comma-separated numbers, got {text!r}") from exc
    if not vals or any(v <= 0 for v in vals):
        raise argparse.ArgumentTypeError(f"expected positive numbers, got {text!r}")
    return vals


def add_parser(subparsers) -> argparse.ArgumentParser:
    p = subparsers.add_parser(
        "scenarios",
        help="run the evaluation campaign (S1-S4 x methods x trials) and write the report",
        description=__doc__,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    g = p.add_argument_group("what to run")
    g.add_argument(
        "--scenarios",
        action="append",
        metavar="LIST",
        help="comma-separated built-in names (S1,S2,S3,S4), .toml/.json files or folders "
        "(default: S1,S2,S3,S4; repeatable)",
    )
    g.add_argument(
        "--methods",
        default="ours",
        help="comma-separated methods or 'all': ours, constant_velocity, no_prediction, "
        "static_person, rrtconnect, ssm (default: ours)",
    )
    g.add_argument("--trials", type=int, default=20, help="trials per scenario (default 20)")
    g.add_argument("--seed", type=int, default=0, help="first seed; trial i uses seed+i")
    g.add_argument("--tau", type=float, default=20.0, help="APF threshold τ (default 20)")
    g.add_argument("--d-th", type=float, default=0.6, help="APF influence distance (m, 0.6)")
    g.add_argument(
        "--plant",
        choices=("twin", "kinematic"),
        default="twin",
        help="SAPIEN twin (default, the judge) or the ideal kinematic arm",
    )
    g.add_argument(
        "--latency",
        choices=("measured", "fixed"),
        default="measured",
        help="charge measured compute time to sim time (default), or fixed times for "
        "bit-reproducible results on any machine/backend",
    )
    g.add_argument(
        "--clearance-target",
        type=float,
        default=0.25,
        help="clearance (m) below which the arm driving counts as a miss (0.25)",
    )
    g = p.add_argument_group("sensitivity and faults")
    g.add_argument("--sweep", action="store_true", help="also sweep τ and d_th (one at a time)")
    g.add_argument(
        "--tau-grid",
        type=_floats,
        default=[10.0, 15.0, 20.0, 30.0, 40.0],
        help="τ values of --sweep (default 10,15,20,30,40)",
    )
    g.add_argument(
        "--dth-grid",
        type=_floats,
        default=[0.4, 0.5, 0.6, 0.8],
        help="d_th values (m) of --sweep (default 0.4,0.5,0.6,0.8)",
    )
    g.add_argument("--sweep-trials", type=int, default=5, help="trials per sweep point (5)")
    g.add_argument(
        "--faults",
        nargs="?",
        const="all",
        default=None,
        metavar="SETS",
        help="also run injected faults: 'all' (default when given) or comma-separated of "
        "dropout, frozen, nan, inf, id_swap, phantom, latency, out_of_order, "
        "planner_timeout, combined",
    )
    g.add_argument("--fault-trials", type=int, default=5, help="trials per fault set (5)")
    g = p.add_argument_group("execution and output")
    g.add_argument("--out", type=Path, default=Path("runs/scenarios"), help="output folder")
    g.add_argument("--workers", type=int, default=None, help="local processes (default: cores)")
    g.add_argument("--inline", action="store_true", help="run trials in this process (debug)")
    g.add_argument("--ray", action="store_true", help="run trials as Ray tasks (optional extra)")
    g.add_argument(
        "--ray-address",
        default=None,
        help="Ray cluster address (implies --ray); default: a local Ray instance",
    )
    g.add_argument(
        "--max-trials",
        type=int,
        default=None,
        help="stop after this many new trials (rerun to continue)",
    )
    g.add_argument("--report-only", action="store_true", help="rewrite the report; run nothing")
    g.add_argument("--no-progress", action="store_true", help="no progress bar")
    g.add_argument("--json", action="store_true", help="print summary.json's results")
    g.add_argument("--list", action="store_true", help="list scenarios, methods, fault sets")
    g.add_argument(
        "--write-scenarios",
        type=Path,
        default=None,
        metavar="DIR",
        help="write the built-in scenarios as TOML files into DIR and exit",
    )
    p.set_defaults(func=run)
    return p


def _scenario_names(args) -> list[str]:
    items = args.scenarios or ["S1,S2,S3,S4"]
    return [s.strip() for item in items for s in item.split(",") if s.strip()]


def build_specs(args, scenarios, methods, fault_sets) -> list:
    """Every :class:`~hrc_ompl.campaign.runner.TrialSpec` the options ask for (main first)."""
    from hrc_ompl.campaign.runner import TrialSpec

    common = dict(plant=args.plant, latency=args.latency, clearance_target_m=args.clearance_target)
    specs = []
    for i in range(args.trials):
        for sc in scenarios:
            for m in methods:
                specs.append(
                    TrialSpec(
                        sc, m, args.seed + i, tau=args.tau, d_th_m=args.d_th, group="main", **common
                    )
                )
    if args.sweep:
        for i in range(args.sweep_trials):
            for sc in scenarios:
                for m in methods:
                    for t in args.tau_grid:
                        specs.append(
                            TrialSpec(
                                sc,
                                m,
                                args.seed + i,
                                tau=t,
                                d_th_m=args.d_th,
                                group="sweep",
                                **common,
                            )
                        )
                    for d in args.dth_grid:
                        specs.append(
                            TrialSpec(
                                sc,
                                m,
                                args.seed + i,
                                tau=args.tau,
                                d_th_m=d,
                                group="sweep",
                                **common,
                            )
                        )
    for i in range(args.fault_trials if fault_sets else 0):
        for sc in scenarios:
            for m in methods:
                specs.append(
                    TrialSpec(
                        sc,
                        m,
                        args.seed + i,
                        tau=args.tau,
                        d_th_m=args.d_th,
                        group="faults",
                        **common,
                    )
                )
                for f in fault_sets:
                    specs.append(
                        TrialSpec(
                            sc,
                            m,
                            args.seed + i,
                            tau=args.tau,
                            d_th_m=args.d_th,
                            fault=f,
                            group="faults",
                            **common,
                        )
                    )
    return specs


def _list() -> None:
    from hrc_ompl.campaign.faults import FAULT_SETS
    from hrc_ompl.campaign.methods import METHOD_LABELS
    from hrc_ompl.campaign.scenarios import builtin_scenarios

    print("scenarios:")
    for name, s in builtin_scenarios().items():
        print(f"  {name:4s} {s.description}")
    print("methods:")
    for name, label in METHOD_LABELS.items():
        print(f"  {name:18s} {label}")
    print("fault sets: " + ", ".join(FAULT_SETS))


def run(args: argparse.Namespace) -> int:
    from hrc_ompl.campaign.faults import parse_fault_sets
    from hrc_ompl.campaign.methods import parse_methods
    from hrc_ompl.campaign.report import write_report
    from hrc_ompl.campaign.runner import run_campaign
    from hrc_ompl.campaign.scenarios import builtin_scenarios, dump_scenario, resolve_scenarios
    from hrc_ompl.errors import InputError

    if args.list:
        _list()
        return 0
    if args.write_scenarios is not None:
        for name, spec in builtin_scenarios().items():
            path = dump_scenario(spec, args.write_scenarios / f"{name}.toml")
            print(path)
        return 0
    for name in ("trials", "sweep_trials", "fault_trials"):
        if getattr(args, name) < 0:
            raise InputError(f"--{name.replace('_', '-')} must be >= 0, got {getattr(args, name)}")
    if args.workers is not None and args.workers < 1:
        raise InputError(f"--workers must be >= 1, got {args.workers}")
    scenarios = resolve_scenarios(_scenario_names(args))
    methods = parse_methods(args.methods)
    fault_sets = parse_fault_sets(args.faults) if args.faults is not None else []
    command = "hrc-ompl " + shlex.join(sys.argv[1:]) if sys.argv[1:] else None
    t0 = time.perf_counter()
    wall = None
    if not args.report_only:
        specs = build_specs(args, scenarios, methods, fault_sets)
        backend = (
            "ray" if (args.ray or args.ray_address) else ("inline" if args.inline else "process")
        )
        workers = args.workers or os.cpu_count() or 1
        print(
            f"hrc-ompl scenarios: {len(specs)} trials ({len(scenarios)} scenarios x "
            f"{len(methods)} methods), backend {backend}, {workers} workers, out {args.out}",
            file=sys.stderr,
        )
        stats = run_campaign(
            specs,
            args.out,
            workers=workers,
            backend=backend,
            ray_address=args.ray_address,
            progress=not args.no_progress,
            max_trials=args.max_trials,
        )
        wall = time.perf_counter() - t0
        print(
            f"ran {stats['ran']} trials ({stats['errors']} errors), skipped "
            f"{stats['skipped']} finished, in {wall:.0f} s",
            file=sys.stderr,
        )
    summary = write_report(args.out, tau=args.tau, d_th_m=args.d_th, command=command, wall_s=wall)
    if args.json:
        print(json.dumps(summary["results"], indent=1))
    else:
        ours = summary["results"].get(methods[0], {}).get("all")
        if ours:
            print(
                f"{methods[0]}: {ours['trials']} trials, contacts {ours['contacts']}, "
                f"min clearance "
                f"{_mm(ours['min_clearance_m'])} (excl. intrusions "
                f"{_mm(ours['min_clearance_excl_intrusions_m'])}), missed hazards "
                f"{ours['missed_hazards']}, plan p95 {_ms(ours['plan_latency_p95_s'])}, "
                f"pred-to-act p95 {_ms(ours['pred_to_act_p95_s'])}, task-time overhead "
                f"{_pct(ours['task_time_overhead'])}"
            )
        print(f"report: {args.out / 'report.md'}")
    errors = summary["meta"].get("errors", 0)
    return 1 if errors else 0


def _mm(v) -> str:
    return "n/a" if v is None else f"{v * 1e3:.0f} mm"


def _ms(v) -> str:
    return "n/a" if v is None else f"{v * 1e3:.1f} ms"


def _pct(v) -> str:
    return "n/a" if v is None else f"{v * 100:.1f} %"
