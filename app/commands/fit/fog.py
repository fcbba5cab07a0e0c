"""`treasurehunt fit fog` and `treasurehunt fit recover fog`: AdaptiveSwitch vs ForwardExplore under fog.

    treasurehunt fit fog LOGS... --out params.json [--figures DIR] [--k-grid 15,30,...] [--lapse E]
        [--scenario FILE ...] [--jobs J] [--dask ADDRESS|local]
    treasurehunt fit recover fog --agents N --seed S --out DIR [--forward-agents M] [--episodes 3]
        [--scenarios webots-a-7,...] [--condition fog] [--jobs J]

`fit fog` reads every episode of LOGS (episode logs under fog; a file may hold several), rebuilds each
episode's observations by replaying it on its scenario (a shipped scenario by the logged id, or one given
with --scenario), fits both models to all episodes jointly (`strategies.fit.fog`) and writes:

| file | what |
|---|---|
| `--out` F (params.json) | AdaptiveSwitch's fitted parameters (`bench --params adaptive-switch=F`) |
| params.forward-explore.json | ForwardExplore's fitted parameters, the same format |
| params.report.json | schema `treasurehunt.fit.fog/1`: fitted values, log-likelihoods, BIC, |
|                    | the K profile, each episode's log-likelihood under both models |
| `--figures` DIR | episodes.csv, k_profile.csv, k_profile.png, loglik_comparison.png (per-episode |
|                 | log-likelihood, AdaptiveSwitch vs ForwardExplore) |

`fit recover fog` draws N AdaptiveSwitch agents (b ~ Dirichlet(1,1,1), K ~ U{50..400} off every K grid
searched, γ ~ U(0.1, 0.9), β ~ logU(0.25, 4)) and M ForwardExplore agents (turn_probability ~ logU(0.005,
0.1)), runs each for --episodes episodes through `sim.runner.run_episode` into a `MemoryLog` (the normal
episode and log path), fits both models to each agent's episodes and writes recovery.csv (true and fitted
values, log-likelihoods, the winning model by BIC), recovery.json (Pearson r and bias per parameter, the
confusion matrix, timing) and recovery.png (recovered against true, the confusion matrix) and
recovery_loglik.png (each agent's log-likelihood per step under both models) into DIR.

Both fits estimate the lapse ε (unless --lapse holds it) and flag what the data leave undetermined: a
value at the bound of its range, a parameter along which the log-likelihood is flat, a K at the edge of
the search or beyond every run (no timeout seen), a fit no better per step than the symbols' own
frequencies or with ε > 0.1. Each flag is a warning on stderr and an entry of the report's `flags`.

One file, just over 600 lines: `fit fog` and `fit recover fog` share its arguments, the report's document
and its flags, and the recovery is the fit run on agents of known truth.
"""

from __future__ import annotations

import argparse
import json
import math
import sys
import time
from pathlib import Path

from app.commands.options import open_unit_interval, positive_int, positive_ints

REPORT_SCHEMA = "treasurehunt.fit.fog/1"
RECOVERY_SCENARIOS = "webots-a-7,webots-b-7,matlab-1,matlab-2,matlab-3,matlab-4"
_NAMES = {1: "wall-follow", 2: "area-coverage", 3: "random-walk"}


def add_fit_arguments(parser: argparse.ArgumentParser) -> None:
    _add_model_arguments(parser)
    parser.add_argument(
        "--dask",
        metavar="ADDRESS",
        help="score the segments on the workers of the Dask scheduler at ADDRESS (each holds a share of the "
        "episodes, replayed there from their logs), or 'local' for a LocalCluster of --jobs workers; "
        "the fit is the same",
    )


def _add_model_arguments(parser: argparse.ArgumentParser) -> None:
    from strategies.fit.fog_defaults import DEFAULT_K_GRID, DEFAULT_LAPSE

    parser.add_argument(
        "--k-grid",
        type=positive_ints,
        default=list(DEFAULT_K_GRID),
        help=f"values of K tried (profile likelihood; default {','.join(map(str, DEFAULT_K_GRID))})",
    )
    parser.add_argument(
        "--lapse",
        type=open_unit_interval,
        default=None,
        help="hold the lapse rate ε at this value (default: ε is fitted, from a start at "
        f"{DEFAULT_LAPSE}, within (1e-4, 0.5))",
    )
    parser.add_argument(
        "--scenario",
        action="append",
        default=[],
        metavar="FILE",
        help="a scenario file for logs of a scenario that is not shipped (repeatable)",
    )
    parser.add_argument(
        "--jobs",
        type=positive_int,
        default=None,
        help="worker processes: fit fog scores the episodes' heuristic segments under each K on them "
        "(default 1); fit recover fog fits its agents on them (default: 2 or fewer)",
    )


