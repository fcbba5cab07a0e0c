"""A study's plots (matplotlib, Agg, drawn on the server): each as PNG or SVG bytes, with its data as CSV.

| plot | shows (its CSV: the data shown) |
|---|---|
| `accuracy` | passive accuracy (95 % Wilson interval) and timed-out share per group × phase × deadline |
| `rt` | passive response-time distributions (box, and every RT) per group × phase × deadline |
| `hunts` | per condition, one mark per participant (their mean over its hunts) of N_v, correct, D, J, B, |
|  | η_v, η_B, η_J, contact, and in black each robot's mean on those hunts' worlds (the latest `robots` |
|  | job, `treasurehunt compare`) (the CSV: one hunt a row, then a row per robot run, group `robot: …`) |
| `trajectories-<condition>` | every participant's paths in that condition over the world's map, small |
|  | multiples, with the panels' pixel boxes (`TrajectoryFigure.areas`: a click replays; CSV: a pose a row) |

Why matplotlib on the server: it is already a dependency (the bench and fit figures), the same figure is
the download, nothing participant-facing loads a plotting library, and a study's plots are a few per page.
"""

from __future__ import annotations

import csv
import io
import math
import zlib
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Any, Literal

import matplotlib
import numpy as np

matplotlib.use("Agg")
from matplotlib.collections import LineCollection, PolyCollection
from matplotlib.figure import Figure
from matplotlib.lines import Line2D

from app.results.study import CONDITION_ORDER, HUNT_COLUMNS, PASSIVE_COLUMNS, StudyResults

Format = Literal["png", "svg"]
HUNT_PANELS = (
    ("N_v", "N_v (classified)"),
    ("correct", "correct"),
    ("D_m", "D [m]"),
    ("J", "J (features read)"),
    ("B_bits", "B [bit]"),
    ("eta_v", "η_v [1/m]"),
    ("eta_B", "η_B [bit/m]"),
    ("eta_J", "η_J [bit]"),
    ("contact_s", "contact [s]"),
)
ROBOT_MARKERS = ("D", "s", "^", "v", "P", "X")  # a robot's mean beside the participants' marks
PANEL_IN = 1.7  # a trajectory panel's size [inch]
TITLE_IN = 0.4  # the trajectory figure's title band [inch]
PANEL_COLUMNS = 8
LABELLED_PANELS = 64  # trajectory panels named in the image up to this many participants
DPI = 100
GROUP_COLOURS = ("#1f77b4", "#d62728", "#2ca02c", "#9467bd", "#ff7f0e", "#8c564b", "#e377c2", "#17becf")


def _bytes(fig: Figure, fmt: Format) -> bytes:
    out = io.BytesIO()
    fig.savefig(out, format=fmt, dpi=DPI)
    return out.getvalue()


def _empty(fig: Figure, text: str) -> None:
    ax = fig.add_subplot()
    ax.set_axis_off()
    ax.text(0.5, 0.5, text, ha="center", va="center", fontsize=11, color="#656d76")


def _cell_label(row: Mapping[str, Any]) -> str:
    deadline = "no deadline" if row["deadline_ms"] == "none" else f"{row['deadline_ms']} ms"
    return f"{row['group']}\n{row['phase']}\n{deadline}"


def accuracy(results: StudyResults, fmt: Format = "png") -> bytes:
    rows = results.passive
    fig = Figure(figsize=(max(6.0, 1.1 * len(rows) + 1.5), 4.2), layout="constrained")
    if not rows:
        _empty(fig, "no passive trials yet")
        return _bytes(fig, fmt)
    ax = fig.add_subplot()
    xs = range(len(rows))
    acc = [r["accuracy"] if r["accuracy"] is not None else math.nan for r in rows]
    low = [a - (r["accuracy_low"] or a) if not math.isnan(a) else 0 for a, r in zip(acc, rows, strict=True)]
    high = [(r["accuracy_high"] or a) - a if not math.isnan(a) else 0 for a, r in zip(acc, rows, strict=True)]
    groups = sorted({r["group"] for r in rows})
    colours = [GROUP_COLOURS[groups.index(r["group"]) % len(GROUP_COLOURS)] for r in rows]
    ax.bar(xs, acc, yerr=[low, high], color=colours, alpha=0.8, capsize=3, label="accuracy (answered)")
    ax.plot(xs, [r["timed_out_share"] for r in rows], "kx", ms=8, label="timed-out share")
    for x, r in zip(xs, rows, strict=True):
        ax.annotate(f"n={r['answered']}/{r['trials']}", (x, 0.02), ha="center", fontsize=7, color="white")
    ax.axhline(0.5, color="#999", lw=0.8, ls=":")
    ax.set_xticks(list(xs), [_cell_label(r) for r in rows], fontsize=7)
    ax.set_ylim(0, 1.05)
    ax.set_ylabel("share of trials")
    ax.set_title(f"{results.study_name}: passive task accuracy (95 % Wilson) and time-outs", fontsize=10)
    ax.legend(fontsize=7, loc="upper right")
    return _bytes(fig, fmt)


