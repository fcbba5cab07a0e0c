"""`treasurehunt bench`: every scenario × strategy × condition × seed headless, with tables and figures.

Writes into `--out`: runs.csv (one row per episode, with `mode_share_<mode>`: the fraction of its steps in
each mode label seen in the batch), summary.csv and summary.json (per scenario × strategy
× condition: n, mean, s.d., 95 % CI), trajectories_*.png and bars_*.png, bench.json (command, timing,
executor), and errors.log when an episode failed. Exits 1 when any episode failed (after writing
everything), 2 on bad input, 130 on Ctrl-C.

Nothing finished is lost: the output folder is checked by writing to it before the first episode, and
every episode is appended to its journal, episodes.jsonl, as its chunk finishes (app.batch). `--resume DIR`
runs only the episodes that DIR's journal lacks, then writes every file as an uninterrupted run would;
without plan options it takes the recorded ones, and it refuses options that would change the plan
(scenarios, strategies, conditions, seeds, --max-steps, --params, --no-figures), naming each difference.
The executor, --jobs and --chunk-size may change: they do not change the rows.

--jobs is capped at the number of episodes to run and at the cores available (said on stderr), unless
--force-jobs is given.
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

from app.commands.options import comma_separated


def add_parser(subparsers: argparse._SubParsersAction) -> None:
    from app.presets import preset_names

    p = subparsers.add_parser(
        "bench",
        help="run a batch of episodes headless; write runs, summaries and figures",
        description="Run every combination of scenarios × strategies × conditions × seeds headless, "
        "in chunks on a process pool (or on Dask), and write runs.csv, summary.csv, summary.json, "
        "figures and bench.json into --out. A preset fills scenarios, strategies and conditions; "
        "options given beside it replace the preset's lists.",
    )
    p.add_argument("--preset", help=f"a named experiment: {', '.join(preset_names())}")
    p.add_argument("--scenarios", type=comma_separated, help="comma-separated scenario names or files")
    p.add_argument("--strategies", type=comma_separated, help="comma-separated strategy names")
    p.add_argument(
        "--conditions", type=comma_separated, help="comma-separated conditions, e.g. fog,none,fog+money"
    )
    p.add_argument(
        "--seeds",
        type=int,
        default=None,
        help="number of seeds per combination (default: the preset's, 20 for every preset; else 20)",
    )
    p.add_argument("--seed-start", type=int, default=None, help="first seed (default 0)")
    p.add_argument("--jobs", type=int, default=None, help="worker processes (default: the cores available)")
    p.add_argument(
        "--force-jobs",
        action="store_true",
        help="start --jobs workers even beyond the episodes to run or the cores available",
    )
    p.add_argument("--chunk-size", type=int, default=None, help="episodes per task (default: automatic)")
    p.add_argument(
        "--dask",
        metavar="ADDRESS",
        help="run the chunks on a Dask scheduler at ADDRESS, or 'local' for a LocalCluster of --jobs workers",
    )
    p.add_argument(
        "--params",
        action="append",
        default=[],
        metavar="NAME=FILE",
        help="parameters for strategy NAME from a JSON file (repeatable)",
    )
    where = p.add_mutually_exclusive_group(required=True)
    where.add_argument("--out", help="output directory (created; files in it are replaced)")
    where.add_argument(
        "--resume",
        metavar="DIR",
        help="finish the interrupted batch in DIR: run only the episodes its journal (episodes.jsonl) lacks",
    )
    p.add_argument("--max-steps", type=int, default=None, help="cut each episode after this many steps")
    p.add_argument(
        "--start",
        choices=("scenario", "random"),
        default=None,
        help="scenario: each scenario's start pose (or its start region; the default); random: a start "
        "position and heading drawn from each episode's seed over the whole free workspace",
    )
    p.add_argument("--no-figures", action="store_true", help="write no PNG figures")
    p.set_defaults(handler=handle)


def _params_files(items: list[str]) -> dict[str, str]:
    out: dict[str, str] = {}
    for item in items:
        name, sep, path = item.partition("=")
        if not sep or not name.strip() or not path.strip():
            raise ValueError(f"--params expects NAME=FILE, got {item!r}")
        if name.strip() in out:
            raise ValueError(f"--params gives strategy {name.strip()!r} twice")
        out[name.strip()] = path.strip()
    return out


MAX_SEEDS = 100_000  # seeds per combination: more is no experiment (and the plan must fit in memory)

# The options that make the plan (what a resumed batch must keep), with their names for messages.
PLAN_OPTIONS = (
    "preset",
    "scenarios",
    "strategies",
    "conditions",
    "seeds",
    "seed_start",
    "max_steps",
    "params",
    "start",
)
RECORD_OPTIONS = {
    "scenarios": "--scenarios",
    "scenario_hashes": "the content of the scenarios",
    "strategies": "--strategies",
    "conditions": "--conditions",
    "seeds": "--seeds/--seed-start",
    "max_steps": "--max-steps",
    "start": "--start",
    "params": "--params",
    "figures": "--no-figures",
}


def _plan_options_given(args: argparse.Namespace) -> bool:
    return args.no_figures or any(getattr(args, name) not in (None, []) for name in PLAN_OPTIONS)


def _writable(out: Path, option: str) -> None:
    """Create `out` and write a probe file in it, so that an unwritable folder fails before any episode."""
    try:
        out.mkdir(parents=True, exist_ok=True)
        probe = out / ".write-probe"
        probe.write_bytes(b"")
        probe.unlink()
    except OSError as exc:
        raise ValueError(
            f"{option} {out}: cannot write the results there ({exc.strerror or exc}); "
            "give a folder that can be created and written"
        ) from None


def _differences(now: dict, recorded: dict) -> list[str]:
    now = json.loads(json.dumps(now))  # as the journal holds it (lists, not tuples)
    return [
        f"{label}: {now.get(key)!r} now, {recorded.get(key)!r} recorded"
        for key, label in RECORD_OPTIONS.items()
        if now.get(key) != recorded.get(key)
    ]


def handle(args: argparse.Namespace) -> int:
    from app import batch
    from app.presets import check_registered, get_preset
    from strategies.registry import strategy_names

    started = time.perf_counter()
    resume = args.resume is not None
    option = "--resume" if resume else "--out"
    out = Path(args.resume if resume else args.out)
    journal_path = out / batch.JOURNAL
    recorded: dict | None = None
    done: list[batch.EpisodeResult] = []
    if resume:
        if not journal_path.is_file():
            raise ValueError(
                f"--resume {out}: no bench journal ({batch.JOURNAL}) there; start a batch with --out {out}"
            )
        recorded, done = batch.read_journal(journal_path)
        if not _plan_options_given(args):
            for name, value in recorded["options"].items():
                setattr(args, name, value)

    scenarios, strategies, conditions = args.scenarios, args.strategies, args.conditions
    n_seeds = 20 if args.seeds is None else args.seeds
    seed_start = 0 if args.seed_start is None else args.seed_start
    if args.preset is not None:
        preset = get_preset(args.preset)
        n_seeds = preset.seeds if args.seeds is None else args.seeds
        scenarios = scenarios or list(preset.scenarios)
        conditions = conditions or list(preset.conditions)
        if strategies is None:
            check_registered(preset, strategy_names())
            strategies = list(preset.strategies)
    missing = [
        opt
        for opt, value in (
            ("--scenarios", scenarios),
            ("--strategies", strategies),
            ("--conditions", conditions),
        )
        if not value
    ]
    if missing:
        raise ValueError(f"give {', '.join(missing)} (or --preset)")
    if not 1 <= n_seeds <= MAX_SEEDS:
        raise ValueError(f"--seeds must be from 1 to {MAX_SEEDS}, got {n_seeds}")
    if seed_start < 0:
        raise ValueError(f"--seed-start must be >= 0, got {seed_start}")
    if args.max_steps is not None and args.max_steps < 1:
        raise ValueError(f"--max-steps must be >= 1, got {args.max_steps}")
    if args.chunk_size is not None and args.chunk_size < 1:
        raise ValueError(f"--chunk-size must be >= 1, got {args.chunk_size}")
    if args.jobs is not None and args.jobs < 1:
        raise ValueError(f"--jobs must be >= 1, got {args.jobs}")

    plan = batch.plan_batch(
        scenarios,
        strategies,
        conditions,
        range(seed_start, seed_start + n_seeds),
        params_files=_params_files(args.params),
        figures=not args.no_figures,
        start=args.start or "scenario",
    )
    plan_record = batch.plan_record(plan, args.max_steps, args.start or "scenario")
    if recorded is not None:
        diffs = _differences(plan_record, recorded["plan"])
        if diffs:
            raise ValueError(
                f"--resume {out}: the options differ from the recorded batch's ({'; '.join(diffs)}); "
                "give the recorded options, or none to take them from the journal"
            )
    all_jobs = batch.expand_jobs(plan)
    kept = {
        r.index: r
        for r in done
        if r.index < len(all_jobs)
        and _same_job(r.row, all_jobs[r.index])
        and not str(r.row.get("error") or "").startswith("chunk failed")  # a dead worker: run it again
    }
    todo = [job for job in all_jobs if job.index not in kept]

    jobs = _workers(args, len(todo), batch.available_cores())
    chunk_size = args.chunk_size or batch.default_chunk_size(len(todo), jobs)  # validated above
    chunks = batch.chunk_jobs(todo, chunk_size)
    _writable(out, option)
    executor = batch.executor_name(jobs, args.dask)
    options = {
        "preset": args.preset,
        "scenarios": list(scenarios),
        "strategies": list(strategies),
        "conditions": list(conditions),
        "seeds": n_seeds,
        "seed_start": seed_start,
        "max_steps": args.max_steps,
        "params": list(args.params),
        "no_figures": bool(args.no_figures),
        "start": args.start,
    }
    journal = open(journal_path, "a" if resume else "w", encoding="utf-8")  # noqa: SIM115 - closed below
    if not resume:
        journal.write(json.dumps({"type": "plan", "plan": plan_record, "options": options}) + "\n")
        journal.flush()
    if kept and todo:
        print(
            f"treasurehunt: resuming {out}: {len(kept)} of {len(all_jobs)} episodes are done, "
            f"running the other {len(todo)}",
            file=sys.stderr,
        )

    from tqdm import tqdm

    bar = tqdm(total=len(todo), unit="ep", file=sys.stderr, desc=f"bench ({executor})", leave=True)
    counts = {"chunks": 0, "failed": 0}

    def on_chunk(results: list[batch.EpisodeResult]) -> None:
        journal.writelines(batch.journal_line(r) for r in results)
        journal.flush()
        counts["chunks"] += 1
        counts["failed"] += sum(r.row["error"] is not None for r in results)
        bar.set_postfix_str(f"chunks {counts['chunks']}/{len(chunks)}, failed {counts['failed']}")
        bar.update(len(results))

    run_start = time.perf_counter()
    try:
        new = batch.execute(
            chunks, batch.RunSettings(max_steps=args.max_steps), jobs=jobs, dask=args.dask, on_chunk=on_chunk
        )
    except KeyboardInterrupt:
        bar.close()
        journal.close()
        _, finished = batch.read_journal(journal_path)
        print(
            f"treasurehunt: interrupted: {len(finished)} of {len(all_jobs)} episodes are kept in "
            f"{journal_path}; `treasurehunt bench --resume {out}` runs the rest",
            file=sys.stderr,
        )
        return 130
    finally:
        bar.close()
        journal.close()
    run_s = time.perf_counter() - run_start
    results = sorted([*kept.values(), *new], key=lambda r: r.index)

    groups = batch.summarise(results)
    batch.write_runs_csv(out / "runs.csv", results)
    batch.write_summary_csv(out / "summary.csv", groups)
    batch.write_summary_json(out / "summary.json", groups, plan)
    failed = batch.write_errors(out / "errors.log", results)
    figures = []
    if plan.figures:
        from app.bench_figures import write_figures

        figures = write_figures(out, plan.scenarios, plan.conditions, results, groups, plan.seeds[0])
    elapsed_s = time.perf_counter() - started
    n = len(results)
    ran = len(new)
    record = {
        "command": ["treasurehunt", *getattr(args, "argv", [])],
        "preset": args.preset,
        "scenarios": [sc.id for sc in plan.scenarios],
        "strategies": list(plan.strategies),
        "conditions": list(plan.conditions),
        "seeds": list(plan.seeds),
        "max_steps": args.max_steps,
        "episodes": n,
        "resumed": len(kept),
        "failed": failed,
        "elapsed_s": elapsed_s,
        "run_s": run_s,
        "episodes_per_s": ran / run_s if run_s > 0 else None,
        "jobs": jobs,
        "executor": executor,
        "chunk_size": chunk_size,
        "chunks": len(chunks),
        "figures": [p.name for p in figures],
    }
    (out / "bench.json").write_text(json.dumps(record, indent=1) + "\n", encoding="utf-8")

    print(batch.summary_table(groups))
    print(
        f"{ran} episodes in {run_s:.1f} s ({record['episodes_per_s'] or 0:.2f} episodes/s, {executor}, "
        f"{jobs} jobs, "
        f"{len(chunks)} chunks of ≤ {chunk_size}); {elapsed_s:.1f} s in all; wrote {out}/"
    )
    if failed:
        print(
            f"treasurehunt: {failed} of {n} episodes failed: see the 'error' column of "
            f"{out / 'runs.csv'} and {out / 'errors.log'}",
            file=sys.stderr,
        )
        return 1
    return 0


def _same_job(row: dict, job: object) -> bool:
    return (row.get("scenario"), row.get("strategy"), row.get("condition"), row.get("seed")) == (
        job.scenario.id,
        job.strategy,
        job.condition,
        job.seed,
    )


def _workers(args: argparse.Namespace, n_todo: int, cores: int) -> int:
    """--jobs, capped at the episodes to run and at the cores (for a local pool or cluster) unless forced."""
    if args.jobs is None:
        return max(1, min(cores, n_todo))
    if args.force_jobs or (args.dask is not None and args.dask != "local"):
        return args.jobs
    cap = max(1, min(cores, n_todo))
    if args.jobs > cap:
        why = f"{cores} cores available" if cores <= n_todo else f"{n_todo} episodes to run"
        print(
            f"treasurehunt: --jobs {args.jobs} capped at {cap} ({why}); --force-jobs starts {args.jobs}",
            file=sys.stderr,
        )
        return cap
    return args.jobs
