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
        return out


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
    for row in rows:
        kind = row["type"]
        if kind == "header":
            n_targets = len(row["targets"])
            anchor = tuple(row["start_pose"][:2])
            radius_m = still_radius_m or STILL_RADII * row["body"]["radius_m"]
            continue
        if kind != "step":
            continue
        steps += 1
        t_s = row["t_s"]
        contact += bool(row["contact"])
        collisions += bool(row["contact"]) and not was_contact
        was_contact = bool(row["contact"])
        x, y = row["pose"][:2]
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
    )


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


def pillar_scenario(world: PillarWorld) -> Any:
    from sim.scenario import parse_scenario

    data = world.build()
    return parse_scenario(data, data["id"])
