"""Scenario suites (sb3_iql.experiments.suite, ``sb3-iql suite``): rows that agree with single-query ``train``
runs, bad scenario rows, the selection, a loaded model of another map, and resume after SIGKILL with real
processes."""

from __future__ import annotations

import csv
import json
import random
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from sb3_iql import IQL
from sb3_iql.cli.commands import main
from sb3_iql.common.callbacks import greedy_rollout
from sb3_iql.engine.sweeping import UNKNOWN
from sb3_iql.envs import GridEnv, as_grid_env
from sb3_iql.experiments.suite import Learner, load_suite, run_suite, suite_rows
from sb3_iql.experiments.suite.records import RESULTS, SUITE_JSONL, TIMING, row_problem
from sb3_iql.experiments.suite.run import greedy_length, make_row
from sb3_iql.grid.maps import read_movingai_grid

CLI = [sys.executable, "-m", "sb3_iql.cli.commands"]
MOVINGAI_DIR = Path(__file__).parent / "data" / "movingai"
SCEN10 = MOVINGAI_DIR / "random-32-32-10-random-1.scen"
SCEN20 = MOVINGAI_DIR / "random-32-32-20-random-1.scen"
EMPTY = MOVINGAI_DIR / "empty-16-16.map"


def _jsonl(out: Path) -> list[dict]:
    return [json.loads(line) for line in (out / SUITE_JSONL).read_bytes().splitlines() if line.strip()]


def _without_timing(row: dict) -> dict:
    return {k: v for k, v in row.items() if k not in TIMING}


# ---------------------------------------------------------------------------------------------- agreement
def test_fresh_rows_agree_with_single_query_train_runs(tmp_path: Path, capsys: pytest.CaptureFixture) -> None:
    rows_k = [0, 7, 120]
    suite = load_suite(scen=SCEN10, indices=rows_k)
    learner = Learner(seed=3, timesteps=50_000)
    store = run_suite(suite, learner, tmp_path / "out", modes=("fresh",))
    rows = suite_rows(suite, learner, store, "fresh")
    assert [r["query"] for r in rows] == rows_k and all(r["ok"] for r in rows)
    for row in rows:
        k, save = row["query"], tmp_path / f"train{row['query']}.zip"
        argv = ["train", "--scen", str(SCEN10), "--scen-index", str(k), "--variant", "default", "--seed", "3"]
        assert main([*argv, "--timesteps", "50000", "--stop-on-convergence", "--no-progress", "--save", str(save)]) == 0
        model = IQL.load(save)
        assert model.num_timesteps == row["env_steps"]
        assert model.planning_backups == row["backups"] and model.planning_expansions == row["expansions"]
        assert f"{row['greedy_length']:.4f}" in capsys.readouterr().out  # train's table: greedy path length
        assert abs(row["greedy_length"] - row["scen_optimal"]) <= 1e-4


def test_carried_and_fresh_rows_end_optimal_and_carried_needs_fewer_steps(tmp_path: Path) -> None:
    suite = load_suite(scen=SCEN20, indices=list(range(40)))
    store = run_suite(suite, Learner(), tmp_path, modes=("carried", "fresh"))
    carried, fresh = (suite_rows(suite, Learner(), store, m) for m in ("carried", "fresh"))
    assert len(carried) == len(fresh) == 40 and all(r["ok"] for r in carried + fresh)
    assert carried[0]["env_steps"] == fresh[0]["env_steps"]  # the first query: the same learner
    assert sum(r["env_steps"] for r in carried[20:]) < sum(r["env_steps"] for r in fresh[20:])
    assert all(row_problem(r) is None for r in carried + fresh)


