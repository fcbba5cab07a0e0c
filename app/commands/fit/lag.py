"""`treasurehunt fit lag` and `treasurehunt fit recover lag`: the observation-lag model tests.

    treasurehunt fit lag LOGS... --out lag.json [--figures DIR] [--max-lag 10] [--alpha 0.05]
    treasurehunt fit recover lag --agents 50 --seed 0 --out DIR [--episodes-per-agent 3]

`fit lag` reads episode logs (several episodes a file allowed), runs `strategies.fit.lag.fit_lag` per
condition and writes its JSON document (schema `treasurehunt.fit.lag/1`: G, df, p-value and its
Holm-corrected value per m, "not tested" where df is 0, the selected lag and the paper's beside it, and a
flags table per condition) and prints the same, flags included. With `--figures`: `lag_tests.csv` (one
row per condition × m), `lagged_tables.csv` (the counts of (O_{k-m}, D_k), m = 1..max_lag, non-zero cells) and
`lag_pvalues.png` (p-value against m per condition, α marked). With `--params-dir`: per condition
`lagged_<condition>.json`, the `lagged` strategy's parameter file with delay_steps = selected lag − 1
(row k's decision acts on row k − 1's observation: lag 1 is no delay), so that `--params` runs an agent
whose perception runs that late; a reading of the lag as a delay, which the recovery tests.

`fit recover lag` draws, for each agent, a perception delay d uniform in 0..--max-delay (true lag d + 1,
see `strategies.lagged`), runs `lagged` (base `--base`) through `sim.runner.run_episode` into a
`MemoryLog` for `--episodes-per-agent` episodes per condition, fits each agent × condition alone and
writes `recovery.csv` (true and selected lags, p-values), `confusion_<condition>_<rule>.csv`,
`recovery.json` (Pearson r, bias, exact and ±1 agreement per condition and selection rule) and
`recovery_confusion.png`. A selected lag of "> max_lag" counts as max_lag + 1 in r and bias, and has
its own column in the confusion matrix; an agent whose reading stopped at an untested m has no lag and
is left out of both, counted as `not_tested`.
"""

from __future__ import annotations

import argparse
import csv
import json
import math
from pathlib import Path

from app.commands.options import nonnegative_int


def add_fit_arguments(parser: argparse.ArgumentParser) -> None:
    _test_options(parser)
    parser.add_argument(
        "--params-dir",
        type=Path,
        default=None,
        help="also write lagged_<condition>.json: the `lagged` strategy's parameters with "
        "delay_steps = selected lag - 1 (for --params)",
    )
    parser.add_argument("--base", default="forward-explore", help="base strategy named in those files")
    parser.add_argument(
        "--seed", type=nonnegative_int, default=0, help="seed of the permutations (default 0)"
    )


