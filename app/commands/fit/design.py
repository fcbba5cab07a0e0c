"""`treasurehunt fit design`: how much data a study design needs, before anyone is recruited.

    treasurehunt fit design [PROTOCOL] --out DIR [--agents N] [--seed S]
        [--passive-trials 60,120,240,480] [--hunts 1,2,3,5,10] [--analyses passive,money,fog]

For a protocol (a shipped name, `paper` by default, or a protocol file) it simulates participants of known
parameters under that protocol's design — its passive test deadlines (one per group), its hunts' scenario,
horizons and money budget — at several amounts of data per participant, fits each of them with the fit a
study's data gets, and tabulates how well the fit recovers the truth:

| analysis | data per participant varied | what is recovered                                            |
|----------|----------------------------|--------------------------------------------------------------|
| passive  | test trials                | λ of the generating heuristic, from choices and from choices |
|          |                            | + response times; the heuristic itself                       |
| money    | hunts under money          | β = ω/τ of B, D, J; the indices I_IG, I_IC                   |
| fog      | hunts under fog            | K, b₂:b₃, γ, β of AdaptiveSwitch; the model (AdaptiveSwitch  |
|          |                            | vs ForwardExplore by BIC)                                    |

Each cell is one `treasurehunt fit recover <analysis>` run (the same code, in DIR/<analysis>-<n>/ with its
own recovery.json, CSVs, figures and console output in recover.log), so a cell can be rerun alone with the
command design.json names. Per parameter: Pearson r of recovered against true over the agents, and the
coverage of the 95 % intervals — the share of agents whose interval holds the true value, with how many
have an interval at all (money: a bootstrap over episodes, which needs 5 hunts; passive: the profile
interval, often open above with few trials). The fog fit reports flags (flat, at a bound, the K search's
edge) rather than intervals: its rows give the share of agents flagged instead. The `lag` analysis tests
hypotheses rather than estimating a parameter per participant and is not in the table.

Written into DIR: design.csv (one row per analysis, amount and quantity), design.json (the same with the
protocol, the settings and each cell's command), design.md (the table as docs/results.md shows it) and
design.png (r and coverage against the amount of data).
"""

from __future__ import annotations

import argparse
import contextlib
import csv
import json
import math
import shlex
import sys
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from app.commands.fit.analyses import add_recover_parser, analysis_module, nan_as_null
from app.commands.options import comma_separated, nonnegative_int, positive_int, positive_ints

ANALYSES = ("passive", "money", "fog")
DEFAULT_PASSIVE_TRIALS = (60, 120, 240, 480)
DEFAULT_HUNTS = (1, 2, 3, 5)  # 5: the fewest a money bootstrap interval needs
NO_FOG_INTERVAL = "the fog fit gives flags, not intervals: share flagged instead"


@dataclass(frozen=True)
class ProtocolDesign:
    """What a protocol fixes for the simulated participants (`protocol_design`)."""

    protocol: str
    passive_test_trials: int | None  # per participant; None: the protocol has no passive test
    deadlines_ms: tuple[int, ...]  # the passive test deadline of each group
    scenario: str | None  # the hunts' scenario; None: no hunts
    money_hunts: int  # hunts under money per participant
    money_budget: int | None
    money_horizon_s: float | None
    fog_hunts: int
    fog_horizon_s: float | None


def protocol_design(protocol) -> ProtocolDesign:
    """The passive test and the hunts of a parsed protocol (`app.study.protocol.Protocol`). A protocol's
    several active steps must share one scenario (the recoveries simulate one)."""
    tests = [s for s in protocol.steps if s.kind == "passive" and s.phase == "test"]
    deadlines: list[int] = []
    for step in tests:
        for ms in (
            [g.passive_test_deadline_ms for g in protocol.groups]
            if step.deadline_ms == "group"
            else [step.deadline_ms]
        ):
            if ms not in deadlines:
                deadlines.append(ms)
    active = [s for s in protocol.steps if s.kind == "active"]
    scenarios = {s.scenario for s in active}
    if len(scenarios) > 1:
        raise ValueError(
            f"protocol {protocol.id!r}: its hunts use several scenarios ({', '.join(sorted(scenarios))}); "
            "fit design simulates one: give a protocol with one"
        )
    trials = [t for s in active for t in s.conditions]
    money = [t for t in trials if t.condition == "money"]
    fog = [t for t in trials if t.condition == "fog"]
    return ProtocolDesign(
        protocol=protocol.id,
        passive_test_trials=sum(s.n_trials for s in tests) or None,
        deadlines_ms=tuple(deadlines),
        scenario=next(iter(scenarios), None),
        money_hunts=len(money),
        money_budget=money[0].budget if money else None,
        money_horizon_s=money[0].horizon_s if money else None,
        fog_hunts=len(fog),
        fog_horizon_s=fog[0].horizon_s if fog else None,
    )


