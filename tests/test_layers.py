"""The layers of docs/architecture.md, "Layers": `app → strategies → sim`, never upward, and no shipped code
imports the harness, the tests, the benchmarks or the tools (a clone's served app has none of them)."""

import ast
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
NEVER = {"tests", "testkit", "benchmarks", "tools"}
FORBIDDEN = {"sim": {"strategies", "app"} | NEVER, "strategies": {"app"} | NEVER, "app": NEVER}


def imported_tops(path: Path) -> list[tuple[int, str]]:
    """(line, top-level package) of every absolute import in the file, lazy ones inside functions too."""
    found = []
    for node in ast.walk(ast.parse(path.read_text(encoding="utf-8"))):
        if isinstance(node, ast.Import):
            found += [(node.lineno, alias.name.split(".")[0]) for alias in node.names]
        elif isinstance(node, ast.ImportFrom) and node.module and node.level == 0:
            found.append((node.lineno, node.module.split(".")[0]))
    return found


@pytest.mark.parametrize("layer", sorted(FORBIDDEN))
def test_no_import_runs_up_or_into_the_harness(layer):
    files = sorted((ROOT / layer).rglob("*.py"))
    assert files, f"no Python files under {layer}/"
    upward = [
        f"{path.relative_to(ROOT)}:{line} imports {top}"
        for path in files
        for line, top in imported_tops(path)
        if top in FORBIDDEN[layer]
    ]
    assert upward == []


def test_the_scan_sees_lazy_imports(tmp_path):
    path = tmp_path / "m.py"
    path.write_text("def f():\n    from app.web import factory\n    import tests.x\n")
    assert imported_tops(path) == [(2, "app"), (3, "tests")]
