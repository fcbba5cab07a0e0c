"""The passive fit of a set of logs, whole: group the trials, fit every group, pool per level, and (unless
asked not to) fit choices and response times together.
"""

from __future__ import annotations

from collections.abc import Callable, Iterable, Mapping
from dataclasses import dataclass

import numpy as np

from sim.passive_log import PassiveLog
from strategies.fit.passive.choices import GroupFit, LevelFit, fit_group, fit_levels
from strategies.fit.passive.model import GAMMA_GRID, HEURISTICS, FitTables, PairModel
from strategies.fit.passive.rt import RtFit, fit_rt
from strategies.fit.passive.trials import TrialGroup, group_trials


@dataclass(frozen=True)
class PassiveFit:
    model: PairModel
    gammas: np.ndarray
    include_training: bool
    groups: tuple[GroupFit, ...]
    skipped: tuple[TrialGroup, ...]  # groups with no answered trial
    levels: tuple[LevelFit, ...]
    choice_rules: Mapping[str, int]  # heuristic -> `FitTables.n_choice_rules`
    rt: RtFit | None = None  # choices and response times together (None: not asked for, or no RTs)


def fit_passive(
    logs: Iterable[PassiveLog],
    *,
    include_training: bool = False,
    gammas: np.ndarray = GAMMA_GRID,
    each: Callable[[Iterable], Iterable] = lambda it: it,
    response_times: bool = True,
    merge: bool = False,
    rt_form: str | None = None,
) -> PassiveFit:
    """Group, fit every group, pool per level. ``each`` wraps the loop over groups (a progress bar).
    With ``response_times``, also the joint fit of choices and response times
    (`strategies.fit.passive.rt`, which assumes a response-time model beyond the paper), in the form
    `rt_form` across deadlines (None: the one of least AIC)."""
    model, groups = group_trials(logs, include_training=include_training, merge=merge)
    g = np.asarray(gammas, dtype=float)
    if g.ndim != 1 or g.size == 0 or np.any(g <= 0) or np.any(g > 1):
        raise ValueError(f"gammas must be a non-empty 1-D grid in (0, 1], got {gammas!r:.60}")
    tables = FitTables.of(model, g)
    usable = [gr for gr in groups if gr.n_answered]
    fits = tuple(fit_group(tables, gr) for gr in each(usable))
    return PassiveFit(
        model=model,
        gammas=g,
        include_training=include_training,
        groups=fits,
        skipped=tuple(gr for gr in groups if not gr.n_answered),
        levels=fit_levels(tables, fits),
        choice_rules={name: tables.n_choice_rules(name) for name in HEURISTICS},
        rt=fit_rt(tables, usable, fits, form=rt_form) if response_times else None,
    )
