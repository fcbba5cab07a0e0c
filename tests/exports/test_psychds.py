"""The study export's `psychds/` folder (app/exports/psychds.py) against the Psych-DS 1.0.0 rules (an
excerpt of the public schema model, with its source, in `psychds_rules_1.0.0.json` beside this file),
checked by a validator written here from those rules. The validator is attacked too: each rule it checks
catches a dataset that breaks it.

Where the rules leave a reading open: `schemaVersion` is defined by `objects/metadata.yaml` as "the
version of the data specification that this dataset conforms to" and is how a validator picks its rules, so
it is required here and must name 1.0.0 (`compiled_metadata.yaml`'s own list names only name,
description and variableMeasured); the JSON-LD check asks for an `@context` naming schema.org (with or
without "www", http or https, a trailing slash or not), as the Psych-DS validators accept.
"""

from __future__ import annotations

import csv
import io
import json
import re
import shutil
from dataclasses import dataclass
from pathlib import Path

import pytest

from app.exports.study import export_study
from tests.exports.test_study import keyboard_logs, study  # noqa: F401 - fixtures

RULES = json.loads((Path(__file__).with_name("psychds_rules_1.0.0.json")).read_text(encoding="utf-8"))
_TYPES = {"string": str, "array": list}
_SCHEMA_ORG = re.compile(r"^https?://(www\.)?schema\.org/?$")


@dataclass(frozen=True)
class Issue:
    code: str
    level: str  # "error" | "warning"
    path: str
    detail: str


def _level(code: str) -> str:
    return RULES["errors"].get(code, "error")


def _read_json(path: Path, root: Path, issues: list[Issue]) -> object:
    rel = path.relative_to(root).as_posix()
    data = path.read_bytes()
    if not data:
        issues.append(Issue("EMPTY_FILE", _level("EMPTY_FILE"), rel, "empty file"))
        return None
    try:
        text = data.decode("utf-8")
    except UnicodeDecodeError as exc:
        issues.append(Issue("INVALID_JSON_ENCODING", _level("INVALID_JSON_ENCODING"), rel, str(exc)))
        return None
    try:
        return json.loads(text)
    except json.JSONDecodeError as exc:
        issues.append(Issue("JSON_INVALID", _level("JSON_INVALID"), rel, str(exc)))
        return None