def add_parser(analyses: argparse._SubParsersAction) -> None:
    p = analyses.add_parser(
        "design",
        help="how much data a protocol needs: recovery against trials and hunts per participant",
        description=__doc__.split("\n\n")[2],
    )
    p.add_argument(
        "protocol",
        nargs="?",
        default="paper",
        metavar="PROTOCOL",
        help="a shipped protocol (paper, demo) or a protocol file (default paper)",
    )
    p.add_argument("--out", type=Path, required=True, help="output folder")
    p.add_argument(
        "--agents",
        type=positive_int,
        default=20,
        help="simulated participants per cell (default 20; passive: as many heuristic and subset agents "
        "each; fog: half of them ForwardExplore)",
    )
    p.add_argument("--seed", type=nonnegative_int, default=0, help="seed of every cell (default 0)")
    p.add_argument(
        "--passive-trials",
        type=positive_ints,
        default=None,
        metavar="N,N...",
        help="passive test trials per participant to try (default "
        f"{','.join(map(str, DEFAULT_PASSIVE_TRIALS))} and the protocol's)",
    )
    p.add_argument(
        "--hunts",
        type=positive_ints,
        default=None,
        metavar="N,N...",
        help="hunts per participant under money and under fog to try (default "
        f"{','.join(map(str, DEFAULT_HUNTS))} and the protocol's)",
    )
    p.add_argument(
        "--analyses",
        type=comma_separated,
        default=list(ANALYSES),
        help=f"which of {', '.join(ANALYSES)} (default all that the protocol has)",
    )
    p.add_argument(
        "--bootstrap",
        type=nonnegative_int,
        default=100,
        help="bootstrap resamples of each money fit, for its intervals (default 100)",
    )
    p.add_argument(
        "--jobs",
        type=positive_int,
        default=None,
        help="worker processes of the fog cells (default 2 or fewer)",
    )
    p.set_defaults(handler=run_design)


def _levels(given: list[int] | None, default: tuple[int, ...], protocol_level: int | None) -> list[int]:
    levels = set(default if given is None else given)
    if given is None and protocol_level:
        levels.add(protocol_level)
    return sorted(levels)


def cells(args: argparse.Namespace, design: ProtocolDesign) -> list[dict[str, Any]]:
    """Each recovery run: analysis, the amount of data, the `fit recover` arguments."""
    unknown = [a for a in args.analyses if a not in ANALYSES]
    if unknown:
        raise ValueError(f"--analyses: unknown {', '.join(unknown)}; choose from {', '.join(ANALYSES)}")
    common = ["--agents", str(args.agents), "--seed", str(args.seed)]
    out: list[dict[str, Any]] = []
    if "passive" in args.analyses and design.passive_test_trials:
        deadlines = ",".join(map(str, design.deadlines_ms))
        for n in _levels(args.passive_trials, DEFAULT_PASSIVE_TRIALS, design.passive_test_trials):
            argv = [*common, "--test-trials", str(n), "--test-blocks", "1", "--deadlines-ms", deadlines]
            out.append({"analysis": "passive", "data": "passive test trials", "n": n, "argv": argv})
    horizon = ["--horizon-s", f"{design.money_horizon_s:g}"] if design.money_horizon_s else []
    if "money" in args.analyses and design.money_hunts:
        condition = "money" if design.money_budget is None else f"money={design.money_budget}"
        for n in _levels(args.hunts, DEFAULT_HUNTS, design.money_hunts):
            argv = [*common, "--episodes-per-agent", str(n), "--scenario", design.scenario]
            argv += ["--condition", condition, *horizon, "--bootstrap", str(args.bootstrap)]
            out.append({"analysis": "money", "data": "hunts under money", "n": n, "argv": argv})
    horizon = ["--horizon-s", f"{design.fog_horizon_s:g}"] if design.fog_horizon_s else []
    if "fog" in args.analyses and design.fog_hunts:
        jobs = [] if args.jobs is None else ["--jobs", str(args.jobs)]
        for n in _levels(args.hunts, DEFAULT_HUNTS, design.fog_hunts):
            argv = [*common, "--episodes", str(n), "--scenarios", design.scenario, "--condition", "fog"]
            out.append(
                {"analysis": "fog", "data": "hunts under fog", "n": n, "argv": [*argv, *horizon, *jobs]}
            )
    if not out:
        raise ValueError(
            f"protocol {design.protocol!r} has none of {', '.join(args.analyses)} to design for "
            "(no passive test step, no money or fog hunt)"
        )
    return out


