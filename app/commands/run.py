"""`treasurehunt run`: one headless episode; prints its metrics (from the event log).

With `--strategy replay --replay LOG` the episode runs under the log's seed (a different --seed is
refused, naming both) and stops at the log's last step. A log without an end row (its run was killed) is
played to its last step: stderr says the source was incomplete, the metrics are of what was played and
the new log ends with reason `stopped`. A header-only or empty log is refused, saying which.
--max-steps must be >= 1, and --replay is refused with any other strategy.
"""

from __future__ import annotations

import argparse
import json
import sys

from app.commands import output_path


def add_parser(subparsers: argparse._SubParsersAction) -> None:
    from strategies.registry import strategy_names

    p = subparsers.add_parser(
        "run",
        help="run one episode headless and print its metrics",
        description="Run one episode of a scenario under a condition with a strategy, headless. Prints the "
        "metrics computed from the episode's event log (a table, or one JSON object with --json).",
    )
    p.add_argument(
        "--scenario", required=True, help="a shipped scenario name (see `scenario list`) or a file path"
    )
    p.add_argument(
        "--condition",
        default="none",
        help="none, time, money, fog or a combination like fog+money; values override the "
        "scenario's: time=SECONDS, money=BUDGET, fog=METRES (default: none)",
    )
    p.add_argument(
        "--seed", type=int, default=None, help="episode seed (default 0; with --replay, the log's)"
    )
    p.add_argument("--strategy", required=True, help=f"one of: {', '.join(strategy_names())}")
    p.add_argument("--replay", metavar="LOG", help="the log to play back, for --strategy replay")
    p.add_argument(
        "--params", metavar="FILE", help='strategy parameters as JSON: {"strategy": NAME, "params": {...}}'
    )
    p.add_argument("--log", metavar="FILE", help="write the event log here (JSON Lines)")
    p.add_argument("--json", action="store_true", help="print the metrics as one JSON object")
    p.add_argument("--max-steps", type=int, default=None, help="stop after this many steps")
    p.add_argument("--known-map", action="store_true", help="give the agent the obstacle map")
    p.set_defaults(handler=handle)


def handle(args: argparse.Namespace) -> int:
    from sim.episode import Episode
    from sim.log import JsonlWriter, MemoryLog, parse_rows
    from sim.metrics import metrics_from_log
    from sim.runner import run_episode
    from sim.scenario import load_scenario
    from strategies.registry import make_strategy

    if args.max_steps is not None and args.max_steps < 1:
        raise ValueError(f"--max-steps must be >= 1, got {args.max_steps}")
    if args.seed is not None and args.seed < 0:
        raise ValueError(f"--seed must be a non-negative integer, got {args.seed}")
    if args.replay is not None and args.strategy != "replay":
        raise ValueError(f"--replay {args.replay} is for --strategy replay, not --strategy {args.strategy!r}")
    max_steps = args.max_steps
    seed = 0 if args.seed is None else args.seed
    source = None
    if args.strategy == "replay" and args.replay is not None:
        if args.params is not None:
            raise ValueError(f"strategy 'replay' takes no parameters (--params {args.params})")
        source = _read_replay(args.replay)
        logged_seed = source.header.get("seed")
        if args.seed is not None and args.seed != logged_seed:
            raise ValueError(
                f"--seed {args.seed} differs from the seed of the log {args.replay} ({logged_seed}); "
                "a replay runs under its log's seed: omit --seed"
            )
        seed = logged_seed
        if not source.steps:
            raise ValueError(
                f"--replay {args.replay}: header-only log (the run stopped before its first step); "
                "nothing to replay"
            )
        played = len(source.steps)
        max_steps = played if max_steps is None else min(max_steps, played)
    scenario = load_scenario(args.scenario)
    if source is not None and source.header.get("scenario", {}).get("content_hash") == scenario.content_hash:
        from sim.log import logged_scenario

        # from the logged start (a study hunt's is drawn from a region its scenario file lacks), and under
        # the logged horizon and budget when the condition is the logged one
        same = source.header.get("condition", {}).get("name") == args.condition
        try:
            scenario = logged_scenario(
                scenario, source.header if same else {"start_pose": source.header.get("start_pose")}
            )
        except ValueError as exc:
            raise ValueError(f"--replay {args.replay}: {exc}") from None
    episode = Episode(scenario, args.condition, seed, known_map=args.known_map)
    if source is not None:
        from strategies.base import ReplayStrategy

        strategy = ReplayStrategy(source)
    else:
        strategy = make_strategy(args.strategy, params_file=args.params, replay_log=args.replay)
    memory = MemoryLog()
    writer = JsonlWriter(output_path(args.log, "--log")) if args.log else None

    class Tee:
        def write(self, row: dict) -> None:
            memory.write(row)
            if writer is not None:
                writer.write(row)

    try:
        run_episode(episode, strategy, log=Tee(), max_steps=max_steps)
    finally:
        if writer is not None:
            writer.close()
    metrics = metrics_from_log(parse_rows(memory.rows))
    out = {
        "scenario": scenario.id,
        "condition": episode.condition.name,
        "seed": seed,
        "strategy": strategy.name,
        **metrics.as_dict(),
    }
    if args.json:
        print(json.dumps(out))
    else:
        width = max(len(k) for k in out)
        for key, value in out.items():
            shown = f"{value:.4f}" if isinstance(value, float) else ("-" if value is None else value)
            print(f"{key:<{width}}  {shown}")
    sys.stdout.flush()
    if source is not None and source.end is None:
        print(
            f"treasurehunt: the source log {args.replay} was incomplete (no end row: its run was cut short); "
            f"played its {len(source.steps)} steps, these are the metrics of what was played",
            file=sys.stderr,
        )
    return 0


def _read_replay(path: str):  # -> sim.log.EpisodeLog
    from sim.log import LogFormatError, read_log

    try:
        return read_log(path)
    except LogFormatError as exc:
        raise ValueError(f"--replay {exc}") from None
    except FileNotFoundError:
        raise ValueError(f"--replay {path}: no such log file") from None
    except IsADirectoryError:
        raise ValueError(f"--replay {path}: is a folder, not a log file") from None
    except OSError as exc:
        raise ValueError(f"--replay {path}: cannot read the log ({exc.strerror or exc})") from None
