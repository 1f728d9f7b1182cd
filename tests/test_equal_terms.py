"""`compare --exploration`: every method under one ε schedule, recorded in the cells' ids; no J for QMABC."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from sb3_iql import IQL
from sb3_iql.baselines import baseline_kwargs
from sb3_iql.cli.commands import main
from sb3_iql.experiments.cells import Cell, cell_id
from sb3_iql.experiments.runner import exploration_kwargs
from sb3_iql.iql.variants import variant_kwargs


def test_exploration_enters_tabular_ids_only_and_native_is_the_default() -> None:
    iql, deep = Cell("S10", "iql", "d", "euclidean", 0), Cell("S10", "dqn", seed=0)
    ids = {e: cell_id(iql, {"exploration": e}) for e in ("native", "zero", "decay")}
    assert len(set(ids.values())) == 3
    assert ids["native"] == cell_id(iql, {})
    assert cell_id(deep, {"exploration": "zero"}) == cell_id(deep, {})


@pytest.mark.parametrize("name", ["dfql", "fiql", "ppql"])
def test_zero_and_decay_give_every_method_the_same_schedule(name: str) -> None:
    for exploration, eps, decay in (("zero", 0.0, None), ("decay", 0.5, 0.99)):  # no preset: None = no decay
        for kw in (baseline_kwargs(name), variant_kwargs("d")):
            model = IQL("GridS10-v0", **{**kw, **exploration_kwargs(exploration)})
            assert (model.exploration_initial_eps, model.exploration_decay) == (eps, decay), (name, exploration)
    assert IQL("GridS10-v0", **baseline_kwargs(name)).exploration_initial_eps == 0.5  # native: its own
    assert IQL("GridS10-v0").exploration_initial_eps == 0.0
    with pytest.raises(ValueError, match="unknown exploration 'greedy'"):
        exploration_kwargs("greedy")


def test_compare_with_epsilon_zero_for_all_and_no_j_for_qmabc(tmp_path: Path) -> None:
    out = tmp_path / "r"
    argv = ["compare", "--maps", "S10", "--seeds", "1", "--variants", "a,d", "--baselines", "dfql,qmabc"]
    argv += ["--exploration", "zero", "--timesteps", "100000", "--jobs", "1", "--out", str(out)]
    assert main(argv) == 0
    rows = json.loads((out / "summary.json").read_text())
    by = {r["algo"] if r["algo"] != "iql" else r["variant"]: r for r in rows}
    assert all(r["converged"] == 1 for r in rows)
    assert by["qmabc"]["J"] != by["qmabc"]["J"]  # nan: colony iterations are not episodes
    assert by["dfql"]["J"] == by["dfql"]["J"]
    md = (out / "summary.md").read_text()
    assert "ε = 0 for every method" in md and "QMABC's d and η count colony iterations" in md
    cells = [json.loads(line) for line in (out / "cells.jsonl").read_text().splitlines() if line.strip()]
    assert {c["settings"].get("exploration") for c in cells} == {"zero"}
