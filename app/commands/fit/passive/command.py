"""`treasurehunt fit passive` and `fit recover passive`: their options and the fit's run; the fitting itself
is `strategies.fit.passive`.

    treasurehunt fit passive LOGS... --out fit.json [--figures DIR] [--include-training]
    treasurehunt fit recover passive --agents N --seed S --out DIR [--gamma-min G] [--lapse-max E]

`fit passive` reads passive logs (`sim.passive_log`, through `app.commands.fit.logs.load_passive_logs`) and
writes one JSON document (schema ``treasurehunt.fit.passive/1``, below); with --figures also
enumeration.csv (every participant × level × cue subset), enumeration_levels.csv (one subset for all
participants of a level), heuristics.csv (participant × level × heuristic), levels.csv (pooled per
level), profile.csv (the pooled profile likelihood over the γ grid) and features_used.png (the paper's
figure), enumeration.png and profile.png.

The document: ``levels`` (per pressure level: participants' features used, the most probable subsets, and per
heuristic the λ shared by the level with its identified and 95 % intervals, likelihood, BIC, features used,
and ``params``: the keyword arguments that build the fitted heuristic, ``strategies.passive.<estimator>
(**params)``; no registered episode strategy takes λ, so this is the heuristics' own parameter format),
``participants`` (the same per participant × level, with the best subset), ``skipped`` (groups with no
answered trial), and ``notes`` (what the data do not identify). An interval's upper end is null when it is
unbounded (λ → ∞). A value resting on a parameter the data do not identify (a λ whose profile is flat over
the whole γ grid; ε when every trial is a tie) is null, and ``not_identified`` says why. ``rt`` (unless
--no-rt, and when the logs carry response times or timeouts): the joint fit of choices and response times
(`strategies.fit.passive.rt`), beside the choice-only fit. It assumes, beyond the paper, RT = t0 + k ·
(features the heuristic reads) + Normal(0, σ²), censored at the deadline, with t0, k, σ shared by all
participants of a deadline and, across deadlines, in the form of least AIC (`--rt-form`): one set for all
(`shared`), one set scaled by the deadline (`scaled`), or one per deadline (`per_deadline`); ``rt.forms``
gives each form's ln L and AIC, ``rt.goodness`` each deadline's observed and predicted response-time
deciles with the Kolmogorov–Smirnov distance, ``poor`` when above the 1 % critical value.

Trials are counted once per participant and trial id (a log given twice, a repeated row); a trial with a
phase other than training/test, a deadline that is not > 0, or a response on a timed-out or interrupted
trial is refused with ``file:line: ...``.

`fit recover passive` draws N heuristic agents (ProbGain, LogOdds, InfoFree in turn; level none, moderate,
intense in turn; γ ~ U(gamma_min, 1), λ = -t_T ln γ; lapse ~ U(0, lapse_max)) and N cue-subset agents (the
2^n subsets in turn, lapse ~ U(0, lapse_max)), answers `strategies.stimuli.generate_trials` with them,
writes each as a passive log into DIR/logs, reads them back through the same reader as `fit passive`,
fits, and writes recovery_heuristic.csv, recovery_subset.csv, recovery.json (Pearson r, bias, RMSE,
confusion matrices) and recovery_*.png.

Here: the options and `fit passive`'s run, with its console summary. The JSON document is `document`, the CSV
tables `tables`, the figures `figures`, `fit recover passive` `recovery`.
"""

from __future__ import annotations

import argparse
import json

from app.commands.fit.passive.document import RT_ASSUMPTION, document
from app.commands.fit.progress import FitProgress
from app.commands.options import cue_validities, positive_int, positive_ints

HEURISTIC_NAMES = (
    "ProbGain",
    "LogOdds",
    "InfoFree",
)  # strategies.fit.passive.HEURISTICS, without importing it


def add_rt_form_argument(parser: argparse.ArgumentParser) -> None:
    parser.add_argument(
        "--rt-form",
        choices=("auto", "shared", "scaled", "per_deadline"),
        default="auto",
        help="how t0, k, σ go across deadlines: one set (shared), one scaled by the deadline, one per "
        "deadline, or the form of least AIC (auto, the default)",
    )


def add_fit_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument(
        "--no-rt",
        action="store_true",
        help="skip the joint fit of choices and response times (the `rt` block). " + RT_ASSUMPTION,
    )
    add_rt_form_argument(parser)
    parser.add_argument(
        "--merge",
        action="store_true",
        help="fit logs of one participant id from different sessions as one participant (default: refused)",
    )
    parser.add_argument(
        "--include-training",
        action="store_true",
        help="also fit the training phase (default: test trials only; training trials are grouped by "
        "their own deadline)",
    )


