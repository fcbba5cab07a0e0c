"""A stuck detector over an episode's step rows, and generated worlds with pillars to run it on.

A robot is stuck when it spends its time pressed against something, or when it stays on one spot for
long, learning nothing, while targets are left. Both are read from the log alone (the rows `sim.log`
writes; the step rows' `contact`, `pose`, `visible`, `outcome` and the header's body radius):

| check | fails when |
|---|---|
| contact share | more than `CONTACT_SHARE_MAX` of the steps are in contact |
| no progress | `NO_PROGRESS_S` pass, with a target unclassified, in which the robot neither gets |
|             | farther than `STILL_RADII` body radii from where it last made progress, nor sees |
|             | a target it had not seen, nor has a test decision accepted |
| livelock    | `LIVELOCK_S` pass, with a target unclassified, inside `STILL_RADII` body radii of one |
|             | spot while driving at least `LIVELOCK_PATH_M` — sightings and tests do not excuse it |
| spinning    | with a target unclassified, the heading turns more than `SPIN_TURNS` full turns while |
|             | the robot stays within one body radius of one spot |

Thresholds, and why (the figures are in docs/results.md, "Robots: no stuck robots"):

- `CONTACT_SHARE_MAX = 0.25`. Each contact is a mistake: on the shipped worlds (200 s, every strategy
  and condition of the conformance test) the navigating strategies touch walls on a few per cent of
  their steps at most; the reactive heuristics graze walls more: random-walk up to 23 % of an episode's
  steps, area-coverage 21 % (lab-2 under time pressure, the crowded lab layout). A robot pinned
  against a wall is in contact on 26-97 % of its steps (softmax-money once: 79 % on
  webots-b-13, 97 % on lab-3; 5,772 of 6,000 in one run).
- `NO_PROGRESS_S = 60`, `STILL_RADII = 5` (1 m for the 0.2 m robot, 0.75 m in the lab boxes). Moving
  five body radii away means going somewhere; wandering over ground already seen does not count as
  stuck (a random explorer does that), and the lab boxes are 3 m long, hence body radii, not metres.
  60 s is longer than any pause of a strategy that works: a random walk started in a corner under fog
  (AdaptiveSwitch's π3 on matlab-3) redraws its heading into the walls for up to ~36 s, and AdaptiveSwitch
  took 45 s to leave lab-3's 1 m pocket; it is a tenth of the paper's 600 s, and every stuck robot
  found (wall-follow, prm-explore, softmax-money) stayed so for 150 s or more (spinning 153 s, pinned
  577 s, orbiting to the end), so a robot stuck in the first 140 s is caught inside the conformance
  test's 200 s; later ones by the benchmark (`benchmarks/bench_stuck.py`, full length).
- Livelock (`LIVELOCK_S = 120`, `LIVELOCK_PATH_M = 10`): a robot that keeps moving without getting
  anywhere — orbiting a door, shuttling between two goals — for two minutes, having driven 10 m (0.08 m/s
  on average; the livelocks found drove ~0.27 m/s for 206-272 s inside 1 m, docs/results.md). It is the
  no-progress check without its excuses: a robot that glimpses a new target now and then through a door
  it never passes is still livelocked. Planners included (`idle_by_design` does not exempt it).
- Spinning (`SPIN_TURNS = 6`): a full turn in place is a scan (the planners' S_P is a 90° sector, the
  reactive heuristics turn round at a dead end), and a robot reading several targets from one spot turns
  to face each: the most a working strategy turned on one spot in the conformance sweep is 5.2 turns (prm
  under fog in lab-2, facing targets and false alarms in turn; random-walk redrawing its heading in a
  corner 4.0). The spinning robots found turned 34-138 times (softmax-money dithering at a goal cell,
  and in a pocket its margin closed) or for the whole episode (the planners with nothing to plan).
  Planners included.
- Targets left means some target unclassified. The paper's planners (`prm`, `cells`) turn in place by
  design when they have nothing to plan, having detected nothing or skipped what they detected
  (strategies/planning/planner.py, docs/results.md "Money", fog table): the no-progress check is not
  theirs (`idle_by_design`); their exploring variants have it.
"""

from __future__ import annotations

import math
from collections.abc import Iterable, Mapping
from dataclasses import dataclass
from typing import Any

import numpy as np

CONTACT_SHARE_MAX = 0.25
NO_PROGRESS_S = 60.0
STILL_RADII = 5.0
LIVELOCK_S = 120.0
LIVELOCK_PATH_M = 10.0
SPIN_TURNS = 6.0


