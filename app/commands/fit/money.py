"""`treasurehunt fit money` and `treasurehunt fit recover money`: the money-pressure IRL (files and figures).

    treasurehunt fit money LOGS... --out params.json [--figures DIR] [--bootstrap 200] [--seed 0]
        [--reach-m 1.0] [--params-condition NAME]
    treasurehunt fit recover money --agents 50 --seed 0 --out DIR [--episodes-per-agent 3]
        [--scenario human-study] [--condition money] [--logs DIR] [--no-known-map]

`fit money` fits β = (ω_B, ω_D, ω_J)/τ per condition (`strategies.fit.money`) and writes one JSON document
that is at once a `softmax-money` parameter file (`--params params.json` runs the fitted agent: the fitted
β of `--params-condition`, with τ = 1) and the fit's report:

    {"strategy": "softmax-money", "params": {"omega_B": ..., "omega_D": ..., "omega_J": ...,
                                             "temperature": 1.0, "reach_m": 1.0, "speed_frac": 0.9},
     "schema": "treasurehunt.fit.money/1", "analysis": "money", "params_condition": "money",
     "units": {...}, "identifiable": "...", "model": {...},
     "conditions": {"money": {"n_episodes", "n_decisions", "omega_B", "omega_B_ci95", ..., "I_IG",
                              "I_IG_ci95", "I_IC", "I_IC_ci95", "log_likelihood", ...,
                              "visits_left_out"}, ...}}

`visits_left_out` counts visits the model cannot read as a choice (censored at the end of an episode,
or of a target never seen in a logged row before). Each condition has `n_reading_decisions` (decisions
that read a feature: what tells β_B from β_J) and a `flags` table, [{parameter, flag, reason}], which the
console prints too (`strategies.fit.money` says what each flag means): an interval that is null was not
reported (fewer than 5 episodes, zero width, ...); a CI's upper end that is null is unbounded.

The parameter file is refused when a weight of --params-condition is unidentified or has the wrong sign
(flags not-identified, flat, wrong-sign): the document is then the report only, without "strategy" and
"params" and with "params_refused" saying why, which `--params` names when given the file. `--force`
writes the params anyway, with "params_forced" saying what they rest on. The per-condition files of
--figures follow the same rule.
With --figures: `money_fit.csv` (a row per condition), `decisions.csv` (a row per decision point),
`indices.png` (I_IG and I_IC per condition with 95 % CIs: the paper's Fig. "MoneyPressureIRL"), and a
plain parameter file `softmax-money.<condition>.json` per condition.

`fit recover money` draws ω_B, ω_D, ω_J and τ per agent, runs each `softmax-money` agent through
`sim.runner.run_episode` with a `JsonlWriter` into DIR/logs/ (or --logs), reads the logs back through
`app.commands.fit.logs.load_episode_logs`, fits each agent alone and writes `agents.csv` (true and
recovered), `recovery.csv` (Pearson r, bias, RMSE per quantity), `recovery.json` and `recovery.png`
(recovered against true).
"""

from __future__ import annotations

import argparse
import csv
import json
import math
from pathlib import Path
from typing import Any

from app.commands.options import nonnegative_int, number_at_least

SCHEMA = "treasurehunt.fit.money/1"
IDENTIFIABLE = (
    "Only beta = omega / temperature is identifiable (scaling omega and the temperature together changes no "
    "choice probability); the params below are beta with temperature 1. The ratios I_IG = omega_B/omega_D "
    "[m/bit] and I_IC = omega_B/omega_J [features/bit] are scale-free."
)
UNITS = {
    "omega_B": "1/bit",
    "omega_D": "1/m",
    "omega_J": "1/feature",
    "I_IG": "m/bit",
    "I_IC": "features/bit",
}