def add_recover_arguments(parser: argparse.ArgumentParser) -> None:
    _add_model_arguments(parser)
    parser.add_argument(
        "--forward-agents",
        type=int,
        default=None,
        help="number of ForwardExplore agents for model recovery (default: half of --agents)",
    )
    parser.add_argument("--episodes", type=int, default=3, help="episodes per agent (default 3)")
    parser.add_argument(
        "--scenarios",
        default=RECOVERY_SCENARIOS,
        help=f"scenarios the agents' episodes cycle through (default {RECOVERY_SCENARIOS})",
    )
    parser.add_argument(
        "--condition", default="fog", help="condition of the episodes (default fog; e.g. fog+time=300)"
    )
    parser.add_argument(
        "--horizon-s",
        type=float,
        default=None,
        help="each episode's horizon in seconds, as a protocol's hunt sets it (default: the condition's)",
    )


# ------------------------------------------------------------------------------------------------
def _scenarios(extra: list[str]) -> dict[str, object]:
    from sim.scenario import load_scenario

    out = {}
    for path in extra:
        scenario = load_scenario(path)
        out[scenario.id] = scenario
    return out


def _resolve(header: dict, given: dict, source: str):
    from sim.scenario import load_scenario, shipped_scenarios

    sid = header["scenario"]["id"]
    if sid in given:
        return given[sid]
    if sid in shipped_scenarios():
        return load_scenario(sid)
    raise ValueError(f"{source}: scenario {sid!r} is not shipped; give its file with --scenario FILE")


def _not_fog(log) -> str | None:
    condition = log.header.get("condition", {})
    return None if condition.get("fog") else f"not under fog ({condition.get('name')})"


def replay_logs(found, scenario_files: list[str], progress=None) -> list:
    """Every used episode of `found` (`app.commands.fit.logs.FitEpisodes`) replayed
    (`strategies.fit.fog.ReplayedEpisode`), with clear errors. In this process: replayed on worker
    processes, the observations' pickling back cost more than the replay (10 episodes: 3.7 s here, 5.9 s
    on two workers)."""
    from strategies.fit.fog import replay_episode

    given = _scenarios(scenario_files)
    replayed = []
    for one in found.used:
        replayed.append(replay_episode(one.log, _resolve(one.log.header, given, one.source), one.source))
        if progress is not None:
            progress(1)
    return replayed


def run_fit(args: argparse.Namespace) -> int:
    from app.batch import dask_client

    if getattr(args, "dask", None) is None:
        return _run_fit(args, None)
    with dask_client(args.dask, args.jobs or 1) as client:  # before reading: an unreachable one says so now
        return _run_fit(args, client)