def rt(results: StudyResults, fmt: Format = "png") -> bytes:
    rows = [r for r in results.passive if results.rts.get((r["group"], r["phase"], r["deadline_ms"]))]
    fig = Figure(figsize=(max(6.0, 1.1 * len(rows) + 1.5), 4.2), layout="constrained")
    if not rows:
        _empty(fig, "no answered passive trials yet")
        return _bytes(fig, fmt)
    ax = fig.add_subplot()
    data = [results.rts[(r["group"], r["phase"], r["deadline_ms"])] for r in rows]
    ax.boxplot(data, positions=list(range(len(rows))), widths=0.5, showfliers=False)
    for x, values in enumerate(data):
        offsets = [((i * 0.618) % 1 - 0.5) * 0.35 for i in range(len(values))]  # a fixed spread: no RNG
        ax.scatter([x + o for o in offsets], values, s=4, alpha=0.35, color="#0b6bcb", linewidths=0)
    for x, r in enumerate(rows):
        if r["deadline_ms"] != "none":
            ax.plot([x - 0.35, x + 0.35], [float(r["deadline_ms"])] * 2, color="#c62828", lw=1)
    ax.set_xticks(list(range(len(rows))), [_cell_label(r) for r in rows], fontsize=7)
    ax.set_ylabel("response time [ms]")
    ax.set_title("passive task response times (red: the deadline)", fontsize=10)
    return _bytes(fig, fmt)


def _conditions(results: StudyResults) -> list[str]:
    seen = {h["condition"] for h in results.hunts}
    return [c for c in CONDITION_ORDER if c in seen]


def hunts(results: StudyResults, fmt: Format = "png") -> bytes:
    conditions = _conditions(results)
    fig = Figure(figsize=(11.0, 6.4), layout="constrained")
    if not conditions:
        _empty(fig, "no hunts yet")
        return _bytes(fig, fmt)
    per: dict[tuple[str, str], list[dict[str, Any]]] = {}
    for h in results.hunts:
        per.setdefault((h["participant_id"], h["condition"]), []).append(h)
    groups = sorted({str(h["group"]) for h in results.hunts})
    axes = fig.subplots(3, 3)
    for ax, (metric, title) in zip(axes.flat, HUNT_PANELS, strict=True):
        marks: dict[str, tuple[list[float], list[float]]] = {
            g: ([], []) for g in groups
        }  # one scatter a group
        for (participant, condition), mine in per.items():
            # an η of a path below 2 m says little (sim.metrics.ETA_MIN_D_M)
            short_ok = not metric.startswith("eta_")
            values = [h[metric] for h in mine if h[metric] is not None and (short_ok or not h["short_path"])]
            if not values:
                continue
            jitter = (zlib.crc32(participant.encode()) % 1000 / 1000 - 0.5) * 0.4  # a fixed spread: no RNG
            xs, ys = marks[str(mine[0]["group"])]
            xs.append(conditions.index(condition) + jitter)
            ys.append(sum(values) / len(values))
        for k, (xs, ys) in enumerate(marks.values()):
            ax.scatter(xs, ys, s=14, color=GROUP_COLOURS[k % len(GROUP_COLOURS)], alpha=0.75, linewidths=0)
        if not any(xs for xs, _ in marks.values()):
            why = "no hunt with D ≥ 2 m yet" if metric.startswith("eta_") else "no values yet"
            ax.text(
                0.5, 0.5, why, transform=ax.transAxes, ha="center", va="center", fontsize=8, color="#656d76"
            )
            ax.set_yticks([])
        _robot_marks(ax, results, conditions, metric)
        ax.set_xticks(range(len(conditions)), conditions, fontsize=8)
        ax.set_xlim(-0.6, len(conditions) - 0.4)
        ax.set_title(title, fontsize=9)
        ax.tick_params(axis="y", labelsize=7)
    handles = [
        Line2D([], [], ls="", marker="o", color=GROUP_COLOURS[i % len(GROUP_COLOURS)], label=g)
        for i, g in enumerate(groups)
    ]
    robots = results.robots
    if robots:
        handles += [
            Line2D([], [], ls="", marker=ROBOT_MARKERS[i % len(ROBOT_MARKERS)], color="#1f2328", label=name)
            for i, name in enumerate(robots["strategies"])
        ]
    legend = "group · robot" if robots else "group"
    fig.legend(handles=handles, loc="outside upper right", fontsize=7, title=legend, title_fontsize=7)
    title = "hunts: one mark per participant (their mean over the condition's hunts)"
    if robots:
        title += f"; robots (black): means on the same {robots['n_hunts']} worlds"
    fig.suptitle(title, fontsize=10)
    return _bytes(fig, fmt)


