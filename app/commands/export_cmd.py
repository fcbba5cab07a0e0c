"""`treasurehunt export SESSION --out FILE`: a stored session's event log as JSON Lines (and CSV tables).

The JSON Lines are the session's episodes one after another, each row as it was stored: an imported file
comes back byte for byte (docs/store.md gives the rule). `--out -` writes to stdout.
"""

from __future__ import annotations

import argparse
import sys

from app.commands import output_path
from app.commands.import_cmd import add_database_options


def add_parser(subparsers: argparse._SubParsersAction) -> None:
    p = subparsers.add_parser(
        "export",
        help="write a stored session's event log as JSON Lines",
        description="Write a stored session's event log as JSON Lines (header, steps and end row of each "
        "episode, in order) to FILE or, with `--out -`, to stdout; `--csv DIR` also writes the session's "
        "rows of every table as CSV files in DIR.",
    )
    p.add_argument("session", metavar="SESSION", help="the session id (as `import` printed it)")
    p.add_argument("--out", required=True, metavar="FILE", help="where to write the JSON Lines; - for stdout")
    p.add_argument("--csv", metavar="DIR", help="also write sessions.csv, episodes.csv, ... into DIR")
    add_database_options(p)
    p.set_defaults(handler=handle)


def handle(args: argparse.Namespace) -> int:
    from app.store import Store, UnknownSession, database_url_for

    with Store(database_url_for(args.data_dir, args.database_url)) as store:
        try:
            if args.out == "-":
                sys.stdout.reconfigure(encoding="utf-8", newline="")  # the stored bytes, on every platform
                store.export_jsonl(args.session, sys.stdout)
                sys.stdout.flush()
            else:
                store.export_jsonl(args.session, output_path(args.out, "--out"))
            if args.csv:
                store.export_csv(args.csv, [args.session])
        except UnknownSession as exc:
            raise ValueError(str(exc)) from None
    return 0
