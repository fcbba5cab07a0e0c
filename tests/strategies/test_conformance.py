"""Every strategy on every shipped scenario and condition: it runs, acts sanely, sees only observations,
repeats itself under a seed, and does not get stuck.

Each strategy runs in a spawned process that holds no world (see `isolated.py`); the episodes run here
and only pickled TaskInfo and Observations cross over — all scenarios × conditions of one strategy in
lockstep, one message per step. Each episode is then run again in-process, and the two logs must be
identical, row for row. The stuck detector (`testkit/stuck.py`: share of steps in contact, no progress for
60 s, livelock, spinning in place) reads those logs; `test_no_strategy_gets_stuck_on_generated_worlds` runs
it on generated worlds as well — rooms with pillars, a corridor with side rooms, a maze — 150 s each (the
full 600 s sweep is `benchmarks/bench_stuck.py`).
"""

from __future__ import annotations

import math
import multiprocessing
import pickle

import pytest

from sim.episode import Episode
from sim.interface import Action, Classify, Observe
from sim.log import MemoryLog, dumps, end_row, header_row, step_row
from sim.runner import run_episode
from sim.scenario import load_scenario, shipped_scenarios
from strategies.registry import make_strategy, strategy_names
from testkit.stuck import FAMILY_WORLDS, NOT_AGENTS, PILLAR_WORLDS, pillar_scenario, strategy_problems
from tests.strategies import isolated

STRATEGIES = [
    n for n in strategy_names() if n != "replay"
]  # replay needs a log; tests/sim/test_log.py has it
SCENARIOS = sorted(shipped_scenarios())
CONDITIONS = ["none", "time", "money", "fog", "time+money+fog"]
STEPS = 2000
# Generated worlds, one condition each, 150 s apiece (all strategies: about half the shipped sweep).
GENERATED = [
    *zip(PILLAR_WORLDS, ["none", "money", "fog"], strict=True),
    *zip(FAMILY_WORLDS, ["none", "fog"], strict=True),  # the corridor with side rooms, the maze
]
GENERATED_STEPS = 1500


class Isolated:
    """The parent's end of a strategy process."""

    def __init__(self, name: str) -> None:
        self.name = name
        ctx = multiprocessing.get_context("spawn")
        self._conn, child = ctx.Pipe()
        self._proc = ctx.Process(target=isolated.serve, args=(child, name), daemon=True)
        self._proc.start()

    def call(self, kind: str, payload: object) -> object:
        self._conn.send_bytes(isolated.dumps((kind, payload)))
        status, value = pickle.loads(self._conn.recv_bytes())
        if status == "error":
            raise AssertionError(f"{self.name} raised in its process:\n{value}")
        return value if status in ("actions", "ok") else (status, value)

    def close(self) -> None:
        self._conn.send_bytes(isolated.dumps(("stop", None)))
        self._proc.join(timeout=10)


@pytest.fixture
def process(request):
    proc = Isolated(request.param)
    yield proc
    proc.close()


def check_action(action: object, where: str) -> None:
    assert isinstance(action, Action), f"{where}: act() returned {type(action).__name__}"
    for field in ("speed_mps", "turn_rate_radps"):
        value = getattr(action, field)
        assert isinstance(value, int | float) and math.isfinite(value), f"{where}: {field} = {value!r}"
    assert action.test is None or isinstance(action.test, Observe | Classify), (
        f"{where}: test = {action.test!r}"
    )


def run_isolated(proc: Isolated) -> dict[tuple[str, str], list[str]]:
    """Every scenario × condition for STEPS steps (or to its end) with the strategy in its process."""
    params = getattr(make_strategy(proc.name), "params", None)  # for the header, as run_episode does
    episodes, obs, rows = {}, {}, {}
    for scenario_name in SCENARIOS:
        scenario = load_scenario(scenario_name)
        for i, condition in enumerate(CONDITIONS):
            key = (scenario.id, condition)
            episodes[key] = Episode(scenario, condition, 11 + i)
            obs[key] = episodes[key].reset()
            rows[key] = [header_row(episodes[key], proc.name, params)]
    proc.call("reset", [(key, ep.task, ep.seed) for key, ep in episodes.items()])
    live = set(episodes)
    last = {}
    for _ in range(STEPS):
        if not live:
            break
        for key, action in proc.call("act", [(key, obs[key]) for key in sorted(live)]):
            check_action(action, f"{proc.name} on {key[0]}/{key[1]} k={obs[key].k}")
            result = episodes[key].step(action)
            rows[key].append(step_row(result))
            last[key] = result
            if result.done or episodes[key]._k >= min(STEPS, episodes[key].max_steps):
                live.discard(key)
            obs[key] = result.observation
    for key, result in last.items():
        rows[key].append(end_row(result.k + 1, result.t_s, result.end_reason if result.done else "stopped"))
    return {key: [dumps(r) for r in rs] for key, rs in rows.items()}


@pytest.mark.parametrize("process", STRATEGIES, indirect=True)
def test_the_strategy_process_cannot_read_files(process):
    status, message = process.call("probe", str(load_scenario("webots-a").source))
    assert status == "refused" and "may not open" in message


@pytest.mark.parametrize("process", STRATEGIES, indirect=True)
def test_conformance(process):
    isolated_rows = run_isolated(process)
    assert len(isolated_rows) == len(SCENARIOS) * len(CONDITIONS)
    stuck = []
    for (scenario_id, condition), rows in isolated_rows.items():
        assert len(rows) >= 3, f"{process.name} on {scenario_id}/{condition} took no step"
        seed = 11 + CONDITIONS.index(condition)
        log = MemoryLog()
        run_episode(
            Episode(load_scenario(scenario_id), condition, seed),
            make_strategy(process.name),
            log=log,
            max_steps=STEPS,
        )
        assert rows == [dumps(r) for r in log.rows], f"{process.name} on {scenario_id}/{condition} differs"
        stuck += [f"{scenario_id}/{condition}: {p}" for p in strategy_problems(process.name, log.rows)]
    assert not stuck, f"{process.name} got stuck:\n" + "\n".join(stuck)


@pytest.mark.parametrize("name", [n for n in STRATEGIES if n not in NOT_AGENTS and n != "lagged"])
def test_no_strategy_gets_stuck_on_generated_worlds(name):
    """Rooms, corridors and pillars from `sim.generate` (seeds fixed in testkit/stuck.py before any run).
    `lagged` is its base strategy (forward-explore by default) acting on old observations: covered by that."""
    stuck = []
    for world, condition in GENERATED:
        log = MemoryLog()
        run_episode(
            Episode(pillar_scenario(world), condition, 1),
            make_strategy(name),
            log=log,
            max_steps=GENERATED_STEPS,
        )
        stuck += [f"{world.id}/{condition}: {p}" for p in strategy_problems(name, log.rows)]
    assert not stuck, f"{name} got stuck:\n" + "\n".join(stuck)