def _recover_args(analysis: str, argv: list[str], out: Path) -> argparse.Namespace:
    """`fit recover <analysis>`'s own options, parsed from argv (defaults and checks are the command's)."""
    parser = argparse.ArgumentParser(prog=f"treasurehunt fit recover {analysis}")
    add_recover_parser(parser, analysis)
    return parser.parse_args([*argv, "--out", str(out)])


def run_design(args: argparse.Namespace) -> int:
    from tqdm import tqdm

    from app.study.protocol import load_protocol

    design = protocol_design(load_protocol(args.protocol))
    todo = cells(args, design)
    args.out.mkdir(parents=True, exist_ok=True)
    rows: list[dict[str, Any]] = []
    runs = []
    with tqdm(total=len(todo), desc="design cells", unit="cell", file=sys.stderr, disable=None) as bar:
        for cell in todo:
            folder = args.out / f"{cell['analysis']}-{cell['n']}"
            ns = _recover_args(cell["analysis"], cell["argv"], folder)
            folder.mkdir(parents=True, exist_ok=True)
            started = time.perf_counter()
            with (
                open(folder / "recover.log", "w", encoding="utf-8") as log,
                contextlib.redirect_stdout(log),
                contextlib.redirect_stderr(log),  # the cell's own bars; this command's bar stays
            ):
                analysis_module(cell["analysis"]).run_recover(ns)
            summary = json.loads((folder / "recovery.json").read_text(encoding="utf-8"))
            protocol_n = {
                "passive": design.passive_test_trials,
                "money": design.money_hunts,
                "fog": design.fog_hunts,
            }[cell["analysis"]]
            for row in ROWS[cell["analysis"]](summary):
                rows.append(
                    {"analysis": cell["analysis"], "data": cell["data"], "n": cell["n"]}
                    | {"protocol": cell["n"] == protocol_n}
                    | row
                )
            command = [
                "treasurehunt",
                "fit",
                "recover",
                cell["analysis"],
                *cell["argv"],
                "--out",
                str(folder),
            ]
            runs.append(
                {**cell, "command": shlex.join(command), "seconds": round(time.perf_counter() - started, 1)}
            )
            bar.update(1)
    document = {
        "schema": "treasurehunt.fit.design/1",
        "protocol": vars(design),
        "command": shlex.join(["treasurehunt", "fit", "design", *sys.argv[3:]])
        if sys.argv[1:3] == ["fit", "design"]
        else None,
        "agents": args.agents,
        "seed": args.seed,
        "cells": runs,
        "rows": rows,
    }
    (args.out / "design.json").write_text(
        json.dumps(nan_as_null(document), indent=1) + "\n", encoding="utf-8"
    )
    _write_csv(args.out / "design.csv", rows)
    table = markdown(rows, design, args.agents)
    (args.out / "design.md").write_text(table + "\n", encoding="utf-8")
    _figure(args.out / "design.png", rows, design, args.agents)
    print(table)
    print(f"wrote {args.out}/ (design.json, design.csv, design.md, design.png and a folder per cell)")
    return 0