def _test_options(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--max-lag", type=int, default=10, help="test lags m+1 against m for m = 1..this")
    parser.add_argument("--alpha", type=float, default=0.05, help="significance level (default 0.05)")
    parser.add_argument(
        "--centre-bearing-deg",
        type=float,
        default=5.0,
        help="a visible target within ± this bearing is 'centre' (default 5)",
    )
    parser.add_argument(
        "--permutations",
        type=int,
        default=0,
        help="p-values by shuffling O_{k-m-1} within windows this many times (for sparse windows; "
        "see strategies.fit.lag); default 0: the χ² p of G",
    )
    parser.add_argument(
        "--no-previous-decision",
        action="store_true",
        help="leave D_{k-1} out of the windows (the models then hold observations only)",
    )


def _fit_options(args: argparse.Namespace) -> dict:
    from strategies.fit.lag import Discretisation

    return {
        "max_lag": args.max_lag,
        "alpha": args.alpha,
        "discretisation": Discretisation(centre_bearing_deg=args.centre_bearing_deg),
        "previous_decision": not args.no_previous_decision,
        "permutations": args.permutations,
    }


def run_fit(args: argparse.Namespace) -> int:
    from app.commands.fit.logs import by_group, load_fit_episodes
    from app.commands.fit.progress import FitProgress
    from strategies.fit.lag import fit_lag

    progress = FitProgress.of(args)
    found = load_fit_episodes(args.logs, getattr(args, "labels", None), progress=progress)
    logs = [e.log for e in found.used]
    with progress.counter("lag tests", "fit", 1) as count:
        result = fit_lag(logs, **_fit_options(args), seed=args.seed)
        count(1)
    document = result.to_document() | {
        "participants": (participants := _participants(found)),
        "groups": by_group(participants, ("n_episodes",)),
        "sources": list(getattr(args, "sources", [])),
        "skipped": found.skipped_document(),
    }
    args.out.parent.mkdir(parents=True, exist_ok=True)
    args.out.write_text(json.dumps(document, indent=1) + "\n", encoding="utf-8")
    line = found.skipped_line()
    if line:
        print(line)
    print_document(document)
    if args.figures is not None:
        _write_figures(result, logs, args.figures)
    if args.params_dir is not None:
        _write_params(result, args.params_dir, args.base)
    print(f"wrote {args.out}")
    return 0


def print_document(document: dict) -> None:
    """The console summary, read from the document written to --out (so the two cannot disagree)."""
    from app.commands.fit.flags import print_flags

    print(f"tests corrected by {document['correction']}")
    for name, c in document["conditions"].items():
        selected = {
            "selected": c["selected_lag"],
            "above-max-lag": f"> {document['max_lag']}",
            "not-tested": "none (not tested)",
        }[c["selection"]]
        last = c["last_significant_lag"] if c["last_significant_lag"] is not None else "none (not tested)"
        paper = c["paper_selected_lag"] if c["paper_selected_lag"] is not None else "-"
        without = c["episodes_without_rows"]
        skipped = f" ({without} without rows left out)" if without else ""
        tested = sum(t["tested"] for t in c["tests"])
        print(
            f"{name}: {c['episodes']} episodes{skipped}, {c['rows']} rows, {tested} of {len(c['tests'])} "
            f"tests tested: selected lag {selected} (paper: {paper}); last significant lag {last}"
        )
        print_flags(c["flags"])


def _participants(found) -> list[dict]:
    """Per participant of a study: group, and the episodes and step rows (per condition) that went into the
    pooled tests (the tests pool every episode of a condition)."""
    from app.commands.fit.logs import by_participant

    def rows(_: int, one) -> dict:
        condition = str(one.log.header.get("condition", {}).get("name"))
        return {"rows_by_condition": {condition: len(one.log.steps)}}

    return by_participant(found, rows)


def _write_params(result, folder: Path, base: str) -> None:
    from strategies.lagged import LaggedParams
    from strategies.params import save_params
    from strategies.registry import make_strategy

    make_strategy(base)  # an unknown base is refused before anything is written
    folder.mkdir(parents=True, exist_ok=True)
    for name, c in result.conditions.items():
        if c.selected_lag is None:
            why = "not tested" if c.selection == "not-tested" else f"> {result.max_lag}"
            print(f"{name}: no lagged parameters (selected lag {why})")
            continue
        path = folder / f"lagged_{name.replace('+', '_').replace('=', '-')}.json"
        save_params("lagged", LaggedParams(base=base, delay_steps=c.selected_lag - 1), path)
        print(f"wrote {path}")


def _write_figures(result, logs, folder: Path) -> None:
    from strategies.fit.lag import DECISION_STATES, OBSERVATION_STATES, encode_episode, lagged_table

    folder.mkdir(parents=True, exist_ok=True)
    with open(folder / "lag_tests.csv", "w", newline="", encoding="utf-8") as f:
        w = csv.writer(f)
        w.writerow(
            ["condition", "m", "G", "df", "tested", "p_value", "p_chi2", "p_holm", "rejected",
             "log_likelihood_m", "strata_m"]
        )  # fmt: skip
        for name, c in result.conditions.items():
            for t in c.tests:
                w.writerow(
                    [name, t.m, t.g, t.df, t.tested, t.p_value, t.p_chi2, t.p_holm, t.rejected(result.alpha),
                     t.log_likelihood_m, t.strata_m]
                )  # fmt: skip
    by_condition: dict[str, list] = {}
    for log in logs:
        ep = encode_episode(log, result.discretisation)
        by_condition.setdefault(ep.condition, []).append(ep)
    with open(folder / "lagged_tables.csv", "w", newline="", encoding="utf-8") as f:
        w = csv.writer(f)
        w.writerow(["condition", "m", "observation_k_minus_m", "decision_k", "count"])
        for name, episodes in by_condition.items():
            for m in range(1, result.max_lag + 1):
                table = lagged_table(episodes, m)
                for i, j in zip(*table.nonzero(), strict=True):
                    w.writerow([name, m, OBSERVATION_STATES[i], DECISION_STATES[j], int(table[i, j])])
    _plot_pvalues(result, folder / "lag_pvalues.png")
    print(f"wrote {folder}/lag_tests.csv, lagged_tables.csv, lag_pvalues.png")


def _plot_pvalues(result, path: Path, title: str | None = None) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(6.4, 4.0))
    floor = 1e-300  # p underflows to 0 for huge G; draw it at the floor

    def shown(p):  # an untested m (0 df) has no p: a gap in the line
        return math.nan if p is None else max(p, floor)

    for name, c in result.conditions.items():
        ms = [t.m for t in c.tests]
        sel = {"selected": c.selected_lag, "above-max-lag": f">{result.max_lag}"}.get(c.selection, "n/t")
        paper = f", paper {c.paper_selected_lag}" if c.paper_selected_lag is not None else ""
        (line,) = ax.semilogy(
            ms,
            [shown(t.p_holm) for t in c.tests],
            marker="o",
            label=f"{name} ({c.episodes} ep.): selected {sel}{paper}",
        )
        ax.semilogy(ms, [shown(t.p_value) for t in c.tests], ":", color=line.get_color(), lw=1)
        untested = [t.m for t in c.tests if not t.tested]
        if untested:
            ax.plot(untested, [1.0] * len(untested), "x", color=line.get_color())
    ax.axhline(result.alpha, color="grey", linestyle="--", label=f"α = {result.alpha:g}")
    ax.set_ylim(top=3.0)  # p ≤ 1; a p that underflowed to 0 is drawn at 1e-300
    ax.set_xlabel("m (null: lag m+1 fits no better than lag m)")
    kind = f"permutation, {result.permutations} draws" if result.permutations else "χ²"
    ax.set_ylabel(f"p, Holm-corrected ({kind})\ndotted: uncorrected; x: not tested")
    ax.set_xticks(range(1, result.max_lag + 1))
    ax.set_title(title or "observation-lag tests per condition")
    ax.legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)


