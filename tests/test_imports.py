"""The package's layers, enforced: every module imports only its own layer and the layers below it.

The folders of ``sb3_iql/`` are the layers (README, Layout), lowest first in :data:`LAYERS`. Imports
inside functions count too (a lazy import still ties two modules together), and so does ``import a.b``
of a package, whose ``__init__`` runs first. No module imports the top-level ``sb3_iql``, the public
façade (only its own ``__init__`` re-exports); so env registration happens in ``envs/``, called once
by the façade, and no module triggers it by a side-effect import. Heavy dependencies load only where
used: a DQN user's callbacks do not load numba, and ``import sb3_iql`` loads neither matplotlib nor
rl_zoo3 nor dask.
"""

from __future__ import annotations

import ast
import subprocess
import sys
from pathlib import Path

import pytest

PACKAGE = Path(__file__).resolve().parents[1] / "sb3_iql"
TOP = PACKAGE.name

#: the layers, lowest first
LAYERS = [
    "utils",
    "grid",
    "engine",
    "paco",
    "changing",
    "envs",
    "common",
    "iql",
    "baselines",
    "experiments",
    "paper",
    "cli",
]


def _module(path: Path) -> str:
    parts = path.relative_to(PACKAGE.parent).with_suffix("").parts
    return ".".join(parts[:-1] if parts[-1] == "__init__" else parts)


def import_graph() -> dict[str, set[str]]:
    """Module -> the sb3_iql modules it imports (``sb3_iql`` itself included), from the source."""
    files = {_module(p): p for p in PACKAGE.rglob("*.py")}
    graph: dict[str, set[str]] = {m: set() for m in files}
    for mod, path in files.items():
        package = mod if path.name == "__init__.py" else mod.rpartition(".")[0]
        for node in ast.walk(ast.parse(path.read_text(encoding="utf-8"))):
            if isinstance(node, ast.Import):
                names = [a.name for a in node.names]
            elif isinstance(node, ast.ImportFrom):
                base = node.module or ""
                if node.level:
                    up = package.split(".")[: len(package.split(".")) - node.level + 1]
                    base = ".".join([*up, base] if base else up)
                names = [base] + [f"{base}.{a.name}" for a in node.names]
            else:
                continue
            for name in names:
                if name != TOP and not name.startswith(TOP + "."):
                    continue
                while name not in files:
                    name = name.rpartition(".")[0]
                if name != mod:
                    graph[mod].add(name)
    return graph


def layer_of(module: str) -> int:
    parts = module.split(".")
    assert len(parts) >= 2 and parts[1] in LAYERS, f"{module} is in no layer: add its folder to LAYERS"
    return LAYERS.index(parts[1])


def cycles(graph: dict[str, set[str]]) -> list[list[str]]:
    """Strongly connected components of more than one module (Tarjan, iterative)."""
    index: dict[str, int] = {}
    low: dict[str, int] = {}
    stack: list[str] = []
    on: set[str] = set()
    out: list[list[str]] = []
    for root in sorted(graph):
        if root in index:
            continue
        work = [(root, iter(sorted(graph[root])))]
        index[root] = low[root] = len(index)
        stack.append(root)
        on.add(root)
        while work:
            v, it = work[-1]
            w = next(it, None)
            if w is not None:
                if w not in index:
                    index[w] = low[w] = len(index)
                    stack.append(w)
                    on.add(w)
                    work.append((w, iter(sorted(graph[w]))))
                elif w in on:
                    low[v] = min(low[v], index[w])
                continue
            work.pop()
            if work:
                low[work[-1][0]] = min(low[work[-1][0]], low[v])
            if low[v] == index[v]:
                comp = []
                while True:
                    w = stack.pop()
                    on.discard(w)
                    comp.append(w)
                    if w == v:
                        break
                if len(comp) > 1:
                    out.append(sorted(comp))
    return out


def test_the_checker_finds_a_cycle() -> None:
    assert cycles({"a": {"b"}, "b": {"c"}, "c": {"a"}, "d": {"a"}}) == [["a", "b", "c"]]
    assert cycles({"a": {"b"}, "b": set()}) == []


def test_the_top_level_holds_only_the_facade_and_the_layers() -> None:
    files = sorted(p.name for p in PACKAGE.iterdir() if p.is_file() and p.suffix in (".py", ".typed"))
    assert files == ["__init__.py", "py.typed"]
    folders = sorted(p.name for p in PACKAGE.iterdir() if (p / "__init__.py").is_file())
    assert folders == sorted(LAYERS)
    for layer in LAYERS:
        doc = ast.get_docstring(ast.parse((PACKAGE / layer / "__init__.py").read_text(encoding="utf-8")))
        assert doc and f"Layer {LAYERS.index(layer) + 1} of {len(LAYERS)}" in doc, layer


