"""Issue 29: no lost work, no traceback, no input accepted that should not be. One test per point.

The full disk is real: a 64 KiB tmpfs, filled to the last page before the write (root mounts it; a
machine where it cannot be mounted skips those tests and says why). Results folders are real folders
written by ``sb3-iql compare`` and then edited on disk. Nothing is mocked.
"""

from __future__ import annotations

import importlib.util
import json
import os
import re
import subprocess
from collections.abc import Callable, Iterator
from pathlib import Path

import numpy as np
import pytest
from test_folder_edits_and_interrupts import _run

from sb3_iql import IQL, GridEnv
from sb3_iql.cli.commands import main


def _one_line(err: str) -> str:
    """The one line of an error on stderr; the note a command prints before a cold numba cache compiles
    (a fresh clone's first run, as in CI) is not part of it."""
    lines = [line for line in err.strip().splitlines() if "compiling the engine's numba kernels" not in line]
    assert len(lines) == 1 and "Traceback" not in err, err
    return lines[0]


# ---------------------------------------------------------------------------------------------- 1. a full disk
@pytest.fixture
def full_disk(tmp_path: Path) -> Iterator[Path]:
    """A real 64 KiB tmpfs, filled with a file until the kernel says ENOSPC."""
    mount = tmp_path / "full"
    mount.mkdir()
    done = subprocess.run(["mount", "-t", "tmpfs", "-o", "size=64k", "tmpfs", str(mount)], capture_output=True)
    if done.returncode != 0:
        pytest.skip(f"cannot mount a 64 KiB tmpfs here (needs root): {done.stderr.decode().strip()}")
    try:
        fd = os.open(mount / "filler", os.O_WRONLY | os.O_CREAT)
        try:
            while os.write(fd, b"\0" * 1024):
                pass
        except OSError:  # ENOSPC: the disk is full
            pass
        finally:
            os.close(fd)
        yield mount
    finally:
        subprocess.run(["umount", "-l", str(mount)], check=False)


def _only_the_filler(folder: Path) -> None:
    """Nothing was left behind by a failed write: no truncated target, no temporary file."""
    assert sorted(p.name for p in folder.iterdir()) == ["filler"]


def test_train_save_onto_a_full_disk_names_the_path_and_keeps_the_model(full_disk: Path, capsys) -> None:
    target = full_disk / "model"
    code, _, err = _run(["train", "S10", "--timesteps", "2000", "--no-progress", "--save", str(target)], capsys)
    line = _one_line(err)
    assert code == 2
    assert line.startswith(f"sb3-iql: error: cannot write {target}.zip: No space left on device"), line
    kept = Path(line.rsplit("the trained model was kept in ", 1)[1].removesuffix(" instead"))
    _only_the_filler(full_disk)
    try:
        model = IQL.load(kept)  # the whole model, trained: it loads and plays
        assert model.num_timesteps == 2000 and np.abs(model.q_table).sum() > 0
    finally:
        kept.unlink()
        kept.parent.rmdir()


def test_iql_save_onto_a_full_disk_raises_naming_the_path_and_a_retry_works(full_disk: Path, tmp_path: Path) -> None:
    model = IQL("GridS10-v0", seed=3).learn(2000)
    q = model.q_table.copy()
    with pytest.raises(OSError, match=f"^cannot write {full_disk / 'model.zip'}: No space left on device$"):
        model.save(full_disk / "model")
    _only_the_filler(full_disk)
    assert np.array_equal(model.q_table, q) and model.num_timesteps == 2000  # untouched, in memory
    model.save(tmp_path / "model")
    assert np.array_equal(IQL.load(tmp_path / "model.zip").q_table, q)


def _summary(folder: Path) -> None:
    from sb3_iql.experiments.reports import write_summary

    write_summary([{"map": "S10", "algo": "iql", "variant": "a", "label": "a) Q-learning"}], folder)


def _report(folder: Path) -> None:
    from sb3_iql.paper.report import write_report

    write_report([], folder / "reproduction.md", "sb3-iql reproduce", 1.0, {})


def _png(folder: Path) -> None:
    GridEnv("S10").save_png(folder / "map.png")


def _examples(folder: Path) -> None:
    from sb3_iql.cli.examples import write_examples

    write_examples(folder)


#: every writer of the package, by what it writes: each goes through sb3_iql.utils.outputs.atomic_write
WRITERS = {"summary": _summary, "paper report": _report, "env PNG": _png, "example files": _examples}