# --- what each recovery.json says, one row per quantity ------------------------------------------------
def _row(quantity: str, r, coverage=None, with_interval=None, agents=None, flagged=None, note="") -> dict:
    return {
        "quantity": quantity,
        "agents": agents,
        "pearson_r": r,
        "true_in_ci95": coverage,
        "with_interval": with_interval,
        "flagged": flagged,
        "ties": None,
        "note": note,
    }


def _lambda_row(quantity: str, agents: dict) -> dict:
    """λ's row from a passive recovery's block of heuristic agents (choices alone, or with RTs)."""
    return _row(
        quantity,
        agents["parameters"]["lambda_s"]["pearson_r"],
        agents.get("true_lambda_in_ci95"),
        agents.get("lambda_ci95_bounded"),
        agents["n"],
        note="with_interval: share of 95 % intervals bounded above",
    )


def _passive_rows(s: dict) -> list[dict]:
    out = []
    h = s.get("heuristic_agents")
    if h:
        out.append(_lambda_row("λ (choices)", h))
        out.append(
            _row("heuristic (choices)", h["diagonal_fraction"], agents=h["n"])
            | {"ties": h["tie_fraction"], "note": "share recovered; ties: share whose best heuristics tie"}
        )
    rt = (s.get("response_times") or {}).get("heuristic_agents")
    if rt:
        out.append(_lambda_row("λ (choices + RT)", rt))
        distinct = rt["n"] - rt["n_reading_one_feature_everywhere"]
        out.append(
            _row(
                "heuristic (choices + RT)",
                rt["diagonal_fraction_reading_more"],
                agents=distinct,
                note="share recovered among agents reading more than one feature somewhere",
            )
        )
    return out


def _money_rows(s: dict) -> list[dict]:
    cover = {c["quantity"]: c for c in s.get("intervals", [])}
    out = []
    for rec in s["recovery"]:
        c = cover.get(rec["quantity"], {})
        share = None if not c.get("agents") else c["with_interval"] / c["agents"]
        out.append(
            _row(rec["quantity"], rec["pearson_r"], c.get("true_in_ci95"), share, rec["n"])
            | {"note": "with_interval: share of agents with a bootstrap interval (5 hunts or more)"}
        )
    return out


def _fog_rows(s: dict) -> list[dict]:
    out = []
    for name in ("K", "b_ratio", "gamma", "beta"):
        p = s["parameters"].get(name)
        if p:
            label = {"b_ratio": "b₂:b₃", "gamma": "γ", "beta": "β"}.get(name, name)
            out.append(
                _row(label, p["pearson_r"], agents=p["n"], flagged=p.get("flagged"), note=NO_FOG_INTERVAL)
            )
    m = s["confusion"]["counts"]
    total = sum(map(sum, m))
    out.append(
        _row(
            "model (BIC)",
            (m[0][0] + m[1][1]) / total if total else None,
            agents=total,
            note="share recovered",
        )
    )
    return out


ROWS = {"passive": _passive_rows, "money": _money_rows, "fog": _fog_rows}


# --- output ---------------------------------------------------------------------------------------------
def _write_csv(path: Path, rows: list[dict]) -> None:
    with open(path, "w", newline="", encoding="utf-8") as f:
        writer = csv.DictWriter(f, fieldnames=list(rows[0]))
        writer.writeheader()
        writer.writerows(nan_as_null(rows))


def _cell(row: dict) -> str:
    """`r` (or the share recovered), then the interval coverage or the share flagged."""
    r = row["pearson_r"]
    text = "–" if r is None or (isinstance(r, float) and math.isnan(r)) else f"{r:.2f}"
    if row["true_in_ci95"] is not None:
        text += f" · {row['true_in_ci95']:.0%}"
        if row["with_interval"] is not None:
            text += f" ({row['with_interval']:.0%})"
    elif row["flagged"] is not None and not math.isnan(row["flagged"]):
        text += f" · ⚑{row['flagged']:.0%}"
    elif row["with_interval"] == 0:
        text += " · no interval"
    if row.get("ties"):
        text += f" (ties {row['ties']:.0%})"
    return text