def _run_fit(args: argparse.Namespace, client) -> int:
    from app.commands.fit.logs import CONSOLE_PARTICIPANTS, load_fit_episodes
    from app.commands.fit.progress import FitProgress
    from strategies.fit.fog import bic, fit_adaptive, fit_forward
    from strategies.params import save_params

    out = Path(args.out)
    progress = FitProgress.of(args)
    jobs = args.jobs or 1
    found = load_fit_episodes(
        list(args.logs), getattr(args, "labels", None), reject=_not_fog, progress=progress
    )
    whose = [e.label and e.label.participant for e in found.used]
    with progress.counter("replaying episodes", "episode", len(found.used), whose) as count:
        episodes = replay_logs(found, args.scenario, count)
    started = time.perf_counter()
    with progress.counter("fitting AdaptiveSwitch", "K") as count:
        adaptive = fit_adaptive(
            episodes, k_grid=args.k_grid, lapse=args.lapse, progress=count, jobs=jobs, client=client
        )
    forward = fit_forward(episodes, lapse=args.lapse)
    for flag in (*adaptive.flags, *forward.flags):
        print(f"treasurehunt: warning: {flag.message}", file=sys.stderr)
    fit_s = time.perf_counter() - started
    forward_path = out.with_name(out.stem + ".forward-explore.json")
    report_path = out.with_name(out.stem + ".report.json")
    out.parent.mkdir(parents=True, exist_ok=True)
    save_params("adaptive-switch", adaptive.params, out)
    save_params("forward-explore", forward.params, forward_path)
    report = _report(episodes, adaptive, forward, args, fit_s, found)
    report_path.write_text(json.dumps(report, indent=1) + "\n")
    if args.figures is not None:
        _figures(Path(args.figures), report)
    b_as = bic(adaptive.loglik, adaptive.n_free, adaptive.n_steps)
    b_fe = bic(forward.loglik, forward.n_free, forward.n_steps)
    p = adaptive.params
    skipped = found.skipped_line()
    print(f"{len(episodes)} episodes fitted" + (f"; {skipped}" if skipped else ""))
    print(
        f"AdaptiveSwitch: K={p.K} b2/(b2+b3)={adaptive.b_ratio:.3f} gamma={p.gamma:.3f} beta={p.beta:.3f} "
        f"lapse={adaptive.lapse:.4f} logL={adaptive.loglik:.1f} BIC={b_as:.1f}"
        f"{_flag_note(adaptive.flags)}  -> {out}"
    )
    print(
        f"ForwardExplore: turn_probability={forward.params.turn_probability:.4f} lapse={forward.lapse:.4f} "
        f"logL={forward.loglik:.1f} BIC={b_fe:.1f}{_flag_note(forward.flags)}  -> {forward_path}"
    )
    for row in report["participants"] if len(report["participants"]) <= CONSOLE_PARTICIPANTS else ():
        print(
            f"participant {row['participant']} (group {row['group']}): {row['n_episodes']} episodes, "
            f"{row['n_steps']} steps; better per log-likelihood at the pooled fit: {row['better']}"
        )
    for row in report["groups"]:
        print(
            f"group {row['group']}: {row['n_participants']} participants, {row['n_episodes']} episodes; "
            f"better per log-likelihood at the pooled fit: {row['better']}"
        )
    print(
        f"better by BIC: {'adaptive-switch' if b_as < b_fe else 'forward-explore'}; report -> {report_path}"
    )
    return 0


def _flag_note(flags) -> str:
    return f" [flags: {', '.join(sorted({f'{f.parameter} {f.code}' for f in flags}))}]" if flags else ""


def _flags(flags) -> list[dict]:
    return [{"parameter": f.parameter, "code": f.code, "message": f.message} for f in flags]


def _report(episodes, adaptive, forward, args, fit_s: float, found) -> dict:
    from app.commands.fit.logs import label_cells
    from strategies.fit.fog import bic

    p = adaptive.params
    rows = []
    for ep, one, la, lf in zip(
        episodes, found.used, adaptive.episode_loglik, forward.episode_loglik, strict=True
    ):
        rows.append(
            {
                "source": ep.source,
                **label_cells(one.label),
                "scenario": ep.task.scenario_id,
                "condition": ep.task.condition,
                "n_steps": len(ep.classes),
                "loglik_adaptive_switch": la,
                "loglik_forward_explore": lf,
                "better": "adaptive-switch" if la > lf else "forward-explore",
            }
        )
    return {
        "schema": REPORT_SCHEMA,
        "settings": {
            "k_grid": sorted(set(args.k_grid)),
            "lapse": "fitted" if args.lapse is None else args.lapse,
            "motion": "classes",
        },
        "n_episodes": len(episodes),
        "n_steps": adaptive.n_steps,
        "fit_s": fit_s,
        "adaptive_switch": {
            "K": p.K,
            "b_ratio": adaptive.b_ratio,
            "gamma": p.gamma,
            "beta": p.beta,
            "b": list(p.b),
            "b1_identifiable": False,
            "lapse": adaptive.lapse,
            "lapse_fitted": adaptive.lapse_fitted,
            "loglik": adaptive.loglik,
            "loglik_per_step": adaptive.loglik / adaptive.n_steps,
            "baseline_loglik_per_step": adaptive.baseline_loglik / adaptive.n_steps,
            "flags": _flags(adaptive.flags),
            "bic": bic(adaptive.loglik, adaptive.n_free, adaptive.n_steps),
            "n_free": adaptive.n_free,
            "k_profile": [{"K": k, "loglik": ll} for k, ll in adaptive.k_profile],
        },
        "forward_explore": {
            "turn_probability": forward.params.turn_probability,
            "lapse": forward.lapse,
            "lapse_fitted": forward.lapse_fitted,
            "loglik": forward.loglik,
            "loglik_per_step": forward.loglik / forward.n_steps,
            "flags": _flags(forward.flags),
            "bic": bic(forward.loglik, forward.n_free, forward.n_steps),
            "n_free": forward.n_free,
        },
        "episodes": rows,
        "participants": (participants := _participants(rows)),
        "groups": _groups(participants),
        "sources": list(getattr(args, "sources", [])),
        "skipped": found.skipped_document(),
    }


