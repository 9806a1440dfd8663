"""``hrc-ompl bench <suite>``: benchmarks that print measured figures.

Each suite is a module in :mod:`hrc_ompl.bench` exposing

- ``add_arguments(parser)`` to add its own options, and
- ``run(args) -> dict`` returning the measured figures (JSON-serialisable),
- optionally ``render(result) -> str`` for the human-readable report.

With ``--json`` the command prints exactly one JSON object (the dict).
"""

from __future__ import annotations

import argparse
import importlib
import json

#: suite name -> module implementing it. Add yours here.
SUITES: dict[str, str] = {
    "kernels": "hrc_ompl.bench.kernels",
    "forecast": "hrc_ompl.bench.forecast",
    "twin": "hrc_ompl.bench.twin",
    "risk": "hrc_ompl.bench.risk",
    "perception": "hrc_ompl.bench.perception",
    "planners": "hrc_ompl.bench.planners",
}


def add_parser(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("bench", help="run a benchmark suite and print its figures")
    suites = p.add_subparsers(dest="suite", metavar="SUITE", required=True)
    for name, module in SUITES.items():
        mod = importlib.import_module(module)
        sp = suites.add_parser(name, help=(mod.__doc__ or "").strip().splitlines()[0])
        sp.add_argument("--json", action="store_true", help="print one JSON object")
        mod.add_arguments(sp)
        sp.set_defaults(func=_runner(mod))


def _runner(mod):
    def run(args: argparse.Namespace) -> int:
        result = mod.run(args)
        if args.json:
            print(json.dumps(result, sort_keys=True))
        elif hasattr(mod, "render"):
            print(mod.render(result))
        else:
            for key, value in result.items():
                print(f"{key}: {value}")
        return 0

    return run
