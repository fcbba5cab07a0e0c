"""`treasurehunt fit`: fit strategy models to logged sessions, and prove each fit by recovery.

    treasurehunt fit passive|money|lag|fog LOGS... --out params.json [--figures DIR]
    treasurehunt fit recover passive|money|lag|fog --agents N --seed S --out DIR
    treasurehunt fit design [PROTOCOL] --out DIR     (recovery against the data per participant)

LOGS are any mix of
- JSON Lines files (episode logs, several episodes a file; passive logs, one a file);
- a study export's folder (`treasurehunt export --study`: its `manifest.json` names each log file and whose
  it is);
- `session:ID`, a session in the store (`--data-dir` / `--database-url`, as `export` takes them);
- `study:ID`, every included participant of a stored study: not excluded, not deleted, not a pilot unless
  `--include-pilot` (`app.exports.study_logs.study_logs`, the same participants the study export writes).
A stored session or study is written as the JSON Lines files `export` writes and read by the same reader
as files: the fits read no database. The episodes (or, for `passive`, the passive logs) of a study, from
the store or its export, and of a participant's `session:ID`, carry their participant, group and condition
(args.labels); the fits label their
results with them and count what they skip (`app.commands.fit.logs.load_fit_episodes`). A study with no
hunts (or, for `passive`, no passive trials) of its included participants, and an unknown study, are
one-line errors.

Each analysis lives in `app.commands.fit.<analysis>` (the fitting itself in `strategies.fit.<analysis>`;
files are read and written here, in `app`; the logs are read by `app.commands.fit.logs`) and exposes four
functions:

    add_fit_arguments(parser)       the options of `fit <analysis>` beyond LOGS, --out and --figures
    run_fit(args) -> int            args.logs: list[Path], args.out: Path, args.figures: Path | None,
                                    args.labels: {Path: Label}, args.sources: what each study gave
    add_recover_arguments(parser)   the options of `fit recover <analysis>` beyond --agents/--seed/--out
    run_recover(args) -> int        args.agents: int, args.seed: int, args.out: Path

Modules import their heavy dependencies inside `run_*`, so that `treasurehunt --help` stays fast.
"""

from __future__ import annotations

import argparse
from pathlib import Path

from app.commands.fit import design
from app.commands.fit.analyses import ANALYSES, add_recover_parser, analysis_module
from app.commands.import_cmd import add_database_options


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
        p.add_argument(
            "logs",
            nargs="+",
            type=Path,
            metavar="LOGS",
            help=f"log files (JSON Lines), study export folders, {SESSION_PREFIX}ID or {STUDY_PREFIX}ID",
        )
        p.add_argument("--out", type=Path, required=True, help="where to write the fitted parameters (JSON)")
        p.add_argument("--figures", type=Path, default=None, help="write figures and tables into this folder")
        add_database_options(p)
        add_study_options(p)
        module = analysis_module(name)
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
        add_recover_parser(p, name)
    design.add_parser(analyses)


def add_study_options(p: argparse.ArgumentParser) -> None:
    """Whom of a `study:ID` to read (`--include-pilot`, `--participants`) and `--progress`: the options the
    web app's fit jobs pass, shared by `fit` and `compare`."""
    p.add_argument(
        "--include-pilot",
        action="store_true",
        help=f"with {STUDY_PREFIX}ID: the pilot participants (the experimenter's previews) too",
    )
    p.add_argument(
        "--participants",
        type=participant_ids,
        default=None,
        metavar="ID,ID...",
        help=f"with {STUDY_PREFIX}ID: only these of its included participants (default: all)",
    )
    p.add_argument(
        "--progress",
        type=Path,
        default=None,
        metavar="FILE",
        help="append the progress to FILE, a JSON line per update (the web app's fit jobs read it)",
    )


def participant_ids(text: str) -> tuple[str, ...]:
    ids = tuple(dict.fromkeys(p.strip() for p in text.split(",") if p.strip()))
    if not ids:
        raise argparse.ArgumentTypeError("give participant ids separated by commas")
    return ids


SESSION_PREFIX = "session:"
STUDY_PREFIX = "study:"


def _reading_sessions(handler):
    """Run `handler` with args.logs made files: a `session:ID` or `study:ID` of the store written as the
    JSON Lines files `export` writes, a study export's folder replaced by its log files. args.labels maps
    each file of a study (store or export) to its `app.exports.study_logs.Label`; args.sources says what
    each source gave (participants, episodes, who was left out), for the fits' documents."""

    def run(args: argparse.Namespace) -> int:
        import tempfile

        items = [str(p) for p in args.logs]
        if args.participants is not None and not any(i.startswith(STUDY_PREFIX) for i in items):
            raise ValueError(f"--participants selects among the participants of a {STUDY_PREFIX}ID source")
        args.labels, args.sources = {}, []
        with tempfile.TemporaryDirectory() as tmp, _StoreOnDemand(args) as store:
            paths: list[Path] = []
            for n, item in enumerate(items):
                folder = Path(tmp) / str(n)
                if item.startswith(SESSION_PREFIX):
                    paths.extend(_session_files(store(), args, item.removeprefix(SESSION_PREFIX), folder))
                elif item.startswith(STUDY_PREFIX):
                    paths.extend(_study_files(store(), args, item.removeprefix(STUDY_PREFIX), folder))
                elif Path(item).is_dir():
                    paths.extend(_export_files(args, Path(item)))
                else:
                    paths.append(Path(item))
            args.logs = paths
            return handler(args)

    return run


