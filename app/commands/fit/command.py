"""`treasurehunt fit`: fit strategy models to logged sessions, and prove each fit by recovery.

    treasurehunt fit passive|money|lag|fog LOGS... --out params.json [--figures DIR]
    treasurehunt fit recover passive|money|lag|fog --agents N --seed S --out DIR

LOGS are JSON Lines files, or `session:ID` for a session in the store (`--data-dir` / `--database-url`, as
`export` takes them): its episodes (or, for `passive`, its passive trials with the session's cue table) are
written as the same JSON Lines `export` writes and read by the same reader as files.

Each analysis lives in `app.commands.fit.<analysis>` (the fitting itself in `strategies.fit.<analysis>`;
files are read and written here, in `app`; the logs are read by `app.commands.fit.logs`) and exposes four
functions:

    add_fit_arguments(parser)       the options of `fit <analysis>` beyond LOGS, --out and --figures
    run_fit(args) -> int            args.logs: list[Path], args.out: Path, args.figures: Path | None
    add_recover_arguments(parser)   the options of `fit recover <analysis>` beyond --agents/--seed/--out
    run_recover(args) -> int        args.agents: int, args.seed: int, args.out: Path

Modules import their heavy dependencies inside `run_*`, so that `treasurehunt --help` stays fast.
"""

from __future__ import annotations

import argparse
from importlib import import_module
from pathlib import Path

from app.commands.import_cmd import add_database_options
from app.commands.options import nonnegative_int

ANALYSES = {
    "passive": "passive task: decision-model enumeration over cue subsets and λ of the heuristics, from "
    "choices and, assuming RT = t0 + k·features read + noise (not in the paper), from response times",
    "money": "maximum-entropy IRL of the weights ω_B, ω_D, ω_J under money pressure",
    "lag": "observation-lag model tests (lag m+1 against m, m = 1..10)",
    "fog": "AdaptiveSwitch and ForwardExplore parameters by maximum likelihood under fog",
}


def _module(analysis: str):
    return import_module(f"app.commands.fit.{analysis}")


def add_parser(subparsers: argparse._SubParsersAction) -> None:
    parser = subparsers.add_parser(
        "fit",
        help="fit strategy models to logged sessions; recover known parameters from simulated agents",
        description="Fit the paper's models to event logs (JSON Lines, as written by run, bench, export "
        "and the study export) and write the fitted parameters as a JSON file that --params loads.",
    )
    analyses = parser.add_subparsers(dest="analysis", required=True, metavar="ANALYSIS")
    for name, help_text in ANALYSES.items():
        p = analyses.add_parser(name, help=help_text, description=help_text)
        p.add_argument("logs", nargs="+", type=Path, metavar="LOGS", help="log files (JSON Lines)")
        p.add_argument("--out", type=Path, required=True, help="where to write the fitted parameters (JSON)")
        p.add_argument("--figures", type=Path, default=None, help="write figures and tables into this folder")
        add_database_options(p)
        module = _module(name)
        module.add_fit_arguments(p)
        p.set_defaults(handler=_reading_sessions(module.run_fit))
    recover = analyses.add_parser(
        "recover",
        help="simulate agents with known parameters, fit them, report recovered against true",
        description="Parameter and model recovery: agents with drawn parameters run through the normal "
        "episode and log path, are fitted, and recovered values are compared with the true ones.",
    )
    which = recover.add_subparsers(dest="recover_analysis", required=True, metavar="ANALYSIS")
    for name, help_text in ANALYSES.items():
        p = which.add_parser(name, help=f"recovery of: {help_text}", description=f"Recovery of: {help_text}")
        p.add_argument("--agents", type=int, default=50, help="number of simulated agents (default 50)")
        p.add_argument(
            "--seed", type=nonnegative_int, default=0, help="seed of the drawn parameters (default 0)"
        )
        p.add_argument("--out", type=Path, required=True, help="output folder (CSV, JSON, PNG)")
        module = _module(name)
        module.add_recover_arguments(p)
        p.set_defaults(handler=module.run_recover)


SESSION_PREFIX = "session:"


def _reading_sessions(handler):
    """Run `handler` with every `session:ID` of args.logs replaced by a file holding that stored session."""

    def run(args: argparse.Namespace) -> int:
        items = [str(p) for p in args.logs]
        if not any(i.startswith(SESSION_PREFIX) for i in items):
            return handler(args)
        import tempfile

        from app.store import Store, UnknownSession, database_url_for

        with (
            tempfile.TemporaryDirectory() as tmp,
            Store(database_url_for(args.data_dir, args.database_url)) as store,
        ):
            paths = []
            for item in items:
                if not item.startswith(SESSION_PREFIX):
                    paths.append(Path(item))
                    continue
                session_id = item.removeprefix(SESSION_PREFIX)
                path = Path(tmp) / f"{session_id}.jsonl"
                try:
                    if args.analysis == "passive":
                        _write_passive_session(store, session_id, path)
                    else:
                        store.export_jsonl(session_id, path)
                except UnknownSession as exc:
                    raise ValueError(str(exc)) from None
                paths.append(path)
            args.logs = paths
            return handler(args)

    return run


def _write_passive_session(store, session_id: str, path: Path) -> None:
    from sim.passive_log import write_passive_log

    log = store.passive_log(session_id)  # a session that is not a participant's: NoPassiveLog, a ValueError
    write_passive_log(path, log.header, log.trials)
