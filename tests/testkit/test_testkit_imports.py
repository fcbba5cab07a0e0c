"""Who may import what around testkit (tests/test_layers.py keeps the shipped packages from importing it):
testkit never imports the tests, benchmarks or tools, and benchmarks/ and tools/ reach the project through
the installed packages only (no sys.path edits, no imports of tests/ or of one another)."""

from __future__ import annotations

import ast
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]
SCRIPTS = ("benchmarks", "tools")


def imported_tops(path: Path) -> list[tuple[int, str]]:
    """(line, top-level module) of every absolute import in the file."""
    out = []
    for node in ast.walk(ast.parse(path.read_text(encoding="utf-8"), filename=str(path))):
        if isinstance(node, ast.Import):
            out += [(node.lineno, a.name.split(".")[0]) for a in node.names]
        elif isinstance(node, ast.ImportFrom) and node.level == 0 and node.module:
            out.append((node.lineno, node.module.split(".")[0]))
    return out


def sys_path_uses(path: Path) -> list[int]:
    return [
        node.lineno
        for node in ast.walk(ast.parse(path.read_text(encoding="utf-8")))
        if isinstance(node, ast.Attribute)
        and node.attr == "path"
        and isinstance(node.value, ast.Name)
        and node.value.id == "sys"
    ]


def test_testkit_never_imports_tests_benchmarks_or_tools():
    bad = [
        f"{p.relative_to(ROOT)}:{line} imports {top}"
        for p in sorted((ROOT / "testkit").rglob("*.py"))
        for line, top in imported_tops(p)
        if top in {"tests", "benchmarks", "tools"}
    ]
    assert not bad, bad


@pytest.mark.parametrize("folder", SCRIPTS)
def test_scripts_import_installed_packages_only(folder):
    """A script run as `python benchmarks/x.py` has only its own folder on sys.path, one run as
    `python -m benchmarks.x` or imported by a test only the project's root: a sibling import works in
    one of the two ways, never in both, and tests/ is not installed."""
    scripts = sorted((ROOT / folder).glob("*.py"))
    siblings = {p.stem for p in scripts}
    assert scripts
    bad = []
    for p in scripts:
        bad += [f"{p.relative_to(ROOT)}:{line} uses sys.path" for line in sys_path_uses(p)]
        bad += [
            f"{p.relative_to(ROOT)}:{line} imports {top}"
            for line, top in imported_tops(p)
            if top in {"tests", "benchmarks", "tools"} | siblings
        ]
    assert not bad, bad
