"""A newcomer's path through the commands (issue 29): what a long command shows in a log file, the one
line before numba's first compile, ``train`` without a budget, ``plot`` on a folder of several map groups.

Each test fails on the code before the change it covers: a rich bar printed nothing to a file until the
end, the first compile was silent, ``train`` stopped at 200,000 steps with "goal not reached" on the
README's own maze, and ``plot`` drew every map of a folder side by side in one figure.
"""

from __future__ import annotations

import io
import os
import shutil
from pathlib import Path

import numpy as np
import pytest

from sb3_iql import IQL
from sb3_iql.cli.commands import main
from sb3_iql.utils import numba_cache
from sb3_iql.utils.progress import LineProgress, is_terminal


class Clock:
    def __init__(self) -> None:
        self.now = 0.0

    def __call__(self) -> float:
        return self.now


# ---------------------------------------------------------------------------------------------- progress
def test_line_progress_prints_the_first_update_every_interval_and_the_end() -> None:
    out, clock = io.StringIO(), Clock()
    lines = LineProgress(40, "compare", "cells", stream=out, every=10.0, clock=clock)
    lines.update(0)
    for k in range(1, 41):
        clock.now = k * 1.5  # a cell every 1.5 s: a line every 10 s, not one per cell
        lines.update(k)
    lines.close()
    text = out.getvalue().splitlines()
    assert text[0] == "compare: 0/40 cells (0 %), 0:00 elapsed"
    assert text[-1] == "compare: 40/40 cells (100 %), 1:00 elapsed"
    assert 6 <= len(text) <= 9  # 60 s at one line per 10 s, plus the first and the last
    stopped = io.StringIO()
    early = LineProgress(1_000, "IQL.learn", "env steps", stream=stopped, clock=clock)
    early.update(0)
    early.update(120)
    early.close()
    assert stopped.getvalue().splitlines()[-1].endswith("elapsed, stopped")
    assert not is_terminal(io.StringIO())


@pytest.mark.parametrize("engine", ["auto", "python"])
def test_learn_with_a_progress_bar_writes_lines_to_a_log_file(engine: str, capsys: pytest.CaptureFixture[str]) -> None:
    """pytest's captured stdout is not a terminal, as a log file is not: the bar becomes lines."""
    IQL("GridS10-v0", seed=3).learn(2_000, progress_bar=True, engine=engine)
    out = capsys.readouterr().out.splitlines()
    progress = [line for line in out if line.startswith("IQL.learn: ")]
    assert progress[0].startswith("IQL.learn: 0/2,000 env steps (0 %)")
    assert progress[-1].startswith("IQL.learn: 2,000/2,000 env steps (100 %)")


def test_compare_writes_line_progress_when_its_output_is_a_file(tmp_path: Path) -> None:
    from rich.console import Console

    from sb3_iql.experiments import runner as ex

    log = io.StringIO()
    cells = ex.make_cells(["S10"], 2, "a", ["euclidean"])
    ex.compare(cells, tmp_path / "r", {"budget": {"S10": 5_000}}, jobs=1, console=Console(file=log, width=150))
    lines = [line for line in log.getvalue().splitlines() if line.startswith("compare: ")]
    assert lines[0].startswith("compare: 0/2 cells (0 %)") and lines[-1].startswith("compare: 2/2 cells (100 %)")


def test_reproduce_prints_each_row_with_its_count(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    argv = ["reproduce", "--seeds", "1", "--maps", "S10", "--presets", "paper", "--baselines", ""]
    assert main([*argv, "--timesteps", "3000", "--out", str(tmp_path / "r.md")]) == 0
    rows = [line for line in capsys.readouterr().out.splitlines() if line.startswith("[")]
    assert rows[0].startswith("[1/") and rows[-1].startswith(f"[{len(rows)}/{len(rows)},")


# ---------------------------------------------------------------------------------------------- compile note
def _package_copy(tmp_path: Path) -> Path:
    package = tmp_path / "sb3_iql"
    for name in numba_cache.KERNEL_MODULES:
        (package / name).parent.mkdir(parents=True, exist_ok=True)
        shutil.copy(numba_cache.PACKAGE / name, package / name)
    return package


def test_the_cache_is_cold_without_index_files_and_when_they_are_older_than_the_source(tmp_path: Path) -> None:
    package = _package_copy(tmp_path)
    assert numba_cache.cold_modules(package) == list(numba_cache.KERNEL_MODULES)
    assert "first run only" in (numba_cache.compile_note(package) or "")
    for name in numba_cache.KERNEL_MODULES:  # numba's index beside each module, written after it
        module = package / name
        (module.parent / "__pycache__").mkdir(exist_ok=True)
        (module.parent / "__pycache__" / f"{module.stem}.kernel-12.py311.nbi").write_bytes(b"")
    assert numba_cache.cold_modules(package) == [] and numba_cache.compile_note(package) is None
    edited = package / "engine" / "exact.py"
    edited.write_text(edited.read_text() + "\n")  # an edit after the cache was written: it compiles again
    index = next((edited.parent / "__pycache__").glob("exact.*.nbi"))
    stamp = edited.stat().st_mtime
    os.utime(index, (stamp - 10, stamp - 10))
    assert numba_cache.cold_modules(package) == ["engine/exact.py"]


def test_a_command_says_it_compiles_before_a_cold_start(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]
) -> None:
    monkeypatch.setattr(numba_cache, "PACKAGE", _package_copy(tmp_path))  # a fresh clone's cache: none
    assert main(["train", "S10", "--timesteps", "2000", "--no-progress"]) == 0
    err = capsys.readouterr().err.splitlines()
    notes = [line for line in err if "compiling the engine's numba kernels" in line]
    assert len(notes) == 1 and notes[0].startswith("sb3-iql train: compiling") and "first run only" in notes[0]


