"""Writes the shipped scenarios in sim/scenarios/ (from the project root: python tools/design_scenarios.py).

The maps of the paper's workspaces are not published, so these are designed to match their descriptions
in the paper. Target positions are placed by a seeded uniform draw (seed fixed here, chosen once, never
re-drawn to change a result) except the lab layouts, which follow the paper's prose by hand. Target ids
`t01`… are shuffled by `sim.generate.scenario_dict` with its fixed `id_seed` (0), so in the robot worlds an
id does not name its room; the lab layouts name their targets by object.
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np

from sim.generate import box, obstacles_from, place_targets, rect, scenario_dict, wall
from sim.reachability import reachability_report
from sim.scenario import parse_scenario

OUT = Path(__file__).resolve().parents[1] / "sim" / "scenarios"
T = 0.15  # wall thickness [m]


def write(data: dict) -> None:
    scenario = parse_scenario(data, data["id"])
    bad = reachability_report(scenario)
    if bad:
        raise SystemExit(f"{data['id']}: targets not observable from reachable space: {bad}")
    (OUT / f"{data['id']}.json").write_text(json.dumps(data, indent=1) + "\n")
    print(f"wrote {data['id']}: {scenario.n_targets} targets, {len(scenario.workspace.obstacles)} obstacles")


def variants(base_id: str, description: str, obstacles, regions, start, seed: int, alias_full: str) -> None:
    rng = np.random.default_rng(seed)
    positions = place_targets(
        rng, obstacles, 20.0, 20.0, 15, regions=regions, keep_away=[(start[0], start[1], 2.0)]
    )
    for n in (7, 13, 15):
        write(
            scenario_dict(
                f"{base_id}-{n}",
                f"{description} {n} targets.",
                20.0,
                20.0,
                obstacles,
                positions[:n],
                start,
                horizon_s=600.0,
                aliases=[alias_full] if n == 15 else [],
            )
        )


def webots_a() -> None:
    # Rooms on both sides of a north–south corridor (x 9–11).
    polys = []
    polys += wall(9, 0, 9, 20, thickness_m=T, doors=[(3.3, 1.2), (10.0, 1.2), (16.7, 1.2)])
    polys += wall(11, 0, 11, 20, thickness_m=T, doors=[(5.0, 1.2), (15.0, 1.2)])
    polys += wall(0, 20 / 3, 9, 20 / 3, thickness_m=T, doors=[(2.0, 1.0)])
    polys += wall(0, 40 / 3, 9, 40 / 3, thickness_m=T)
    polys += wall(11, 10, 20, 10, thickness_m=T)
    polys += [
        box(4.5, 3.3, 1.2, 0.8),
        box(15.5, 5.0, 1.0, 2.0),
        box(16.0, 15.5, 2.0, 1.0),
        box(3.0, 16.5, 0.8, 0.8),
    ]
    obstacles = obstacles_from(polys)
    regions = [
        (0, 0, 9, 20 / 3),
        (0, 20 / 3, 9, 40 / 3),
        (0, 40 / 3, 9, 20),
        (11, 0, 20, 10),
        (11, 10, 20, 20),
        (9, 0, 11, 20),
    ]
    variants(
        "webots-a",
        "Workspace A (after the paper's Webots workspace A): three rooms west and two east of a "
        "north–south corridor, furniture boxes.",
        obstacles,
        regions,
        (10.0, 1.0, 90.0),
        seed=1,
        alias_full="webots-a",
    )


def webots_b() -> None:
    # A ring corridor (3 m wide) around a block of four rooms.
    polys = []
    polys += wall(3, 3, 17, 3, thickness_m=T, doors=[(3.5, 1.2)])
    polys += wall(3, 17, 17, 17, thickness_m=T, doors=[(10.5, 1.2)])
    polys += wall(3, 3, 3, 17, thickness_m=T, doors=[(10.5, 1.2)])
    polys += wall(17, 3, 17, 17, thickness_m=T, doors=[(3.5, 1.2)])
    polys += wall(10, 3, 10, 17, thickness_m=T, doors=[(3.5, 1.2), (10.5, 1.2)])
    polys += wall(3, 10, 17, 10, thickness_m=T, doors=[(3.5, 1.2), (10.5, 1.2)])
    polys += [
        box(1.5, 10.0, 0.8, 2.0),
        box(18.5, 10.0, 0.8, 2.0),
        box(10.0, 18.5, 2.0, 0.8),
        box(6.5, 13.5, 1.2, 1.2),
        box(13.5, 6.5, 1.2, 1.2),
    ]
    obstacles = obstacles_from(polys)
    regions = [
        (3, 3, 10, 10),
        (10, 3, 17, 10),
        (3, 10, 10, 17),
        (10, 10, 17, 17),
        (0, 0, 20, 3),
        (0, 17, 20, 20),
        (0, 3, 3, 17),
        (17, 3, 20, 17),
    ]
    variants(
        "webots-b",
        "Workspace B (after the paper's Webots workspace B): a 3 m ring corridor around four "
        "rooms, pillars in the ring.",
        obstacles,
        regions,
        (1.5, 1.5, 0.0),
        seed=2,
        alias_full="webots-b",
    )


def matlab() -> None:
    layouts = {
        "matlab-1": (
            "Open hall with scattered boxes.",
            [
                box(4, 4, 1.5, 1.5),
                box(10, 5, 3, 0.6),
                box(16, 4, 1.2, 2.5),
                box(5, 11, 0.6, 4),
                box(11, 11, 2, 2),
                box(16, 12, 2.5, 0.8),
                box(4, 16.5, 2, 1),
                box(11, 16, 0.8, 2.5),
                box(16.5, 17, 1.5, 1.5),
            ],
            (1.0, 1.0, 45.0),
        ),
        "matlab-2": (
            "Serpentine: four long walls with the gap at alternating ends.",
            wall(0, 4, 20, 4, thickness_m=T, doors=[(18.8, 2.4)])
            + wall(0, 8, 20, 8, thickness_m=T, doors=[(1.2, 2.4)])
            + wall(0, 12, 20, 12, thickness_m=T, doors=[(18.8, 2.4)])
            + wall(0, 16, 20, 16, thickness_m=T, doors=[(1.2, 2.4)]),
            (1.0, 2.0, 0.0),
        ),
        "matlab-3": (
            "Three by three rooms joined by ten doors (every room reachable, with loops).",
            wall(20 / 3, 0, 20 / 3, 20, thickness_m=T, doors=[(3.33, 1.2), (16.67, 1.2)])
            + wall(40 / 3, 0, 40 / 3, 20, thickness_m=T, doors=[(3.33, 1.2), (10.0, 1.2)])
            + wall(0, 20 / 3, 20, 20 / 3, thickness_m=T, doors=[(3.33, 1.2), (16.67, 1.2)])
            + wall(0, 40 / 3, 20, 40 / 3, thickness_m=T, doors=[(3.33, 1.2), (10.0, 1.2), (16.67, 1.2)]),
            (1.0, 1.0, 0.0),
        ),
        "matlab-4": (
            "An L-shaped corridor between two large rooms, with pillars.",
            wall(0, 6, 14, 6, thickness_m=T, doors=[(4.0, 1.2), (11.0, 1.2)])
            + wall(14, 6, 14, 20, thickness_m=T, doors=[(5.0, 1.2), (11.0, 1.2)])
            + wall(0, 9, 11, 9, thickness_m=T, doors=[(6.0, 1.2)])
            + wall(11, 9, 11, 20, thickness_m=T, doors=[(7.0, 1.2)])
            + [box(x, y, 0.5, 0.5) for x in (3.0, 7.0) for y in (12.5, 16.5)]
            + [box(17, y, 0.6, 0.6) for y in (10.0, 15.0)]
            + [box(17.5, 3.0, 2.0, 1.0)],
            (1.0, 3.0, 0.0),
        ),
    }
    for i, (sid, (desc, polys, start)) in enumerate(layouts.items()):
        obstacles = obstacles_from(polys)
        rng = np.random.default_rng(10 + i)
        positions = place_targets(rng, obstacles, 20.0, 20.0, 10, keep_away=[(start[0], start[1], 2.0)])
        write(
            scenario_dict(
                sid,
                f"Fixed-truncated-range layout {i + 1}: {desc}",
                20.0,
                20.0,
                obstacles,
                positions,
                start,
                horizon_s=600.0,
            )
        )


def lab() -> None:
    w, h = 3.05, 1.83  # the 10 ft × 6 ft box
    board = 0.05
    layouts = {
        "lab-1": (
            "Six targets; two boards from opposite sides.",
            [rect(1.0, 0.0, 1.0 + board, 0.95), rect(2.0, h - 0.95, 2.0 + board, h)],
            {
                "watermelon": (0.7, 0.35),
                "wooden-box": (1.5, 0.3),
                "basketball": (1.5, 1.5),
                "book": (2.5, 0.3),
                "apple": (2.7, 1.5),
                "computer": (0.6, 1.55),
            },
            (0.3, 0.9, 0.0),
        ),
        "lab-2": (
            "Eight targets, crowded; the cardboard box sits in a nook seen only from the west.",
            [rect(2.45, 0.42, w, 0.42 + board), rect(1.2, 0.9, 1.6, 1.3)],
            {
                "watermelon": (0.6, 0.3),
                "wooden-box": (0.9, 1.5),
                "basketball": (1.4, 0.4),
                "book": (1.9, 1.5),
                "computer": (2.0, 0.75),
                "cardboard-box": (2.85, 0.2),
                "apple": (2.7, 1.0),
                "apple-2": (2.6, 1.6),
            },
            (0.3, 0.9, 0.0),
        ),
        "lab-3": (
            "Two targets hidden behind walls.",
            [
                rect(1.0, 0.0, 1.0 + board, 1.0),
                rect(1.0, 1.0, 1.5, 1.0 + board),
                rect(2.2, 0.8, 2.2 + board, h),
                rect(2.2, 0.8, 2.5, 0.8 + board),
            ],
            {"cardboard-box": (1.3, 0.3), "watermelon": (2.6, 1.5)},
            (0.3, 0.3, 90.0),
        ),
    }
    for sid, (desc, polys, targets, start) in layouts.items():
        data = scenario_dict(
            sid,
            f"Physical-experiment box (3.05 m × 1.83 m): {desc}",
            w,
            h,
            obstacles_from(polys, "board"),
            list(targets.values()),
            start,
            horizon_s=300.0,
            # ROSbot 2.0: a 0.20 m × 0.235 m footprint, so a disc of 0.15 m; every passage is ≥ 0.75 m wide.
            body={"radius_m": 0.15},
            # The physical runs had missed detections, false alarms and misread features (YOLOv3 in real
            # fog); the paper gives no rates, these are ours: per step, per target in view, per reading.
            extra={"recognition": {"miss_rate": 0.1, "false_alarm_rate": 0.01, "misread_rate": 0.1}},
        )
        for t, name in zip(data["targets"], targets, strict=True):
            t["id"] = name
        write(data)


def human_study() -> None:
    polys = [
        rect(2.5, 2.5, 2.65, 6.0),
        rect(2.5, 7.0, 6.0, 7.15),
        rect(6.5, 1.5, 6.65, 5.0),
        rect(4.0, 4.0, 5.0, 5.0),
        box(8.3, 7.8, 1.2, 0.6),
        box(1.2, 8.8, 0.8, 0.8),
    ]
    obstacles = obstacles_from(polys)
    rng = np.random.default_rng(4)
    positions = place_targets(
        rng, obstacles, 10.0, 10.0, 30, spacing_m=0.9, wall_clearance_m=0.4, keep_away=[(1.0, 1.0, 1.2)]
    )
    write(
        scenario_dict(
            "human-study",
            "Active-task study workspace: 10 m × 10 m, 30 targets, R = 30 under money.",
            10.0,
            10.0,
            obstacles,
            positions,
            (1.0, 1.0, 45.0),
            kind="human",
            horizon_s=600.0,
            budget=30,
        )
    )


if __name__ == "__main__":
    OUT.mkdir(parents=True, exist_ok=True)
    webots_a()
    webots_b()
    matlab()
    lab()
    human_study()