@pytest.mark.parametrize("write", list(WRITERS.values()), ids=list(WRITERS))
def test_every_writer_leaves_nothing_on_a_full_disk(write: Callable[[Path], None], full_disk: Path) -> None:
    with pytest.raises(OSError, match=f"^cannot write {full_disk}/[^ ]+: No space left on device$"):
        write(full_disk)
    _only_the_filler(full_disk)


def test_plot_onto_a_full_disk_is_one_line_and_leaves_no_figure(full_disk: Path, tmp_path: Path, capsys) -> None:
    pytest.importorskip("matplotlib")
    out = tmp_path / "results"
    assert main(["compare", "--maps", "S10", "--variants", "a", "--seeds", "1", "--timesteps", "500",
                 "--jobs", "1", "--out", str(out)]) == 0  # fmt: skip
    capsys.readouterr()
    code, _, err = _run(["plot", "--results", str(out), "--out", str(full_disk)], capsys)
    assert code == 2 and _one_line(err).startswith(f"sb3-iql: error: cannot write {full_disk}/paths.png: No space")
    _only_the_filler(full_disk)


def test_compare_onto_a_full_disk_is_one_line_and_keeps_nothing_truncated(full_disk: Path, capsys) -> None:
    out = full_disk / "results"
    argv = ["compare", "--maps", "S10", "--variants", "a", "--seeds", "1", "--timesteps", "500", "--jobs", "1"]
    code, _, err = _run([*argv, "--out", str(out)], capsys)
    assert code == 2 and "No space left on device" in _one_line(err) and str(out) in err
    for path in out.rglob("*"):  # what is there is whole: no temporary file, no half record
        assert not path.name.endswith(".tmp"), path
        if path.name == "cells.jsonl":
            assert all(json.loads(line) for line in path.read_text().splitlines())


# ---------------------------------------------------------------------------------------------- 2. edited records
COMPARE = ["compare", "--maps", "S10", "--variants", "a,d", "--seeds", "2", "--timesteps", "20000", "--jobs", "1"]