def _groups(participants: list[dict]) -> list[dict]:
    from app.commands.fit.logs import by_group

    sums = ("n_episodes", "n_steps", "loglik_adaptive_switch", "loglik_forward_explore")
    groups = by_group(participants, sums)
    for g in groups:
        better = g["loglik_adaptive_switch"] > g["loglik_forward_explore"]
        g["better"] = "adaptive-switch" if better else "forward-explore"
    return groups


def _participants(rows: list[dict]) -> list[dict]:
    """Per participant of a study: episodes, steps and log-likelihood under both models at the pooled fit
    (the fit pools every episode; a participant's own fit is `fit fog study:ID` on their episodes alone)."""
    out: dict[tuple, dict] = {}
    for r in rows:
        if r["participant"] is None:
            continue
        one = out.setdefault(
            (r["study"], r["participant"]),
            {
                "study": r["study"],
                "participant": r["participant"],
                "group": r["group"],
                "n_episodes": 0,
                "n_steps": 0,
                "loglik_adaptive_switch": 0.0,
                "loglik_forward_explore": 0.0,
            },
        )
        one["n_episodes"] += 1
        one["n_steps"] += r["n_steps"]
        one["loglik_adaptive_switch"] += r["loglik_adaptive_switch"]
        one["loglik_forward_explore"] += r["loglik_forward_explore"]
    for one in out.values():
        better = one["loglik_adaptive_switch"] > one["loglik_forward_explore"]
        one["better"] = "adaptive-switch" if better else "forward-explore"
    return list(out.values())


def _figures(folder: Path, report: dict) -> None:
    import csv

    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    folder.mkdir(parents=True, exist_ok=True)
    rows = report["episodes"]
    with open(folder / "episodes.csv", "w", newline="", encoding="utf-8") as f:
        writer = csv.DictWriter(f, fieldnames=list(rows[0]))
        writer.writeheader()
        writer.writerows(rows)
    profile = report["adaptive_switch"]["k_profile"]
    with open(folder / "k_profile.csv", "w", newline="", encoding="utf-8") as f:
        writer = csv.DictWriter(f, fieldnames=["K", "loglik"])
        writer.writeheader()
        writer.writerows(profile)
    la = [r["loglik_adaptive_switch"] / r["n_steps"] for r in rows]
    lf = [r["loglik_forward_explore"] / r["n_steps"] for r in rows]
    fig, ax = plt.subplots(figsize=(5, 5))
    ax.scatter(lf, la, s=18)
    lo, hi = min(la + lf), max(la + lf)
    pad = 0.05 * (hi - lo or 1.0)
    ax.plot([lo - pad, hi + pad], [lo - pad, hi + pad], "k--", lw=0.8)
    ax.set_xlabel("ForwardExplore: log-likelihood per step")
    ax.set_ylabel("AdaptiveSwitch: log-likelihood per step")
    wins = sum(a > b for a, b in zip(la, lf, strict=True))
    ax.set_title(f"per episode (above the line: AdaptiveSwitch; {wins}/{len(rows)})", fontsize=9)
    fig.tight_layout()
    fig.savefig(folder / "loglik_comparison.png", dpi=120)
    plt.close(fig)
    fig, ax = plt.subplots(figsize=(5, 3.2))
    ax.plot([r["K"] for r in profile], [r["loglik"] for r in profile], "o-")
    ax.set_xlabel("K (steps)")
    ax.set_ylabel("max log-likelihood")
    ax.set_title(f"profile likelihood of K (best {report['adaptive_switch']['K']})", fontsize=9)
    fig.tight_layout()
    fig.savefig(folder / "k_profile.png", dpi=120)
    plt.close(fig)