@dataclass(frozen=True)
class StuckReport:
    steps: int
    contact_steps: int
    collisions: int  # onsets of contact
    longest_no_progress_s: float  # with a target unclassified
    no_progress_from_s: float  # where that stretch began
    still_radius_m: float
    found: int  # targets seen at least once
    classified: int
    n_targets: int
    longest_livelock_s: float = 0.0  # inside the still radius, with a target unclassified
    livelock_from_s: float = 0.0
    livelock_path_m: float = 0.0  # driven in that stretch
    most_turns_in_place: float = 0.0  # full turns within one body radius, with a target unclassified
    spin_from_s: float = 0.0

    @property
    def contact_share(self) -> float:
        return self.contact_steps / self.steps if self.steps else 0.0

    def problems(self, *, idle_by_design: bool = False) -> list[str]:
        """What is wrong, one line each; `idle_by_design` for the paper's planners (see above)."""
        out = []
        if self.contact_share > CONTACT_SHARE_MAX:
            out.append(
                f"in contact on {self.contact_steps} of {self.steps} steps "
                f"({self.contact_share:.0%} > {CONTACT_SHARE_MAX:.0%})"
            )
        if not idle_by_design and self.longest_no_progress_s >= NO_PROGRESS_S:
            out.append(
                f"no progress for {self.longest_no_progress_s:.1f} s "
                f"from t = {self.no_progress_from_s:.1f} s "
                f"(within {self.still_radius_m:g} m, no new target, no accepted test; "
                f"{self.classified} of {self.n_targets} classified)"
            )
        if self.longest_livelock_s >= LIVELOCK_S:
            out.append(
                f"livelock: {self.longest_livelock_s:.1f} s within {self.still_radius_m:g} m "
                f"from t = {self.livelock_from_s:.1f} s, driving {self.livelock_path_m:.1f} m "
                f"({self.classified} of {self.n_targets} classified)"
            )
        if self.most_turns_in_place > SPIN_TURNS:
            out.append(
                f"spinning: {self.most_turns_in_place:.1f} full turns in place "
                f"from t = {self.spin_from_s:.1f} s ({self.classified} of {self.n_targets} classified)"
            )
        return out


class _Stay:
    """One stretch on one spot: its anchor, since when, and what was driven or turned in it."""

    def __init__(self, radius_m: float) -> None:
        self.radius_m = radius_m
        self.anchor: tuple[float, float] | None = None
        self.from_s = 0.0
        self.path_m = 0.0
        self.turn_rad = 0.0
        self.last: tuple[float, float, float] | None = None

    def step(self, x: float, y: float, theta: float, t_s: float, busy: bool) -> None:
        """Add a pose; `busy` is False once every target is classified (the stretch ends)."""
        away = self.anchor is None or math.hypot(x - self.anchor[0], y - self.anchor[1]) > self.radius_m
        if not busy or away:
            self.anchor, self.from_s, self.path_m, self.turn_rad = (x, y), t_s, 0.0, 0.0
        elif self.last is not None:
            lx, ly, lt = self.last
            self.path_m += math.hypot(x - lx, y - ly)
            self.turn_rad += abs((theta - lt + math.pi) % (2 * math.pi) - math.pi)
        self.last = (x, y, theta)


def stuck_report(rows: Iterable[Mapping[str, Any]], still_radius_m: float | None = None) -> StuckReport:
    """The stuck checks of one episode's log rows (header, steps, end); the still radius defaults to
    `STILL_RADII` body radii."""
    n_targets, steps, contact, collisions = 0, 0, 0, 0
    was_contact = False
    seen: set[str] = set()
    classified: set[str] = set()
    anchor = (0.0, 0.0)  # where progress was last made
    last_progress_s = 0.0
    longest, longest_from = 0.0, 0.0
    radius_m = still_radius_m or 0.0
    stay = spin = _Stay(0.0)
    livelock = (0.0, 0.0, 0.0)  # seconds, from, path
    turns = (0.0, 0.0)  # full turns, from
    for row in rows:
        kind = row["type"]
        if kind == "header":
            n_targets = len(row["targets"])
            anchor = tuple(row["start_pose"][:2])
            radius_m = still_radius_m or STILL_RADII * row["body"]["radius_m"]
            stay, spin = _Stay(radius_m), _Stay(row["body"]["radius_m"])
            continue
        if kind != "step":
            continue
        steps += 1
        t_s = row["t_s"]
        contact += bool(row["contact"])
        collisions += bool(row["contact"]) and not was_contact
        was_contact = bool(row["contact"])
        x, y, theta = row["pose"][:3]
        busy = len(classified) < n_targets
        stay.step(x, y, theta, t_s, busy)
        spin.step(x, y, theta, t_s, busy)
        if stay.path_m >= LIVELOCK_PATH_M and t_s - stay.from_s > livelock[0]:
            livelock = (t_s - stay.from_s, stay.from_s, stay.path_m)
        if spin.turn_rad / (2 * math.pi) > turns[0]:
            turns = (spin.turn_rad / (2 * math.pi), spin.from_s)
        progress = math.hypot(x - anchor[0], y - anchor[1]) > radius_m
        new = set(row["visible"]) - seen
        if new:
            seen |= new
            progress = True
        outcome = row["outcome"]
        if outcome is not None and outcome["accepted"]:
            progress = True
            if row["test"]["kind"] == "classify":
                classified.add(row["test"]["target"])
        if progress or len(classified) == n_targets:
            anchor, last_progress_s = (x, y), t_s
        elif t_s - last_progress_s > longest:
            longest, longest_from = t_s - last_progress_s, last_progress_s
    return StuckReport(
        steps,
        contact,
        collisions,
        round(longest, 6),
        round(longest_from, 6),
        radius_m,
        len(seen),
        len(classified),
        n_targets,
        round(livelock[0], 6),
        round(livelock[1], 6),
        round(livelock[2], 6),
        round(turns[0], 6),
        round(turns[1], 6),
    )


