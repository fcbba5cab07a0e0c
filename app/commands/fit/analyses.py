"""The analyses of `treasurehunt fit`, each a module `app.commands.fit.<analysis>` (its interface: the
docstring of `app.commands.fit.command`), and the options of `fit recover <analysis>`, which `fit design`
parses for each of its cells too."""

from __future__ import annotations

import argparse
import math
from importlib import import_module
from pathlib import Path

from app.commands.options import nonnegative_int

ANALYSES = {
    "passive": "passive task: decision-model enumeration over cue subsets and λ of the heuristics, from "
    "choices and, assuming RT = t0 + k·features read + noise (not in the paper), from response times",
    "money": "maximum-entropy IRL of the weights ω_B, ω_D, ω_J under money pressure",
    "lag": "observation-lag model tests (lag m+1 against m, m = 1..10)",
    "fog": "AdaptiveSwitch and ForwardExplore parameters by maximum likelihood under fog",
}


def analysis_module(analysis: str):
    return import_module(f"app.commands.fit.{analysis}")


def add_recover_parser(p: argparse.ArgumentParser, analysis: str) -> None:
    """The options of `fit recover <analysis>` (also parsed by `fit design` for each of its cells)."""
    p.add_argument("--agents", type=int, default=50, help="number of simulated agents (default 50)")
    p.add_argument("--seed", type=nonnegative_int, default=0, help="seed of the drawn parameters (default 0)")
    p.add_argument("--out", type=Path, required=True, help="output folder (CSV, JSON, PNG)")
    module = analysis_module(analysis)
    module.add_recover_arguments(p)
    p.set_defaults(handler=module.run_recover)


def nan_as_null(value):
    """A document with NaN (an undefined correlation: too few agents, or one value throughout) as None, for
    JSON (the recoveries' and the design's documents)."""
    if isinstance(value, float) and math.isnan(value):
        return None
    if isinstance(value, dict):
        return {k: nan_as_null(v) for k, v in value.items()}
    if isinstance(value, list):
        return [nan_as_null(v) for v in value]
    return value