def _robot_marks(ax: Any, results: StudyResults, conditions: list[str], metric: str) -> None:
    """Each robot's mean on the participants' own worlds (the latest `robots` job), right of the marks."""
    robots = results.robots
    if not robots:
        return
    for i, name in enumerate(robots["strategies"]):
        for family, f in robots["families"].items():
            value = f["robots"].get(name, {}).get(metric)
            if family in conditions and value is not None:
                x = conditions.index(family) + 0.3 + 0.07 * i
                ax.scatter([x], [value], s=22, marker=ROBOT_MARKERS[i % len(ROBOT_MARKERS)], color="#1f2328")


@dataclass(frozen=True)
class TrajectoryFigure:
    image: bytes
    width_px: int
    height_px: int
    # one per panel: (participant, session, first episode of the condition, x0, y0, x1, y1 in image pixels)
    areas: tuple[tuple[str, str, int, int, int, int, int], ...]


def _panels(results: StudyResults, condition: str) -> tuple[dict[str, list[int]], int, int]:
    """The trajectory grid of `condition`: each participant's hunts (indices into `results.hunts`), in
    order, and the grid's columns and rows."""
    mine: dict[str, list[int]] = {}
    for i, h in enumerate(results.hunts):
        if h["condition"] == condition:
            mine.setdefault(h["participant_id"], []).append(i)
    cols = min(PANEL_COLUMNS, max(1, len(mine)))
    return mine, cols, max(1, math.ceil(len(mine) / cols))


def trajectory_areas(results: StudyResults, condition: str) -> tuple[int, int, tuple[Any, ...]]:
    """(width, height, areas) of `trajectories`' image without drawing it: each panel's box is its grid
    cell, PANEL_IN × DPI pixels a side, under the title band (what a click on the page is matched against)."""
    mine, cols, rows = _panels(results, condition)
    cell_px, top_px = PANEL_IN * DPI, TITLE_IN * DPI
    areas = []
    for k, indices in enumerate(mine.values()):
        row, col = divmod(k, cols)
        first = results.hunts[indices[0]]
        areas.append(
            (first["participant_id"], str(first["session_id"]), int(first["episode"]),
             round(col * cell_px), round(top_px + row * cell_px),
             round((col + 1) * cell_px), round(top_px + (row + 1) * cell_px))
        )  # fmt: skip
    return round(cols * cell_px), round(rows * cell_px + top_px), tuple(areas)


