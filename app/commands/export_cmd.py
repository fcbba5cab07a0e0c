"""`treasurehunt export SESSION --out FILE`: a stored session's event log as JSON Lines (and CSV tables);
`treasurehunt export --study ID --out DIR`: everything a study recorded (`app.exports.study`).

The JSON Lines are the session's episodes one after another, each row as it was stored: an imported file
comes back byte for byte (docs/store.md gives the rule). `--out -` writes to stdout. A study's export goes
into a new (or empty) folder: CSV tables, a Psych-DS dataset, one log per episode and per passive session,
and manifest.json; its warnings (data kept in the tables only) go to stderr.
"""

from __future__ import annotations

import argparse
import sys
from typing import TYPE_CHECKING

from app.commands import output_path
from app.commands.import_cmd import add_database_options

if TYPE_CHECKING:
    from app.store import Store


def add_parser(subparsers: argparse._SubParsersAction) -> None:
    p = subparsers.add_parser(
        "export",
        help="write a stored session's event log as JSON Lines, or a whole study's data",
        description="Write a stored session's event log as JSON Lines (header, steps and end row of each "
        "episode, in order) to FILE or, with `--out -`, to stdout; `--csv DIR` also writes the session's "
        "rows of every table as CSV files in DIR. With `--study ID` instead of SESSION, write the study's "
        "data into the new folder DIR: csv/ (every table, participants.csv), psychds/ (a Psych-DS "
        "dataset), episodes/ and passive/ (one JSON Lines log per episode and per passive session) and "
        "manifest.json. A participant's external id is never exported.",
    )
    which = p.add_mutually_exclusive_group(required=True)
    which.add_argument(
        "session", nargs="?", metavar="SESSION", help="the session id (as `import` printed it)"
    )
    which.add_argument("--study", metavar="ID", help="export this study's data into the folder --out DIR")
    p.add_argument(
        "--out",
        required=True,
        metavar="FILE|DIR",
        help="where to write the JSON Lines (- for stdout); with --study a new or empty folder",
    )
    p.add_argument("--csv", metavar="DIR", help="also write sessions.csv, episodes.csv, ... into DIR")
    p.add_argument(
        "--include-pilot",
        action="store_true",
        help="with --study: also export the experimenter's pilot (preview) participants, left out by default",
    )
    add_database_options(p)
    p.set_defaults(handler=handle)


def handle(args: argparse.Namespace) -> int:
    if args.include_pilot and args.study is None:
        raise ValueError("--include-pilot goes with --study")
    if args.study is not None:
        if args.csv:
            raise ValueError("--csv goes with SESSION: --study writes its CSV tables into DIR/csv")
        if args.out == "-":
            raise ValueError("--study writes a folder: give --out DIR (a new or empty folder), not -")
    from app.exports.tables import export_csv
    from app.store import Store, UnknownSession, database_url_for

    with Store(database_url_for(args.data_dir, args.database_url)) as store:
        if args.study is not None:
            return _export_study(store, args.study, args.out, include_pilot=args.include_pilot)
        try:
            if args.out == "-":
                sys.stdout.reconfigure(encoding="utf-8", newline="")  # the stored bytes, on every platform
                store.export_jsonl(args.session, sys.stdout)
                sys.stdout.flush()
            else:
                store.export_jsonl(args.session, output_path(args.out, "--out"))
            if args.csv:
                export_csv(store, args.csv, [args.session])
        except UnknownSession as exc:
            raise ValueError(str(exc)) from None
    return 0


def _export_study(store: Store, study_id: str, out: str, *, include_pilot: bool = False) -> int:
    from app.exports.study import export_study
    from app.store import UnknownStudy

    try:
        result = export_study(store, study_id, out, include_pilot=include_pilot)
    except UnknownStudy as exc:
        raise ValueError(str(exc)) from None
    for warning in result.warnings:
        print(f"treasurehunt: warning: {warning}", file=sys.stderr)
    c = result.counts
    print(
        f"study {study_id}: {c['participants']} participant(s), {c['sessions']} session(s), "
        f"{c['passive_trials']} passive trial(s), {c['episodes']} episode(s), {c['steps']} step(s) "
        f"-> {result.out_dir}"
    )
    return 0
