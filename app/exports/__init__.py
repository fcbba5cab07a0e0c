"""Exports: what the store holds, written as files for analysis. They read the store (`app.store`); the
store knows nothing of them.

| module | writes |
|---|---|
| `tables` | `export_csv`: one CSV file per table of the store (sessions, episodes, steps, decisions, |
|          | passive trials) |
| `study` | `export_study`: everything a study recorded, in one new folder: the tables, a Psych-DS |
|         | dataset, one JSON Lines log per episode and per passive session, and a manifest |
| `psychds` | the study export's Psych-DS dataset: data files, their columns, `dataset_description.json` |
| `jsonl` | the study export's episode and passive logs |
| `study_logs` | (writes nothing) a study's included participants' episode and passive logs, labelled by |
|              | participant, group and condition, from the store or an export folder: what a fit reads |

A session's own log as JSON Lines, byte for byte as stored or imported, is the store's
(`Store.export_jsonl`), and so is a session's passive log (`Store.passive_log`).
"""