# The detector's exceptions, each with its reason (the conformance test and bench_stuck share them):
NOT_AGENTS = frozenset({"script"})  # the blind benchmark driver: an open-loop script, blind to what it sees
IDLE_BY_DESIGN = frozenset({"prm", "cells"})  # the paper's planners stand still with nothing to plan


def strategy_problems(strategy: str, rows: Iterable[Mapping[str, Any]]) -> list[str]:
    """`stuck_report(rows).problems()` with the strategy's exceptions above."""
    if strategy in NOT_AGENTS:
        return []
    return stuck_report(rows).problems(idle_by_design=strategy in IDLE_BY_DESIGN)


# --- worlds --------------------------------------------------------------------------------------------
PILLAR_M = 0.4  # a square column, narrower than the robot's diameter is wide plus its wall distance


@dataclass(frozen=True)
class PillarWorld:
    """`sim.generate.generate_rooms_and_corridors` with `pillars` square columns added in free space."""

    seed: int
    targets: int
    rows: int
    cols: int
    width_m: float
    height_m: float
    pillars: int

    @property
    def id(self) -> str:
        return f"pillars-s{self.seed}-{self.rows}x{self.cols}-p{self.pillars}"

    def build(self) -> dict[str, Any]:
        """The completed scenario JSON. Pillars keep 1 m from walls, 1.5 m from each other and from the
        start, and 0.9 m from every target; the draw repeats (from the same seeded stream) until every
        target stays observable."""
        from sim.generate import (
            box,
            generate_rooms_and_corridors,
            obstacles_from,
            place_targets,
            scenario_dict,
        )
        from sim.reachability import reachability_report
        from sim.scenario import parse_scenario

        base = generate_rooms_and_corridors(
            self.seed,
            self.targets,
            width_m=self.width_m,
            height_m=self.height_m,
            rows=self.rows,
            cols=self.cols,
        )
        ws = base["workspace"]
        targets = [tuple(t["position_m"]) for t in base["targets"]]
        pose = base["agent"]["start_pose"]
        start = (pose["x_m"], pose["y_m"], pose["theta_deg"])
        rng = np.random.default_rng([self.seed, 19])
        for _ in range(50):
            spots = place_targets(
                rng,
                ws["obstacles"],
                ws["width_m"],
                ws["height_m"],
                self.pillars,
                wall_clearance_m=1.0,
                spacing_m=1.5,
                keep_away=[(start[0], start[1], 1.5), *((x, y, 0.9) for x, y in targets)],
            )
            pillars = obstacles_from([box(x, y, PILLAR_M, PILLAR_M) for x, y in spots], "pillar")
            data = scenario_dict(
                self.id,
                f"{base['description']} Plus {self.pillars} pillars of {PILLAR_M:g} m (testkit/stuck.py).",
                ws["width_m"],
                ws["height_m"],
                [*ws["obstacles"], *pillars],
                targets,
                start,
                id_seed=self.seed,
            )
            if not reachability_report(parse_scenario(data, data["id"])):
                return data
        raise ValueError(f"{self.id}: no pillar draw kept every target observable")


# Chosen before any strategy was run on them: rooms of the default generator, fewer and
# wider rooms, and one hall; each with pillars.
PILLAR_WORLDS = (
    PillarWorld(seed=1, targets=12, rows=2, cols=3, width_m=20.0, height_m=20.0, pillars=6),
    PillarWorld(seed=2, targets=10, rows=1, cols=2, width_m=16.0, height_m=12.0, pillars=6),
    PillarWorld(seed=3, targets=8, rows=1, cols=1, width_m=12.0, height_m=12.0, pillars=9),
)


@dataclass(frozen=True)
class FamilyWorld:
    """A world of one of `sim.generate`'s other families: a corridor with side rooms behind 1 m doors
    (`generate_corridor_rooms`, 40 × 11 m, 16 rooms) or a perfect maze (`generate_maze`, 6 × 6 cells of
    3 m), at the generator's defaults."""

    family: str  # "corridor" or "maze"
    seed: int
    targets: int

    @property
    def id(self) -> str:
        return f"{self.family}-s{self.seed}-r{self.targets}"

    def build(self) -> dict[str, Any]:
        from sim.generate import generate_corridor_rooms, generate_maze

        make = {"corridor": generate_corridor_rooms, "maze": generate_maze}[self.family]
        return make(self.seed, self.targets)


# Chosen before any strategy was run on them, one world of each family: a target in every room of the
# corridor world, one in every third maze cell.
FAMILY_WORLDS = (FamilyWorld("corridor", 1, 16), FamilyWorld("maze", 1, 12))


def pillar_scenario(world: PillarWorld | FamilyWorld) -> Any:
    """The parsed scenario of a generated world (a pillar world or one of `FAMILY_WORLDS`)."""
    from sim.scenario import parse_scenario

    data = world.build()
    return parse_scenario(data, data["id"])