# ---------------------------------------------------------------------------------------------- train
def test_train_without_a_budget_trains_until_the_settled_rule_holds(capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["train", "S10", "--no-progress"]) == 0
    out = capsys.readouterr().out
    assert "goal not reached" not in out and "not settled" not in out
    assert "settled at episode" in out and "greedy / optimal" in out and "1.0000" in out


def test_the_readmes_own_maze_reaches_the_goal_without_a_budget(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]
) -> None:
    """``sb3-iql train --map maze.png --start 1,1 --goal 31,31`` (README, Command line) as written, and a
    held-out maze of another size and seed: before the change both stopped at 200,000 steps short of the goal."""
    from PIL import Image

    from sb3_iql.cli.examples import write_examples
    from sb3_iql.grid.mapgen import maze

    monkeypatch.chdir(tmp_path)
    write_examples(".")
    assert main(["train", "--map", "maze.png", "--start", "1,1", "--goal", "31,31", "--no-progress"]) == 0
    out = capsys.readouterr().out
    assert "goal not reached" not in out and "1.0000" in out
    held_out = maze(45, seed=4_545)
    Image.fromarray(np.where(held_out.grid == 1, 0, 255).astype(np.uint8)).save("held_out.png")
    start, goal = ",".join(map(str, held_out.start)), ",".join(map(str, held_out.goal))
    assert main(["train", "--map", "held_out.png", "--start", start, "--goal", goal, "--no-progress"]) == 0
    out = capsys.readouterr().out
    assert "goal not reached" not in out and "1.0000" in out


def test_train_on_an_env_without_a_map_needs_a_budget(capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["train", "FrozenLake-v1", "--no-progress"]) == 2
    err = capsys.readouterr().err
    assert "--timesteps N" in err and len(err.strip().splitlines()) == 1


def test_train_defaults_to_iqls_defaults_and_variant_d_is_the_papers_model_free_iql() -> None:
    from sb3_iql.cli.commands import _make_model, build_parser

    default = _make_model(build_parser().parse_args(["train", "S10"]), "GridS10-v0")
    paper = _make_model(build_parser().parse_args(["train", "S10", "--variant", "d"]), "GridS10-v0")
    assert default.effective_planning_steps == "all" and default.planner_kind == "exact"
    assert type(default.variant_on(default.env).warm_start).__name__ == "BoundWarmStart"
    assert paper.effective_planning_steps == 0 and paper.variant == "d"


# ---------------------------------------------------------------------------------------------- plot
def test_plot_draws_one_set_of_figures_per_map_group(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    from PIL import Image

    from sb3_iql.experiments.plots import plot_all
    from sb3_iql.grid.mapgen import maze

    out = tmp_path / "results"
    common = ["--seeds", "1", "--variants", "a", "--timesteps", "3000", "--jobs", "1", "--out", str(out)]
    scen = Path(__file__).parent / "data" / "movingai" / "empty-16-16-random-1.scen"
    m = maze(15, seed=3)
    Image.fromarray(np.where(m.grid == 1, 0, 255).astype(np.uint8)).save(tmp_path / "corridor.png")
    cell = lambda c: ",".join(map(str, c))  # noqa: E731
    assert main(["compare", "--maps", "S10,S20", *common]) == 0
    assert main(["compare", "--scen", str(scen), "--scen-index", "0-4", *common]) == 0
    files = ["--map", str(tmp_path / "corridor.png"), "--start", cell(m.start), "--goal", cell(m.goal)]
    assert main(["compare", *files, *common]) == 0
    capsys.readouterr()
    pngs = plot_all(out, tmp_path / "fig")
    names = sorted(p.name for p in pngs)
    groups = ("corridor", "empty-16-16", "paper")
    assert names == sorted(f"{kind}_{g}.png" for kind in ("paths", "curves", "d_bars") for g in groups)
    for p in pngs:
        width, _ = Image.open(p).size
        assert width < 3_000, p  # five scenario maps wrap onto a second row instead of one 6,000-px strip


# ---------------------------------------------------------------------------------------------- benchmarks.md
def test_the_throughput_table_of_benchmarks_md_is_the_one_the_script_prints() -> None:
    """docs/benchmarks.md's current throughput table has the script's columns, in its order, and its rows;
    each ratio is the row's rate over the step loop's (above 1: faster), as the script computes it."""
    import re

    root = Path(__file__).resolve().parents[1]
    script = (root / "benchmarks" / "throughput.py").read_text(encoding="utf-8")
    columns = re.findall(r'table\.add_column\("([^"]+)"', script)
    rows = re.findall(r'^\s+"([^"]+)": rate\(', script, re.M)
    doc = (root / "docs" / "benchmarks.md").read_text(encoding="utf-8")
    current = doc[doc.index("### Current run") : doc.index("### Earlier runs")]
    table = [
        [c.strip() for c in line.strip().strip("|").split("|")]
        for line in current.splitlines()
        if line.startswith("| ")
    ]
    assert table[0] == columns
    assert [r[0] for r in table[1:]] == rows
    rate = {r[0]: float(r[1].replace(",", "")) for r in table[1:]}
    loop = rate["IQL.learn (1 env, plain Q-learning)"]
    for r in table[1:]:
        assert float(r[2].rstrip("×")) == pytest.approx(rate[r[0]] / loop, rel=5e-3), r