# --- recovery ----------------------------------------------------------------------------------------
def _draw_agents(n_adaptive: int, n_forward: int, seed: int, avoid_k=()) -> list[dict]:
    """K ~ U{50..400} without the values in `avoid_k` (the grid searched: K must be found, not listed)."""
    import numpy as np

    rng = np.random.default_rng(seed)
    allowed = [k for k in range(50, 401) if k not in set(avoid_k)]
    agents = []
    for i in range(n_adaptive):
        b = rng.dirichlet([1.0, 1.0, 1.0])
        agents.append(
            {
                "agent": i,
                "model": "adaptive-switch",
                "b": [float(v) for v in b],
                "K": int(allowed[int(rng.integers(len(allowed)))]),
                "gamma": float(rng.uniform(0.1, 0.9)),
                "beta": float(math.exp(rng.uniform(math.log(0.25), math.log(4.0)))),
            }
        )
    for i in range(n_forward):
        p = float(math.exp(rng.uniform(math.log(0.005), math.log(0.1))))
        agents.append({"agent": n_adaptive + i, "model": "forward-explore", "turn_probability": p})
    return agents


def recover_agent(task: dict) -> dict:
    """Simulate one agent's episodes through the normal episode/log path, fit both models (a worker)."""
    from dataclasses import replace

    from sim.episode import Episode
    from sim.log import MemoryLog, parse_rows
    from sim.runner import run_episode
    from sim.scenario import load_scenario
    from strategies.fit.fog import bic, fit_adaptive, fit_forward, replay_episode
    from strategies.registry import make_strategy

    agent = task["agent"]
    started = time.perf_counter()
    if agent["model"] == "adaptive-switch":
        params = {"b": agent["b"], "K": agent["K"], "gamma": agent["gamma"], "beta": agent["beta"]}
    else:
        params = {"turn_probability": agent["turn_probability"]}
    episodes = []
    for e in range(task["episodes"]):
        scenario = load_scenario(task["scenarios"][(agent["agent"] + e) % len(task["scenarios"])])
        if task["horizon_s"] is not None:
            scenario = replace(scenario, limits=replace(scenario.limits, horizon_s=task["horizon_s"]))
        seed = task["seed"] * 100003 + agent["agent"] * 101 + e
        strategy = make_strategy(agent["model"], params=params)
        memory = MemoryLog()
        run_episode(Episode(scenario, task["condition"], seed), strategy, log=memory)
        episodes.append(replay_episode(parse_rows(memory.rows), scenario, f"agent {agent['agent']} ep {e}"))
    adaptive = fit_adaptive(episodes, k_grid=task["k_grid"], lapse=task["lapse"])
    forward = fit_forward(episodes, lapse=task["lapse"])
    b_as = bic(adaptive.loglik, adaptive.n_free, adaptive.n_steps)
    b_fe = bic(forward.loglik, forward.n_free, forward.n_steps)
    true_b = agent.get("b")
    return {
        **{k: v for k, v in agent.items() if k != "b"},
        "true_b_ratio": (true_b[1] / (true_b[1] + true_b[2])) if true_b else None,
        "fit_K": adaptive.params.K,
        "fit_b_ratio": adaptive.b_ratio,
        "fit_gamma": adaptive.params.gamma,
        "fit_beta": adaptive.params.beta,
        "fit_turn_probability": forward.params.turn_probability,
        "fit_lapse_adaptive_switch": adaptive.lapse,
        "fit_lapse_forward_explore": forward.lapse,
        "flags_adaptive_switch": ";".join(f"{f.parameter} {f.code}" for f in adaptive.flags),
        "flags_forward_explore": ";".join(f"{f.parameter} {f.code}" for f in forward.flags),
        "loglik_adaptive_switch": adaptive.loglik,
        "loglik_forward_explore": forward.loglik,
        "bic_adaptive_switch": b_as,
        "bic_forward_explore": b_fe,
        "winner": "adaptive-switch" if b_as < b_fe else "forward-explore",
        "n_steps": adaptive.n_steps,
        "seconds": time.perf_counter() - started,
    }