def add_recover_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument(
        "--gamma-min", type=float, default=0.2, help="heuristic agents' γ ~ U(gamma_min, 1) (default 0.2)"
    )
    parser.add_argument(
        "--lapse-max", type=float, default=0.2, help="agents' lapse rate ~ U(0, lapse_max) (default 0.2)"
    )
    parser.add_argument(
        "--no-rt", action="store_true", help="simulate choices only (no response times, no timeouts)"
    )
    parser.add_argument(
        "--rt-t0-ms", type=float, default=250.0, help="simulated t0 [ms] (default 250). " + RT_ASSUMPTION
    )
    parser.add_argument(
        "--rt-ms-per-feature", type=float, default=60.0, help="simulated k [ms per feature read] (default 60)"
    )
    parser.add_argument("--rt-sd-ms", type=float, default=40.0, help="simulated σ [ms] (default 40)")
    add_rt_form_argument(parser)
    parser.add_argument(
        "--rt-noise",
        choices=("additive", "scaled-lognormal"),
        default="additive",
        help="simulated response times: the fit's own model (additive Normal noise, the same t0, k, σ at "
        "every deadline; default), or scaled-lognormal: (t0 + k·n)·T/2000 ms times lognormal noise of "
        "log-sd σ/(t0 + k) — people who answer faster, in proportion, under a shorter deadline",
    )
    parser.add_argument(
        "--validities",
        type=cue_validities,
        default=None,
        help="comma-separated cue validities of the simulated task, one per cue (default: "
        "strategies.stimuli's 0.8,0.7,0.6,0.55); identifiability depends on them",
    )
    parser.add_argument(
        "--test-trials",
        type=positive_int,
        default=120,
        help="test trials per block of each agent (default 120, the paper's; with --test-blocks 2: 240)",
    )
    parser.add_argument(
        "--test-blocks", type=positive_int, default=2, help="test blocks of each agent (default 2)"
    )
    parser.add_argument(
        "--deadlines-ms",
        type=positive_ints,
        default=None,
        metavar="MS,MS...",
        help="the test deadline of each group, agents spread over them in turn (default 2000,750,500: the "
        "paper's none, moderate, intense)",
    )


def run_fit(args: argparse.Namespace) -> int:
    from app.commands.fit.logs import load_passive_logs
    from app.commands.fit.passive.figures import fit_figures
    from app.commands.fit.passive.tables import write_tables
    from strategies.fit.passive import fit_passive

    labels = getattr(args, "labels", {})
    progress = FitProgress.of(args)
    logs = load_passive_logs(args.logs, labels, progress)
    result = fit_passive(
        logs,
        include_training=args.include_training,
        each=lambda groups: progress.over(
            groups := list(groups), "fit passive", "group", [g.participant for g in groups]
        ),
        response_times=not args.no_rt,
        merge=args.merge,
        rt_form=None if args.rt_form == "auto" else args.rt_form,
    )
    # a study's logs are temporary files (study:ID) or the export's: name them by whose they are
    names = [f"study {labels[p].study}: {labels[p].describe()}" if p in labels else str(p) for p in args.logs]
    doc = document(result, names) | {"studies": list(getattr(args, "sources", []))}
    args.out.parent.mkdir(parents=True, exist_ok=True)
    args.out.write_text(json.dumps(doc, indent=1, allow_nan=False) + "\n", encoding="utf-8")
    written = [args.out]
    if args.figures is not None:
        written += write_tables(result, args.figures)
        written += fit_figures(result, args.figures)
    print(format_levels(result))
    for path in written:
        print(f"wrote {path}")
    return 0


def format_levels(result) -> str:
    lines = [
        f"{'level':<12} {'n':>3} {'participant':>13}  "
        + "  ".join(f"{name + ' features [range] (λ s)':>36}" for name in HEURISTIC_NAMES)
        + "  best"
    ]
    for lv in result.levels:
        cells = []
        for h in lv.heuristics:
            lam = "n.i." if "lambda_s" in h.not_identified else f"{h.lambda_s:.3g}"
            lo, hi = h.features_used_interval
            cell = f"{h.features_used_mean:4.2f}±{h.features_used_sd:4.2f} [{lo:4.2f}-{hi:4.2f}] ({lam:>6})"
            cells.append(cell.rjust(36))
        part = f"{lv.participant_features_mean:.2f}±{lv.participant_features_sd:.2f}"
        lines.append(
            f"{lv.level:<12} {len(lv.participants):>3} {part:>13}  "
            + "  ".join(cells)
            + f"  {lv.best_heuristic} (evidence: {lv.best_heuristic_evidence})"
        )
    if result.skipped:
        lines.append(f"skipped {len(result.skipped)} participant × level group(s) with no answered trial")
    if result.rt is not None:
        rt = result.rt
        aic = ", ".join(f"{f.form} {f.aic:.1f}" for f in rt.forms)
        lines.append(
            f"choices + response times (assumes RT = t0 + k·features read + noise; form across deadlines: "
            f"{rt.form}" + (f", by AIC: {aic}" if len(rt.forms) > 1 else "") + ")"
        )
        goodness = {g.deadline_ms: g for g in rt.goodness}
        for lv in rt.levels:
            p = rt.params_at(lv.deadline_ms)
            cells = ", ".join(
                f"{h.name} λ = " + ("n.i." if "lambda_s" in h.not_identified else f"{h.lambda_s:.3g} s")
                for h in lv.heuristics
            )
            g = goodness.get(lv.deadline_ms)
            fit = "" if g is None or not g.n else f"; KS D = {g.ks_d:.3f}" + (" POOR FIT" if g.poor else "")
            lines.append(
                f"  {lv.level:<12} t0 = {p.t0_ms:.0f} ms, k = {p.ms_per_feature:.1f} ms/feature, "
                f"σ = {p.sd_ms:.0f} ms{fit}; {cells}; best {lv.best_heuristic}"
            )
    duplicates = sum(f.n_duplicates for f in result.groups) + sum(s.n_duplicates for s in result.skipped)
    if duplicates:
        lines.append(f"{duplicates} repeated trial(s) (same participant and trial id) counted once")
    if any("lambda_s" in h.not_identified for lv in result.levels for h in lv.heuristics):
        lines.append("n.i.: λ not identified (flat likelihood over the whole γ grid): null in the output")
    return "\n".join(lines)
