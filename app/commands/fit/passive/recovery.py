"""`treasurehunt fit recover passive`: synthetic participants with known parameters written as passive logs,
read back through the reader `fit passive` uses, fitted, and compared with the truth (recovery.json, the
recovery tables, the console summary; the figures are `figures`').
"""

from __future__ import annotations

import argparse
import json
import math
import sys
from pathlib import Path

from app.commands.fit.analyses import nan_as_null
from app.commands.fit.passive.document import RT_ASSUMPTION
from app.commands.fit.passive.figures import recovery_figures, rt_figure
from app.commands.fit.passive.tables import write_csv
from app.commands.fit.progress import FitProgress


def deadline_groups(deadlines_ms) -> list[tuple[str, int]]:
    """(group name, test deadline in ms) of each group: the paper's level names for its deadlines (the
    default), "<ms>ms" for another deadline."""
    from strategies.stimuli import TEST_DEADLINES_MS

    if deadlines_ms is None:
        return list(TEST_DEADLINES_MS.items())
    names = {ms: name for name, ms in TEST_DEADLINES_MS.items()}
    if len(set(deadlines_ms)) != len(deadlines_ms):
        raise ValueError(f"--deadlines-ms: a deadline given twice in {deadlines_ms!r}")
    return [(names.get(ms, f"{ms}ms"), int(ms)) for ms in deadlines_ms]


def trial_records(trials, answers, rts_ms=None):
    """Passive-log records of generated trials (`strategies.stimuli.PassiveTrial`) and their answers; with
    response times, a trial whose time reaches its deadline is written as timed out (no response)."""
    if rts_ms is None:
        return [
            t.record(f"{t.phase}-{t.block}-{t.trial}", a, None, False)
            for t, a in zip(trials, answers, strict=True)
        ]
    out = []
    for t, a, rt in zip(trials, answers, rts_ms, strict=True):
        late = rt >= t.deadline_ms
        out.append(
            t.record(f"{t.phase}-{t.block}-{t.trial}", None if late else a, None if late else rt, late)
        )
    return out


def _ci95(rows) -> dict:
    """The 95 % profile intervals of λ over (truth, fit, heuristic fit) rows: the share holding the true λ,
    the share bounded above (an open end is ∞: it holds any large λ) and their median width; None where
    no fit has an interval (untimed trials)."""
    import numpy as np

    cis = [(t["lambda_s"], h.lambda_ci95_s) for t, _, h in rows if h.lambda_ci95_s is not None]
    if not cis:
        return {"true_lambda_in_ci95": None, "lambda_ci95_bounded": None, "lambda_ci95_width_median_s": None}
    inside = [lo - 1e-9 <= true <= (math.inf if hi is None else hi + 1e-9) for true, (lo, hi) in cis]
    widths = [hi - lo for _, (lo, hi) in cis if hi is not None]
    return {
        "true_lambda_in_ci95": sum(inside) / len(cis),
        "lambda_ci95_bounded": len(widths) / len(cis),
        "lambda_ci95_width_median_s": float(np.median(widths)) if widths else None,
    }


def _heuristic_n_used(model, name: str, lambda_s: float, trials) -> list[int]:
    """Features the heuristic reads on each trial, at each trial's own deadline."""
    out, cache = [], {}
    for t in trials:
        if t.deadline_ms not in cache:
            gamma = math.exp(-lambda_s / (t.deadline_ms / 1000.0))
            cache[t.deadline_ms] = model.heuristic_tables(name, gammas=[gamma])[1][0]
        out.append(int(cache[t.deadline_ms][model.pattern_index(t.left, t.right)]))
    return out