@pytest.fixture(scope="module")
def results(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """A real results folder: S10, variants a and d, 2 seeds (d converges)."""
    out = tmp_path_factory.mktemp("robustness") / "results"
    assert main([*COMPARE, "--out", str(out)]) == 0
    return out


def _edit_record(folder: Path, edit: Callable[[dict], str | None]) -> int:
    """Edit, in place, the first converged record of cells.jsonl with ``edit``; its 1-based line number."""
    path = folder / "cells.jsonl"
    lines = path.read_text().splitlines()
    k = next(i for i, line in enumerate(lines) if json.loads(line)["converged"])
    rec = json.loads(lines[k])
    lines[k] = edit(rec) or json.dumps(rec)
    path.write_text("\n".join(lines) + "\n")
    return k + 1


def _set(field: str, value: object) -> Callable[[dict], None]:
    return lambda rec: rec.__setitem__(field, value)


def _drop(field: str) -> Callable[[dict], None]:
    return lambda rec: rec.__delitem__(field)


def _budget(rec: dict) -> None:
    rec["settings"]["budget"] += 1  # the settings id stays: it no longer names these settings


def _digits(rec: dict) -> str:
    return json.dumps(rec).replace(f'"n_episodes": {rec["n_episodes"]}', '"n_episodes": ' + "7" * 5000)


# (case, the edit, what the one note line says after "line N: ")
RECORD_EDITS = [
    ("a field removed", _drop("eta"), "field 'eta': missing, but converged is true"),
    ("a path of bad cells", _set("path", [[1e9, -5], "x"]), "field 'path': expected a list of [row, col] cells"),
    ("a path that is text", _set("path", "hello"), "field 'path': expected a list of [row, col] cells, got 'hello'"),
    ("a path off the map", _set("path", [[0, 0], [50, 50]]), "field 'path': the cell [50, 50] is outside the 10×10"),
    ("a count below zero", _set("n_episodes", -3), "field 'n_episodes': expected a whole number >= 0, got -3"),
    ("a budget edited", _budget, "field 'settings': they are not the settings of the id"),
    ("a 5,000-digit integer", _digits, "field 'n_episodes': an integer of 5,000 digits, more than Python reads"),
]


@pytest.mark.parametrize(("edit", "expected"), [e[1:] for e in RECORD_EDITS], ids=[e[0] for e in RECORD_EDITS])
def test_a_bad_record_is_one_note_naming_file_line_and_field_and_compare_runs_it_again(
    edit: Callable[[dict], str | None], expected: str, results: Path, tmp_path: Path, capsys
) -> None:
    import shutil

    from sb3_iql.experiments.store import Store

    folder = tmp_path / "results"
    shutil.copytree(results, folder)
    line = _edit_record(folder, edit)
    note = f"note: {folder / 'cells.jsonl'}: skipped 1 record(s) that are not usable: line {line}: {expected}"
    code, _, err = _run(["plot", "--results", str(folder), "--out", str(tmp_path / "fig")], capsys)
    assert code == 0 and _one_line(err).startswith(note), err
    assert sorted(p.name for p in (tmp_path / "fig").iterdir()) == ["curves.png", "d_bars.png", "paths.png"]
    code, out, _ = _run([*COMPARE, "--out", str(folder)], capsys)  # the resume runs that cell again
    assert code == 0 and note in " ".join(out.split()) and "1 cells run, 3 already done" in out, out
    store = Store(folder, readonly=True)
    assert len(store.records) == 4 and len(store.skipped) == 1 and store.torn == 0


def test_a_deleted_curves_file_is_one_note_naming_it(results: Path, tmp_path: Path, capsys) -> None:
    import shutil

    folder = tmp_path / "results"
    shutil.copytree(results, folder)
    gone = sorted((folder / "curves").iterdir())[0]
    gone.unlink()
    code, _, err = _run(["plot", "--results", str(folder), "--out", str(tmp_path / "fig")], capsys)
    assert code == 0
    assert _one_line(err) == f"note: {gone}: no such curves file (deleted?): 1 cell(s) have no line in curves.png"


# ---------------------------------------------------------------------------------------------- 3, 6. bounds
# (argv, the one error line's text): refused by the parser, before any work or allocation
BOUNDS_CLI = [
    (["compare", "--seeds", "1e9"], "argument --seeds: must be at most 100,000 seeds (5,000 times the paper's 20)"),
    (["compare", "--seeds", "2", "--deep", "dqn", "--deep-seeds", "1e9"], "argument --deep-seeds: must be at most"),
    (["reproduce", "--seeds", "1e9"], "argument --seeds: must be at most 100,000 seeds"),
    (["compare", "--timesteps", "1e30"], "argument --timesteps: must be at most 1e+15 steps, got '1e30'"),
    (["train", "S10", "--seed", "1e30"], "argument --seed: must be at most 2**32 - 1 = 4,294,967,295 (numpy and SB3"),
    (["train", "S10", "--seed", "4294967296"], "argument --seed: must be at most 2**32 - 1"),
]


@pytest.mark.parametrize(("argv", "expected"), BOUNDS_CLI, ids=[" ".join(a[0]) for a in BOUNDS_CLI])
def test_a_seed_count_seed_or_budget_past_its_bound_is_refused_first(
    argv: list[str], expected: str, tmp_path: Path, capsys
) -> None:
    import time

    t0 = time.perf_counter()
    code, out, err = _run([*argv, "--out" if argv[0] != "train" else "--save", str(tmp_path / "x")], capsys)
    assert code == 2 and expected in _one_line(err) and out == ""
    assert time.perf_counter() - t0 < 5 and not (tmp_path / "x").exists()


def _run_batch_seeds(seeds: object) -> None:
    from sb3_iql.iql.many_seeds import run_batch

    run_batch("GridS10-v0", seeds, 100)  # type: ignore[arg-type]


def _make_cells_seeds(seeds: object) -> None:
    from sb3_iql.experiments.cells import make_cells

    make_cells(["S10"], seeds)  # type: ignore[arg-type]


def _reproduction_seeds(seeds: object) -> None:
    from sb3_iql.paper.reproduction import run_reproduction

    run_reproduction(seeds, ["S10"], ["paper"], [])  # type: ignore[arg-type]


@pytest.mark.parametrize("call", [_run_batch_seeds, _make_cells_seeds, _reproduction_seeds])
@pytest.mark.parametrize(
    ("seeds", "expected"),
    [
        (10**9, "seeds must be at most 100,000 seeds (5,000 times the paper's 20), got 1000000000"),
        (range(10**9), "seeds must be at most 100,000 seeds (5,000 times the paper's 20), got more"),
        ([0, 2**32], "seeds must be at most 2**32 - 1 = 4,294,967,295 (numpy and SB3 take 32-bit seeds), got"),
    ],
)
def test_api_seed_counts_are_bounded_before_any_allocation(call: Callable, seeds: object, expected: str) -> None:
    import time

    t0 = time.perf_counter()
    with pytest.raises(ValueError, match="^" + re.escape(expected)):
        call(seeds)
    assert time.perf_counter() - t0 < 5


def test_seeds_of_models_and_random_maps_name_their_argument() -> None:
    import gymnasium as gym

    with pytest.raises(ValueError, match=r"^seed must be a non-negative integer or None, got -1$"):
        gym.make("GridRandom-v0", seed=-1)
    with pytest.raises(ValueError, match=r"^seed must be at most 2\*\*32 - 1 = 4,294,967,295"):
        IQL("GridS10-v0", seed=2**32)


# ---------------------------------------------------------------------------------------------- 4. unreadable files
def test_zoo_with_a_config_that_is_not_utf8_is_one_line_naming_it(tmp_path: Path, capsys) -> None:
    pytest.importorskip("rl_zoo3")
    conf = tmp_path / "latin1.yml"
    conf.write_bytes("GridS10-v0:\n  n_timesteps: 1000\n  # réglages\n".encode("latin-1"))
    code, _, err = _run(["zoo", "train", "--algo", "iql", "--env", "GridS10-v0", "-conf", str(conf)], capsys)
    assert code == 2
    at = conf.read_bytes().index("é".encode("latin-1"))
    assert (
        _one_line(err)
        == f"sb3-iql zoo train: error: {conf}: not a UTF-8 text file (invalid continuation byte at byte {at})"
    )


@pytest.mark.parametrize(
    ("header", "expected"),
    [
        ("height -5\nwidth 4", "MovingAI header 'height' must be a positive integer, got -5"),
        ("height 0\nwidth 4", "MovingAI header 'height' must be a positive integer, got 0"),
        ("height 1\nwidth -4", "MovingAI header 'width' must be a positive integer, got -4"),
        ("height 1\nwidth 0", "MovingAI header 'width' must be a positive integer, got 0"),
        ("height 1\nwidth 1000000000000", "line 5: row has 4 characters, header says width 1000000000000"),
    ],
)
def test_a_movingai_map_with_a_bad_size_is_one_line_naming_file_and_field(
    header: str, expected: str, tmp_path: Path, capsys
) -> None:
    path = tmp_path / "bad.map"
    path.write_text(f"type octile\n{header}\nmap\n....\n")
    code, out, err = _run(["train", "--map", str(path), "--start", "0,0", "--goal", "0,3", "--no-progress"], capsys)
    assert code == 2 and out == ""
    sep = "," if expected.startswith("line") else ":"
    assert _one_line(err) == f"sb3-iql: error: {path}{sep} {expected}"


# ---------------------------------------------------------------------------------------------- 5, 6. arguments
@pytest.fixture(scope="module")
def saved(tmp_path_factory: pytest.TempPathFactory) -> Path:
    path = tmp_path_factory.mktemp("saved") / "iql_s10.zip"
    IQL("GridS10-v0", seed=0).learn(1000).save(path)
    return path


# (keyword argument of IQL.load, its value, the one line it raises: the constructor's own)
LOAD_KWARGS = [
    ("learning_rate", -1, "learning_rate (α) must be a number in (0, 1], got -1"),
    ("gamma", 5, "gamma must be a number in [0, 1], got 5"),
    ("planning_steps", "x", "planning_steps must be 'all', 'auto' or an integer >= 0, got 'x'"),
    ("planning_steps", 10**30, "planning_steps must be below 2,305,843,009,213,693,951 (the kernels count in"),
    ("exploration_initial_eps", 1.5, "exploration_initial_eps must be a number in [0, 1], got 1.5"),
    ("convergence_rule", "soon", "unknown convergence_rule 'soon'"),
    ("convergence_window", 0, "convergence_window must be a positive integer, got 0"),
    ("seed", -2, "seed must be a non-negative integer or None, got -2"),
    ("verbose", "loud", "verbose must be an integer >= 0 (0 none, 1 training logs, 2 debug), got 'loud'"),
    ("distance", "taxicab", "unknown distance 'taxicab'; valid: euclidean, chebyshev, manhattan"),
    ("q_init", "high", "q_init must be a finite number or 'optimistic', got 'high'"),
    ("reopen_after", 0, "reopen_after must be a positive number of episodes or None, got 0"),
]


@pytest.mark.parametrize(("key", "value", "expected"), LOAD_KWARGS, ids=[f"{k}={v!r:.12}" for k, v, _ in LOAD_KWARGS])
def test_load_keyword_arguments_pass_the_constructors_checks(
    key: str, value: object, expected: str, saved: Path
) -> None:
    with pytest.raises(ValueError, match="^" + re.escape(expected)) as constructed:
        IQL("GridS10-v0", **{key: value})
    with pytest.raises(ValueError) as loaded:
        IQL.load(saved, env="GridS10-v0", **{key: value})
    assert str(loaded.value) == str(constructed.value)


def test_good_load_keyword_arguments_are_still_set(saved: Path) -> None:
    model = IQL.load(saved, env="GridS10-v0", learning_rate=0.5, gamma=0.9, planning_steps=4, verbose=0)
    assert (model.learning_rate, model.gamma, model.planning_steps) == (0.5, 0.9, 4)
    model.learn(500, reset_num_timesteps=False)


# (a call, the one line it raises) — before any training, never numba's, numpy's or Python's own
CALLS = [
    (lambda: IQL("GridS10-v0", planning_steps=10**30), "planning_steps must be below 2,305,843,009,213,693,951"),
    (lambda: IQL("GridS10-v0", verbose="loud"), "verbose must be an integer >= 0"),
    (lambda: IQL("GridS10-v0").learn(100, callback=42), "callback must be None, a BaseCallback, a function"),
    (lambda: IQL("GridS10-v0").learn(100, callback=[print]), "callback must be None, a BaseCallback, a function"),
    (
        lambda: IQL("GridS10-v0").learn(2000, log_interval=0, engine="python"),
        "log_interval must be a positive integer (episodes between log dumps) or None, got 0",
    ),
    (lambda: IQL("GridS10-v0").learn(100, log_interval=2.5), "log_interval must be a positive integer"),
]


@pytest.mark.parametrize(("call", "expected"), CALLS, ids=["planning_steps", "verbose", "callback", "callback list",
                                                          "log_interval", "log_interval float"])  # fmt: skip
def test_a_bad_argument_is_one_line_naming_it(call: Callable[[], object], expected: str) -> None:
    with pytest.raises(ValueError, match="^" + re.escape(expected)):
        call()


def test_log_interval_none_and_callables_still_work() -> None:
    seen = []
    IQL("GridS10-v0").learn(300, callback=lambda loc, glob: seen.append(1) or True, log_interval=None)
    assert seen


# ---------------------------------------------------------------------------------------------- 7. refused first
def test_train_save_empty_is_refused_before_training(capsys) -> None:
    code, out, err = _run(["train", "S10", "--timesteps", "2000", "--no-progress", "--save", ""], capsys)
    assert code == 2 and out == ""  # no table printed: nothing was trained
    assert _one_line(err) == "sb3-iql: error: --save must be a file name, got an empty path"


def test_plot_settings_with_an_unknown_id_names_it_and_the_known_ones(results: Path, tmp_path: Path, capsys) -> None:
    from sb3_iql.experiments.store import Store

    (sid,) = {r["settings_id"] for r in Store(results, readonly=True).records.values()}
    argv = ["plot", "--results", str(results), "--out", str(tmp_path / "fig"), "--settings", f"{sid},deadbeef0000"]
    code, _, err = _run(argv, capsys)
    assert code == 2 and not (tmp_path / "fig").exists()
    assert _one_line(err) == (
        f"sb3-iql: error: --settings {sid},deadbeef0000: no cells of these settings in {results / 'cells.jsonl'}: "
        f"unknown id deadbeef0000 (its ids: {sid}; or latest)"
    )
    assert _run([*argv[:-1], sid], capsys)[0] == 0  # the known id alone plots


def test_zoo_train_with_a_negative_budget_is_refused(tmp_path: Path, capsys) -> None:
    pytest.importorskip("rl_zoo3")
    argv = ["zoo", "train", "--algo", "iql", "--env", "GridS10-v0", "-n", "-5", "-f", str(tmp_path / "logs")]
    code, _, err = _run(argv, capsys)
    assert code == 2 and not (tmp_path / "logs").exists()
    assert _one_line(err) == (
        "sb3-iql zoo train: error: -n/--n-timesteps must be a positive number of steps of at most 1e+15 "
        "(leave it out for the config's n_timesteps), got '-5'"
    )


def test_a_trailing_slash_gives_no_double_slash_in_printed_paths(tmp_path: Path, capsys) -> None:
    out = f"{tmp_path}/results/"
    argv = ["compare", "--maps", "S10", "--variants", "a", "--seeds", "1", "--timesteps", "500", "--jobs", "1"]
    code, printed, _ = _run([*argv, "--out", out], capsys)
    assert code == 0 and f"{tmp_path}/results/cells.csv" in printed and f"{tmp_path}/results/summary.md" in printed
    assert "//" not in printed
    if importlib.util.find_spec("rl_zoo3") is not None:
        code, _, err = _run(["zoo", "enjoy", "--algo", "iql", "--env", "GridS10-v0", "-f", f"{tmp_path}/logs/"], capsys)
        assert code == 2 and f"under {tmp_path}/logs/iql/" in err and "//" not in err
