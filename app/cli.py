"""The `treasurehunt` command line.

Each subcommand lives in `app.commands.<name>` and exposes `add_parser(subparsers)`; the parser sets
`handler` on the namespace. Command modules import their heavy dependencies inside the handler, so that
`treasurehunt --help` stays fast.
"""

from __future__ import annotations

import argparse
import os
import sys
from importlib import import_module

import sim

COMMANDS = ("run", "scenario", "passive", "bench", "serve", "import_cmd", "export_cmd")


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="treasurehunt",
        description="Treasure Hunt Lab: satisficing active perception for humans and robots.",
    )
    parser.add_argument("--version", action="version", version=f"treasurehunt {sim.__version__}")
    subparsers = parser.add_subparsers(dest="command", required=True, metavar="COMMAND")
    for name in COMMANDS:
        import_module(f"app.commands.{name}").add_parser(subparsers)
    return parser


def main(argv: list[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    args.argv = list(sys.argv[1:] if argv is None else argv)  # for commands that record how they ran
    try:
        return int(args.handler(args) or 0)
    except (ValueError, OSError) as exc:
        # Bad input (a scenario, a condition, a log file) is the user's to fix: say what, not where.
        if os.environ.get("TREASUREHUNT_DEBUG"):
            raise
        print(f"treasurehunt: error: {exc}", file=sys.stderr)
        return 2


if __name__ == "__main__":
    sys.exit(main())
