"""``hrc-ompl`` entry point.

Each command lives in its own module under :mod:`hrc_ompl.cli` and exposes
``add_parser(subparsers)``, which registers a sub-parser whose ``func``
default takes the parsed ``argparse.Namespace`` and returns an exit code.
Command modules are imported only when the CLI starts, and each keeps its
heavy imports (torch, sapien, ompl) inside its ``func``, so ``--help`` is fast.
"""

from __future__ import annotations

import argparse
import importlib
import logging
import sys

from hrc_ompl import __version__
from hrc_ompl.errors import HrcOmplError

#: Command modules, in the order ``--help`` lists them. Add yours here.
COMMAND_MODULES: tuple[str, ...] = (
    "hrc_ompl.cli.bench",
    "hrc_ompl.cli.train",
    "hrc_ompl.cli.eval_forecast",
    "hrc_ompl.cli.demo",
    "hrc_ompl.cli.scenarios",
)


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="hrc-ompl",
        description="Proactive human-robot collision avoidance for a UR16e "
        "(forecast -> capsule APF -> A-RRT* -> TOPP-RA -> SAPIEN twin).",
    )
    parser.add_argument("--version", action="version", version=f"hrc-ompl {__version__}")
    parser.add_argument("-v", "--verbose", action="count", default=0, help="more logging")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")
    for name in COMMAND_MODULES:
        importlib.import_module(name).add_parser(sub)
    return parser


def main(argv: list[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    level = logging.WARNING - 10 * min(args.verbose, 2)
    logging.basicConfig(level=level, format="%(levelname)s %(name)s: %(message)s")
    if not getattr(args, "func", None):
        parser.print_help()
        return 2
    try:
        return int(args.func(args) or 0)
    except HrcOmplError as exc:
        # Our own errors carry a message meant for the user: no traceback.
        print(f"hrc-ompl {args.command}: error: {exc}", file=sys.stderr)
        return 1
    except KeyboardInterrupt:
        print(f"hrc-ompl {args.command}: interrupted", file=sys.stderr)
        return 130


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