def add_fit_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument(
        "--bootstrap",
        type=nonnegative_int,  # 0: no resampling, no interval
        default=200,
        help="bootstrap resamples of the episodes (default 200)",
    )
    parser.add_argument("--seed", type=nonnegative_int, default=0, help="seed of the bootstrap (default 0)")
    parser.add_argument(
        "--reach-m",
        type=number_at_least(0.2, "metres"),  # SoftmaxMoneyParams.reach_m's range
        default=1.0,
        help="distance from which a target is read (default 1.0 m)",
    )
    parser.add_argument(
        "--params-condition",
        default=None,
        help="the condition whose fit goes into the file's params (default: the only one, else one with "
        "'money' in its name, else the first in sorted order)",
    )
    parser.add_argument(
        "--force",
        action="store_true",
        help="write the softmax-money params even when a weight is unidentified or of the wrong sign "
        "(the file then says so under params_forced)",
    )


def _params_condition(names: list[str], wanted: str | None) -> str:
    if wanted is not None:
        if wanted not in names:
            raise ValueError(f"--params-condition {wanted!r}: the logs have conditions {names}")
        return wanted
    money = [n for n in names if "money" in n]
    return money[0] if money else names[0]


def _params_of(fit: Any, reach_m: float) -> Any:
    from strategies.softmax_money import SoftmaxMoneyParams

    b, d, j = fit.beta
    return SoftmaxMoneyParams(omega_B=b, omega_D=d, omega_J=j, temperature=1.0, reach_m=reach_m)


def params_part(fit: Any, reach_m: float, force: bool) -> dict[str, Any]:
    """The keys that make a document a `softmax-money` parameter file, or, when the fit's weights are not
    fit for one (unidentified or of the wrong sign) and `force` is not given, the refusal that says why."""
    from strategies.params import params_to_dict

    problems = "; ".join(f"{f.parameter} {f.flag}: {f.reason}" for f in fit.unfit_for_params())
    if problems and not force:
        return {
            "params_refused": f"condition {fit.condition!r}: no softmax-money parameters written, because "
            f"{problems} (fit money --force writes them anyway)"
        }
    part: dict[str, Any] = {
        "strategy": "softmax-money",
        "params": params_to_dict(_params_of(fit, reach_m)),
    }
    if problems:
        part["params_forced"] = f"written with --force although {problems}"
    return part


def run_fit(args: argparse.Namespace) -> int:
    from app.commands.fit.logs import CONSOLE_PARTICIPANTS, by_group, load_fit_episodes
    from app.commands.fit.progress import FitProgress
    from strategies.fit.money import (
        MIN_BOOTSTRAP_EPISODES,
        CandidateModel,
        decisions_by_condition,
        fit_decisions,
    )

    progress = FitProgress.of(args)
    found = load_fit_episodes(args.logs, getattr(args, "labels", None), progress=progress)
    logs = [e.log for e in found.used]  # a decision's `episode` is its place here
    skipped: dict[str, list] = {}
    by_condition = decisions_by_condition(
        progress.over(
            logs, "decision points", "episode", [e.label and e.label.participant for e in found.used]
        ),
        CandidateModel(args.reach_m),
        skipped,
    )
    fits = {}
    for name in progress.over(sorted(by_condition), "fit + bootstrap", "condition"):
        fits[name] = fit_decisions(
            by_condition[name], condition=name, n_bootstrap=args.bootstrap, seed=args.seed
        )
    chosen = _params_condition(sorted(fits), args.params_condition)
    document = {
        **params_part(fits[chosen], args.reach_m, args.force),
        "schema": SCHEMA,
        "analysis": "money",
        "params_condition": chosen,
        "units": UNITS,
        "identifiable": IDENTIFIABLE,
        "model": {
            "method": "MaxEnt IRL over candidate decisions (target, features to read): strategies.fit.money",
            "reach_m": args.reach_m,
            "bootstrap": {
                "resamples": args.bootstrap,
                "unit": "episode",
                "min_units": MIN_BOOTSTRAP_EPISODES,
                "seed": args.seed,
            },
        },
        "conditions": {
            c: {**f.as_dict(), "visits_left_out": len(skipped.get(c, []))} for c, f in fits.items()
        },
        "participants": (participants := _participants(found, by_condition)),
        "groups": by_group(participants, ("n_episodes", "n_decisions")),
        "sources": list(getattr(args, "sources", [])),
        "skipped": found.skipped_document(),
    }
    args.out.parent.mkdir(parents=True, exist_ok=True)
    args.out.write_text(json.dumps(document, indent=1) + "\n", encoding="utf-8")
    if args.figures is not None:
        args.figures.mkdir(parents=True, exist_ok=True)
        _write_fit_tables(args.figures, fits, by_condition, found)
        _plot_indices(args.figures / "indices.png", fits)
        for c, f in fits.items():
            part = params_part(f, args.reach_m, args.force)
            (args.figures / f"softmax-money.{c}.json").write_text(json.dumps(part, indent=1) + "\n")
    print_document(document)
    line = found.skipped_line()
    if line:
        print(line)
    for row in document["participants"] if len(document["participants"]) <= CONSOLE_PARTICIPANTS else ():
        print(
            f"participant {row['participant']} (group {row['group']}): {row['n_episodes']} episodes, "
            f"{row['n_decisions']} decisions"
        )
    for row in document["groups"]:
        print(
            f"group {row['group']}: {row['n_participants']} participants, {row['n_episodes']} episodes, "
            f"{row['n_decisions']} decisions"
        )
    print(f"wrote {args.out}" + (f" and {args.figures}/" if args.figures else ""))
    return 0