class _StoreOnDemand:
    """The store, opened at the first `session:` or `study:` source and closed at the end."""

    def __init__(self, args: argparse.Namespace) -> None:
        self.args, self.store = args, None

    def __enter__(self):
        return self

    def __call__(self):
        if self.store is None:
            from app.store import Store, database_url_for

            self.store = Store(database_url_for(self.args.data_dir, self.args.database_url)).__enter__()
        return self.store

    def __exit__(self, *exc) -> None:
        if self.store is not None:
            self.store.__exit__(*exc)


def _session_files(store, args: argparse.Namespace, session_id: str, folder: Path) -> list[Path]:
    """The stored session as files: for `passive`, its passive log (whose header names the participant);
    else its episode log, one file per episode labelled in args.labels when it is a participant's session
    (`app.exports.study_logs.session_logs`), one file for the whole session otherwise."""
    from app.exports.jsonl import write_lines
    from app.exports.study_logs import session_logs
    from app.store import UnknownSession

    folder.mkdir()
    path = folder / f"{session_id}.jsonl"
    try:
        if args.analysis == "passive":
            _write_passive_session(store, session_id, path)
            return [path]
        logs = session_logs(store, session_id)
        if logs is None or not logs.episodes:
            store.export_jsonl(session_id, path)
            return [path]
    except UnknownSession as exc:
        raise ValueError(str(exc)) from None
    paths = []
    for i, one in enumerate(logs.episodes):
        path = folder / f"episode-{i}.jsonl"
        write_lines(path, one.lines)
        args.labels[path] = one.label
        paths.append(path)
    return paths


def _study_files(store, args: argparse.Namespace, study_id: str, folder: Path) -> list[Path]:
    """The included participants' logs of the stored study (`app.exports.study_logs.study_logs`), one file
    each, labelled in args.labels."""
    from app.exports.jsonl import write_lines, write_passive
    from app.exports.study_logs import study_logs
    from app.store import UnknownStudy

    try:
        logs = study_logs(store, study_id, include_pilot=args.include_pilot, participants=args.participants)
    except UnknownStudy:
        known = sorted(s.id for s in store.list_studies())
        raise ValueError(
            f"{STUDY_PREFIX}{study_id}: unknown study {study_id!r} "
            f"(the store has: {', '.join(known) or 'no study'})"
        ) from None
    source = f"{STUDY_PREFIX}{study_id}"
    folder.mkdir()
    paths = []
    if args.analysis == "passive":
        if not logs.passive:
            raise ValueError(f"{source}: {_nothing(logs, 'passive trials')}")
        for i, one in enumerate(logs.passive):
            path = folder / f"passive-{i}.jsonl"
            write_passive(path, one.log)
            args.labels[path] = one.label
            paths.append(path)
    else:
        if not logs.episodes:
            raise ValueError(f"{source}: {_nothing(logs, 'hunts (episode logs)')}")
        for i, one in enumerate(logs.episodes):
            path = folder / f"episode-{i}.jsonl"
            write_lines(path, one.lines)
            args.labels[path] = one.label
            paths.append(path)
    args.sources.append(_source_summary(source, logs, len(paths), logs.notes))
    return paths


def _export_files(args: argparse.Namespace, folder: Path) -> list[Path]:
    from app.exports.study_logs import export_logs, is_study_export

    if not is_study_export(folder):
        raise ValueError(
            f"{folder}: a folder without a manifest.json: give log files, a study export's folder "
            f"(`treasurehunt export --study`), {SESSION_PREFIX}ID or {STUDY_PREFIX}ID"
        )
    logs = export_logs(folder)
    files = logs.passive if args.analysis == "passive" else logs.episodes
    if not files:
        what = "passive trials" if args.analysis == "passive" else "hunts (episode logs)"
        raise ValueError(f"{folder}: {_nothing(logs, what, f'the export of study {logs.study!r}')}")
    for f in files:
        args.labels[f.path] = f.label
    args.sources.append(_source_summary(str(folder), logs, len(files), ()))
    return [f.path for f in files]


def _nothing(logs, what: str, subject: str = "the study") -> str:
    left = ", ".join(f"{n} {why.replace('_', ' ')}" for why, n in logs.left_out.items() if n)
    return (
        f"{subject} has no {what} of its included participants ({logs.participants} included"
        f"{'; left out: ' + left if left else ''}): nothing to fit"
    )


def _source_summary(source: str, logs, n_files: int, notes) -> dict:
    return {
        "source": source,
        "study": logs.study,
        "participants": logs.participants,
        "left_out_participants": dict(logs.left_out),
        "files": n_files,
        "notes": list(notes),
    }


def _write_passive_session(store, session_id: str, path: Path) -> None:
    from sim.passive_log import write_passive_log

    log = store.passive_log(session_id)  # a session that is not a participant's: NoPassiveLog, a ValueError
    write_passive_log(path, log.header, log.trials)