def validate(root: Path) -> list[Issue]:
    """Every error and warning of the Psych-DS 1.0.0 rules excerpt for the dataset at `root`."""
    issues: list[Issue] = []

    def add(code: str, path: str, detail: str) -> None:
        issues.append(Issue(code, _level(code), path, detail))

    # core files and directories (rules/files/common/core.yaml)
    for name, rule in RULES["core"].items():
        if rule.get("directory"):
            if not (root / rule["path"].lstrip("/")).is_dir():
                issues.append(Issue(rule["code"], rule["level"], rule["path"], f"no {name}/ directory"))
            continue
        if not any((root / (rule["stem"] + ext)).is_file() for ext in rule["extensions"]):
            issues.append(Issue(rule["code"], rule["level"], "/", f"no {rule['stem']}{rule['extensions']}"))

    description = {}
    if (root / "dataset_description.json").is_file():
        loaded = _read_json(root / "dataset_description.json", root, issues)
        if isinstance(loaded, dict):
            description = loaded
        elif loaded is not None:
            add("JSON_INVALID", "dataset_description.json", "not a JSON object")

    # the data files (rules/files/tabular_data/data.yaml, rules/csv_data.yaml)
    rule = RULES["datafile"]
    regex = re.compile(rule["fileRegex"])
    data_dir = root / rule["baseDir"]
    datafiles = sorted(p for p in data_dir.rglob("*") if p.is_file()) if data_dir.is_dir() else []
    csvs = []
    for path in datafiles:
        rel = path.relative_to(root).as_posix()
        if path.name.endswith(".json"):  # sidecar or directory metadata: must be valid JSON
            _read_json(path, root, issues)
            continue
        stem, _, ext = path.name.partition(".")
        if stem.endswith("_" + rule["suffix"]) and "." + ext not in rule["extensions"]:
            add("EXTENSION_MISMATCH", rel, f"{path.name}: a _data file must be one of {rule['extensions']}")
            continue
        if not regex.fullmatch(path.name):
            add("KEYWORD_FORMATTING_ERROR", rel, f"{path.name} does not match {rule['fileRegex']}")
            continue
        for pair in path.name.removesuffix("_data.csv").split("_"):
            keyword = pair.split("-", 1)[0]
            if keyword not in RULES["keywords"]:
                code = (
                    "UNOFFICIAL_KEYWORD_WARNING"
                    if rule["nonCanonicalKeywordsAllowed"]
                    else "UNOFFICIAL_KEYWORD_ERROR"
                )
                add(code, rel, f"keyword {keyword!r} is not one of {RULES['keywords']}")
        csvs.append(path)
    if not csvs:
        add(rule["code"], "/data", "no valid csv data file under data/")

    # the compiled metadata of each data file (rules/compiled_metadata.yaml); with no sidecar or directory
    # metadata written, that is dataset_description.json for every file
    meta = RULES["compiled_metadata"]
    for field, need in meta["fields"].items():
        if field not in description:
            add(
                "JSON_KEY_REQUIRED" if need == "required" else "JSON_KEY_RECOMMENDED",
                "dataset_description.json",
                field,
            )
    if "schemaVersion" not in description:
        add("JSON_KEY_REQUIRED", "dataset_description.json", "schemaVersion")
    elif not str(description["schemaVersion"]).endswith("1.0.0"):
        add(
            "JSON_KEY_REQUIRED", "dataset_description.json", f"schemaVersion {description['schemaVersion']!r}"
        )
    for field, kind in RULES["metadata_types"].items():
        if field in description and not isinstance(description[field], _TYPES[kind]):
            add("JSON_SCHEMA_VALIDATION_ERROR", "dataset_description.json", f"{field} must be a {kind}")
    if meta["jsonld"]:
        context = description.get("@context")
        contexts = context if isinstance(context, list) else [context]
        if not any(isinstance(c, str) and _SCHEMA_ORG.match(c) for c in contexts):
            add("UNKNOWN_NAMESPACE", "dataset_description.json", f"@context {context!r} is not schema.org")
        kind = description.get("@type", description.get("type"))
        if kind is None:
            add("MISSING_DATASET_TYPE", "dataset_description.json", "no @type")
        elif kind != "Dataset":
            add("INCORRECT_DATASET_TYPE", "dataset_description.json", f"@type {kind!r}")
    names: set[str] = set()
    for i, variable in enumerate(description.get("variableMeasured") or []):
        if isinstance(variable, str):
            names.add(variable)
        elif isinstance(variable, dict) and isinstance(variable.get("name"), str):
            names.add(variable["name"])
            if meta["variableMeasured_obeys_schemaOrg"] and variable.get("@type") != "PropertyValue":
                add(
                    "OBJECT_TYPE_MISSING",
                    "dataset_description.json",
                    f"variableMeasured.{i} has no PropertyValue @type",
                )
        else:
            add("JSON_SCHEMA_VALIDATION_ERROR", "dataset_description.json", f"variableMeasured.{i}: no name")

    for path in csvs:
        rel = path.relative_to(root).as_posix()
        data = path.read_bytes()
        if not data:
            add("EMPTY_FILE", rel, "empty file")
            continue
        try:
            rows = list(csv.reader(io.StringIO(data.decode("utf-8"), newline="")))
        except UnicodeDecodeError as exc:
            add("FILE_READ", rel, f"not UTF-8: {exc}")
            continue
        header = rows[0] if rows else []
        if not header or not all(header):
            add("NO_HEADER", rel, "no header row naming every column")
            continue
        if any(len(row) != len(header) for row in rows[1:]):
            add("HEADER_ROW_MISMATCH", rel, "a row's column count differs from the header's")
        if "row_id" in header:
            ids = [row[header.index("row_id")] for row in rows[1:]]
            if len(ids) != len(set(ids)):
                add("ROWID_VALUES_NOT_UNIQUE", rel, "row_id repeats")
        if meta["contains_all_columns"]:
            missing = [c for c in header if c not in names]
            if missing:
                add("CSV_COLUMN_MISSING", rel, f"columns not in variableMeasured: {missing}")
    return issues


