"""The JSON document of `fit passive` (schema ``treasurehunt.fit.passive/1``; the fields are described in
`app.commands.fit.passive.command`'s docstring): a `PassiveFit` as plain values, every value that rests on
a parameter the data do not identify nulled, with the reason beside it.
"""

from __future__ import annotations

from strategies.fit.flags import Flag, flag_table

SCHEMA = "treasurehunt.fit.passive/1"
RT_ASSUMPTION = (
    "λ from response times assumes, beyond the paper, RT = t0 + k·(features the heuristic reads) + "
    "Normal(0, σ²) noise, censored at the deadline (a timeout), with t0, k, σ shared by all participants "
    "of a deadline and, across deadlines, one set, one set scaled by the deadline, or one per deadline "
    "(the form of least AIC unless forced)"
)


def _interval(iv):
    return None if iv is None else [iv[0], iv[1]]


def _heuristic_entry(h, deadline_ms) -> dict:
    entry = {
        "gamma": h.gamma,
        "lambda_s": h.lambda_s,
        "lambda_interval_s": _interval(h.lambda_interval_s),
        "lambda_ci95_s": _interval(h.lambda_ci95_s),
        "loglik": h.loglik,
        "bic": h.bic,
        "features_used": {
            "mean": h.features_used_mean,
            "sd": h.features_used_sd,
            "interval": list(h.features_used_interval),
        },
    }
    if hasattr(h, "lapse"):
        entry["lapse"] = h.lapse
        entry["gamma_interval"] = list(h.gamma_interval)
    entry["log_evidence"] = h.log_evidence
    if hasattr(h, "n_best"):
        entry["n_best"] = h.n_best
    entry["params"] = {
        "estimator": f"strategies.passive:{h.name}",
        "params": {"deadline_s": deadline_ms / 1000.0, "lambda_s": h.lambda_s},
    }
    return _mark_unidentified(entry, h.not_identified)


def _mark_unidentified(entry: dict, reasons) -> dict:
    """Null every value that rests on a parameter the data do not identify, and say why."""
    if "lambda_s" in reasons:
        for key in ("gamma", "lambda_s", "lambda_interval_s", "lambda_ci95_s", "gamma_interval", "params"):
            if key in entry:
                entry[key] = None
        entry["features_used"]["mean"] = entry["features_used"]["sd"] = None  # at an arbitrary λ
    if "lapse" in reasons and "lapse" in entry:
        entry["lapse"] = None
    entry["not_identified"] = dict(reasons)
    return entry


NOTES = (
    "lapse: with probability lapse the answer is a coin flip; missed trials (timed out, interrupted) are "
    "left out of every likelihood and counted.",
    "λ enters only through γ = exp(-λ / t_T) and the heuristics' choices are step functions of γ: "
    "lambda_interval_s is the range of λ with the same (maximal) likelihood; lambda_s is its middle grid "
    "point and is not identified beyond that interval. features_used.interval is the range of the "
    "features-used mean over that interval.",
    "participants' features used = number of cues of the subset with the highest posterior probability "
    "(BIC, uniform prior over the 2^n subsets), one per participant × level.",
    "choice_rules: how many different choice rules each heuristic realises over the whole γ grid on this "
    "cue table; choices cannot tell apart more values of λ than that, nor heuristics whose rules coincide.",
)


def _subset_entry(s) -> dict:
    return {
        "cues": list(s.cues),
        "n_features": s.n_features,
        "info_bits": s.info_bits,
        "lapse": s.lapse,
        "loglik": s.loglik,
        "bic": s.bic,
        "posterior": s.posterior,
    }