QUANTITIES = (
    ("omega_B", "beta_B", "/bit"),
    ("omega_D", "beta_D", "/m"),
    ("omega_J", "beta_J", "/feature"),
    ("I_IG", "I_IG", " m/bit"),
    ("I_IC", "I_IC", " features/bit"),
)


def print_document(document: dict) -> None:
    """The console summary, read from the document written to --out (so the two cannot disagree): a null
    value or interval prints as n/a or "no interval", and the flags table says why."""
    import sys

    from app.commands.fit.flags import print_flags

    for c, d in document["conditions"].items():
        values = "; ".join(
            f"{label}={_fmt(d[key], d[f'{key}_ci95'], unit)}" for key, label, unit in QUANTITIES
        )
        print(
            f"{c}: {d['n_episodes']} episodes, {d['n_decisions']} decisions "
            f"({d['n_reading_decisions']} read a feature); {values}"
        )
        print_flags(d["flags"])
    chosen = document["params_condition"]
    if "params_refused" in document:
        print(f"treasurehunt: warning: {document['params_refused']}", file=sys.stderr)
        print(f"no softmax-money params written (condition {chosen!r}): see params_refused")
    elif "params_forced" in document:
        print(f"treasurehunt: warning: {document['params_forced']}", file=sys.stderr)
        print(f"softmax-money params of {chosen!r} written with --force: see params_forced")
    else:
        print(f"softmax-money params of {chosen!r} written")


def _fmt(value: float | None, ci: list | None, unit: str) -> str:
    def one(x: float | None, missing: str) -> str:
        return missing if x is None else f"{x:.3g}"

    interval = "(no interval)" if ci is None else f"[{one(ci[0], 'unbounded')}, {one(ci[1], 'unbounded')}]"
    return f"{one(value, 'n/a')}{'' if value is None else unit} {interval}"


def _participants(found, by_condition: dict) -> list[dict]:
    """Per participant of a study: group, episodes fitted and decision points in the pooled fit (per
    condition)."""
    from app.commands.fit.logs import by_participant

    decisions: dict[int, dict[str, int]] = {}
    for c, ds in by_condition.items():
        for d in ds:
            decisions.setdefault(d.episode, {}).setdefault(c, 0)
            decisions[d.episode][c] += 1

    def counts(i: int, _) -> dict:
        mine = decisions.get(i, {})
        return {"n_decisions": sum(mine.values()), "n_decisions_by_condition": mine}

    return by_participant(found, counts)


