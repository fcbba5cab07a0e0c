"""What a finished fit job found, as tables for /admin's results page: pooled (per condition or level),
per participant, the model comparison, and every flag (what the data cannot tell) with its reason.

Read from the files the fit wrote (the CLI's JSON documents, `app.results.jobs`), nothing recomputed: a
table shows what the download holds. Values are formatted for reading (3 significant digits, a 95 %
interval in brackets, "n.i." where the fit nulled a value it does not identify); the JSON keeps them whole.
"""

from __future__ import annotations

import json
from collections.abc import Mapping, Sequence
from typing import Any

from app.results.fit_child import OUT_NAME

NOT_IDENTIFIED = "n.i."


def fmt(x: Any) -> str:
    if x is None:
        return "–"
    if isinstance(x, bool):
        return "yes" if x else "no"
    if isinstance(x, int):
        return str(x)
    if isinstance(x, float):
        return f"{x:.3g}"
    return str(x)


def with_interval(value: Any, interval: Sequence[Any] | None) -> str:
    text = fmt(value)
    if interval:
        text += f" [{fmt(interval[0])}, {fmt(interval[1])}]"
    return text


def table(title: str, columns: Sequence[str], rows: Sequence[Sequence[Any]]) -> dict[str, Any]:
    return {"title": title, "columns": list(columns), "rows": [[fmt(c) for c in r] for r in rows]}


def fit_summary(analysis: str, files: Mapping[str, str]) -> dict[str, Any]:
    """Tables, flags and notes of a fit's files; a file that does not parse is a ValueError naming it."""
    docs = {}
    for name, text in files.items():
        try:
            docs[name] = json.loads(text)
        except json.JSONDecodeError as exc:
            raise ValueError(f"{name}: not JSON ({exc})") from None
    main = docs.get(OUT_NAME)
    if main is None:
        raise ValueError(f"the fit wrote no {OUT_NAME} (it wrote: {', '.join(files) or 'nothing'})")
    summarise = {"money": _money, "lag": _lag, "fog": _fog, "passive": _passive, "robots": _robots}[analysis]
    out = summarise(main, docs)
    out["analysis"] = analysis
    out["files"] = sorted(files)
    # the parameter files among them: a robot each (`params_fit` of a /watch lane runs it)
    out["robots"] = [
        {"strategy": d["strategy"], "file": name}
        for name, d in sorted(docs.items(), key=lambda item: (item[0] != OUT_NAME, item[0]))
        if isinstance(d, dict) and isinstance(d.get("strategy"), str) and isinstance(d.get("params"), dict)
    ]
    skipped = (main.get("skipped") if isinstance(main.get("skipped"), dict) else None) or (
        docs.get("fit.report.json", {}).get("skipped")
    )
    if skipped and analysis == "robots":
        reasons = "; ".join(f"{n} {why}" for why, n in skipped.get("by_reason", {}).items())
        if reasons:
            out["notes"].append(
                f"{skipped['n_hunts'] - skipped['n_used']} of {skipped['n_hunts']} hunts left out: {reasons}"
            )
    elif skipped and skipped.get("n_skipped"):
        reasons = "; ".join(f"{n} {why}" for why, n in skipped.get("by_reason", {}).items())
        out["notes"].append(f"{skipped['n_skipped']} of {skipped['n_episodes']} hunts skipped: {reasons}")
    return out


def _flags(where: str, flags: Sequence[Mapping[str, Any]] | None) -> list[dict[str, str]]:
    return [
        {
            "where": where,
            "parameter": str(f.get("parameter", "")),
            "flag": str(f.get("flag") or f.get("code") or ""),
            "reason": str(f.get("reason") or f.get("message") or ""),
        }
        for f in flags or ()
    ]


def _participant_rows(doc: Mapping[str, Any], keys: Sequence[str]) -> list[list[Any]]:
    return [
        [p.get("participant"), p.get("group"), *(p.get(k) for k in keys)] for p in doc.get("participants", [])
    ]


# ------------------------------------------------------------------------------------------ money
def _money(doc: Mapping[str, Any], docs) -> dict[str, Any]:
    names = ("omega_B", "omega_D", "omega_J", "I_IG", "I_IC")
    rows, flags = [], []
    for condition, c in doc.get("conditions", {}).items():
        unidentified = {
            f["parameter"] for f in c.get("flags", []) if f.get("flag") in ("not-identified", "flat")
        }
        cells = [
            NOT_IDENTIFIED if n in unidentified else with_interval(c.get(n), c.get(f"{n}_ci95"))
            for n in names
        ]
        rows.append([condition, c.get("n_episodes"), c.get("n_decisions"), *cells, c.get("log_likelihood")])
        flags += _flags(condition, c.get("flags"))
    notes = [doc["identifiable"]] if doc.get("identifiable") else []
    if doc.get("params_refused"):
        notes.append(doc["params_refused"])
    return {
        "tables": [
            table(
                "pooled, per condition (95 % bootstrap interval over episodes)",
                ("condition", "hunts", "decisions", "ω_B [1/bit]", "ω_D [1/m]", "ω_J [1/feature]",
                 "I_IG [m/bit]", "I_IC [features/bit]", "ln L"),
                rows,
            ),
            table(
                "per participant",
                ("participant", "group", "hunts", "decisions"),
                _participant_rows(doc, ("n_episodes", "n_decisions")),
            ),
        ],
        "flags": flags,
        "notes": notes,
    }  # fmt: skip


