"""Passive-task fits (paper §"Model Fit Test Against Human Data"): which cues a participant's choices use,
and λ of the time-pressure heuristics, from parsed passive logs (`sim.passive_log.PassiveLog`).

Contract: `group_trials(logs)` groups the trials by participant × pressure level (the trial's
``deadline_ms``; the test phase only unless ``include_training``); `fit_group(FitTables.of(model), group)`
fits one group, `fit_levels(tables, fits)` pools the groups of each level, `fit_passive(logs)` does all
three and the joint fit with response times. Results are frozen dataclasses; no file I/O here (that is
`app.commands.fit.passive`).

| module | its job |
|---|---|
| `model` | the cue table seen through pairs (`PairModel`); what each fit of a cue table reads (`FitTables`) |
| `trials` | the logs' trials, checked (`check_trial`) and grouped per participant × level (`group_trials`) |
| `profile` | the likelihood of a choice rule with a lapse rate; what a profile over the γ grid identifies |
| `choices` | (a) the cue-subset enumeration and (b) λ by profile likelihood, per group and pooled per level |
| `rt` | choices and response times together (assumes a response-time model beyond the paper) |
| `analysis` | the whole fit of a set of logs (`fit_passive` → `PassiveFit`) |
| `recovery` | synthetic participants (a heuristic or a cue subset with a lapse rate), recovery statistics |

Each module imports only those above it in this table, never one below.
"""

from strategies.fit.passive.analysis import PassiveFit, fit_passive
from strategies.fit.passive.choices import GroupFit, HeuristicFit, LevelFit, SubsetFit, fit_group, fit_levels
from strategies.fit.passive.model import GAMMA_GRID, HEURISTICS, FitTables, PairModel
from strategies.fit.passive.profile import lambda_of, lapse_fit
from strategies.fit.passive.recovery import (
    Recovery,
    confusion,
    recovery,
    simulate_heuristic_agent,
    simulate_subset_agent,
)
from strategies.fit.passive.trials import TrialGroup, check_trial, group_trials, level_name

__all__ = [
    "GAMMA_GRID",
    "HEURISTICS",
    "FitTables",
    "GroupFit",
    "HeuristicFit",
    "LevelFit",
    "PairModel",
    "PassiveFit",
    "Recovery",
    "SubsetFit",
    "TrialGroup",
    "check_trial",
    "confusion",
    "fit_group",
    "fit_levels",
    "fit_passive",
    "group_trials",
    "lambda_of",
    "lapse_fit",
    "level_name",
    "recovery",
    "simulate_heuristic_agent",
    "simulate_subset_agent",
]