def _write_fit_tables(folder: Path, fits: dict, by_condition: dict, found) -> None:
    from app.commands.fit.logs import label_cells
    from strategies.fit.money import choice_probabilities

    rows = []
    for c, f in fits.items():
        d = f.as_dict()
        rows.append({"condition": c, **{k: _cell(v) for k, v in d.items()}})
    _write_csv(folder / "money_fit.csv", rows)
    decision_rows = []
    for c, decisions in by_condition.items():
        beta = fits[c].beta
        for d in decisions:
            b, dist, j = d.features[d.chosen]
            label = label_cells(found.used[d.episode].label)
            decision_rows.append(
                {
                    "condition": c,
                    "episode": d.episode,  # its place among the fitted episodes
                    "participant": label["participant"],
                    "group": label["group"],
                    "session": label["session"],
                    "session_episode": label["episode"],  # its index in the study session
                    "k": d.k,
                    "target": d.target,
                    "features_read": d.n_read,
                    "n_candidates": len(d.choices),
                    "dB_bits": round(float(b), 6),
                    "dD_m": round(float(dist), 4),
                    "dJ": int(j),
                    "p_chosen": round(float(choice_probabilities(d.features, beta)[d.chosen]), 6),
                }
            )
    _write_csv(folder / "decisions.csv", decision_rows)


def _cell(value: Any) -> Any:
    if isinstance(value, list):
        if value and isinstance(value[0], dict):  # the flags table
            return ";".join(f"{f['parameter']} {f['flag']}" for f in value)
        return ";".join("" if v is None else f"{v:.6g}" for v in value)
    return "" if value is None else value


def _write_csv(path: Path, rows: list[dict]) -> None:
    with open(path, "w", newline="", encoding="utf-8") as f:
        writer = csv.DictWriter(f, fieldnames=list(rows[0]) if rows else ["empty"])
        writer.writeheader()
        writer.writerows(rows)


def _plot_indices(path: Path, fits: dict) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    names = sorted(fits)
    fig, axes = plt.subplots(1, 2, figsize=(8, 3.4))
    for ax, key, label in (
        (axes[0], "I_IG", "$I_{IG} = \\omega_B/\\omega_D$ [m/bit]"),
        (axes[1], "I_IC", "$I_{IC} = \\omega_B/\\omega_J$ [features/bit]"),
    ):
        values = [getattr(fits[n], key) for n in names]
        cis = [getattr(fits[n], f"{key}_ci") for n in names]
        shown = [v if math.isfinite(v) else 0.0 for v in values]
        ax.bar(names, shown, color="#4c72b0")
        for i, ci in enumerate(cis):  # the percentile interval need not straddle the estimate
            if ci is None:
                ax.annotate("no interval", (i, shown[i]), ha="center", va="bottom", fontsize=8)
                continue
            lo, hi = ci
            if math.isfinite(lo):
                top = hi if math.isfinite(hi) else max(shown[i], lo) * 1.5 + 1.0
                ax.plot([i, i], [lo, top], color="k", lw=1.5)
                ax.plot([i - 0.1, i + 0.1], [lo, lo], color="k", lw=1.5)
                if math.isfinite(hi):
                    ax.plot([i - 0.1, i + 0.1], [hi, hi], color="k", lw=1.5)
            if not math.isfinite(hi):
                ax.annotate("CI unbounded", (i, shown[i]), ha="center", va="bottom", fontsize=8)
        ax.set_ylabel(label)
        ax.set_title(key)
    fig.suptitle("MaxEnt IRL indices per condition (95 % bootstrap CI over episodes)", fontsize=10)
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)


# --- recovery -----------------------------------------------------------------------------------------
TRUE_RANGES = {
    "omega_B": (10.0, 40.0),
    "omega_D": (0.2, 1.5),
    "omega_J": (0.5, 5.0),
    "temperature": (0.5, 2.0),
}


def add_recover_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument(
        "--episodes-per-agent",
        type=int,
        default=3,
        help="episodes (worlds) per agent (default 3, the paper's)",
    )
    parser.add_argument("--scenario", default="human-study", help="scenario (default human-study)")
    parser.add_argument("--condition", default="money", help="condition (default money: R = the scenario's)")
    parser.add_argument(
        "--logs", type=Path, default=None, help="where the agents' event logs go (default: OUT/logs)"
    )
    parser.add_argument(
        "--no-known-map",
        action="store_true",
        help="do not give the agents the obstacle map (they map walls from their depth rays; slower)",
    )
    parser.add_argument(
        "--horizon-s",
        type=float,
        default=None,
        help="each episode's horizon in seconds, as a protocol's hunt sets it (default: the condition's)",
    )
    parser.add_argument(
        "--bootstrap",
        type=nonnegative_int,
        default=0,
        help="bootstrap resamples of each agent's fit (default 0: no intervals); with them, recovery.json "
        "says how often the true value lies in the 95 %% interval (an agent needs 5 episodes for one)",
    )


