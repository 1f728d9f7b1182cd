"""The benchmark scripts follow the package's API: every name they import from ``sb3_iql`` exists, and every
attribute they read off such a name does too (a renamed or removed method fails here, not an hour into a run).

Benchmarks are not run by the tests (they print tables for docs/); this reads them as text.
"""

from __future__ import annotations

import ast
import importlib
from pathlib import Path

import pytest

BENCHMARKS = sorted((Path(__file__).resolve().parents[1] / "benchmarks").glob("*.py"))


def _imported_names(tree: ast.Module) -> dict[str, object]:
    names: dict[str, object] = {}
    for node in ast.walk(tree):
        if isinstance(node, ast.ImportFrom) and node.module and node.module.split(".")[0] == "sb3_iql":
            module = importlib.import_module(node.module)
            for alias in node.names:
                assert hasattr(module, alias.name), f"{node.module} has no {alias.name}"
                names[alias.asname or alias.name] = getattr(module, alias.name)
    return names


@pytest.mark.parametrize("script", BENCHMARKS, ids=lambda p: p.name)
def test_a_benchmark_reads_only_names_the_package_has(script: Path) -> None:
    tree = ast.parse(script.read_text(encoding="utf-8"))
    names = _imported_names(tree)
    missing = [
        f"{script.name}:{node.lineno}: {node.value.id}.{node.attr}"
        for node in ast.walk(tree)
        if isinstance(node, ast.Attribute) and isinstance(node.value, ast.Name) and node.value.id in names
        and not hasattr(names[node.value.id], node.attr)
    ]  # fmt: skip
    assert not missing, missing


def test_the_check_finds_a_removed_method(tmp_path: Path) -> None:
    tree = ast.parse("from sb3_iql.engine import LearnSettings\nLearnSettings.from_model(None)\n")
    names = _imported_names(tree)
    attrs = [n for n in ast.walk(tree) if isinstance(n, ast.Attribute)]
    assert [a.attr for a in attrs if not hasattr(names[a.value.id], a.attr)] == ["from_model"]  # type: ignore[attr-defined]
