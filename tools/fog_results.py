"""Markdown tables of the fog presets beside the paper's numbers (for docs/results.md).

    treasurehunt bench --preset fog-webots --seeds 20 --jobs 2 --out out/fog-webots
    treasurehunt bench --preset fog-matlab --seeds 20 --jobs 2 --out out/fog-matlab
    treasurehunt bench --preset lab --seeds 20 --jobs 2 --out out/lab
    python tools/fog_results.py out/fog-webots out/fog-matlab out/lab > out/fog-tables.md

Reads each directory's summary.json and bench.json; the paper's figures are its Tables (Webots
workspaces A and B, physical layouts 1–3), copied here as published.
"""

from __future__ import annotations

import json
import sys
from pathlib import Path

# Paper, Tables "Webots Workspace A/B": (D [m], N_v, η_v) per strategy and target count.
PAPER_WEBOTS = {
    "a": {
        7: {
            "adaptive-switch": (86.19, 7, 0.0812),
            "random-walk": (164.87, 7, 0.0425),
            "area-coverage": (224.18, 3, 0.0134),
        },
        13: {
            "adaptive-switch": (148.98, 13, 0.0873),
            "random-walk": (291.69, 11, 0.0377),
            "area-coverage": (246.38, 6, 0.0244),
        },
        15: {
            "adaptive-switch": (159.97, 15, 0.0938),
            "random-walk": (236.86, 11, 0.0464),
            "area-coverage": (205.78, 8, 0.0389),
        },
    },
    "b": {
        7: {
            "adaptive-switch": (122.86, 7, 0.0570),
            "random-walk": (218.72, 5, 0.0229),
            "area-coverage": (265.49, 5, 0.0188),
        },
        13: {
            "adaptive-switch": (122.57, 13, 0.0873),
            "random-walk": (219.49, 10, 0.0456),
            "area-coverage": (234.70, 7, 0.0298),
        },
        15: {
            "adaptive-switch": (129.19, 15, 0.1161),
            "random-walk": (226.57, 12, 0.0530),
            "area-coverage": (216.25, 8, 0.0370),
        },
    },
}
# Paper, Tables "target layout 1–3": D [m] mean ± sd, correct feature classifications, η_B [bit/m].
PAPER_LAB = {
    1: {
        "adaptive-switch": ("6.43 ± 0.90", "13.40 ± 1.82", "0.155 ± 0.023"),
        "forward-explore": ("8.38 ± 2.07", "12.40 ± 1.95", "0.090 ± 0.018"),
    },
    2: {
        "adaptive-switch": ("8.41 ± 0.46", "17.80 ± 1.10", "0.151 ± 0.008"),
        "forward-explore": ("13.45 ± 2.10", "15.20 ± 1.64", "0.091 ± 0.016"),
    },
    3: {
        "adaptive-switch": ("7.48 ± 0.465", "5.00 ± 1.00", "0.033 ± 0.003"),
        "forward-explore": ("11.67 ± 1.37", "4.80 ± 1.64", "0.021 ± 0.002"),
    },
}
PAPER_LAB_SAVING = {
    1: 30.33,
    2: 59.93,
    3: 56.02,
}  # (FE − AS)/AS [%]: the paper's D figures give exactly these


def load(directory: str) -> tuple[dict, dict]:
    d = Path(directory)
    summary = json.loads((d / "summary.json").read_text())
    bench = json.loads((d / "bench.json").read_text())
    groups = {(g["scenario"], g["strategy"]): g for g in summary["groups"]}
    return groups, bench


def m(g: dict, key: str, digits: int = 1) -> str:
    s = g["metrics"][key]
    if s["mean"] is None:
        return "–"
    half = None if s["ci95_high"] is None else (s["ci95_high"] - s["ci95_low"]) / 2
    return f"{s['mean']:.{digits}f}" + ("" if half is None else f" ± {half:.{digits}f}")


def command(bench: dict) -> str:
    return " ".join(bench["command"])