def _draw(rng: Any) -> dict[str, float]:
    out = {}
    for name, (lo, hi) in TRUE_RANGES.items():
        # Log-uniform: the weights are scales, and ratios of them are what the paper reads.
        out[name] = float(math.exp(rng.uniform(math.log(lo), math.log(hi))))
    return out


def _true_quantities(t: dict[str, float]) -> list[float]:
    """β = ω/τ and the two indices of drawn parameters, in the order of the recovery table."""
    tau = t["temperature"]
    return [t["omega_B"] / tau, t["omega_D"] / tau, t["omega_J"] / tau, t["omega_B"] / t["omega_D"],
            t["omega_B"] / t["omega_J"]]  # fmt: skip


def run_recover(args: argparse.Namespace) -> int:
    from dataclasses import replace

    import numpy as np
    from tqdm import tqdm

    from app.commands.fit.logs import load_episode_logs
    from sim.episode import Episode
    from sim.log import JsonlWriter
    from sim.runner import run_episode
    from sim.scenario import load_scenario
    from strategies.fit.money import decisions_from_log, fit_decisions, recovery_table
    from strategies.registry import make_strategy

    if args.agents < 3:
        raise ValueError(f"--agents must be >= 3 for a correlation, got {args.agents}")
    if args.episodes_per_agent < 1:
        raise ValueError(f"--episodes-per-agent must be >= 1, got {args.episodes_per_agent}")
    scenario = load_scenario(args.scenario)
    if args.horizon_s is not None:
        if not args.horizon_s > 0:
            raise ValueError(f"--horizon-s must be > 0, got {args.horizon_s}")
        scenario = replace(scenario, limits=replace(scenario.limits, horizon_s=args.horizon_s))
    logs_dir = args.logs if args.logs is not None else args.out / "logs"
    logs_dir.mkdir(parents=True, exist_ok=True)
    args.out.mkdir(parents=True, exist_ok=True)
    rng = np.random.default_rng(args.seed)
    agents = []
    for i in tqdm(range(args.agents), desc="agents", unit="agent", disable=None):
        truth = _draw(rng)
        path = logs_dir / f"agent-{i:03d}.jsonl"
        with JsonlWriter(path) as writer:
            for e in range(args.episodes_per_agent):
                seed = args.seed * 100_000 + i * args.episodes_per_agent + e  # a new world per episode
                episode = Episode(scenario, args.condition, seed, known_map=not args.no_known_map)
                run_episode(episode, make_strategy("softmax-money", params=truth), log=writer)
        logs = load_episode_logs([path])
        decisions = [d for n, log in enumerate(logs) for d in decisions_from_log(log, n)]
        fit = fit_decisions(
            decisions, condition=args.condition, n_bootstrap=args.bootstrap, seed=args.seed + i
        )
        agents.append((truth, fit, sum(len(log.steps) for log in logs), fit.n_reading_decisions))
    true = np.array([_true_quantities(t) for t, _, _, _ in agents])
    recovered = np.array([[*f.beta, f.I_IG, f.I_IC] for _, f, _, _ in agents])
    names = ["beta_B", "beta_D", "beta_J", "I_IG", "I_IC"]
    table = recovery_table(true, recovered, names)
    raw = np.array([[t["omega_B"], t["omega_D"], t["omega_J"]] for t, _, _, _ in agents])
    raw_table = recovery_table(
        raw, recovered[:, :3], ["omega_B (raw, tau ignored)", "omega_D (raw)", "omega_J (raw)"]
    )
    rows = []
    for i, (t, f, steps, reading) in enumerate(agents):
        rows.append(
            {
                "agent": i,
                **{f"true_{k}": round(v, 6) for k, v in t.items()},
                **{f"true_{n}": round(float(v), 6) for n, v in zip(names, true[i], strict=True)},
                **{f"fit_{n}": round(float(v), 6) for n, v in zip(names, recovered[i], strict=True)},
                "decisions": f.n_decisions,
                "reading_decisions": reading,  # what tells β_B from β_J apart (strategies.fit.money)
                "steps": steps,
                "flags": ";".join(f"{g.parameter} {g.flag}" for g in f.flags if g.flag != "no-interval"),
            }
        )
    _write_csv(args.out / "agents.csv", rows)
    _write_csv(args.out / "recovery.csv", table + raw_table)
    (args.out / "recovery.json").write_text(
        json.dumps(
            {
                "schema": "treasurehunt.fit.money.recovery/1",
                "scenario": args.scenario,
                "condition": args.condition,
                "known_map": not args.no_known_map,
                "agents": args.agents,
                "episodes_per_agent": args.episodes_per_agent,
                "seed": args.seed,
                "true_ranges_log_uniform": TRUE_RANGES,
                "identifiable": IDENTIFIABLE,
                "horizon_s": args.horizon_s,
                "bootstrap": args.bootstrap,
                "recovery": table,
                "intervals": _coverage(true, [f for _, f, _, _ in agents], names),
                "raw_weights_against_beta": raw_table,
            },
            indent=1,
            allow_nan=True,
        ).replace("NaN", "null")
        + "\n",
        encoding="utf-8",
    )
    _plot_recovery(args.out / "recovery.png", true, recovered, names, table, raw, raw_table)
    for row in table + raw_table:
        print(
            f"{row['quantity']}: r = {row['pearson_r']:.3f} (Spearman {row['spearman_r']:.3f}), "
            f"bias = {row['bias']:.3g}, n = {row['n']}"
        )
    print(f"wrote {args.out}/ (agents.csv, recovery.csv, recovery.json, recovery.png) and {logs_dir}/")
    return 0