def document(result, sources: list[str]) -> dict:
    """The JSON document of a `PassiveFit` (schema treasurehunt.fit.passive/1)."""
    import sim

    m = result.model
    g = result.gammas
    levels = []
    for lv in result.levels:
        levels.append(
            {
                "level": lv.level,
                "deadline_ms": lv.deadline_ms,
                "n_participants": len(lv.participants),
                "n_answered": lv.n_answered,
                "participant_features_used": {
                    "mean": lv.participant_features_mean,
                    "sd": lv.participant_features_sd,
                },
                "best_subsets": dict(lv.best_subset_counts),
                "pooled_best_subset": _subset_entry(lv.pooled_subsets[lv.pooled_best_subset]),
                "best_heuristic": lv.best_heuristic,
                "best_heuristic_evidence": lv.best_heuristic_evidence,
                "heuristics": {h.name: _heuristic_entry(h, lv.deadline_ms) for h in lv.heuristics},
            }
        )
    participants = []
    for f in result.groups:
        s = f.subsets[f.best_subset]
        participants.append(
            {
                "participant": f.participant,
                "level": f.level,
                "deadline_ms": f.deadline_ms,
                "n_trials": f.n_trials,
                "n_answered": f.n_answered,
                "n_timed_out": f.n_timed_out,
                "n_interrupted": f.n_interrupted,
                "n_duplicates": f.n_duplicates,
                "best_subset": _subset_entry(s),
                "best_heuristic": f.best_heuristic,
                "best_heuristic_evidence": f.best_heuristic_evidence,
                "heuristics": {h.name: _heuristic_entry(h, f.deadline_ms) for h in f.heuristics},
            }
        )
    return {
        "schema": SCHEMA,
        "software": {"name": "treasurehunt", "version": sim.__version__},
        "sources": sources,
        "include_training": result.include_training,
        "cues": [{"name": n, "validity": w} for n, w in zip(m.names, m.validities, strict=True)],
        "gamma_grid": {"from": float(g[0]), "to": float(g[-1]), "points": int(g.size)},
        "choice_rules": dict(result.choice_rules),
        "n_duplicates": sum(f.n_duplicates for f in result.groups)
        + sum(s.n_duplicates for s in result.skipped),
        "levels": levels,
        "participants": participants,
        "skipped": [
            {
                "participant": s.participant,
                "level": s.level,
                "n_trials": s.n_trials,
                "n_timed_out": s.n_timed_out,
                "n_interrupted": s.n_interrupted,
            }
            for s in result.skipped
        ],
        "notes": list(NOTES),
        "rt": _rt_document(result.rt),
    }


def _rt_heuristic(h) -> dict:
    entry = {
        "gamma": h.gamma,
        "gamma_interval": list(h.gamma_interval),
        "lambda_s": h.lambda_s,
        "lambda_interval_s": _interval(h.lambda_interval_s),
        "lambda_ci95_s": _interval(h.lambda_ci95_s),
        "loglik": h.loglik,
        "loglik_choice": h.loglik_choice,
        "loglik_rt": h.loglik_rt,
        "log_evidence": h.log_evidence,
        "features_used": {"mean": h.features_used_mean, "sd": None, "interval": None},
    }
    entry = _mark_unidentified(entry, h.not_identified)
    del entry["features_used"]["sd"], entry["features_used"]["interval"]
    return entry


def _rt_params(deadline_ms: float, p) -> dict:
    return {
        "deadline_ms": deadline_ms,
        "t0_ms": p.t0_ms,
        "ms_per_feature": p.ms_per_feature,
        "sd_ms": p.sd_ms,
    }


def _rt_document(rt) -> dict | None:
    """The joint fit of choices and response times (`strategies.fit.passive.rt`), or None."""
    if rt is None:
        return None
    return {
        "assumption": RT_ASSUMPTION + "; the choice follows the heuristic with the choice-only fit's lapse",
        "form": rt.form,  # across deadlines; the one of least AIC unless --rt-form forced it
        "params": [_rt_params(ms, p) for ms, p in rt.params_by_deadline],
        "forms": [
            {"form": f.form, "loglik": f.loglik, "n_params": f.n_params, "aic": f.aic} for f in rt.forms
        ],
        "goodness": [
            {
                "deadline_ms": g.deadline_ms,
                "n": g.n,
                "ks_d": None if g.n == 0 else g.ks_d,
                "ks_critical_01": None if g.n == 0 else g.ks_critical,
                "poor": g.poor,
                "deciles": [{"q": q, "observed_ms": o, "predicted_ms": p} for q, o, p in g.quantiles],
            }
            for g in rt.goodness
        ],
        "flags": flag_table(
            Flag(
                f"rt at {g.deadline_ms:g} ms",
                "poor-fit",
                f"the answered response times are not the model's: Kolmogorov–Smirnov D = {g.ks_d:.3f} over "
                f"{g.n} times, above the 1 % critical value {g.ks_critical:.3f} (see the deciles); λ from "
                "response times at this deadline rests on a model the data reject",
            )
            for g in rt.goodness
            if g.poor
        ),
        "loglik": rt.loglik,
        "n_rt": rt.n_rt,
        "n_censored": rt.n_censored,
        "levels": [
            {
                "level": lv.level,
                "deadline_ms": lv.deadline_ms,
                "n_participants": len(lv.participants),
                "best_heuristic": lv.best_heuristic,
                "heuristics": {h.name: _rt_heuristic(h) for h in lv.heuristics},
            }
            for lv in rt.levels
        ],
        "participants": [
            {
                "participant": g.participant,
                "level": g.level,
                "deadline_ms": g.deadline_ms,
                "n_rt": g.n_rt,
                "n_censored": g.n_censored,
                "best_heuristic": g.best_heuristic,
                "best_heuristic_evidence": g.best_heuristic_evidence,
                "heuristics": {h.name: _rt_heuristic(h) for h in g.heuristics},
            }
            for g in rt.groups
        ],
    }