def webots(groups: dict, bench: dict) -> list[str]:
    strategies = bench["strategies"]
    out = [
        f"Command: `{command(bench)}` (seeds {bench['seeds'][0]}–{bench['seeds'][-1]}; "
        f"{bench['episodes']} episodes in {bench['run_s']:.0f} s, {bench['episodes_per_s']:.1f} episodes/s, "
        f'{bench["jobs"]} jobs). Ours: mean ± 95 % CI over the seeds; "all" = episodes that classified '
        "every target. Paper: one run per cell.",
        "",
    ]
    for ws in ("a", "b"):
        out += [
            f"**Workspace {ws.upper()}**",
            "",
            "| targets | strategy | D [m] ours | D paper | N_v ours (all) | N_v paper "
            "| η_v [1/m] ours | η_v paper |",
            "|---|---|---|---|---|---|---|---|",
        ]
        for n in (7, 13, 15):
            for strategy in strategies:
                g = groups.get((f"webots-{ws}-{n}", strategy))
                if g is None:
                    continue
                paper = PAPER_WEBOTS[ws][n].get(strategy)
                p = (
                    ("–", "–", "–")
                    if paper is None
                    else (f"{paper[0]:.1f}", f"{paper[1]}/{n}", f"{paper[2]:.4f}")
                )
                out.append(
                    f"| {n} | {strategy} | {m(g, 'D_m')} | {p[0]} | {m(g, 'N_v')} /{n} "
                    f"({g['n_all_classified']}/{g['n']}) | {p[1]} | {m(g, 'eta_v', 4)} | {p[2]} |"
                )
        out.append("")
    out += [
        "η_v of AdaptiveSwitch over that of each standalone heuristic (paper: ≥ 2 against RandomWalk and "
        "AreaCoverage in every cell):",
        "",
        "| scenario | " + " | ".join(s for s in strategies if s != "adaptive-switch") + " |",
        "|---|" + "---|" * (len(strategies) - 1),
    ]
    for ws in ("a", "b"):
        for n in (7, 13, 15):
            sid = f"webots-{ws}-{n}"
            base = groups[(sid, "adaptive-switch")]["metrics"]["eta_v"]["mean"]
            cells = []
            for s in strategies:
                if s == "adaptive-switch":
                    continue
                other = groups[(sid, s)]["metrics"]["eta_v"]["mean"]
                cells.append("∞" if not other else f"{base / other:.2f}")
            out.append(f"| {sid} | " + " | ".join(cells) + " |")
    return out


def matlab(groups: dict, bench: dict) -> list[str]:
    out = [
        f"Command: `{command(bench)}` (seeds {bench['seeds'][0]}–{bench['seeds'][-1]}, "
        f"{bench['episodes']} episodes in {bench['run_s']:.0f} s).",
        "",
        "| layout | strategy | D [m] | N_v (all) | B [bit] | η_v [1/m] |",
        "|---|---|---|---|---|---|",
    ]
    for i in range(1, 5):
        for strategy in bench["strategies"]:
            g = groups[(f"matlab-{i}", strategy)]
            out.append(
                f"| matlab-{i} | {strategy} | {m(g, 'D_m')} | {m(g, 'N_v')} /{g['n_targets']} "
                f"({g['n_all_classified']}/{g['n']}) | {m(g, 'B_bits', 2)} | {m(g, 'eta_v', 4)} |"
            )
    return out


def lab(groups: dict, bench: dict) -> list[str]:
    out = [
        f"Command: `{command(bench)}` (seeds {bench['seeds'][0]}–{bench['seeds'][-1]}, "
        f"{bench['episodes']} episodes). Ours: mean ± s.d. over the seeds, like the paper's five runs.",
        "",
        "| layout | strategy | all classified | D [m] ours | D paper | features read right ours | paper "
        "| η_B [bit/m] ours | paper |",
        "|---|---|---|---|---|---|---|---|---|",
    ]
    savings = []
    for i in (1, 2, 3):
        for strategy in ("adaptive-switch", "forward-explore"):
            g = groups[(f"lab-{i}", strategy)]
            p = PAPER_LAB[i][strategy]

            def sd(key: str, digits: int = 2, g: dict = g) -> str:
                s = g["metrics"][key]
                return f"{s['mean']:.{digits}f} ± {s['sd']:.{digits}f}"

            out.append(
                f"| {i} | {strategy} | {g['n_all_classified']}/{g['n']} | {sd('D_m')} | {p[0]} | "
                f"{sd('features_correct')} | {p[1]} | {sd('eta_B', 3)} | {p[2]} |"
            )
        a = groups[(f"lab-{i}", "adaptive-switch")]["metrics"]["D_m"]["mean"]
        f = groups[(f"lab-{i}", "forward-explore")]["metrics"]["D_m"]["mean"]
        # the paper's formula: ForwardExplore's extra travel relative to AdaptiveSwitch's, (FE - AS) / AS;
        # beside it the share of ForwardExplore's path AdaptiveSwitch saves, (FE - AS) / FE
        savings.append(
            f"layout {i}: {100 * (f - a) / a:+.1f} % (paper {PAPER_LAB_SAVING[i]:+.1f} %; "
            f"as a share of ForwardExplore's path, (FE − AS)/FE: {100 * (f - a) / f:+.1f} %)"
        )
    out += [
        "",
        "ForwardExplore's travel beyond AdaptiveSwitch's, (FE − AS)/AS as the paper computes it: "
        + "; ".join(savings)
        + ".",
    ]
    return out


def main(argv: list[str]) -> int:
    for directory in argv:
        groups, bench = load(directory)
        preset = bench.get("preset")
        section = {"fog-webots": webots, "fog-matlab": matlab, "lab": lab}.get(preset)
        if section is None:
            raise SystemExit(
                f"{directory}: not a fog-webots, fog-matlab or lab preset run (preset {preset!r})"
            )
        print(f"### {preset}\n")
        print("\n".join(section(groups, bench)))
        print()
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