def run_recover(args: argparse.Namespace) -> int:
    import os
    from concurrent.futures import ProcessPoolExecutor

    from tqdm import tqdm

    from sim.scenario import load_scenario

    if args.agents < 1:
        raise ValueError(f"--agents must be >= 1, got {args.agents}")
    if args.episodes < 1:
        raise ValueError(f"--episodes must be >= 1, got {args.episodes}")
    n_forward = args.agents // 2 if args.forward_agents is None else args.forward_agents
    if n_forward < 0:
        raise ValueError(f"--forward-agents must be >= 0, got {n_forward}")
    scenarios = [s.strip() for s in args.scenarios.split(",") if s.strip()]
    for name in scenarios:
        load_scenario(name)  # a bad name fails here, before any work
    from sim.conditions import Condition

    if not Condition.parse(args.condition).fog:
        raise ValueError(f"--condition must include fog, got {args.condition!r}")
    if args.horizon_s is not None and not args.horizon_s > 0:
        raise ValueError(f"--horizon-s must be > 0, got {args.horizon_s}")
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    from strategies.fit.fog_defaults import DEFAULT_K_GRID

    agents = _draw_agents(args.agents, n_forward, args.seed, avoid_k={*DEFAULT_K_GRID, *args.k_grid})
    common = {
        "episodes": args.episodes,
        "scenarios": scenarios,
        "condition": args.condition,
        "seed": args.seed,
        "k_grid": sorted(set(args.k_grid)),
        "lapse": args.lapse,
        "horizon_s": args.horizon_s,
    }
    jobs = args.jobs or min(2, os.cpu_count() or 1)
    started = time.perf_counter()
    rows = []
    with tqdm(
        total=len(agents), desc="recovering agents", unit="agent", file=sys.stderr, disable=None
    ) as bar:
        if jobs <= 1:
            for agent in agents:
                rows.append(recover_agent({**common, "agent": agent}))
                bar.update(1)
        else:
            with ProcessPoolExecutor(max_workers=jobs) as pool:
                for row in pool.map(recover_agent, [{**common, "agent": a} for a in agents]):
                    rows.append(row)
                    bar.update(1)
    elapsed = time.perf_counter() - started
    summary = _recovery_summary(rows, common, elapsed, jobs)
    _write_recovery(out, rows, summary)
    for name, stats in summary["parameters"].items():
        print(f"{name}: r={stats['pearson_r']:.3f} bias={stats['bias']:+.4f} (n={stats['n']})")
    m = summary["confusion"]
    print(f"model recovery (rows: generating model; columns: winner): {m['labels']} {m['counts']}")
    print(f"{len(rows)} agents in {elapsed:.0f} s on {jobs} process(es) -> {out}")
    return 0


def _recovery_summary(rows: list[dict], common: dict, elapsed: float, jobs: int) -> dict:
    import numpy as np

    def stats(true, fit, log=False, flagged=None):
        t, f = np.array(true, dtype=float), np.array(fit, dtype=float)
        if log:
            t, f = np.log(t), np.log(f)
        r = float(np.corrcoef(t, f)[0, 1]) if len(t) > 2 and t.std() > 0 and f.std() > 0 else float("nan")
        out = {
            "n": len(t),
            "pearson_r": r,
            "bias": float((f - t).mean()) if len(t) else float("nan"),
            "scale": "log" if log else "linear",
        }
        if flagged is not None:  # the fit gives no interval: how often it says the data cannot tell
            out["flagged"] = sum(flagged) / len(flagged) if flagged else float("nan")
        return out

    def flagged(rows, parameter, column="flags_adaptive_switch"):
        return [any(f.split(" ")[0] == parameter for f in r[column].split(";") if f) for r in rows]

    a = [r for r in rows if r["model"] == "adaptive-switch"]
    fw = [r for r in rows if r["model"] == "forward-explore"]
    params = {}
    if a:
        params["K"] = stats([r["K"] for r in a], [r["fit_K"] for r in a], flagged=flagged(a, "K"))
        params["b_ratio"] = stats(
            [r["true_b_ratio"] for r in a], [r["fit_b_ratio"] for r in a], flagged=flagged(a, "b_ratio")
        )
        params["gamma"] = stats(
            [r["gamma"] for r in a], [r["fit_gamma"] for r in a], flagged=flagged(a, "gamma")
        )
        params["beta"] = stats(
            [r["beta"] for r in a], [r["fit_beta"] for r in a], log=True, flagged=flagged(a, "beta")
        )
    if fw:
        params["turn_probability"] = stats(
            [r["turn_probability"] for r in fw], [r["fit_turn_probability"] for r in fw], log=True
        )
    labels = ["adaptive-switch", "forward-explore"]
    counts = [[sum(1 for r in rows if r["model"] == g and r["winner"] == w) for w in labels] for g in labels]
    return {
        "schema": "treasurehunt.fit.fog.recovery/1",
        "settings": common,
        "n_agents": len(rows),
        "seconds": elapsed,
        "jobs": jobs,
        "parameters": params,
        "confusion": {"labels": labels, "counts": counts},
        "note": "b1 is not identifiable (Algorithm 1 overwrites Π[1] before every choice); "
        "b_ratio = b2/(b2+b3)",
    }