# ------------------------------------------------------------------------------------------ lag
def _lag(doc: Mapping[str, Any], docs) -> dict[str, Any]:
    pooled, tests, flags = [], [], []
    for condition, c in doc.get("conditions", {}).items():
        pooled.append(
            [condition, c.get("episodes"), c.get("rows"), c.get("selected_lag"), c.get("selection"),
             c.get("last_significant_lag")]
        )  # fmt: skip
        for t in c.get("tests", []):
            tested = t.get("tested")
            tests.append(
                [condition, t.get("m"), t.get("G"), t.get("df"), t.get("p_value") if tested else "not tested",
                 t.get("p_holm") if tested else "–", t.get("rejected") if tested else "–"]
            )  # fmt: skip
        flags += _flags(condition, c.get("flags"))
    per = [
        [p.get("participant"), p.get("group"), p.get("n_episodes"),
         ", ".join(f"{k}: {v}" for k, v in (p.get("rows_by_condition") or {}).items())]
        for p in doc.get("participants", [])
    ]  # fmt: skip
    return {
        "tables": [
            table("pooled, per condition", ("condition", "hunts", "rows", "selected lag", "selection",
                                            "last significant lag"), pooled),
            table(f"model comparison: lag m+1 against m ({doc.get('correction', '')})",
                  ("condition", "m", "G", "df", "p", "p (Holm)", "rejected"), tests),
            table("per participant", ("participant", "group", "hunts", "rows by condition"), per),
        ],
        "flags": flags,
        "notes": [doc["null_hypothesis"]] if doc.get("null_hypothesis") else [],
    }  # fmt: skip


# ------------------------------------------------------------------------------------------ fog
def _fog(doc: Mapping[str, Any], docs) -> dict[str, Any]:
    report = docs.get("fit.report.json")
    if report is None:
        raise ValueError("the fog fit wrote no fit.report.json")
    a, f = report.get("adaptive_switch", {}), report.get("forward_explore", {})
    models = [
        ["adaptive-switch",
         f"K = {fmt(a.get('K'))}, b2/(b2+b3) = {fmt(a.get('b_ratio'))}, γ = {fmt(a.get('gamma'))}, "
         f"β = {fmt(a.get('beta'))}, lapse = {fmt(a.get('lapse'))}",
         a.get("loglik"), a.get("loglik_per_step"), a.get("n_free"), a.get("bic")],
        ["forward-explore",
         f"turn probability = {fmt(f.get('turn_probability'))}, lapse = {fmt(f.get('lapse'))}",
         f.get("loglik"), f.get("loglik_per_step"), f.get("n_free"), f.get("bic")],
    ]  # fmt: skip
    keys = ("n_episodes", "n_steps", "loglik_adaptive_switch", "loglik_forward_explore", "better")
    columns = ("hunts", "steps", "ln L adaptive-switch", "ln L forward-explore", "better")
    groups = [
        [g.get("group"), g.get("n_participants"), *(g.get(k) for k in keys)] for g in report.get("groups", [])
    ]
    notes = []
    if a.get("baseline_loglik_per_step") is not None:
        notes.append(
            f"the steps' own frequencies give ln L {fmt(a['baseline_loglik_per_step'])} a step: a model "
            "no better than that does not explain them"
        )
    return {
        "tables": [
            table(f"model comparison, pooled over {fmt(report.get('n_episodes'))} hunts under fog",
                  ("model", "parameters", "ln L", "ln L a step", "free parameters", "BIC"), models),
            table("per group", ("group", "participants", *columns), groups),
            table("per participant", ("participant", "group", *columns), _participant_rows(report, keys)),
        ],
        "flags": _flags("adaptive-switch", a.get("flags")) + _flags("forward-explore", f.get("flags")),
        "notes": notes,
    }  # fmt: skip


# ------------------------------------------------------------------------------------------ passive
def _lambda(h: Mapping[str, Any]) -> str:
    if "lambda_s" in (h.get("not_identified") or {}):
        return NOT_IDENTIFIED
    return with_interval(h.get("lambda_s"), h.get("lambda_interval_s"))


