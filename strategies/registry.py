"""Strategies by name, with their parameter classes, for the CLI and batch runs.

`make_strategy("adaptive-switch", params_file="fitted.json")` builds a strategy with parameters from a
file written by `strategies.params.save_params` (or with `params=` an instance or a mapping). Classes are
named as "module:attribute" and imported on use, so that listing the names (the CLI's help) stays cheap.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass
from importlib import import_module
from pathlib import Path
from types import MappingProxyType
from typing import Any


@dataclass(frozen=True)
class StrategySpec:
    name: str
    cls: str  # "module:Class"; the class takes its params instance (or nothing)
    params_cls: str | None  # "module:Class" of its frozen parameter dataclass
    description: str

    def load(self) -> tuple[type, type | None]:
        return _resolve(self.cls), (_resolve(self.params_cls) if self.params_cls else None)


def _resolve(path: str) -> Any:
    module, _, attr = path.partition(":")
    return getattr(import_module(module), attr)


REGISTRY: Mapping[str, StrategySpec] = MappingProxyType(
    {
        spec.name: spec
        for spec in (
            StrategySpec(
                "script",
                "strategies.base:ScriptedMotion",
                "strategies.base:ScriptParams",
                "open-loop seeded motion script (benchmark driver)",
            ),
            StrategySpec(
                "frontier",
                "strategies.frontier:FrontierExplore",
                "strategies.frontier:FrontierParams",
                "nearest-frontier exploration on an occupancy grid from the depth rays (Yamauchi 1997)",
            ),
            StrategySpec(
                "replay", "strategies.base:ReplayStrategy", None, "plays back a logged episode (--replay)"
            ),
            StrategySpec(
                "adaptive-switch",
                "strategies.adaptive:AdaptiveSwitch",
                "strategies.adaptive:AdaptiveSwitchParams",
                "Algorithm 1: greedy target policies, adaptive switching among π1, π2, π3",
            ),
            StrategySpec(
                "wall-follow",
                "strategies.exploration:wall_follow_strategy",
                "strategies.exploration:WallFollowStrategyParams",
                "π_I/π_P, else follow a wall (π1)",
            ),
            StrategySpec(
                "area-coverage",
                "strategies.exploration:area_coverage_strategy",
                "strategies.exploration:AreaCoverageStrategyParams",
                "π_I/π_P, else boustrophedon sweeps (π2)",
            ),
            StrategySpec(
                "random-walk",
                "strategies.exploration:random_walk_strategy",
                "strategies.exploration:RandomWalkStrategyParams",
                "π_I/π_P, else a random walk (π3)",
            ),
            StrategySpec(
                "forward-explore",
                "strategies.exploration:forward_explore_strategy",
                "strategies.exploration:ForwardExploreParams",
                "π_I/π_P, else mostly forward, turning rarely or when blocked",
            ),
            StrategySpec(
                "softmax-money",
                "strategies.softmax_money:SoftmaxMoney",
                "strategies.softmax_money:SoftmaxMoneyParams",
                "Boltzmann choice of (target, features to read) by ω_B B − ω_D D − ω_J J (money IRL's model)",
            ),
            StrategySpec(
                "lagged",
                "strategies.lagged:LaggedStrategy",
                "strategies.lagged:LaggedParams",
                "a registered strategy on the observation of delay_steps steps ago (lag recovery); "
                "by default delay 0 on forward-explore: forward-explore itself",
            ),
            StrategySpec(
                "prm",
                "strategies.planning.planner:prm_planner",
                "strategies.planning.planner:PlannerParams",
                "§Money planner: PRM roadmap, Dijkstra, exact budgeted choice (CP-SAT); idle: 1 turn, waits",
            ),
            StrategySpec(
                "cells",
                "strategies.planning.planner:cells_planner",
                "strategies.planning.planner:PlannerParams",
                "§Money planner: cell decomposition, Dijkstra, exact budgeted choice (CP-SAT)",
            ),
            StrategySpec(
                "prm-explore",
                "strategies.planning.planner:prm_explore_planner",
                "strategies.planning.planner:PlannerParams",
                "the PRM planner, exploring by frontier while nothing is planned (not in the paper)",
            ),
            StrategySpec(
                "cells-explore",
                "strategies.planning.planner:cells_explore_planner",
                "strategies.planning.planner:PlannerParams",
                "the cell planner, exploring by frontier while nothing is planned (not in the paper)",
            ),
            StrategySpec(
                "greedy-read-all",
                "strategies.planning.planner:GreedyReadAll",
                "strategies.planning.planner:GreedyReadAllParams",
                "pursue the nearest visible target, read every feature, classify; frontier otherwise",
            ),
        )
    }
)


def strategy_names() -> list[str]:
    return sorted(REGISTRY)


def parse_params(name: str, document: Any, source: str = "<params>") -> Any:
    """The parameter instance of strategy `name` from a parsed parameter file (an upload, say)."""
    from strategies.params import params_from_document

    spec = get_spec(name)
    _, params_cls = spec.load()
    if params_cls is None:
        raise ValueError(f"strategy {name!r} takes no parameters")
    return params_from_document(name, params_cls, document, source)


def get_spec(name: str) -> StrategySpec:
    try:
        return REGISTRY[name]
    except KeyError:
        raise ValueError(f"unknown strategy {name!r}; expected one of {strategy_names()}") from None


def make_strategy(
    name: str,
    *,
    params: Any = None,
    params_file: str | Path | None = None,
    replay_log: str | Path | None = None,
) -> Any:
    from strategies.params import load_params, params_from_dict

    spec = get_spec(name)
    cls, params_cls = spec.load()
    if params_cls is None and (params is not None or params_file is not None):
        raise ValueError(f"strategy {name!r} takes no parameters")
    if name == "replay":
        if replay_log is None:
            raise ValueError("strategy 'replay' needs a log to play back (--replay FILE)")
        from sim.log import read_log

        return cls(read_log(replay_log))
    if params_cls is None:
        return cls()
    if params_file is not None:
        if params is not None:
            raise ValueError("give params or params_file, not both")
        params = load_params(name, params_cls, params_file)
    elif isinstance(params, Mapping):
        params = params_from_dict(params_cls, dict(params), f"parameters of {name!r}")
    elif params is not None and not isinstance(params, params_cls):
        raise ValueError(f"parameters of {name!r} must be {params_cls.__name__}, got {type(params).__name__}")
    return cls(params)
