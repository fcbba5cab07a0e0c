"""Cost of the passive fits: tables, fitting per participant, and the whole recovery.

    python -m benchmarks.bench_fit_passive [--repeats 5] [--agents 50] [--out bench_fit_passive.json]

1. `FitTables.of` for the default 4-cue table (the heuristics' decisions on all 81 difference patterns at
   the 300 grid values of γ, the 16 subset rules and their information values): once per fit.
2. `fit_passive` on 10 / 50 / 100 parsed logs (synthetic participants of 480 trials, 240 of them test),
   sizes interleaved within each repeat; reading the files (`load_passive_logs`) timed apart.
3. `treasurehunt fit recover passive --agents N` end to end (simulate 2N agents, write 2N logs, read them
   back, fit, write tables and figures), in-process, `--recover-repeats` times.

Target: recovery of 50 agents <= 10 min on this 2-core machine. The machine is shared by
other jobs: read the medians and the CPU time beside the wall time.
"""

from __future__ import annotations

import argparse
import contextlib
import json
import os
import platform
import tempfile
import time
from pathlib import Path

import numpy as np

from app.commands.fit.logs import load_passive_logs
from app.commands.fit.passive.command import add_recover_arguments
from app.commands.fit.passive.recovery import run_recover, trial_records
from sim.passive_log import passive_header, write_passive_log
from strategies.fit.passive import FitTables, PairModel, fit_passive, simulate_heuristic_agent
from strategies.stimuli import DEFAULT_CUES

SIZES = (10, 50, 100)


def _clock() -> tuple[float, float]:
    return time.perf_counter(), time.process_time()


def _since(start: tuple[float, float]) -> tuple[float, float]:
    wall, cpu = _clock()
    return wall - start[0], cpu - start[1]


def _medians(samples: list[tuple[float, float]]) -> list[float]:
    return [float(np.median([s[0] for s in samples])), float(np.median([s[1] for s in samples]))]


def _write_logs(folder: Path, n: int) -> list[Path]:
    cues = [{"name": c.name, "values": list(c.values), "validity": c.validity} for c in DEFAULT_CUES]
    names = ("ProbGain", "LogOdds", "InfoFree")
    levels = ("none", "moderate", "intense")
    paths = []
    for i in range(n):
        trials, answers = simulate_heuristic_agent(
            names[i % 3], levels[i % 3], 0.2, 0.1, seed=i, cues=DEFAULT_CUES
        )
        path = folder / f"p{i:03d}.jsonl"
        write_passive_log(path, passive_header(cues, participant=f"p{i:03d}"), trial_records(trials, answers))
        paths.append(path)
    return paths


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeats", type=int, default=5)
    parser.add_argument("--agents", type=int, default=50, help="agents of each kind in the recovery run")
    parser.add_argument("--recover-repeats", type=int, default=1)
    parser.add_argument("--out", type=Path, default=None, help="write the figures as JSON here")
    args = parser.parse_args()

    model = PairModel(tuple(c.name for c in DEFAULT_CUES), tuple(c.validity for c in DEFAULT_CUES))
    tables_s = []
    for _ in range(args.repeats):
        start = _clock()
        FitTables.of(model)
        tables_s.append(_since(start))

    with tempfile.TemporaryDirectory() as tmp:
        paths = _write_logs(Path(tmp), max(SIZES))
        read_s, fit_s = [], {n: [] for n in SIZES}
        logs = None
        for _ in range(args.repeats):
            start = _clock()
            logs = load_passive_logs(paths)
            read_s.append(_since(start))
            for n in SIZES:
                start = _clock()
                fit_passive(logs[:n])
                fit_s[n].append(_since(start))

    recover = []
    for r in range(args.recover_repeats):
        with tempfile.TemporaryDirectory() as tmp:
            # the command's own options at their defaults (a Namespace written out here went stale
            # when the response-time options came)
            options = argparse.ArgumentParser()
            add_recover_arguments(options)
            ns = options.parse_args([])
            ns.agents, ns.seed, ns.out = args.agents, r, Path(tmp) / "rec"
            start = _clock()
            with (
                open(os.devnull, "w") as devnull,
                contextlib.redirect_stdout(devnull),
                contextlib.redirect_stderr(devnull),
            ):
                run_recover(ns)
            recover.append(_since(start))

    result = {
        "command": "python -m benchmarks.bench_fit_passive "
        f"--repeats {args.repeats} --agents {args.agents} --recover-repeats {args.recover_repeats}",
        "machine": {"cpus": os.cpu_count(), "python": platform.python_version()},
        # [wall, cpu] medians in seconds
        "tables_s_median": _medians(tables_s),
        "read_100_logs_s_median": _medians(read_s),
        "fit_s_median": {str(n): _medians(v) for n, v in fit_s.items()},
        "recover": {
            "agents_each_kind": args.agents,
            "wall_s": [w for w, _ in recover],
            "cpu_s": [c for _, c in recover],
            "target_s": 600,
        },
    }
    print(f"# {result['command']}")
    print(f"medians of {args.repeats} repeats, wall | CPU")
    w, c = result["tables_s_median"]
    print(f"FitTables.of, 4 cues, 300 γ:     {w * 1e3:8.1f} | {c * 1e3:8.1f} ms")
    w, c = result["read_100_logs_s_median"]
    print(f"load_passive_logs, 100 files:   {w * 1e3:8.1f} | {c * 1e3:8.1f} ms")
    for n in SIZES:
        w, c = result["fit_s_median"][str(n)]
        print(
            f"fit_passive, {n:>3} participants: {w * 1e3:8.1f} | {c * 1e3:8.1f} ms "
            f"({c / n * 1e3:.2f} ms CPU per participant, tables included)"
        )
    for w, c in recover:
        verdict = "met" if w <= 600 else "NOT met"
        print(
            f"fit recover passive --agents {args.agents} ({2 * args.agents} logs): wall {w:.1f} s, "
            f"CPU {c:.1f} s; target <= 600 s: {verdict}"
        )
    if args.out:
        args.out.write_text(json.dumps(result, indent=1) + "\n")


if __name__ == "__main__":
    main()