# ------------------------------------------------------------------------------------------------
def add_recover_arguments(parser: argparse.ArgumentParser) -> None:
    _test_options(parser)
    parser.add_argument("--scenario", default="human-study", help="scenario (default human-study)")
    parser.add_argument("--conditions", default="none,money", help="comma-separated (default none,money)")
    parser.add_argument("--base", default="forward-explore", help="strategy the lagged agents wrap")
    parser.add_argument("--max-delay", type=int, default=9, help="delays are drawn from 0..this (default 9)")
    parser.add_argument("--episodes-per-agent", type=int, default=3, help="episodes per agent and condition")


def run_recover(args: argparse.Namespace) -> int:
    import numpy as np
    from tqdm import tqdm

    from sim.episode import Episode
    from sim.log import MemoryLog, parse_rows
    from sim.runner import run_episode
    from sim.scenario import load_scenario
    from strategies.fit.lag import fit_lag
    from strategies.lagged import LaggedParams
    from strategies.registry import make_strategy

    if args.agents < 1:
        raise ValueError(f"--agents must be ≥ 1, got {args.agents}")
    if args.episodes_per_agent < 1:
        raise ValueError(f"--episodes-per-agent must be ≥ 1, got {args.episodes_per_agent}")
    if not 0 <= args.max_delay < args.max_lag:
        raise ValueError(f"--max-delay must be in 0..max-lag - 1 = {args.max_lag - 1}, got {args.max_delay}")
    conditions = [c.strip() for c in args.conditions.split(",") if c.strip()]
    if not conditions:
        raise ValueError(f"--conditions: no condition in {args.conditions!r}")
    scenario = load_scenario(args.scenario)
    make_strategy(args.base)  # an unknown base fails here, before any episode
    options = _fit_options(args)
    rng = np.random.default_rng(args.seed)
    delays = rng.integers(0, args.max_delay + 1, size=args.agents)
    rows = []
    with tqdm(total=args.agents * len(conditions), desc="recover lag", unit="agent") as bar:
        for i, delay in enumerate(delays):
            params = LaggedParams(base=args.base, delay_steps=int(delay))
            seeds = np.random.SeedSequence([args.seed, i]).generate_state(args.episodes_per_agent)
            for condition in conditions:
                logs = []
                for seed in seeds:
                    log = MemoryLog()
                    run_episode(
                        Episode(scenario, condition, int(seed)),
                        make_strategy("lagged", params=params),
                        log=log,
                    )
                    logs.append(parse_rows(log.rows, f"agent {i}"))
                result = fit_lag(logs, **options, seed=int(seeds[0]))
                (c,) = result.conditions.values()
                rows.append(
                    {
                        "agent": i,
                        "condition": condition,
                        "delay_steps": int(delay),
                        "true_lag": int(delay) + 1,
                        "selected_lag": c.selected_lag,
                        "selection": c.selection,
                        "last_significant_lag": c.last_significant_lag,
                        "rows": c.rows,
                        **{f"p_m{t.m}": t.p_value for t in c.tests},
                    }
                )
                bar.update()
    args.out.mkdir(parents=True, exist_ok=True)
    summary = _write_recovery(rows, conditions, args)
    for condition, by_rule in summary["conditions"].items():
        for rule in RULES:
            print(f"{condition}, {rule}: {_scores(by_rule[rule])} ({by_rule['agents']} agents)")
    print(f"wrote {args.out}/recovery.csv, recovery.json, confusion_*.csv, recovery_confusion.png")
    return 0


RULES = {
    "selected_lag": "first m not rejected (the paper's reading, Holm-corrected)",
    "last_significant_lag": "1 + last m rejected (Holm-corrected)",
}