def _coverage(true: Any, fits: list, names: list[str]) -> list[dict[str, Any]]:
    """Per quantity: how many agents' fits report a 95 % interval (none below 5 episodes, or without
    --bootstrap) and the share of those holding the true value (an upper end of inf holds any)."""
    out = []
    for j, name in enumerate(names):
        cis = [(*f.beta_ci, f.I_IG_ci, f.I_IC_ci)[j] for f in fits]
        held = [ci[0] <= true[i, j] <= ci[1] for i, ci in enumerate(cis) if ci is not None]
        out.append(
            {
                "quantity": name,
                "agents": len(fits),
                "with_interval": len(held),
                "true_in_ci95": sum(held) / len(held) if held else None,
            }
        )
    return out


def _plot_recovery(
    path: Path, true: Any, recovered: Any, names: list[str], table: list, raw: Any, raw_table: list
) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    import numpy as np

    fig, axes = plt.subplots(2, 4, figsize=(13, 6.2))
    panels = [(true[:, j], recovered[:, j], names[j], table[j]) for j in range(5)]
    panels += [
        (raw[:, j], recovered[:, j], f"raw {w} vs fitted", raw_table[j])
        for j, w in enumerate(("ω_B", "ω_D", "ω_J"))
    ]
    for ax, (t, r, name, row) in zip(axes.ravel(), panels, strict=True):
        ok = np.isfinite(t) & np.isfinite(r)
        ax.scatter(t[ok], r[ok], s=14, alpha=0.8)
        if ok.any():
            lo, hi = min(t[ok].min(), r[ok].min()), max(t[ok].max(), r[ok].max())
            ax.plot([lo, hi], [lo, hi], "k--", lw=0.8)
        ax.set_xlabel("true")
        ax.set_ylabel("recovered")
        ax.set_title(
            f"{name}\nr = {row['pearson_r']:.2f} (rank {row['spearman_r']:.2f}), bias = {row['bias']:.2g}",
            fontsize=9,
        )
    fig.suptitle("Money IRL recovery: softmax-money agents, recovered β = ω/τ against true", fontsize=10)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