def test_the_study_export_is_a_valid_psychds_1_0_0_dataset(store, study, tmp_path):  # noqa: F811
    export_study(store, study["id"], tmp_path / "x")
    root = tmp_path / "x" / "psychds"
    issues = validate(root)
    # the rules' recommended fields the store cannot know (author, licence, funder, ...) stay warnings
    unknowable = {"author", "citation", "license", "funder", "url", "privacyPolicy"}
    assert [i for i in issues if i.level == "error"] == []
    assert {i.detail for i in issues if i.level == "warning"} <= unknowable, issues
    description = json.loads((root / "dataset_description.json").read_text(encoding="utf-8"))
    assert description["schemaVersion"] == "Psych-DS 1.0.0"


def _broken(root: Path, tmp_path: Path, name: str) -> Path:
    copy = tmp_path / name
    shutil.copytree(root, copy)
    return copy


def _edit_description(root: Path, change) -> None:
    path = root / "dataset_description.json"
    description = json.loads(path.read_text(encoding="utf-8"))
    change(description)
    path.write_text(json.dumps(description), encoding="utf-8")


@pytest.mark.parametrize(
    ("breakage", "code"),
    [
        (lambda r: _edit_description(r, lambda d: d.pop("schemaVersion")), "JSON_KEY_REQUIRED"),
        (lambda r: _edit_description(r, lambda d: d.pop("name")), "JSON_KEY_REQUIRED"),
        (
            lambda r: _edit_description(r, lambda d: d.update({"@type": "CreativeWork"})),
            "INCORRECT_DATASET_TYPE",
        ),
        (lambda r: _edit_description(r, lambda d: d.pop("@type")), "MISSING_DATASET_TYPE"),
        (lambda r: _edit_description(r, lambda d: d["variableMeasured"].pop()), "CSV_COLUMN_MISSING"),
        (
            lambda r: _edit_description(r, lambda d: d.update({"variableMeasured": "k"})),
            "JSON_SCHEMA_VALIDATION_ERROR",
        ),
        (lambda r: (r / "dataset_description.json").write_text("{", encoding="utf-8"), "JSON_INVALID"),
        (lambda r: (r / "dataset_description.json").unlink(), "MISSING_DATASET_DESCRIPTION"),
        (lambda r: (r / "README.md").unlink(), "MISSING_README_DOC"),
        (lambda r: shutil.rmtree(r / "data"), "MISSING_DATA_DIRECTORY"),
        (
            lambda r: next((r / "data").iterdir()).rename(r / "data" / "Study-a_data.csv"),
            "KEYWORD_FORMATTING_ERROR",
        ),
        (
            lambda r: next((r / "data").iterdir()).rename(r / "data" / "lab-a_data.csv"),
            "UNOFFICIAL_KEYWORD_WARNING",
        ),
        (
            lambda r: (r / "data" / "study-a_data.csv").write_text("a,b\n1\n", encoding="utf-8"),
            "HEADER_ROW_MISMATCH",
        ),
        (lambda r: (r / "data" / "study-b_data.csv").write_text("", encoding="utf-8"), "EMPTY_FILE"),
    ],
)
def test_the_validator_catches_each_rule_broken(store, study, tmp_path, breakage, code):  # noqa: F811
    export_study(store, study["id"], tmp_path / "x")
    root = _broken(tmp_path / "x" / "psychds", tmp_path, "broken")
    assert code not in {i.code for i in validate(root)}
    breakage(root)
    assert code in {i.code for i in validate(root)}