def test_no_module_imports_a_higher_layer_or_the_facade() -> None:
    graph = import_graph()
    assert graph["sb3_iql.iql.many_seeds"] >= {"sb3_iql.engine", "sb3_iql.iql.learner"}  # the parser sees imports
    wrong = []
    for mod, deps in sorted(graph.items()):
        if mod == TOP:
            continue
        for dep in sorted(deps):
            if dep == TOP:
                wrong.append(f"{mod} imports the top-level package")
            elif layer_of(dep) > layer_of(mod):
                wrong.append(f"{mod} (layer {LAYERS[layer_of(mod)]}) imports {dep} (layer {LAYERS[layer_of(dep)]})")
    assert not wrong, "\n".join(wrong)


def test_no_import_cycles_the_top_level_package_included() -> None:
    assert cycles(import_graph()) == []


def _fresh(code: str) -> str:
    return subprocess.run(
        [sys.executable, "-c", code], check=True, capture_output=True, text=True, cwd=PACKAGE.parent
    ).stdout.strip()


def test_callbacks_do_not_load_numba() -> None:
    code = "import sys, sb3_iql.common.callbacks; print(sorted(m for m in ('numba',) if m in sys.modules))"
    assert _fresh(code) == "[]"


@pytest.mark.parametrize("module", ["sb3_iql", "sb3_iql.iql.uch", "sb3_iql.grid.maps", "sb3_iql.common.metrics"])
def test_light_imports_stay_light(module: str) -> None:
    heavy = ("matplotlib", "rl_zoo3", "dask", "numba", "torch")
    code = f"import sys, {module}; print(sorted(m for m in {heavy!r} if m in sys.modules))"
    assert _fresh(code) == "[]"


def test_import_time_of_the_package() -> None:
    code = "import time; t = time.perf_counter(); import sb3_iql; print(time.perf_counter() - t)"
    seconds = min(float(_fresh(code)) for _ in range(3))
    print(f"import sb3_iql: {seconds:.3f} s")
    assert seconds < 5.0


DOCUMENTED = [
    "sb3_iql:IQL",
    "sb3_iql:GridEnv",
    "sb3_iql:GridMap",
    "sb3_iql:PACOWarmStart",
    "sb3_iql:UCHRewardWrapper",
    "sb3_iql:shortest_path",
    "sb3_iql:cost_to_go",
    "sb3_iql:TabularQPolicy",
    "sb3_iql:register_envs",
    "sb3_iql:__version__",
    "sb3_iql.iql.many_seeds:run_batch",
    "sb3_iql.common.callbacks:StopTrainingOnConvergence",
    "sb3_iql.common.metrics:time_to_optimum",
    "sb3_iql.common.metrics:improvement_index",
    "sb3_iql.baselines:fiql",
    "sb3_iql.changing.changes:MapSchedule",
    "sb3_iql.changing.changes:MapChange",
    "sb3_iql.envs:GridVecEnv",
    "sb3_iql.cli.commands:main",
    "sb3_iql.cli.zoo:main",
]


@pytest.mark.parametrize("path", DOCUMENTED)
def test_every_documented_name_imports(path: str) -> None:
    from importlib import import_module

    module, _, name = path.rpartition(":")
    assert getattr(import_module(module), name) is not None


def test_the_module_paths_before_the_layout_still_import() -> None:
    """Zips saved by 0.2.0 pickle class paths such as ``sb3_iql.<old>.Convergence``."""
    from importlib import import_module

    from sb3_iql import _MOVED as moved

    assert len(moved) == 34 and "batch" in moved and "metrics" in moved
    for old, new in moved.items():
        sys.modules.pop(f"{TOP}.{old}", None)
        with pytest.warns(DeprecationWarning, match=rf"{TOP}\.{old} moved to {TOP}\.{new.replace('.', '[.]')}"):
            assert import_module(f"{TOP}.{old}") is import_module(f"{TOP}.{new}"), old


@pytest.mark.parametrize(
    ("package", "name"),
    [
        ("paco", "run_paco"), ("paco", "PACOParams"), ("grid", "GridMap"), ("grid", "shortest_path"),
        ("grid", "maze"), ("changing", "MapSchedule"), ("changing", "named_schedule"), ("common", "Convergence"),
        ("common", "StopTrainingOnConvergence"), ("engine", "train_table"), ("iql", "IQL"),
    ],
)  # fmt: skip
def test_packages_export_their_main_names(package: str, name: str) -> None:
    """``from sb3_iql.paco import run_paco`` (the documented path of 0.2.0) and each package's other main names;
    each package's ``__all__`` lists only names it has."""
    from importlib import import_module

    module = import_module(f"{TOP}.{package}")
    assert name in module.__all__ and getattr(module, name) is not None
    assert all(getattr(module, n) is not None for n in module.__all__)