# ---------------------------------------------------------------------------------------------- bad rows
def _bad_suite(tmp_path: Path) -> tuple[Path, Path]:
    """A 16×16 map with a walled-in cell (row 1, col 1) and a .scen of good and bad rows."""
    rows = ["." * 16 for _ in range(16)]
    grid = [list(r) for r in rows]
    for r, c in [(0, 0), (0, 1), (0, 2), (1, 0), (1, 2), (2, 0), (2, 1), (2, 2), (8, 8)]:
        grid[r][c] = "@"
    mp = tmp_path / "walled.map"
    mp.write_text("type octile\nheight 16\nwidth 16\nmap\n" + "\n".join("".join(r) for r in grid) + "\n")
    lines = [
        "version 1",
        "0\twalled.map\t16\t16\t5\t5\t9\t5\t4",  # good: (5,5) → (5,9)
        "0\tother.map\t16\t16\t5\t5\t9\t5\t4",  # another map
        "0\twalled.map\t16\t16\t5\t5\t20\t5\t15",  # the goal off the map
        "0\twalled.map\t16\t16\t5\t5\t8\t8\t4.24264069",  # the goal on a wall
        "0\twalled.map\t16\t16\t1\t1\t9\t5\t9",  # the start walled in: unreachable
        "0\twalled.map\t16\t16\t5\t5\t9\t5\t4.5",  # a wrong optimal length
        "0\twalled.map\t32\t32\t5\t5\t9\t5\t4",  # another size
        "0\twalled.map\t16\t16\t5\t5\t5\t5\t0",  # the start is the goal
        "1\twalled.map\t16\t16\t1\t12\t4\t12\t3",  # good: (12,1) → (12,4)
    ]
    scen = tmp_path / "walled.map.scen"
    scen.write_text("\n".join(lines) + "\n")
    return mp, scen


def test_bad_scen_rows_are_one_line_each_and_error_rows(tmp_path: Path) -> None:
    mp, scen = _bad_suite(tmp_path)
    out = tmp_path / "out"
    done = subprocess.run(
        [*CLI, "suite", str(mp), "--scen", str(scen), "--carry", "--fresh", "--out", str(out), "--no-figure"],
        capture_output=True, text=True,
    )  # fmt: skip
    assert done.returncode == 1, done.stderr  # error rows: exit code 1, not a crash
    assert "Traceback" not in done.stderr
    progress = [line for line in done.stdout.splitlines() if line.startswith(("carried ", "fresh "))]
    assert len(progress) == 18 and progress[0].startswith("carried 1/18 row 0 (line 2): ")  # no terminal: lines
    assert progress[1].startswith("carried 2/18 row 1 (line 3): ERROR: ") and progress[-1].startswith("fresh 18/18 ")
    warned = [line for line in done.stderr.splitlines() if line.startswith("warning:")]
    expected = {
        3: "is for the map 'other.map'", 4: "the goal (row 5, col 20) is off the 16×16 map",
        5: "the goal (row 8, col 8) is on a wall", 6: "unreachable", 7: "optimal length 4.5 is not the map's",
        8: "is for a 32×32 map", 9: "the start and the goal are the same cell (row 5, col 5)",
    }  # fmt: skip
    assert len(warned) == len(expected)
    for (line, text), got in zip(expected.items(), warned, strict=True):
        assert f"{scen}, line {line}: " in got and text in got, got
    with open(out / "suite-walled.csv") as fh:
        table = list(csv.DictReader(fh))
    assert len(table) == 2 * 9
    for mode in ("carried", "fresh"):
        mine = {int(r["query"]): r for r in table if r["mode"] == mode}
        assert {k for k, r in mine.items() if r["ok"] == "True"} == {0, 8}
        assert all(f"line {k + 2}:" in mine[k]["error"] for k in range(1, 8))
    rerun = subprocess.run([*CLI, "suite", str(mp), "--scen", str(scen), "--out", str(out), "--no-figure"], text=True,
                           capture_output=True)  # fmt: skip
    assert "0 to run" in rerun.stdout  # the error rows are stored too: nothing runs again


