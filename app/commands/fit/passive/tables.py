"""The CSV tables of `fit passive --figures` (one function per table, its header beside its rows):

| file | a row per |
|---|---|
| enumeration.csv | participant × level × cue subset |
| enumeration_levels.csv | level × cue subset (one subset for all participants of the level) |
| heuristics.csv | participant × level × heuristic |
| levels.csv | level × heuristic (λ shared by the level) |
| profile.csv | level × heuristic × γ grid point: the pooled profile likelihood |

A λ-dependent cell is empty where λ is not identified (the JSON document says why); an unbounded
interval's upper end is "inf".
"""

from __future__ import annotations

import csv
import math
from collections.abc import Iterable
from pathlib import Path

SUBSET_COLUMNS = ["subset", "n_features", "info_bits"]
FIT_COLUMNS = ["loglik", "n_params", "bic", "posterior", "best"]


def write_csv(path: Path, header: list[str], rows: Iterable[list]) -> Path:
    with path.open("w", newline="", encoding="utf-8") as fh:
        w = csv.writer(fh)
        w.writerow(header)
        w.writerows(rows)
    return path


def write_tables(result, out: Path) -> list[Path]:
    """Every table of a `PassiveFit` into folder `out` (made if missing); the paths, in the order above."""
    out.mkdir(parents=True, exist_ok=True)
    return [
        write_csv(out / name, header, rows)
        for name, (header, rows) in (
            ("enumeration.csv", _enumeration(result)),
            ("enumeration_levels.csv", _enumeration_levels(result)),
            ("heuristics.csv", _heuristics(result)),
            ("levels.csv", _levels(result)),
            ("profile.csv", _profile(result)),
        )
    ]


def _subset_cells(s, best: bool) -> list:
    return [
        "+".join(s.cues) or "(none)",
        s.n_features,
        f"{s.info_bits:.6g}",
        f"{s.lapse:.6g}",
        f"{s.loglik:.6g}",
        s.n_params,
        f"{s.bic:.6g}",
        f"{s.posterior:.6g}",
        int(best),
    ]


def _enumeration(result):
    header = ["participant", "level", "deadline_ms", *SUBSET_COLUMNS, "lapse", *FIT_COLUMNS]
    rows = (
        [f.participant, f.level, f.deadline_ms, *_subset_cells(s, i == f.best_subset)]
        for f in result.groups
        for i, s in enumerate(f.subsets)
    )
    return header, rows


def _enumeration_levels(result):
    header = ["level", "deadline_ms", "n_participants", *SUBSET_COLUMNS, "mean_lapse", *FIT_COLUMNS]
    rows = (
        [lv.level, lv.deadline_ms, len(lv.participants), *_subset_cells(s, i == lv.pooled_best_subset)]
        for lv in result.levels
        for i, s in enumerate(lv.pooled_subsets)
    )
    return header, rows


def _fmt_upper(v):
    return "inf" if v is None else v


def _lambda_cells(h, values: list) -> list:
    """CSV cells of λ-dependent values: empty where λ is not identified (the reason is in the JSON)."""
    return [""] * len(values) if "lambda_s" in h.not_identified else values


def _heuristics(result):
    header = ["participant", "level", "deadline_ms", "heuristic", "gamma", "gamma_lo", "gamma_hi"]
    header += ["lambda_s", "lambda_lo_s", "lambda_hi_s", "lambda_ci95_lo_s", "lambda_ci95_hi_s", "lapse"]
    header += ["loglik", "bic", "features_used_mean", "features_used_sd", "features_used_lo"]
    header += ["features_used_hi", "best"]
    rows = (
        [
            f.participant,
            f.level,
            f.deadline_ms,
            h.name,
            *_lambda_cells(h, [h.gamma, *h.gamma_interval, h.lambda_s])
            + _lambda_cells(h, [h.lambda_interval_s[0], _fmt_upper(h.lambda_interval_s[1])])
            + _lambda_cells(h, [h.lambda_ci95_s[0], _fmt_upper(h.lambda_ci95_s[1])]),
            "" if "lapse" in h.not_identified else h.lapse,
            h.loglik,
            h.bic,
            h.features_used_mean,
            h.features_used_sd,
            *h.features_used_interval,
            int(h.name in f.best_heuristic.split(" = ")),
        ]
        for f in result.groups
        for h in f.heuristics
    )
    return header, rows


def _levels(result):
    header = ["level", "deadline_ms", "n_participants", "participant_features_mean"]
    header += ["participant_features_sd", "heuristic", "gamma", "lambda_s", "lambda_lo_s", "lambda_hi_s"]
    header += ["loglik", "bic", "features_used_mean", "features_used_sd", "features_used_lo"]
    header += ["features_used_hi", "n_best"]
    rows = (
        [
            lv.level,
            lv.deadline_ms,
            len(lv.participants),
            lv.participant_features_mean,
            lv.participant_features_sd,
            h.name,
            *_lambda_cells(h, [h.gamma, h.lambda_s, h.lambda_interval_s[0]]),
            *_lambda_cells(h, [_fmt_upper(h.lambda_interval_s[1])]),
            h.loglik,
            h.bic,
            h.features_used_mean,
            h.features_used_sd,
            *h.features_used_interval,
            h.n_best,
        ]
        for lv in result.levels
        for h in lv.heuristics
    )
    return header, rows


def _profile(result):
    """The level's profiles summed over its participants, per heuristic, at every γ of the grid."""
    rows = []
    for lv in result.levels:
        fs = [f for f in result.groups if f.level == lv.level]
        if not fs or not fs[0].heuristics:
            continue
        for i, name in enumerate(h.name for h in fs[0].heuristics):
            total = sum(f.heuristics[i].profile for f in fs)
            t_s = lv.deadline_ms / 1000.0
            for gamma, ll in zip(result.gammas, total, strict=True):
                rows.append([lv.level, name, f"{gamma:.6g}", f"{-t_s * math.log(gamma):.6g}", f"{ll:.6g}"])
    return ["level", "heuristic", "gamma", "lambda_s", "loglik"], rows