def _passive(doc: Mapping[str, Any], docs) -> dict[str, Any]:
    levels, flags = doc.get("levels", []), []
    names = sorted({n for lv in levels for n in lv.get("heuristics", {})})
    pooled = []
    for lv in levels:
        used = lv.get("participant_features_used") or {}
        pooled.append(
            [lv.get("level"), lv.get("deadline_ms"), lv.get("n_participants"), lv.get("n_answered"),
             f"{fmt(used.get('mean'))} ± {fmt(used.get('sd'))}",
             f"{lv.get('best_heuristic')} ({lv.get('best_heuristic_evidence')})",
             *(_lambda(lv["heuristics"][n]) if n in lv.get("heuristics", {}) else "–" for n in names)]
        )  # fmt: skip
        for n, h in lv.get("heuristics", {}).items():
            for parameter, reason in (h.get("not_identified") or {}).items():
                flags.append({"where": f"{lv.get('level')}: {n}", "parameter": parameter,
                              "flag": "not-identified", "reason": str(reason)})  # fmt: skip
    per = [
        [p.get("participant"), p.get("level"), p.get("n_answered"), p.get("n_timed_out"),
         ", ".join(map(str, (p.get("best_subset") or {}).get("cues", []))) or "none",
         f"{p.get('best_heuristic')} ({p.get('best_heuristic_evidence')})",
         *(_lambda(p["heuristics"][n]) if n in p.get("heuristics", {}) else "–" for n in names)]
        for p in doc.get("participants", [])
    ]  # fmt: skip
    tables = [
        table("pooled, per level (λ [interval of equal likelihood], s)",
              ("level", "deadline [ms]", "participants", "answered", "features used", "best heuristic",
               *(f"λ {n}" for n in names)), pooled),
        table("per participant × level", ("participant", "level", "answered", "timed out", "best cue subset",
                                          "best heuristic", *(f"λ {n}" for n in names)), per),
    ]  # fmt: skip
    rt, notes = doc.get("rt"), list(doc.get("notes", []))
    if rt:
        at = {p.get("deadline_ms"): p for p in rt.get("params", []) if isinstance(p, Mapping)}
        check = {g.get("deadline_ms"): g for g in rt.get("goodness", []) if isinstance(g, Mapping)}
        censored: dict[Any, int] = {}
        for p in rt.get("participants", []):
            censored[p.get("level")] = censored.get(p.get("level"), 0) + int(p.get("n_censored") or 0)
        rows = []
        for lv in rt.get("levels", []):
            p, g = at.get(lv.get("deadline_ms"), {}), check.get(lv.get("deadline_ms"), {})
            fit = None if g.get("ks_d") is None else f"D {g['ks_d']:.3f}" + (" poor" if g.get("poor") else "")
            rows.append([lv.get("level"), lv.get("best_heuristic"), p.get("t0_ms"), p.get("ms_per_feature"),
                         p.get("sd_ms"), censored.get(lv.get("level"), 0), fit])  # fmt: skip
        forms = ", ".join(f"{f.get('form')} AIC {f.get('aic', 0):.1f}" for f in rt.get("forms", []))
        tables.append(
            table(f"choices and response times (an assumption beyond the paper: see notes; form across "
                  f"deadlines: {rt.get('form')}" + (f"; {forms}" if forms else "") + ")",
                  ("level", "best heuristic", "t0 [ms]", "k [ms/feature]", "σ [ms]", "timed out (censored)",
                   "RT check (Kolmogorov–Smirnov)"), rows)
        )  # fmt: skip
        for f in rt.get("flags", []):
            flags.append({"where": "response times", **f})
        notes.append(rt.get("assumption", ""))
    return {"tables": tables, "flags": flags, "notes": [n for n in notes if n]}


# ------------------------------------------------------------------------------------------ robots
ROBOT_METRICS = (("N_v", "N_v"), ("correct", "correct"), ("D_m", "D [m]"), ("J", "J"), ("B_bits", "B [bit]"),
                 ("eta_v", "η_v [1/m]"), ("contact_s", "contact [s]"))  # fmt: skip


def _robots(doc: Mapping[str, Any], docs) -> dict[str, Any]:
    strategies = list(doc.get("strategies", []))
    pooled = []
    for family, f in doc.get("families", {}).items():
        pooled.append(
            [family, "participants", f.get("n_hunts"), *(f["person"].get(m) for m, _ in ROBOT_METRICS)]
        )
        for s in strategies:
            pooled.append([family, s, f.get("n_hunts"), *(f["robots"][s].get(m) for m, _ in ROBOT_METRICS)])

    def paired_cells(h: Mapping[str, Any]) -> list[Any]:
        return [
            v
            for m in ("N_v", "correct")
            for v in (h["person"].get(m), *(h["robots"][s].get(m) for s in strategies))
        ]

    per = [
        [h.get("participant"), h.get("group"), h.get("family"), h.get("episode"), *paired_cells(h)]
        for h in doc.get("hunts", [])
    ]
    paired = [f"{m} {who}" for m in ("N_v", "correct") for who in ("theirs", *strategies)]
    return {
        "tables": [
            table("per condition: the participants and each robot on the same worlds (means)",
                  ("condition", "who", "hunts", *(label for _, label in ROBOT_METRICS)), pooled),
            table("per participant's hunt: theirs beside each robot's on that world",
                  ("participant", "group", "condition", "episode", *paired), per),
        ],
        "flags": [],
        "notes": [
            "each robot ran with its default parameters on each hunt's world as it was: the logged scenario, "
            "condition, seed and the participant's start pose; η over paths under 2 m is left out of the "
            "means"
        ],
    }  # fmt: skip