def trajectories(
    results: StudyResults,
    condition: str,
    maps: Mapping[str, Any],
    fmt: Format = "png",
) -> TrajectoryFigure:
    """Every participant's hunts in `condition` over their world's map (`maps`: scenario id -> Scenario,
    a world without a map is drawn bare), one panel per participant. The panels are drawn in one axes,
    each shifted to its place in the grid: one collection for every map and one for every path, so 200
    participants cost about what one does."""
    mine, cols, rows = _panels(results, condition)
    n = len(mine)
    title_in = TITLE_IN
    fig = Figure(figsize=(cols * PANEL_IN, rows * PANEL_IN + title_in))
    width, height = fig.get_figwidth() * DPI, fig.get_figheight() * DPI
    if not n:
        _empty(fig, f"no hunts in {condition}")
        return TrajectoryFigure(_bytes(fig, fmt), round(width), round(height), ())  # no panels
    sizes = [(s.workspace.width_m, s.workspace.height_m) for s in maps.values()]
    for i in (j for js in mine.values() for j in js):  # a bare world: its paths' extent
        path = results.hunt_paths[i]
        if path and results.hunts[i]["scenario_id"] not in maps:
            sizes.append((max(p[0] for p in path), max(p[1] for p in path)))
    cell_m = max(max(w, h) for w, h in sizes) * 1.18 if sizes else 1.0  # a square cell, room for the title
    ax = fig.add_axes((0.0, 0.0, 1.0, 1 - title_in / fig.get_figheight()))
    ax.set_xlim(0, cols * cell_m)
    ax.set_ylim(-rows * cell_m, 0)
    ax.set_axis_off()
    fig.suptitle(
        f"{condition}: each participant's paths (start ○, end ●); click a panel to replay", fontsize=9
    )
    polygons, outlines, lines, line_colours, starts, ends, end_colours = [], [], [], [], [], [], []
    for k, (participant, indices) in enumerate(mine.items()):
        row, col = divmod(k, cols)
        first = results.hunts[indices[0]]
        scenario = maps.get(first["scenario_id"])
        world_h = scenario.workspace.height_m if scenario is not None else cell_m / 1.18
        # the panel's origin: its world drawn from the top of the cell, under the label
        ox, oy = col * cell_m + 0.04 * cell_m, -row * cell_m - 0.12 * cell_m - world_h
        if scenario is not None:
            ws = scenario.workspace
            shift = np.array([ox, oy])
            polygons.extend(np.asarray(o.array()) + shift for o in ws.obstacles)
            outlines.append(np.asarray(ws.boundary_polygon()) + shift)
        for j, i in enumerate(indices):
            path = results.hunt_paths[i]
            if not path:
                continue
            colour = GROUP_COLOURS[j % len(GROUP_COLOURS)]
            lines.append([(x + ox, y + oy) for x, y in path])
            line_colours.append(colour)
            starts.append((path[0][0] + ox, path[0][1] + oy))
            ends.append((path[-1][0] + ox, path[-1][1] + oy))
            end_colours.append(colour)
        if n <= LABELLED_PANELS:  # beyond, a label costs more than the rest (the page names a panel on hover)
            label = f"{participant[:8]} · {first['group']}"
            ax.text((col + 0.5) * cell_m, -(row + 0.02) * cell_m, label, ha="center", va="top", fontsize=6)
    ax.add_collection(PolyCollection(polygons, facecolors="#9a9a9a", edgecolors="none", zorder=1))
    ax.add_collection(
        PolyCollection(outlines, facecolors="none", edgecolors="black", linewidths=0.6, zorder=1)
    )
    ax.add_collection(LineCollection(lines, colors=line_colours, linewidths=0.8, zorder=2))
    if starts:
        ax.scatter(
            *zip(*starts, strict=True),
            s=8,
            facecolors="none",
            edgecolors=end_colours,
            linewidths=0.7,
            zorder=3,
        )
        ax.scatter(*zip(*ends, strict=True), s=8, c=end_colours, linewidths=0, zorder=3)
    return TrajectoryFigure(
        _bytes(fig, fmt), round(width), round(height), trajectory_areas(results, condition)[2]
    )


def csv_bytes(columns: Sequence[str], rows: Sequence[Mapping[str, Any]] | Sequence[Sequence[Any]]) -> bytes:
    out = io.StringIO()
    writer = csv.writer(out)
    writer.writerow(columns)
    for row in rows:
        values = [row.get(c) for c in columns] if isinstance(row, Mapping) else list(row)
        writer.writerow(
            ["" if v is None else ("true" if v is True else "false" if v is False else v) for v in values]
        )
    return out.getvalue().encode("utf-8")


def plot_csv(results: StudyResults, plot: str) -> bytes:
    """The data a plot shows, as CSV (the module docstring)."""
    if plot == "accuracy":
        return csv_bytes(PASSIVE_COLUMNS, results.passive)
    if plot == "rt":
        return csv_bytes(
            ("group", "phase", "deadline_ms", "rt_ms"),
            [(*key, value) for key, values in sorted(results.rts.items()) for value in values],
        )
    if plot == "hunts":  # the participants' hunts, then each robot's run on each of those worlds
        robot_rows = [
            {"group": f"robot: {name}", "session_id": h["session"], "episode": h["episode"],
             "condition": h["family"], "condition_name": h["condition"], "scenario_id": h["scenario_id"],
             "seed": h["seed"], **metrics}
            for h in (results.robots or {}).get("hunts", [])
            for name, metrics in h["robots"].items()
        ]  # fmt: skip
        return csv_bytes(HUNT_COLUMNS, [*results.hunts, *robot_rows])
    if plot.startswith("trajectories-"):
        condition = plot.removeprefix("trajectories-")
        rows = [
            (h["participant_id"], h["session_id"], h["episode"], h["condition"], i, x, y)
            for h, path in zip(results.hunts, results.hunt_paths, strict=True)
            if h["condition"] == condition
            for i, (x, y) in enumerate(path)
        ]
        return csv_bytes(
            ("participant_id", "session_id", "episode", "condition", "point", "x_m", "y_m"), rows
        )
    raise KeyError(plot)