def markdown(rows: list[dict], design: ProtocolDesign, agents: int) -> str:
    """One table per analysis: quantities × amounts of data (the protocol's own amount starred)."""
    lines = [
        f"Recovery under protocol `{design.protocol}` (passive test deadlines "
        f"{', '.join(map(str, design.deadlines_ms))} ms; hunts on {design.scenario}). "
        "Cells: r of recovered against true (for the heuristic and the model: "
        "the share recovered) · share of 95 % intervals holding the truth (share of agents with a bounded "
        "interval) — or ⚑ share flagged, where the fit gives flags instead of intervals. "
        "* = the protocol's amount."
    ]
    for analysis in ANALYSES:
        mine = [r for r in rows if r["analysis"] == analysis]
        if not mine:
            continue
        amounts = sorted({r["n"] for r in mine})
        star = {r["n"] for r in mine if r["protocol"]}
        lines += ["", f"**{analysis}** — {mine[0]['data']} per participant, {agents} agents a cell", ""]
        lines.append("| quantity | " + " | ".join(f"{n}{'*' if n in star else ''}" for n in amounts) + " |")
        lines.append("|---" * (len(amounts) + 1) + "|")
        for quantity in dict.fromkeys(r["quantity"] for r in mine):
            by_n = {r["n"]: r for r in mine if r["quantity"] == quantity}
            lines.append(
                f"| {quantity} | " + " | ".join(_cell(by_n[n]) if n in by_n else "" for n in amounts) + " |"
            )
    return "\n".join(lines)


def _figure(path: Path, rows: list[dict], design: ProtocolDesign, agents: int) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    panels = [a for a in ANALYSES if any(r["analysis"] == a for r in rows)]
    fig, axes = plt.subplots(2, len(panels), figsize=(4.6 * len(panels), 6.4), squeeze=False, sharex="col")
    for j, analysis in enumerate(panels):
        mine = [r for r in rows if r["analysis"] == analysis]
        for k, quantity in enumerate(dict.fromkeys(r["quantity"] for r in mine)):
            pts = sorted(((r["n"], r) for r in mine if r["quantity"] == quantity), key=lambda p: p[0])
            xs = [n for n, _ in pts]
            ys = [math.nan if r["pearson_r"] is None else r["pearson_r"] for _, r in pts]
            axes[0][j].plot(xs, ys, "o-", label=quantity, ms=4, color=f"C{k}")  # one colour per quantity
            cov = [(n, r["true_in_ci95"]) for n, r in pts if r["true_in_ci95"] is not None]
            if cov:
                axes[1][j].plot(*zip(*cov, strict=True), "o-", label=quantity, ms=4, color=f"C{k}")
        protocol_n = [r["n"] for r in mine if r["protocol"]]
        for ax in axes[:, j]:
            ax.set_xscale("log")
            ax.set_xticks(sorted({r["n"] for r in mine}))
            ax.xaxis.set_major_formatter(matplotlib.ticker.ScalarFormatter())
            ax.xaxis.set_minor_locator(matplotlib.ticker.NullLocator())
            for n in protocol_n[:1]:
                ax.axvline(n, color="0.6", ls=":", lw=1)
            ax.set_ylim(-0.05, 1.05)
            ax.grid(alpha=0.3)
        axes[0][j].set_title(f"{analysis}: {mine[0]['data']} per participant", fontsize=9)
        axes[0][j].set_ylabel("r recovered vs true (share recovered)")
        axes[1][j].set_ylabel("true value inside the 95 % interval")
        axes[1][j].set_xlabel(f"{mine[0]['data']} (dotted: the protocol's)")
        axes[0][j].legend(fontsize=7)
        if not any(r["true_in_ci95"] is not None for r in mine):
            axes[1][j].text(0.5, 0.5, "no intervals:\nthe fit reports flags", ha="center", va="center",
                            transform=axes[1][j].transAxes, fontsize=9)  # fmt: skip
        else:
            axes[1][j].axhline(0.95, color="k", ls="--", lw=0.8)
            axes[1][j].legend(fontsize=7)
    fig.suptitle(
        f"fit design: recovery under protocol {design.protocol}, {agents} agents a cell", fontsize=10
    )
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