def _write_recovery(out: Path, rows: list[dict], summary: dict) -> None:
    import csv

    import matplotlib
    import numpy as np

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fields = sorted({k for r in rows for k in r})
    with open(out / "recovery.csv", "w", newline="", encoding="utf-8") as f:
        writer = csv.DictWriter(f, fieldnames=fields)
        writer.writeheader()
        writer.writerows(rows)
    (out / "recovery.json").write_text(json.dumps(summary, indent=1) + "\n")
    panels = [
        ("K", "K", "fit_K", "adaptive-switch", False),
        ("b2/(b2+b3)", "true_b_ratio", "fit_b_ratio", "adaptive-switch", False),
        ("γ", "gamma", "fit_gamma", "adaptive-switch", False),
        ("β", "beta", "fit_beta", "adaptive-switch", True),
        ("turn probability", "turn_probability", "fit_turn_probability", "forward-explore", True),
    ]
    panels = [p for p in panels if any(r["model"] == p[3] for r in rows)]
    fig, axes = plt.subplots(1, len(panels) + 1, figsize=(3.1 * (len(panels) + 1), 3.2))
    for ax, (title, tk, fk, model, log) in zip(axes, panels, strict=False):
        sel = [r for r in rows if r["model"] == model]
        t = [r[tk] for r in sel]
        f = [r[fk] for r in sel]
        ax.scatter(t, f, s=12)
        lo, hi = min(t + f), max(t + f)
        ax.plot([lo, hi], [lo, hi], "k--", lw=0.8)
        if log:
            ax.set_xscale("log")
            ax.set_yscale("log")
        key = {"K": "K", "b2/(b2+b3)": "b_ratio", "γ": "gamma", "β": "beta"}.get(title, "turn_probability")
        r = summary["parameters"][key]["pearson_r"]
        ax.set_title(f"{title}: r = {r:.2f}", fontsize=9)
        ax.set_xlabel("true")
        ax.set_ylabel("fitted")
    ax = axes[-1]
    counts = np.asarray(summary["confusion"]["counts"], dtype=float)
    shares = counts / np.maximum(counts.sum(axis=1, keepdims=True), 1)
    ax.imshow(shares, vmin=0, vmax=1, cmap="Blues")
    for i in range(2):
        for j in range(2):
            ax.text(j, i, f"{int(counts[i, j])}", ha="center", va="center")
    ax.set_xticks([0, 1], ["AS wins", "FE wins"])
    ax.set_yticks([0, 1], ["AS agent", "FE agent"])
    ax.set_title("model recovery (BIC)", fontsize=9)
    fig.tight_layout()
    fig.savefig(out / "recovery.png", dpi=120)
    plt.close(fig)
    # the paper's comparison, per agent: log-likelihood per step under each model, by generating model
    fig, ax = plt.subplots(figsize=(5, 5))
    for model, marker in (("adaptive-switch", "o"), ("forward-explore", "^")):
        sel = [r for r in rows if r["model"] == model]
        if sel:
            ax.scatter(
                [r["loglik_forward_explore"] / r["n_steps"] for r in sel],
                [r["loglik_adaptive_switch"] / r["n_steps"] for r in sel],
                marker=marker,
                s=16,
                label=f"generated by {model}",
            )
    lo = min(min(r["loglik_forward_explore"], r["loglik_adaptive_switch"]) / r["n_steps"] for r in rows)
    hi = max(max(r["loglik_forward_explore"], r["loglik_adaptive_switch"]) / r["n_steps"] for r in rows)
    ax.plot([lo, hi], [lo, hi], "k--", lw=0.8)
    ax.set_xlabel("ForwardExplore: log-likelihood per step")
    ax.set_ylabel("AdaptiveSwitch: log-likelihood per step")
    ax.legend(fontsize=8)
    ax.set_title("per agent (above the line: AdaptiveSwitch explains it better)", fontsize=9)
    fig.tight_layout()
    fig.savefig(out / "recovery_loglik.png", dpi=120)
    plt.close(fig)