def _scores(st: dict, digits: int = 3) -> str:
    if st["bias"] is None:
        return f"no agent's lag was tested ({st['not_tested']} not tested)"
    r = "n/a" if st["pearson_r"] is None else f"{st['pearson_r']:.{digits}f}"
    untested = f", {st['not_tested']} not tested" if st["not_tested"] else ""
    return (
        f"r = {r}, bias = {st['bias']:+.2f}, exact {st['exact']:.0%}, within ±1 {st['within_one']:.0%}"
        f"{untested}"
    )


def _recovered(row: dict, rule: str, max_lag: int) -> int | None:
    """The lag a rule read for an agent, "> max_lag" as max_lag + 1; None: not tested (no lag to score)."""
    if rule == "selected_lag":
        if row["selection"] == "not-tested":
            return None
        return row["selected_lag"] or max_lag + 1
    return row[rule]


def _write_recovery(rows: list[dict], conditions: list[str], args: argparse.Namespace) -> dict:
    import numpy as np

    max_lag = args.max_lag
    with open(args.out / "recovery.csv", "w", newline="", encoding="utf-8") as f:
        w = csv.DictWriter(f, fieldnames=list(rows[0]))
        w.writeheader()
        w.writerows(rows)
    labels = [str(m) for m in range(1, max_lag + 1)] + [f">{max_lag}"]
    summary: dict = {
        "schema": "treasurehunt.fit.lag.recovery/1",
        "command": {
            k: (str(v) if isinstance(v, Path) else v) for k, v in vars(args).items() if k != "handler"
        },
        "selected_above_max_counts_as": max_lag + 1,
        "rules": RULES,
        "conditions": {},
    }
    matrices = {}
    for condition in conditions:
        everyone = [r for r in rows if r["condition"] == condition]
        summary["conditions"][condition] = {"agents": len(everyone)}
        for rule in RULES:
            mine = [r for r in everyone if _recovered(r, rule, max_lag) is not None]
            true = np.array([r["true_lag"] for r in mine], dtype=int)
            sel = np.array([_recovered(r, rule, max_lag) for r in mine], dtype=int)
            matrix = np.zeros((max_lag, max_lag + 1), dtype=int)
            np.add.at(matrix, (true - 1, sel - 1), 1)
            matrices[condition, rule] = matrix
            with open(args.out / f"confusion_{condition}_{rule}.csv", "w", newline="", encoding="utf-8") as f:
                w = csv.writer(f)
                w.writerow(["true_lag \\ selected", *labels])
                for t in range(max_lag):
                    w.writerow([t + 1, *matrix[t].tolist()])
            varied = len(mine) > 1 and true.std() > 0 and sel.std() > 0
            scored = len(mine) > 0
            summary["conditions"][condition][rule] = {
                "not_tested": len(everyone) - len(mine),
                "pearson_r": float(np.corrcoef(true, sel)[0, 1]) if varied else None,
                "bias": float(np.mean(sel - true)) if scored else None,
                "exact": float(np.mean(sel == true)) if scored else None,
                "within_one": float(np.mean(np.abs(sel - true) <= 1)) if scored else None,
                "above_max": int(np.sum(sel > max_lag)),
                "mean_by_true_lag": {
                    int(t): float(np.mean(sel[true == t])) for t in sorted(set(true.tolist()))
                },
            }
    (args.out / "recovery.json").write_text(json.dumps(summary, indent=1) + "\n", encoding="utf-8")
    _plot_confusion(matrices, labels, summary, args.out / "recovery_confusion.png")
    return summary


def _plot_confusion(matrices: dict, labels: list[str], summary: dict, path: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    conditions = list(summary["conditions"])
    fig, axes = plt.subplots(
        len(RULES), len(conditions), figsize=(5.2 * len(conditions), 4.4 * len(RULES)), squeeze=False
    )
    for row, rule in enumerate(RULES):
        for ax, condition in zip(axes[row], conditions, strict=True):
            matrix = matrices[condition, rule]
            ax.imshow(matrix, cmap="Blues", origin="lower", aspect="auto")
            for t in range(matrix.shape[0]):
                for s in range(matrix.shape[1]):
                    if matrix[t, s]:
                        ax.text(s, t, str(matrix[t, s]), ha="center", va="center", fontsize=8)
            ax.plot(range(matrix.shape[0]), range(matrix.shape[0]), color="red", lw=0.8, alpha=0.6)
            st = summary["conditions"][condition][rule]
            ax.set_title(f"{condition}, {RULES[rule]}\n{_scores(st, 2)}", fontsize=9)
            ax.set_xticks(range(len(labels)), labels)
            ax.set_yticks(range(matrix.shape[0]), labels[:-1])
            ax.set_xlabel("selected lag")
            ax.set_ylabel("true lag (delay + 1)")
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)
