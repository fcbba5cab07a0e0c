"""The step kinds' registry: the protocol's union, the runner's and the router's dispatch, and the page's
modules all come from it, one module per kind on each side."""

from __future__ import annotations

import re
from pathlib import Path

from pydantic import BaseModel

from app.study.protocol import STEP_KINDS, Protocol
from app.study.steps.base import In, literal_of
from app.study.steps.registry import ACTIONS, KINDS, PAGE_MODULES, RESERVED_PATHS, VIEW_MODELS

STATIC = Path(__file__).resolve().parents[4] / "static"


def test_each_kind_is_its_models_kind_and_the_protocol_union_is_the_registrys_in_its_order():
    assert list(KINDS) == [
        "consent",
        "instructions",
        "passive",
        "active_training",
        "active",
        "device",
        "attention",
        "debrief",
    ]
    assert tuple(KINDS) == STEP_KINDS
    for name, kind in KINDS.items():
        assert literal_of(kind.model, "kind") == name == kind.kind
        assert kind.model.__module__ == f"app.study.steps.{name}"  # one module per kind
    steps = Protocol.model_json_schema()["$defs"]
    assert {k.model.__name__ for k in KINDS.values()} <= set(steps)


def test_every_view_kind_has_its_page_module_and_every_page_module_a_view_kind():
    assert tuple(literal_of(m, "kind") for m in VIEW_MODELS) == PAGE_MODULES
    assert "done" in PAGE_MODULES and "consent" not in PAGE_MODULES  # consent is shown as instructions
    defined = {}
    for path in (STATIC / "js" / "steps").glob("*.js"):
        for name in re.findall(r"^\s*window\.STEPS\.(\w+) = ", path.read_text(encoding="utf-8"), re.M):
            defined[name] = path.stem
    assert defined == {name: name for name in PAGE_MODULES}


def test_the_page_dispatches_on_the_views_kind_only_through_the_modules():
    study_js = (STATIC / "js" / "study.js").read_text(encoding="utf-8")
    (render,) = re.findall(r"^async function render\(view\) \{\n(.*?)^\}", study_js, re.M | re.S)
    assert "window.STEPS[view.kind](view)" in render and "view.kind ===" not in render
    assert "<!--STEP MODULES-->" in (STATIC / "study.html").read_text(encoding="utf-8")


def test_each_action_has_a_path_of_its_own_and_its_request_model_refuses_unknown_fields():
    paths = [a.path for k in KINDS.values() for a in k.actions]
    assert sorted(paths) == sorted(ACTIONS) and len(set(paths)) == len(paths)
    assert not set(paths) & set(RESERVED_PATHS)
    assert set(ACTIONS) == {"passive/next", "passive/answer", "device", "attention", "debrief"}
    for action in ACTIONS.values():
        assert action.body is None or (
            issubclass(action.body, In) and action.body.model_config["extra"] == "forbid"
        )
        assert action.response is None or issubclass(action.response, BaseModel)