def run_recover(args: argparse.Namespace) -> int:
    from dataclasses import replace

    import numpy as np
    from tqdm import tqdm

    from app.commands.fit.logs import load_passive_logs
    from sim.passive_log import passive_header, write_passive_log
    from strategies.fit.passive import (
        HEURISTICS,
        PairModel,
        confusion,
        fit_passive,
        recovery,
        simulate_heuristic_agent,
        simulate_subset_agent,
    )
    from strategies.stimuli import DEFAULT_CUES, CueValidityTable, PassiveDesign

    if args.agents < 1:
        raise ValueError(f"--agents must be at least 1, got {args.agents}")
    if not 0 < args.gamma_min < 1:
        raise ValueError(f"--gamma-min must be in (0, 1), got {args.gamma_min}")
    if not 0 <= args.lapse_max <= 1:
        raise ValueError(f"--lapse-max must be in [0, 1], got {args.lapse_max}")
    out: Path = args.out
    logs_dir = out / "logs"
    logs_dir.mkdir(parents=True, exist_ok=True)
    cues = DEFAULT_CUES
    if args.validities is not None:
        if len(args.validities) > len(DEFAULT_CUES):
            raise ValueError(f"--validities: at most {len(DEFAULT_CUES)} cues, got {len(args.validities)}")
        cues = tuple(replace(c, validity=v) for c, v in zip(DEFAULT_CUES, args.validities, strict=False))
    model = PairModel(tuple(c.name for c in cues), tuple(c.validity for c in cues))
    groups = deadline_groups(args.deadlines_ms)
    designs = {
        name: PassiveDesign(
            n_test_blocks=args.test_blocks,
            n_test=args.test_trials,
            test_deadline_ms=ms,
            table=CueValidityTable(tuple(cues)),
        )
        for name, ms in groups
    }
    masks = model.subsets()
    rt_params = None
    if not args.no_rt:
        from strategies.fit.passive.rt import RtParams, simulate_rts, simulate_rts_scaled

        rt_params = RtParams(args.rt_t0_ms, args.rt_ms_per_feature, args.rt_sd_ms)
    noise = args.rt_noise
    cue_rows = [{"name": c.name, "values": list(c.values), "validity": c.validity} for c in cues]
    rng = np.random.default_rng(args.seed)
    truth: dict[str, dict] = {}
    paths = []
    names = list(HEURISTICS)
    for i in tqdm(range(2 * args.agents), desc="simulate", unit="agent", file=sys.stderr, leave=False):
        kind, j = ("h", i) if i < args.agents else ("s", i - args.agents)
        level = groups[(j // (3 if kind == "h" else 1)) % len(groups)][0]
        lapse = float(rng.uniform(0, args.lapse_max))
        trial_seed = int(rng.integers(2**31))
        pid = f"agent-{kind}{j:03d}"
        if kind == "h":
            name = names[j % 3]
            gamma = float(rng.uniform(args.gamma_min, 1.0))
            lam = -designs[level].test_deadline_ms / 1000.0 * math.log(gamma)
            trials, answers = simulate_heuristic_agent(
                name, designs[level], lam, lapse, seed=trial_seed, cues=cues
            )
            n_used = _heuristic_n_used(model, name, lam, trials)
            truth[pid] = {
                "kind": "heuristic",
                "heuristic": name,
                "level": level,
                "gamma": gamma,
                "lambda_s": lam,
            }
        else:
            mask = masks[j % len(masks)]
            trials, answers = simulate_subset_agent(mask, designs[level], lapse, seed=trial_seed, cues=cues)
            n_used = [int(mask.sum())] * len(trials)  # naive Bayes on S reads the |S| cues of S
            subset = "+".join(n for n, b in zip(model.names, mask, strict=True) if b) or "(none)"
            truth[pid] = {"kind": "subset", "subset": subset, "n_features": int(mask.sum()), "level": level}
        truth[pid].update(lapse=lapse, trial_seed=trial_seed)
        path = logs_dir / f"{pid}.jsonl"
        header = passive_header(cue_rows, participant=pid, study="recovery", group=level)
        rts = None
        if rt_params is not None:
            rt_rng = np.random.default_rng([args.seed, i, 3])
            if noise == "additive":
                rts = simulate_rts(np.array(n_used), rt_params, rt_rng).tolist()
            else:  # times in proportion to each trial's deadline, lognormal noise
                deadlines = np.array([t.deadline_ms for t in trials], dtype=float)
                rts = simulate_rts_scaled(np.array(n_used), rt_params, deadlines, rt_rng).tolist()
        write_passive_log(path, header, trial_records(trials, answers, rts))
        paths.append(path)

    form = args.rt_form
    result = fit_passive(
        load_passive_logs(paths),
        each=lambda groups: FitProgress(None).over(groups, "fit", "group"),
        rt_form=None if form == "auto" else form,
    )
    fits = {f.participant: f for f in result.groups}
    missing = sorted(set(truth) - set(fits))
    if missing:
        raise ValueError(f"recovery: no fit for {missing[:3]!r} (a log was not read back)")
    summary = _recovery_summary(truth, fits, model, names, recovery, confusion, result.choice_rules)
    if result.rt is not None:
        simulated = None if rt_params is None else vars(rt_params) | {"noise": noise}
        summary["response_times"] = _rt_summary(truth, result.rt, names, recovery, confusion, simulated)
    summary.update(
        command="treasurehunt fit recover passive "
        f"--agents {args.agents} --seed {args.seed} --out {out} --gamma-min {args.gamma_min} "
        f"--lapse-max {args.lapse_max}"
        + ("" if noise == "additive" else f" --rt-noise {noise}")
        + ("" if form == "auto" else f" --rt-form {form}")
        + ("" if args.validities is None else f" --validities {','.join(map(str, args.validities))}")
        + f" --test-trials {args.test_trials} --test-blocks {args.test_blocks}"
        + f" --deadlines-ms {','.join(str(ms) for _, ms in groups)}",
        validities=[c.validity for c in cues],
        agents=args.agents,
        seed=args.seed,
        gamma_min=args.gamma_min,
        lapse_max=args.lapse_max,
        test_trials_per_agent=args.test_trials * args.test_blocks,
        groups=[{"group": name, "test_deadline_ms": ms} for name, ms in groups],
        simulated_rt=None
        if rt_params is None
        else {
            "t0_ms": rt_params.t0_ms,
            "ms_per_feature": rt_params.ms_per_feature,
            "sd_ms": rt_params.sd_ms,
            "noise": noise,
        },
    )
    written = _write_recovery(out, truth, fits, summary, names)
    text = json.dumps(nan_as_null(summary), indent=1, allow_nan=False)
    (out / "recovery.json").write_text(text + "\n", encoding="utf-8")
    written.append(out / "recovery.json")
    print(format_recovery(summary))
    print(f"wrote {len(paths)} logs into {logs_dir}")
    for path in written:
        print(f"wrote {path}")
    return 0


def _recovery_summary(truth, fits, model, names, recovery, confusion, choice_rules) -> dict:
    import numpy as np

    h_ids = [p for p, t in truth.items() if t["kind"] == "heuristic"]
    s_ids = [p for p, t in truth.items() if t["kind"] == "subset"]
    out: dict = {}
    if h_ids:
        rows = []
        for pid in h_ids:
            t, f = truth[pid], fits[pid]
            h = next(x for x in f.heuristics if x.name == t["heuristic"])
            rows.append((t, f, h))
        t_gamma = [t["gamma"] for t, _, _ in rows]
        f_gamma = [h.gamma for _, _, h in rows]
        in_plateau = [
            h.gamma_interval[0] - 1e-9 <= t["gamma"] <= h.gamma_interval[1] + 1e-9 for t, _, h in rows
        ]

        mat, ev = _heuristic_confusions(rows, names, confusion)
        # true features used: the heuristic at the true γ on the agent's own answered test patterns
        t_feat, f_feat = [], []
        for t, f, h in rows:
            _, used = model.heuristic_tables(t["heuristic"], gammas=np.array([t["gamma"]]))
            t_feat.append(float(used[0][f.patterns].mean()))
            f_feat.append(h.features_used_mean)
        rec = [
            recovery("gamma", t_gamma, f_gamma),
            recovery("lambda_s", [t["lambda_s"] for t, _, _ in rows], [h.lambda_s for _, _, h in rows]),
            recovery("lapse", [t["lapse"] for t, _, _ in rows], [h.lapse for _, _, h in rows]),
            recovery("features_used_mean", t_feat, f_feat),
        ]
        by_heuristic = {}
        for name in names:
            sel = [i for i, (t, _, _) in enumerate(rows) if t["heuristic"] == name]
            stats = [
                recovery("gamma", [t_gamma[i] for i in sel], [f_gamma[i] for i in sel]),
                recovery("lapse", [rows[i][0]["lapse"] for i in sel], [rows[i][2].lapse for i in sel]),
                recovery("features_used_mean", [t_feat[i] for i in sel], [f_feat[i] for i in sel]),
            ]
            by_heuristic[name] = {
                "n": len(sel),
                "choice_rules": choice_rules[name],
                "true_gamma_in_identified_interval": float(np.mean([in_plateau[i] for i in sel]))
                if sel
                else None,
                "parameters": {
                    r.name: {"pearson_r": r.pearson_r, "bias": r.bias, "rmse": r.rmse} for r in stats
                },
            }
        out["heuristic_agents"] = {
            "n": len(rows),
            "by_heuristic": by_heuristic,
            "parameters": {
                r.name: {"n": r.n, "pearson_r": r.pearson_r, "bias": r.bias, "rmse": r.rmse} for r in rec
            },
            "true_gamma_in_identified_interval": float(np.mean(in_plateau)),
            **_ci95(rows),
            "identified_gamma_interval_width_median": float(
                np.median([h.gamma_interval[1] - h.gamma_interval[0] for _, _, h in rows])
            ),
            "confusion": {"rows": names, "cols": [*names, "tie"], "counts": mat.tolist()},
            "diagonal_fraction": float(np.trace(mat[:, : len(names)]) / len(rows)),
            "tie_fraction": float(mat[:, -1].sum() / len(rows)),
            "confusion_evidence": {"rows": names, "cols": [*names, "tie"], "counts": ev.tolist()},
            "diagonal_fraction_evidence": float(np.trace(ev[:, : len(names)]) / len(rows)),
            "true_among_tied_fraction": float(
                np.mean([t["heuristic"] in f.best_heuristic.split(" = ") for t, f, _ in rows])
            ),
        }
        for key, tf, ff in zip(h_ids, t_feat, f_feat, strict=True):
            truth[key]["features_used_true"], truth[key]["features_used_fit"] = tf, ff
    if s_ids:
        labels = ["+".join(s.cues) or "(none)" for s in fits[s_ids[0]].subsets]
        best = ["+".join(fits[p].subsets[fits[p].best_subset].cues) or "(none)" for p in s_ids]
        mat = confusion([truth[p]["subset"] for p in s_ids], best, labels, labels)
        sizes = [str(k) for k in range(model.n_cues + 1)]
        size_mat = confusion(
            [str(truth[p]["n_features"]) for p in s_ids],
            [str(fits[p].features_used) for p in s_ids],
            sizes,
            sizes,
        )
        lapse = recovery(
            "lapse",
            [truth[p]["lapse"] for p in s_ids if truth[p]["subset"] != "(none)"],
            [fits[p].subsets[fits[p].best_subset].lapse for p in s_ids if truth[p]["subset"] != "(none)"],
        )
        out["subset_agents"] = {
            "n": len(s_ids),
            "confusion": {"labels": labels, "counts": mat.tolist()},
            "diagonal_fraction": float(np.trace(mat) / len(s_ids)),
            "size_confusion": {"labels": sizes, "counts": size_mat.tolist()},
            "size_diagonal_fraction": float(np.trace(size_mat) / len(s_ids)),
            "parameters": {
                "lapse": {
                    "n": lapse.n,
                    "pearson_r": lapse.pearson_r,
                    "bias": lapse.bias,
                    "rmse": lapse.rmse,
                    "note": "agents on the empty subset excluded: their lapse does not change a choice",
                }
            },
        }
    return out


def _winner(label: str) -> str:
    """The best heuristic of a fit, or "tie" when several share the top ("A = B")."""
    tied = label.split(" = ")
    return tied[0] if len(tied) == 1 else "tie"


def _heuristic_confusions(rows, names, confusion):
    """Generating × recovered heuristic (a column for ties), by likelihood and by evidence."""
    generating = [t["heuristic"] for t, _, _ in rows]
    cols = [*names, "tie"]
    mat = confusion(generating, [_winner(f.best_heuristic) for _, f, _ in rows], names, cols)
    ev = confusion(generating, [_winner(f.best_heuristic_evidence) for _, f, _ in rows], names, cols)
    return mat, ev


RT_COLUMNS = ("rt_gamma_fit", "rt_lambda_fit_s", "rt_best_heuristic", "rt_best_heuristic_evidence")


def _rt_summary(truth, rt, names, recovery, confusion, simulated) -> dict:
    """Heuristic agents under the joint fit of choices and response times: λ, γ, the heuristic."""
    import numpy as np

    fits = {g.participant: g for g in rt.groups}
    h_ids = [p for p, t in truth.items() if t["kind"] == "heuristic" and p in fits]
    rows = [
        (truth[p], fits[p], next(h for h in fits[p].heuristics if h.name == truth[p]["heuristic"]))
        for p in h_ids
    ]

    mat, ev = _heuristic_confusions(rows, names, confusion)
    rec = [
        recovery("lambda_s", [t["lambda_s"] for t, _, _ in rows], [h.lambda_s for _, _, h in rows]),
        recovery("gamma", [t["gamma"] for t, _, _ in rows], [h.gamma for _, _, h in rows]),
    ]
    by = {}
    for name in names:
        sel = [r for r in rows if r[0]["heuristic"] == name]
        lam = recovery("lambda_s", [t["lambda_s"] for t, _, _ in sel], [h.lambda_s for _, _, h in sel])
        by[name] = {
            "n": len(sel),
            "lambda_s_pearson_r": lam.pearson_r,
            "not_identified": sum("lambda_s" in h.not_identified for _, _, h in sel),
        }
    inside = [h.gamma_interval[0] - 1e-9 <= t["gamma"] <= h.gamma_interval[1] + 1e-9 for t, _, h in rows]
    distinct = [(t, f, h) for t, f, h in rows if t.get("features_used_true", 2.0) > 1 + 1e-9]
    for t, f, h in rows:
        t["rt_best_heuristic_evidence"] = f.best_heuristic_evidence
        t["rt_gamma_fit"], t["rt_lambda_fit_s"], t["rt_best_heuristic"] = (
            h.gamma,
            h.lambda_s,
            f.best_heuristic,
        )
    return {
        "assumption": RT_ASSUMPTION + " (strategies.fit.passive.rt)",
        "simulated": simulated,
        "form": rt.form,
        "forms": {f.form: {"loglik": f.loglik, "aic": f.aic} for f in rt.forms},
        "fitted": [
            {"deadline_ms": ms, "t0_ms": p.t0_ms, "ms_per_feature": p.ms_per_feature, "sd_ms": p.sd_ms}
            for ms, p in rt.params_by_deadline
        ],
        "poor_fit_deadlines_ms": [g.deadline_ms for g in rt.goodness if g.poor],
        "n_rt": rt.n_rt,
        "n_censored": rt.n_censored,
        "heuristic_agents": {
            "n": len(rows),
            "parameters": {
                r.name: {"n": r.n, "pearson_r": r.pearson_r, "bias": r.bias, "rmse": r.rmse} for r in rec
            },
            "by_heuristic": by,
            "true_gamma_in_identified_interval": float(np.mean(inside)) if inside else None,
            **_ci95(rows),
            "confusion": {"rows": names, "cols": [*names, "tie"], "counts": mat.tolist()},
            "diagonal_fraction": float(np.trace(mat[:, : len(names)]) / max(1, len(rows))),
            "tie_fraction": float(mat[:, -1].sum() / max(1, len(rows))),
            "true_among_tied_fraction": float(
                np.mean([t["heuristic"] in f.best_heuristic.split(" = ") for t, f, _ in rows])
            )
            if rows
            else None,
            "confusion_evidence": {"rows": names, "cols": [*names, "tie"], "counts": ev.tolist()},
            "diagonal_fraction_evidence": float(np.trace(ev[:, : len(names)]) / max(1, len(rows))),
            # an agent that reads one feature on every trial is the same model under all three
            # heuristics (each reads the cue of highest v_I): nothing can tell which one generated it
            "n_reading_one_feature_everywhere": len(rows) - len(distinct),
            "diagonal_fraction_reading_more": float(
                np.mean([_winner(f.best_heuristic) == t["heuristic"] for t, f, _ in distinct])
            )
            if distinct
            else None,
        },
    }


def format_recovery(summary: dict) -> str:
    lines = []
    h = summary.get("heuristic_agents")
    if h:
        lines.append(f"heuristic agents: {h['n']}")
        for name, r in h["parameters"].items():
            lines.append(
                f"  {name:<20} r = {r['pearson_r']:6.3f}  bias = {r['bias']:+8.4f}  rmse = {r['rmse']:.4f}"
            )
        lines.append(
            f"  true γ inside the identified interval: {h['true_gamma_in_identified_interval']:.0%}; "
            f"heuristic confusion diagonal {h['diagonal_fraction']:.0%}, ties {h['tie_fraction']:.0%}, "
            f"true heuristic among the best {h['true_among_tied_fraction']:.0%}; by evidence: diagonal "
            f"{h['diagonal_fraction_evidence']:.0%}"
        )
        for name, b in h["by_heuristic"].items():
            p = b["parameters"]
            inside = b["true_gamma_in_identified_interval"]
            lines.append(
                f"  {name:<9} n = {b['n']:>3}  choice rules over the γ grid: {b['choice_rules']}; r(γ) = "
                f"{p['gamma']['pearson_r']:.2f}, "
                f"r(features used) = {p['features_used_mean']['pearson_r']:.2f}, "
                f"r(lapse) = {p['lapse']['pearson_r']:.2f}"
                + ("" if inside is None else f", true γ in interval {inside:.0%}")
            )
    r = summary.get("response_times")
    if r:
        h = r["heuristic_agents"]
        fitted = "; ".join(
            f"{f['deadline_ms']:g} ms: t0 = {f['t0_ms']:.1f}, k = {f['ms_per_feature']:.1f}, "
            f"σ = {f['sd_ms']:.1f}"
            for f in r["fitted"]
        )
        aic = ", ".join(f"{name} {v['aic']:.1f}" for name, v in r["forms"].items())
        lines.append(
            f"choices + response times (assumes {r['assumption']}): form {r['form']} (AIC: {aic}); {fitted} "
            f"(simulated: {r['simulated']}); poor fit at {r['poor_fit_deadlines_ms'] or 'no deadline'}"
        )
        for name, v in h["parameters"].items():
            lines.append(
                f"  {name:<20} r = {v['pearson_r']:6.3f}  bias = {v['bias']:+8.4f}  rmse = {v['rmse']:.4f}"
            )
        lines.append(
            f"  heuristic confusion diagonal {h['diagonal_fraction']:.0%}, ties {h['tie_fraction']:.0%}, "
            f"true heuristic among the best {h['true_among_tied_fraction']:.0%}; by evidence: diagonal "
            f"{h['diagonal_fraction_evidence']:.0%}; agents reading more than one feature somewhere: "
            f"{h['diagonal_fraction_reading_more'] or 0:.0%} of "
            f"{h['n'] - h['n_reading_one_feature_everywhere']}; true γ inside the identified interval "
            f"{h['true_gamma_in_identified_interval']:.0%}; "
            + ", ".join(f"{n}: r(λ) = {b['lambda_s_pearson_r']:.2f}" for n, b in h["by_heuristic"].items())
        )
    s = summary.get("subset_agents")
    if s:
        lines.append(
            f"subset agents: {s['n']}; subset confusion diagonal {s['diagonal_fraction']:.0%}, "
            f"subset size {s['size_diagonal_fraction']:.0%}; lapse r = "
            f"{s['parameters']['lapse']['pearson_r']:.3f}, bias = {s['parameters']['lapse']['bias']:+.4f}"
        )
    return "\n".join(lines)


def _write_recovery(out: Path, truth: dict, fits: dict, summary: dict, names: list[str]) -> list[Path]:
    written = []
    h_ids = [p for p, t in truth.items() if t["kind"] == "heuristic"]
    s_ids = [p for p, t in truth.items() if t["kind"] == "subset"]
    rows = []
    for pid in h_ids:
        t, f = truth[pid], fits[pid]
        h = next(x for x in f.heuristics if x.name == t["heuristic"])
        rows.append(
            [
                pid,
                t["heuristic"],
                t["level"],
                t["gamma"],
                t["lambda_s"],
                t["lapse"],
                h.gamma,
                *h.gamma_interval,
            ]
            + [h.lambda_s, h.lapse, t["features_used_true"], h.features_used_mean, f.best_heuristic]
            + [x.loglik for x in f.heuristics]
            + [t.get(k, "") for k in RT_COLUMNS]
        )
    written.append(
        write_csv(
            out / "recovery_heuristic.csv",
            ["participant", "heuristic", "level", "gamma_true", "lambda_true_s", "lapse_true", "gamma_fit"]
            + ["gamma_lo", "gamma_hi", "lambda_fit_s", "lapse_fit", "features_used_true", "features_used_fit"]
            + ["best_heuristic"]
            + [f"loglik_{n}" for n in names]
            + list(RT_COLUMNS),
            rows,
        )
    )
    srows = []
    for pid in s_ids:
        t, f = truth[pid], fits[pid]
        s = f.subsets[f.best_subset]
        srows.append(
            [
                pid,
                t["level"],
                t["subset"],
                t["n_features"],
                t["lapse"],
                "+".join(s.cues) or "(none)",
                s.n_features,
                s.posterior,
                s.lapse,
            ]
        )
    written.append(
        write_csv(
            out / "recovery_subset.csv",
            [
                "participant",
                "level",
                "subset_true",
                "n_features_true",
                "lapse_true",
                "subset_fit",
                "n_features_fit",
                "posterior",
                "lapse_fit",
            ],
            srows,
        )
    )
    written += recovery_figures(out, rows, summary)
    if summary.get("response_times"):
        written.append(rt_figure(out, [truth[p] for p in h_ids], summary["response_times"]))
    return written
