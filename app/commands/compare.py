"""`treasurehunt compare study:ID --out FILE`: robot strategies on the very worlds of a study's hunts.

Each included participant's hunt that ran to its own end (the hunts the fits read: `skip_reason`) is run
again by each robot strategy on its world as it was — the logged scenario, condition and seed, from the
participant's logged start pose (`sim.log.logged_scenario`) — and its metrics (`sim.metrics`) are kept beside
the participant's own. The JSON document (schema `treasurehunt.compare/1`):

    {"strategies": [...], "hunts": [{participant, group, session, episode, condition, family, scenario_id,
      seed, "person": {metrics}, "robots": {strategy: {metrics}}}], "families": {family: {"n_hunts",
      "person": {metric: mean}, "robots": {strategy: {metric: mean}}}}, "skipped": {...}}

The robots run with their default parameters; a seed is kept as text (a study's are 128-bit). The web app
runs this as a fit job (`analysis` `robots`) and its results page draws the robots' means beside the
participants' marks (app.results.plots.hunts).
"""

from __future__ import annotations

import argparse
import json
from collections import Counter
from pathlib import Path
from typing import Any

from app.commands.import_cmd import add_database_options

DEFAULT_STRATEGIES = ("adaptive-switch", "frontier", "forward-explore")
SCHEMA = "treasurehunt.compare/1"


def strategy_names(text: str) -> tuple[str, ...]:
    from strategies.registry import REGISTRY

    names = tuple(dict.fromkeys(n.strip() for n in text.split(",") if n.strip()))
    unknown = [n for n in names if n not in REGISTRY or n in ("replay", "keyboard")]
    if not names or unknown:
        known = ", ".join(sorted(n for n in REGISTRY if n not in ("replay", "keyboard")))
        raise argparse.ArgumentTypeError(
            f"unknown strategies {', '.join(unknown) or '(none given)'}; known: {known}"
        )
    return names


def add_parser(subparsers: argparse._SubParsersAction) -> None:
    from app.commands.fit.command import add_study_options

    p = subparsers.add_parser(
        "compare",
        help="run robot strategies on the worlds of a study's hunts, beside the participants' own metrics",
        description="Run robot strategies on each included participant's hunt world (its scenario, "
        "condition, seed and start) and write their metrics beside the participant's as JSON.",
    )
    p.add_argument("study", metavar="study:ID", help="the stored study whose hunts' worlds the robots run")
    p.add_argument("--out", type=Path, required=True, help="where to write the comparison (JSON)")
    p.add_argument(
        "--strategies",
        type=strategy_names,
        default=DEFAULT_STRATEGIES,
        metavar="A,B,...",
        help=f"robot strategies, default parameters (default {','.join(DEFAULT_STRATEGIES)})",
    )
    add_study_options(p)
    add_database_options(p)
    p.set_defaults(handler=run)


def run(args: argparse.Namespace) -> int:
    from app.commands.fit.command import STUDY_PREFIX
    from app.commands.fit.logs import skip_reason
    from app.commands.fit.progress import FitProgress
    from app.exports.study_logs import study_logs
    from app.store import Store, UnknownStudy, database_url_for
    from sim.log import parse_rows

    if not args.study.startswith(STUDY_PREFIX):
        raise ValueError(f"{args.study}: give the study as {STUDY_PREFIX}ID")
    study_id = args.study.removeprefix(STUDY_PREFIX)
    with Store(database_url_for(args.data_dir, args.database_url)) as store:
        try:
            logs = study_logs(
                store, study_id, include_pilot=args.include_pilot, participants=args.participants
            )
        except UnknownStudy:
            raise ValueError(f"{args.study}: unknown study {study_id!r}") from None
    worlds, skipped = [], Counter()
    for one in logs.episodes:
        log = parse_rows([json.loads(line) for line in one.lines])
        reason = skip_reason(log)
        if reason is None:
            worlds.append((one.label, log))
        else:
            skipped[reason] += 1
    if not worlds:
        raise ValueError(
            f"{args.study}: no hunt of its included participants ran to its end: nothing to compare"
        )
    progress = FitProgress.of(args)
    hunts = [
        _compare(label, log, args.strategies)
        for label, log in progress.over(
            worlds, "robots on the hunts' worlds", "hunt", [lb.participant for lb, _ in worlds]
        )
    ]
    document = {
        "schema": SCHEMA,
        "study": study_id,
        "strategies": list(args.strategies),
        "params": "each strategy's defaults",
        "hunts": hunts,
        "families": _families(hunts, args.strategies),
        "skipped": {"n_hunts": len(logs.episodes), "n_used": len(worlds), "by_reason": dict(skipped)},
    }
    args.out.parent.mkdir(parents=True, exist_ok=True)
    args.out.write_text(json.dumps(document, indent=1, allow_nan=False) + "\n", encoding="utf-8")
    print(f"{len(hunts)} hunts' worlds, {len(args.strategies)} robots each; wrote {args.out}")
    return 0


def _metrics(log: Any) -> dict[str, Any]:
    from app.results.study import HUNT_METRICS as METRICS  # the metrics the results page shows
    from sim.metrics import ETA_MIN_D_M, metrics_from_log

    m = metrics_from_log(log).as_dict()
    out = {k: m.get(k) for k in METRICS}
    out["short_path"] = bool(m.get("D_m") is not None and m["D_m"] < ETA_MIN_D_M)
    return out


def _compare(label: Any, log: Any, strategies: tuple[str, ...]) -> dict[str, Any]:
    from app.results.study import condition_family
    from sim.episode import Episode
    from sim.log import MemoryLog, logged_scenario, parse_rows
    from sim.runner import run_episode
    from sim.scenario import load_scenario
    from strategies.registry import make_strategy

    header = log.header
    scenario = logged_scenario(load_scenario(header["scenario"]["id"]), header)
    condition, seed = header["condition"]["name"], int(header["seed"])
    robots = {}
    for name in strategies:
        memory = MemoryLog()
        run_episode(Episode(scenario, condition, seed), make_strategy(name), log=memory)
        robots[name] = _metrics(parse_rows(memory.rows))
    return {
        "participant": label.participant,
        "group": label.group,
        "session": label.session,
        "episode": label.episode,
        "condition": condition,
        "family": condition_family(header["condition"]),
        "scenario_id": scenario.id,
        "seed": str(seed),
        "person": _metrics(log),
        "robots": robots,
    }


def _mean(values: list[Any]) -> float | None:
    kept = [float(v) for v in values if v is not None]
    return sum(kept) / len(kept) if kept else None


def _families(hunts: list[dict[str, Any]], strategies: tuple[str, ...]) -> dict[str, Any]:
    """Per condition family: the participants' and each robot's mean of every metric over the same worlds
    (η over paths under 2 m left out, as everywhere)."""
    from app.results.study import HUNT_METRICS as METRICS

    def mean_of(rows: list[dict[str, Any]], metric: str) -> float | None:
        eta = metric.startswith("eta_")
        return _mean([r[metric] for r in rows if not (eta and r["short_path"])])

    out: dict[str, Any] = {}
    for family in sorted({h["family"] for h in hunts}):
        mine = [h for h in hunts if h["family"] == family]
        out[family] = {
            "n_hunts": len(mine),
            "person": {m: mean_of([h["person"] for h in mine], m) for m in METRICS},
            "robots": {
                s: {m: mean_of([h["robots"][s] for h in mine], m) for m in METRICS} for s in strategies
            },
        }
    return out
