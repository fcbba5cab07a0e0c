"""The `treasurehunt` command line.

Each subcommand lives in `app.commands.<name>` and exposes `add_parser(subparsers)`; the parser sets
`handler` on the namespace. Command modules import their heavy dependencies inside the handler, so that
`treasurehunt --help` stays fast.

No user input gives a traceback: a usage error is one line naming the option (exit 2); a `ValueError` or
`OSError` from a command is one line `treasurehunt: error: ...` (exit 2; TREASUREHUNT_DEBUG=1 re-raises);
Ctrl-C is one line (exit 130).
"""

from __future__ import annotations

import argparse
import os
import sys
from importlib import import_module
from typing import NoReturn

import sim

COMMANDS = ("run", "scenario", "passive", "bench", "serve", "import_cmd", "export_cmd", "fit", "compare")


class _Parser(argparse.ArgumentParser):
    """Usage errors in one line, without the usage block: `treasurehunt run: error: ... (see --help)`."""

    def error(self, message: str) -> NoReturn:
        self.exit(2, f"{self.prog}: error: {message} (see `{self.prog} --help`)\n")


def build_parser() -> argparse.ArgumentParser:
    parser = _Parser(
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
    except KeyboardInterrupt:
        if os.environ.get("TREASUREHUNT_DEBUG"):
            raise
        print("treasurehunt: interrupted", file=sys.stderr)
        return 130


if __name__ == "__main__":
    sys.exit(main())
