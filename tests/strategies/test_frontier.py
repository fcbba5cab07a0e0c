"""Frontier exploration: exploring a room, targets, determinism, parameters (its grid: test_occupancy.py)."""

import dataclasses
import math

import numpy as np
import pytest

from sim.episode import Episode
from sim.geometry import point_segment_distance, points_in_polygon
from sim.log import MemoryLog, dumps, parse_rows
from sim.metrics import metrics_from_log
from sim.runner import run_episode
from sim.scenario import load_scenario
from strategies.base import ScriptedMotion
from strategies.frontier import FrontierExplore, FrontierParams
from strategies.params import load_params, save_params
from strategies.registry import make_strategy
from tests.sim.conftest import make_scenario

# Two rooms (4 m × 6 m each) joined by a 1.2 m door, with a box in the east room.
TWO_ROOMS = dict(
    width=8.0,
    height=6.0,
    obstacles=(
        ((3.95, 0.0), (4.05, 0.0), (4.05, 2.4), (3.95, 2.4)),
        ((3.95, 3.6), (4.05, 3.6), (4.05, 6.0), (3.95, 6.0)),
        ((5.5, 3.5), (6.5, 3.5), (6.5, 4.5), (5.5, 4.5)),
    ),
    start=(1.0, 1.0, 0.0),
)


class TargetBlind:
    """Shows the wrapped strategy no targets, so that it only explores (for coverage)."""

    def __init__(self, inner):
        self.inner = inner
        self.name = inner.name

    def reset(self, *, task, seed):
        self.inner.reset(task=task, seed=seed)

    def act(self, obs):
        return self.inner.act(dataclasses.replace(obs, visible=()))


def reachable_points(scenario, cell_m=0.25):
    """Centres of a cell_m lattice where the body fits, connected to the start (8-neighbours)."""
    from scipy.ndimage import label

    ws = scenario.workspace
    nx, ny = math.ceil(ws.width_m / cell_m), math.ceil(ws.height_m / cell_m)
    gx, gy = np.meshgrid((np.arange(nx) + 0.5) * cell_m, (np.arange(ny) + 0.5) * cell_m, indexing="ij")
    points = np.stack([gx.ravel(), gy.ravel()], axis=1)
    a, b = ws.edge_arrays()
    fits = point_segment_distance(points, a, b).min(axis=1) >= scenario.agent.radius_m
    for poly in ws.polygons():
        fits &= ~points_in_polygon(points, poly)
    labels, _ = label(fits.reshape(nx, ny), structure=np.ones((3, 3)))
    start = labels[int(scenario.start_pose[0] / cell_m), int(scenario.start_pose[1] / cell_m)]
    return points[labels.ravel() == start]


