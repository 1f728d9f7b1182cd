"""`sb3-iql compare` / `plot` end to end: CSV, resume, dask = joblib, CLI errors."""

from __future__ import annotations

import csv
import json
from pathlib import Path

import numpy as np
import pytest

from sb3_iql.cli.commands import main
from sb3_iql.experiments import runner as ex
from sb3_iql.experiments.cells import cell_id
from sb3_iql.experiments.names import MAPS
from sb3_iql.experiments.plots import plot_all
from sb3_iql.experiments.store import TIMING, Store
from sb3_iql.grid.maps import read_scenarios

BUDGET = {"budget": dict.fromkeys(MAPS, 30_000), "deep_steps": 2000, "greedy_every": 1000}


def _rows(path: Path, drop: tuple[str, ...] = TIMING) -> list[dict[str, str]]:
    with open(path) as fh:
        rows = list(csv.DictReader(fh))
    return sorted(({k: v for k, v in r.items() if k not in drop} for r in rows), key=lambda r: r["key"])


def test_smoke_compare_and_plot(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    out = tmp_path / "results"
    argv = ["compare", "--maps", "S10,S20", "--seeds", "2", "--variants", "a,d", "--deep", "dqn"]
    argv += ["--deep-steps", "2000", "--deep-seeds", "1", "--timesteps", "200000", "--jobs", "2", "--out", str(out)]
    assert main(argv) == 0
    rows = _rows(out / "cells.csv")
    assert len(rows) == 2 * (2 + 2 + 1)
    assert {r["algo"] for r in rows} == {"iql", "dqn"}
    assert {r["map"] for r in rows} == {"S10", "S20"}
    for r in rows:
        assert r["algo"] == "dqn" or r["converged"] == "True"  # 30k steps suffice for a and d on S10/S20
        assert float(r["optimal_length"]) > 0
    dqn = [r for r in rows if r["algo"] == "dqn"]
    assert all(int(r["timesteps"]) <= 2000 for r in dqn)
    summary = json.loads((out / "summary.json").read_text())
    assert {(s["map"], s["label"]) for s in summary} >= {("S10", "d) IQL [euclidean]"), ("S20", "DQN")}
    d = next(s for s in summary if s["map"] == "S20" and s["variant"] == "d")
    assert d["J"] > 0  # IQL improves on Q-learning (eq. 9)
    md = (out / "summary.md").read_text()
    assert "### S10" in md and "J vs a" in md and "Deep hyperparameters" in md
    text = capsys.readouterr().out
    assert "S20" in text and "10 cells run" in text
    from sb3_iql.experiments.plots import plot_all

    pngs = plot_all(out, tmp_path / "fig")
    assert [p.name for p in pngs] == ["paths.png", "curves.png", "d_bars.png"]
    assert all(p.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n" for p in pngs)


def test_resume_loses_nothing_redoes_nothing(tmp_path: Path) -> None:
    cells = ex.make_cells(["S10"], 2, "abcd", ["euclidean", "manhattan"])
    assert len(cells) == 12
    store, n = ex.run_compare(cells, tmp_path, BUDGET, jobs=1, max_cells=5)  # an interrupted run
    assert n == 5
    first = {k: dict(v) for k, v in store.records.items()}
    assert set(first) <= {cell_id(c, BUDGET) for c in cells}
    with open(tmp_path / "cells.jsonl", "a") as fh:
        fh.write('{"key": "S10/iql/d/manhattan/1", "map": "S1')  # a line cut by a kill
    store, n = ex.run_compare(cells, tmp_path, BUDGET, jobs=2)
    assert n == 12 - 5  # the cut line's cell is redone, nothing else
    for key, rec in first.items():
        assert store.records[key] == rec  # nothing lost or rewritten
    lines = (tmp_path / "cells.jsonl").read_text().splitlines()
    assert lines[5] == '{"key": "S10/iql/d/manhattan/1", "map": "S1'  # kept, a line of its own, skipped
    keys = [json.loads(line)["key"] for i, line in enumerate(lines) if i != 5]
    assert sorted(keys) == sorted(c.key for c in cells)
    assert [r["key"] for r in _rows(tmp_path / "cells.csv")] == sorted(c.key for c in cells)
    _, n = ex.run_compare(cells, tmp_path, BUDGET, jobs=2)
    assert n == 0


def test_resume_after_killed_process(tmp_path: Path) -> None:
    import os
    import signal
    import subprocess
    import sys
    import time

    argv = [
        sys.executable,
        "-m",
        "sb3_iql.cli.commands",
        "compare",
        "--maps",
        "S10,S20",
        "--seeds",
        "4",
        "--variants",
        "a,b",
    ]
    argv += ["--timesteps", "200000", "--jobs", "1", "--out", str(tmp_path)]
    proc = subprocess.Popen(argv, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    jl = tmp_path / "cells.jsonl"
    deadline = time.monotonic() + 60
    while time.monotonic() < deadline and proc.poll() is None:
        if jl.exists() and len(jl.read_text().splitlines()) >= 3:
            break
        time.sleep(0.02)
    os.kill(proc.pid, signal.SIGKILL)
    proc.wait()
    before = Store(tmp_path, readonly=True).records
    assert 3 <= len(before) < 16, "the run was not interrupted"
    cells = ex.make_cells(["S10", "S20"], 4, "ab")
    store, n = ex.run_compare(cells, tmp_path, {"budget": dict.fromkeys(MAPS, 200_000)}, jobs=1)
    assert n == 16 - len(before)
    assert all(store.records[k] == v for k, v in before.items())
    assert len(_rows(tmp_path / "cells.csv")) == 16


def test_dask_local_cluster_matches_jobs_1(tmp_path: Path) -> None:
    distributed = pytest.importorskip("distributed")
    cells = ex.make_cells(["S10"], 2, "abcd", ["chebyshev"])
    ex.run_compare(cells, tmp_path / "local", BUDGET, jobs=1)
    with (
        distributed.LocalCluster(n_workers=2, threads_per_worker=1, processes=True, dashboard_address=None) as cluster,
        distributed.Client(cluster) as client,
    ):
        ex.run_compare(cells, tmp_path / "dask", BUDGET, scheduler=client)
    local, dask = _rows(tmp_path / "local" / "cells.csv"), _rows(tmp_path / "dask" / "cells.csv")
    assert len(local) == 8
    assert local == dask


@pytest.mark.parametrize(
    ("argv", "valid"),
    [
        (["--maps", "S10,S99"], "valid: S10, S20, S30"),
        (["--deep", "a2c"], "valid: dqn, ppo"),
        (["--variants", "e"], "valid: a, b, c, d"),
        (["--distances", "cosine"], "valid: euclidean, chebyshev, manhattan"),
    ],
)
def test_cli_errors_are_one_line(
    argv: list[str], valid: str, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    assert main(["compare", "--out", str(tmp_path), *argv]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and valid in err and "Traceback" not in err


def test_plot_without_results_is_an_error(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["plot", "--results", str(tmp_path), "--out", str(tmp_path / "f")]) == 2
    assert "no cells.jsonl" in capsys.readouterr().err


def test_map_files_in_compare_keys_summary_and_plot(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    from PIL import Image

    from sb3_iql.grid.maps import load_builtin_map

    s10 = load_builtin_map("S10")
    png = tmp_path / "maze.png"
    Image.fromarray(np.where(s10.grid == 1, 0, 255).astype(np.uint8)).save(png)
    scen = Path(__file__).parent / "data" / "movingai" / "empty-16-16-random-1.scen"
    out = tmp_path / "results"
    common = ["--seeds", "2", "--variants", "a,d", "--timesteps", "3000", "--jobs", "1", "--out", str(out)]
    start, goal = ",".join(map(str, s10.start)), ",".join(map(str, s10.goal))
    assert main(["compare", "--maps", "S10", "--map", str(png), "--start", start, "--goal", goal, *common]) == 0
    assert main(["compare", "--scen", str(scen), "--scen-index", "0,2", *common]) == 0  # the map next to the .scen
    capsys.readouterr()
    store = Store(out, readonly=True)
    assert {r["map"] for r in store.records.values()} == {"S10", "maze", "empty-16-16#0", "empty-16-16#2"}
    maze = [r for r in store.records.values() if r["map"] == "maze"]
    s10_rows = [r for r in store.records.values() if r["map"] == "S10"]
    assert [r["key"] for r in maze][:1] == ["maze/iql/a/-/0"]
    # the same obstacles, start and goal: the same settings id and the same deterministic results
    assert {r["settings_id"] for r in maze} == {r["settings_id"] for r in s10_rows}
    assert [r["timesteps"] for r in maze] == [r["timesteps"] for r in s10_rows]
    summary = json.loads((out / "summary.json").read_text())
    assert [s["map"] for s in summary] == ["empty-16-16#0", "empty-16-16#0", "empty-16-16#2", "empty-16-16#2"]
    first = read_scenarios(scen)[0]
    lengths = [r["optimal_length"] for r in store.records.values() if r["map"] == "empty-16-16#0"]
    assert lengths == pytest.approx([first["optimal_length"]] * 4, abs=1e-6)  # start and goal of row 0
    pngs = plot_all(out, tmp_path / "fig")  # the map files' maps come from the store (results/maps/)
    assert all(p.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n" for p in pngs)
    assert len(list((out / "maps").iterdir())) == 3  # S10 and maze.png are one map


def test_train_on_map_files(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    movingai = Path(__file__).parent / "data" / "movingai"
    argv = ["train", "--map", str(movingai / "empty-16-16.map"), "--scen", str(movingai / "empty-16-16-random-1.scen")]
    assert main([*argv, "--scen-index", "1", "--timesteps", "20000", "--no-progress", "--stop-on-convergence"]) == 0
    out = capsys.readouterr().out
    assert "iql on empty-16-16#1" in out and "15.8995" in out  # the scenario's optimal length
    npy = tmp_path / "grid.npy"
    np.save(npy, np.zeros((5, 6), dtype=np.uint8))
    assert (
        main(["train", "--map", str(npy), "--start", "0,0", "--goal", "4,5", "--timesteps", "3000", "--no-progress"])
        == 0
    )
    assert "greedy / optimal" in capsys.readouterr().out