def test_a_greedy_length_off_the_scenario_is_an_error_row() -> None:
    suite = load_suite(scen=SCEN10, indices=[0])
    q = suite.queries[0]
    got = {"settled": True, "greedy_success": True, "greedy_length": q.optimal + 2e-4, "env_steps": 9, "rule": "x"}
    row = make_row(suite, "fresh", 0, q, "x/fresh/0@0123456789ab", {}, got)
    assert not row["ok"] and "is not the scenario's optimal length" in row["error"]
    got["greedy_length"] = q.optimal + 5e-5
    assert make_row(suite, "fresh", 0, q, "x/fresh/0@0123456789ab", {}, got)["ok"]


@pytest.mark.parametrize("budget", [1, 40, 400, None])
def test_the_greedy_length_is_the_greedy_rollouts(budget: int | None) -> None:
    suite = load_suite(scen=SCEN20, indices=[300])
    gm = suite.grid_map(suite.queries[0])
    model = IQL(as_grid_env(gm), seed=1)
    model.learn(budget) if budget else model.learn()
    info = greedy_rollout(model, GridEnv(gm))
    length = greedy_length(model, gm)
    assert (length is not None) == info["success"]
    assert length is None or abs(length - info["path_length"]) < 1e-9
    if budget is None:
        assert abs(length - suite.queries[0].optimal) <= 1e-4  # type: ignore[operator]


def test_an_unsettled_query_is_an_error_row(tmp_path: Path) -> None:
    argv = ["suite", "--scen", str(SCEN10), "--index", "5", "--timesteps", "3", "--out", str(tmp_path)]
    assert main([*argv, "--no-figure"]) == 1
    (row,) = _jsonl(tmp_path)
    assert not row["ok"] and "did not hold within 3 env steps" in row["error"]


def test_a_malformed_scen_file_and_bad_options_are_one_line(tmp_path: Path, capsys: pytest.CaptureFixture) -> None:
    scen = tmp_path / "x.scen"
    scen.write_text("version 1\n0\tempty-16-16.map\t16\t16\t1\t1\n")
    cases = [
        (["suite", str(EMPTY), "--scen", str(scen)], f"{scen}, line 2: expected 9 fields"),
        (["suite", "--scen", str(SCEN10), "--index", "461"], "--index 461: the suite has 461 queries"),
        (["suite", "--scen", str(SCEN10), "--queries", "5"], "--queries draws seeded queries"),
        (["suite", "--scen", str(SCEN10), "--buckets", "500"], "--buckets: no query of the selection"),
        (["suite", str(tmp_path / "none.map")], "none.map: no such map file"),
        (["suite", str(EMPTY), "--load", str(tmp_path / "m.zip")], "m.zip: no such model file (--load)"),
    ]
    for argv, text in cases:
        assert main([*argv, "--out", str(tmp_path / "o"), "--no-figure"]) == 2
        err = capsys.readouterr().err.strip().splitlines()
        assert len(err) == 1 and text in err[0], err