def coverage(scenario, log, radius_m=1.0):
    """Share of the reachable lattice within radius_m of a true pose of the log."""
    points = reachable_points(scenario)
    poses = np.array([row["pose"][:2] for row in log.rows if row["type"] == "step"])
    near = np.zeros(len(points), dtype=bool)
    for chunk in np.array_split(poses, max(1, len(poses) // 200)):
        near |= (np.hypot(*(points[:, None, :] - chunk[None, :, :]).transpose(2, 0, 1)) <= radius_m).any(1)
    return float(near.mean())


def steps(log):
    return [row for row in log.rows if row["type"] == "step"]


# ------------------------------------------------------------------------------------------------
def test_frontier_explores_a_two_room_world_under_fog_and_beats_a_blind_script():
    sc = make_scenario(targets=((7.0, 5.0),), **TWO_ROOMS)
    results = {}
    for strategy in (FrontierExplore(), ScriptedMotion()):
        log = MemoryLog()
        run_episode(Episode(sc, "fog", 1), TargetBlind(strategy), log=log, max_steps=1500)
        results[strategy.name] = (coverage(sc, log), metrics_from_log(parse_rows(log.rows)))
    frontier_cov, frontier_m = results["frontier"]
    script_cov, _ = results["script"]
    assert frontier_cov >= 0.9, results  # 150 s: both rooms, through the door
    assert frontier_cov >= script_cov + 0.2, results
    assert frontier_m.collisions == 0


def test_frontier_finds_and_classifies_the_targets_it_comes_across():
    sc = make_scenario(targets=((3.0, 5.0), (6.0, 1.0), (7.3, 5.3)), **TWO_ROOMS)
    log = MemoryLog()
    run_episode(Episode(sc, "fog", 2), FrontierExplore(), log=log)
    m = metrics_from_log(parse_rows(log.rows))
    assert m.end_reason == "all_classified" and m.N_v == 3, m
    modes = {row["mode"] for row in steps(log)}
    assert {"frontier", "pursue", "interact"} <= modes
    script = MemoryLog()
    run_episode(Episode(sc, "fog", 2), ScriptedMotion(), log=script, max_steps=m.steps)
    assert metrics_from_log(parse_rows(script.rows)).N_v == 0  # the script never tests anything


def test_the_map_frame_does_not_matter():
    # Fog with a 5 m radius senses exactly as clear but gives odometry poses (start at 0, heading 0 here,
    # so the grids line up cell for cell): the true trajectory must be the same.
    sc = make_scenario(targets=((7.0, 5.0),), **TWO_ROOMS)
    poses = {}
    for condition in ("none", "fog=5"):
        log = MemoryLog()
        run_episode(Episode(sc, condition, 0), TargetBlind(FrontierExplore()), log=log, max_steps=400)
        poses[condition] = np.array([row["pose"] for row in steps(log)])
    assert steps(log)[-1]["odometry"] is not None
    assert np.abs(poses["none"] - poses["fog=5"]).max() < 1e-6


def test_the_same_seed_gives_the_same_log():
    sc = load_scenario("webots-b-7")

    def rows(seed):
        log = MemoryLog()
        run_episode(Episode(sc, "fog", seed), FrontierExplore(), log=log, max_steps=1500)
        return [dumps(row) for row in log.rows]

    assert rows(4) == rows(4)


@pytest.mark.parametrize("condition", ["fog", "none"])
def test_runs_on_webots_a_without_errors_or_nan(condition):
    log = MemoryLog()
    run_episode(Episode(load_scenario("webots-a"), condition, 0), FrontierExplore(), log=log, max_steps=2000)
    rows = steps(log)
    assert len(rows) == 2000 or log.rows[-1]["reason"] == "all_classified"
    actions = np.array([[row["action"]["v_mps"], row["action"]["w_radps"]] for row in rows])
    assert np.isfinite(actions).all()
    assert {row["mode"] for row in rows} <= {
        "frontier",
        "frontier-spin",
        "frontier-wander",
        "pursue",
        "interact",
    }
    m = metrics_from_log(parse_rows(log.rows))
    assert m.D_m > 100.0 * 2000 / 6000 and m.N_v >= 1, m  # it moves and finds something


def test_no_frontier_left_turns_in_place_then_wanders():
    # A closed 1.6 m × 1.6 m box: once it is mapped, no frontier is left.
    sc = make_scenario(targets=((1.2, 1.2),), width=1.6, height=1.6, start=(0.8, 0.8, 0.0))
    log = MemoryLog()
    run_episode(Episode(sc, "none", 0), TargetBlind(FrontierExplore()), log=log, max_steps=300)
    modes = [row["mode"] for row in steps(log)]
    assert "frontier-spin" in modes and "frontier-wander" in modes
    first_spin = modes.index("frontier-spin")
    assert modes.index("frontier-wander") - first_spin == math.ceil(2 * math.pi / (1.5 * 0.1))
    assert metrics_from_log(parse_rows(log.rows)).collisions <= 2


def test_params_round_trip_and_registry(tmp_path):
    p = FrontierParams(cell_m=0.05, grid_side_m=30.0, min_goal_m=0.8, stop_confidence=0.95, backoff_steps=3)
    path = tmp_path / "frontier.json"
    save_params("frontier", p, path)
    assert load_params("frontier", FrontierParams, path) == p
    strategy = make_strategy("frontier", params={"cell_m": 0.2, "replan_every_steps": 20})
    assert isinstance(strategy, FrontierExplore) and strategy.name == "frontier"
    assert strategy.params["cell_m"] == 0.2 and strategy.params["replan_every_steps"] == 20
    assert make_strategy("frontier", params_file=path).params == FrontierExplore(p).params
    with pytest.raises(ValueError, match=r"replan_every_steps: must be an integer, got 2.5"):
        make_strategy("frontier", params={"replan_every_steps": 2.5})
    with pytest.raises(ValueError, match=r"FrontierParams.cell_m must be > 0, got 0.0"):
        FrontierParams(cell_m=0.0)