# ---------------------------------------------------------------------------------------------- selection
def test_selection_by_index_bucket_and_seeded_sample() -> None:
    every = load_suite(scen=SCEN10)
    assert len(every.queries) == 461 and every.queries[5].line == 7
    picked = load_suite(scen=SCEN10, indices=[9, 3, 4, 5])
    assert [q.index for q in picked.queries] == [9, 3, 4, 5]
    bucket = load_suite(scen=SCEN10, buckets=[2, 3])
    assert bucket.queries and {q.bucket for q in bucket.queries} == {2, 3}
    assert all(q.bucket == int(q.optimal // 4) for q in every.queries)
    a, b = (load_suite(scen=SCEN10, sample=10, sample_seed=s) for s in (1, 1))
    assert a.queries == b.queries and len(a.queries) == 10
    assert [q.index for q in a.queries] == sorted(q.index for q in a.queries)
    assert load_suite(scen=SCEN10, sample=10, sample_seed=2).queries != a.queries


def test_seeded_queries_of_a_map_without_scen_and_fresh_rows_shared(tmp_path: Path) -> None:
    maze = MOVINGAI_DIR / "maze-32-32-4.map"
    suite = load_suite(maze, queries=6, query_seed=1)
    assert suite.source == {"seeded": 6, "seed": 1} and all(q.optimal is None for q in suite.queries)
    store = run_suite(suite, Learner(), tmp_path, modes=("fresh",))
    rows = suite_rows(suite, Learner(), store, "fresh")
    assert len(rows) == 6 and all(r["ok"] and r["line"] is None for r in rows)
    assert all(abs(r["greedy_length"] - r["astar_length"]) <= 1e-9 for r in rows)
    fewer = load_suite(maze, queries=6, query_seed=1, indices=[4, 2])  # another selection: the same fresh rows
    before = (tmp_path / SUITE_JSONL).read_bytes()
    run_suite(fewer, Learner(), tmp_path, modes=("fresh",))
    assert (tmp_path / SUITE_JSONL).read_bytes() == before


# ---------------------------------------------------------------------------------------------- other map
def test_a_loaded_model_of_another_map_carries_nothing_and_says_so_once(tmp_path: Path) -> None:
    first = load_suite(EMPTY, queries=1, query_seed=0)
    model = IQL(as_grid_env(first.grid_map(first.queries[0])), seed=0).learn()
    model.save(tmp_path / "empty.zip")
    grid = read_movingai_grid(EMPTY).copy()
    grid[4:12, 7] = 1  # the same size, another map: another digest
    text = "\n".join("".join("@" if v else "." for v in row) for row in grid)
    other = tmp_path / "walls.map"
    other.write_text(f"type octile\nheight 16\nwidth 16\nmap\n{text}\n")
    out = tmp_path / "out"
    argv = [str(other), "--queries", "5", "--load", str(tmp_path / "empty.zip"), "--out", str(out), "--no-figure"]
    done = subprocess.run([*CLI, "suite", *argv, "--carry", "--fresh"], capture_output=True, text=True)
    assert done.returncode == 0, done.stderr
    warned = [line for line in done.stderr.splitlines() if "for another map" in line]
    assert len(warned) == 1 and warned[0].startswith("warning: walls carried query 0: the model's table")
    rows = _jsonl(out)
    assert all(r["ok"] for r in rows)
    assert [bool(r["notes"]) for r in rows if r["mode"] == "carried"] == [True, False, False, False, False]
    assert all(r["notes"] for r in rows if r["mode"] == "fresh")  # each fresh learner loads it anew
    target = load_suite(other, queries=1)
    with pytest.warns(UserWarning, match="for another map"):
        loaded = IQL.load(tmp_path / "empty.zip", env=as_grid_env(target.grid_map(target.queries[0])))
    assert loaded.planner is not None and (loaded.planner.next == UNKNOWN).all()  # nothing carried


# ---------------------------------------------------------------------------------------------- SIGKILL
def _suite_cmd(out: Path, *extra: str) -> list[str]:
    return [*CLI, "suite", "--scen", str(SCEN20), "--index", "0-149", "--carry", "--fresh", "--out", str(out),
            "--no-figure", "--no-progress", *extra]  # fmt: skip


def _by_id(out: Path) -> dict[str, dict]:
    rows = _jsonl(out)
    ids = [r["id"] for r in rows]
    assert len(ids) == len(set(ids)), "a row stored twice"
    return {r["id"]: _without_timing(r) for r in rows}


@pytest.fixture(scope="module")
def unkilled(tmp_path_factory: pytest.TempPathFactory) -> dict[str, dict]:
    out = tmp_path_factory.mktemp("unkilled")
    subprocess.run(_suite_cmd(out), check=True, capture_output=True)
    return _by_id(out)


@pytest.mark.slow
@pytest.mark.parametrize("kill", [(3, ()), (60, ()), (160, ()), (40, ("--checkpoint-every", "7"))])
def test_a_suite_resumes_after_sigkill_with_nothing_lost_or_run_twice(
    kill: tuple[int, tuple[str, ...]], unkilled: dict[str, dict], tmp_path: Path
) -> None:
    after, extra = kill
    rows_file = tmp_path / SUITE_JSONL
    proc = subprocess.Popen(_suite_cmd(tmp_path, *extra), stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    deadline = time.monotonic() + 120
    while proc.poll() is None and time.monotonic() < deadline:
        if rows_file.exists() and rows_file.read_bytes().count(b"\n") >= after:
            time.sleep(random.Random(after).random() * 0.05)  # somewhere in the next query or checkpoint
            break
        time.sleep(0.002)
    assert proc.poll() is None, "the suite ended before the kill"
    proc.send_signal(signal.SIGKILL)
    proc.wait()
    before = rows_file.read_bytes()
    done = subprocess.run(_suite_cmd(tmp_path, *extra), capture_output=True, text=True)
    assert done.returncode == 0, done.stderr
    assert rows_file.read_bytes().startswith(before)  # append-only
    resumed = _by_id(tmp_path)
    assert resumed.keys() == unkilled.keys()
    assert resumed == unkilled  # every field but the wall-clock, carried rows included
    if after > 150:  # killed in the carried part... or the fresh one: the carried learner rebuilt or untouched
        assert all(unkilled[i][k] == resumed[i][k] for i in unkilled for k in RESULTS)
    assert not list((tmp_path / "models").glob(".*.tmp"))  # a checkpoint cut by the kill is removed


def test_the_replay_refuses_rows_of_another_learner(tmp_path: Path) -> None:
    suite = load_suite(scen=SCEN20, indices=list(range(6)))
    run_suite(suite, Learner(), tmp_path, modes=("carried",), max_queries=4, checkpoint_every=100)
    rows = (tmp_path / SUITE_JSONL).read_bytes().splitlines()
    first = json.loads(rows[1])
    first["env_steps"] += 1  # a forged row that keeps its checks: the replay finds it out
    (tmp_path / SUITE_JSONL).write_bytes(b"\n".join([rows[0], json.dumps(first).encode(), *rows[2:]]) + b"\n")
    with pytest.raises(ValueError, match=r"replaying query 1 of random-32-32-20 .* gave env_steps"):
        run_suite(suite, Learner(), tmp_path, modes=("carried",))


def test_a_damaged_row_is_one_note_and_runs_again(tmp_path: Path) -> None:
    suite = load_suite(scen=SCEN10, indices=[1, 2])
    run_suite(suite, Learner(), tmp_path, modes=("fresh",))
    lines = (tmp_path / SUITE_JSONL).read_text().splitlines()
    bad = json.loads(lines[0]) | {"env_steps": "abc"}
    (tmp_path / SUITE_JSONL).write_text("\n".join([json.dumps(bad), lines[1]]) + "\n")
    notes: list[str] = []
    store = run_suite(suite, Learner(), tmp_path, modes=("fresh",), on_note=notes.append)
    assert len(notes) == 1 and notes[0].startswith("note: ")
    assert "line 1: field 'env_steps': expected a whole number" in notes[0]
    assert len(suite_rows(suite, Learner(), store, "fresh")) == 2


def test_the_figure_and_reports(tmp_path: Path) -> None:
    pytest.importorskip("matplotlib")
    code = main(["suite", "--scen", str(SCEN10), "--index", "0-5", "--carry", "--fresh", "--out", str(tmp_path)])
    assert code == 0
    png = tmp_path / "suite-random-32-32-10.png"
    assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    with open(tmp_path / "suite-random-32-32-10.csv") as fh:
        table = list(csv.DictReader(fh))
    assert [r["mode"] for r in table] == ["carried"] * 6 + ["fresh"] * 6
    assert np.all([r["ok"] == "True" for r in table])
    md = (tmp_path / "suite-random-32-32-10.md").read_text()
    assert "| carried | all | 6 | 1.000 | 0 |" in md and "last half (positions 3 on)" in md
