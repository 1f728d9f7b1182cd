"""Every bad input is one clear line: exit code 2 on the command line (no traceback), or a
ValueError/TypeError naming the argument in the API. One row per case."""

from __future__ import annotations

import subprocess
import sys
import time
from pathlib import Path

import pytest

from sb3_iql import IQL
from sb3_iql.cli.commands import main
from sb3_iql.iql.policies import check_saved_policy

MOVINGAI = Path(__file__).parent / "data" / "movingai"


@pytest.fixture(scope="module")
def results(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """A real, tiny results folder."""
    out = tmp_path_factory.mktemp("results")
    argv = ["compare", "--maps", "S10", "--seeds", "1", "--variants", "a", "--timesteps", "500", "--jobs", "1"]
    assert main([*argv, "--out", str(out)]) == 0
    return out


@pytest.fixture
def paths(tmp_path: Path, results: Path) -> dict[str, str]:
    """``{FILE}`` a plain file, ``{DIR}`` a folder, ``{EMPTY}`` a folder with an empty cells.jsonl,
    ``{NPZ}`` results with a corrupt curves file, ``{RES}`` good results (a malformed record is
    skipped with a note: tests/test_folder_edits_and_interrupts.py)."""
    import shutil

    (tmp_path / "file").write_text("x")
    (tmp_path / "empty").mkdir()
    (tmp_path / "empty" / "cells.jsonl").write_bytes(b"")
    shutil.copytree(results, tmp_path / "npz")
    curves = next((tmp_path / "npz" / "curves").iterdir())
    curves.write_bytes(b"PK\x03\x04 not a zip")
    names = {"FILE": "file", "DIR": "", "EMPTY": "empty", "NPZ": "npz"}
    return {k: str(tmp_path / v) for k, v in names.items()} | {"RES": str(results), "CURVE": str(curves)}


SCEN = str(MOVINGAI / "empty-16-16-random-1.scen")
NPY = "{DIR}/grid.npy"
# (argv, text the one error line must contain). {FILE} etc. are filled in by the fixture above.
CLI_CASES = [
    (["train", "S10", "--timesteps", "0"], "argument --timesteps: must be a positive integer, got '0'"),
    (["train", "S10", "--timesteps", "-1"], "argument --timesteps: must be a positive integer"),
    (["train", "S10", "--timesteps", "2.5"], "argument --timesteps: must be a positive integer"),
    (["train", "S10", "--seed", "-1"], "argument --seed: must be a positive integer, got '-1'"),
    (["train", "S10", "--save", "{FILE}/model"], "--save {FILE}/model.zip: its folder {FILE}: is a file"),
    (["train", "S10", "--save", "{DIR}"], "--save {DIR}: is a folder; give a file name (e.g. {DIR}/model)"),
    (["train", "S10", "--tensorboard-log", "{FILE}/runs"], "--tensorboard-log {FILE}/runs: is under the file"),
    (["train"], "give an env (GridS20-v0, S20, a gymnasium id) or a map file"),
    (["train", "--start", "1,1"], "--start/--goal need a map file: --map FILE"),
    (["train", "--map", "{DIR}/missing.map"], "{DIR}/missing.map: no such map file"),
    (["train", "--map", "{FILE}", "--start", "a,b"], "argument --start: the cell must be ROW,COL"),
    (["train", "--scen", SCEN, "--scen-index", "0,1"], "train runs one scenario: give one --scen-index"),
    (["train", "--scen", SCEN, "--scen-index", "999"], "scenario index 999 out of range"),
    (["train", "--scen-index", "1"], "--scen-index needs --scen FILE"),
    (["compare", "--seeds", "0"], "argument --seeds: must be a positive integer, got '0'"),
    (["compare", "--variants", ""], "nothing to run: --variants is empty and no --baselines or --deep"),
    (["compare", "--variants", "c", "--distances", ""], "--distances is empty, but variants c and d need"),
    (["compare", "--maps", ""], "no maps: give --maps S10,S20 and/or a map file"),
    (["compare", "--jobs", "0"], "argument --jobs: must be a positive integer, got '0'"),
    (["compare", "--timesteps", "0"], "argument --timesteps: must be a positive integer, got '0'"),
    (["compare", "--deep-steps", "0"], "argument --deep-steps: must be a positive integer"),
    (["compare", "--deep-seeds", "0"], "argument --deep-seeds: must be a positive integer"),
    (["compare", "--greedy-every", "0"], "argument --greedy-every: must be a positive integer"),
    (["compare", "--dask-timeout", "0"], "argument --dask-timeout: must be a positive number"),
    (["compare", "--out", "{FILE}"], "--out {FILE}: is a file; give a folder"),
    (["compare", "--out", "{FILE}/results"], "--out {FILE}/results: is under the file"),
    (["compare", "--tensorboard-log", "{FILE}"], "--tensorboard-log {FILE}: is a file"),
    (["compare", "--map", "{FILE}", "--scen", SCEN], "{FILE}: scen= is only meaningful for MovingAI .map files"),
    (["compare", "--map", "{FILE}", "--goal", "0,0", "--scen", SCEN], "give either --scen (start and goal from the"),
    (["compare", "--scen", "{DIR}/none.scen"], "{DIR}/none.scen: no such scenario file"),
    (["compare", "--scen", SCEN, "--scen-index", "x"], "argument --scen-index: the scenario indices must be"),
    (
        ["plot", "--results", "{DIR}", "--out", "{DIR}/fig"],
        "no cells.jsonl in {DIR}: run `sb3-iql compare --out {DIR}` first",
    ),
    (["plot", "--results", "{DIR}/nothing", "--out", "{DIR}/fig"], "{DIR}/nothing: no such results folder"),
    (["plot", "--results", "{EMPTY}", "--out", "{DIR}/fig"], "{EMPTY}/cells.jsonl holds no cell records yet"),
    (["plot", "--results", "{NPZ}", "--out", "{DIR}/fig"], "{CURVE}: not a readable curves file"),
    (["plot", "--results", "{RES}", "--out", "{FILE}/fig"], "plot --out {FILE}/fig: is under the file"),
    (
        ["plot", "--results", "{RES}", "--settings", "0123", "--out", "{DIR}/fig"],
        "--settings 0123: no cells of these settings",
    ),
    (["demo", "--env", "bad"], "argument --env: unknown env 'bad'; use one of"),
    (["demo", "--timesteps", "-1"], "argument --timesteps: must be a positive integer, got '-1'"),
    (
        ["demo", "--env", "FrozenLake-v1", "--timesteps", "10"],
        "the demo needs a grid env (an sb3_iql GridEnv such as 'GridS20-v0'), got FrozenLakeEnv",
    ),
    (["demo", "--figure", "{FILE}/path.png"], "--figure {FILE}/path.png: its folder {FILE}: is a file"),
]


@pytest.mark.parametrize(("argv", "expected"), CLI_CASES, ids=[" ".join(a)[:60] for a, _ in CLI_CASES])
def test_cli_bad_input_is_one_line_and_exit_2(
    argv: list[str], expected: str, paths: dict[str, str], capsys: pytest.CaptureFixture[str]
) -> None:
    argv = [a.format(**paths) for a in argv]
    t0 = time.perf_counter()
    try:
        code = main(argv)
    except SystemExit as exc:  # argparse's own errors
        code = exc.code  # type: ignore[assignment]
    err = capsys.readouterr().err.strip()
    assert code == 2
    assert len(err.splitlines()) == 1 and "Traceback" not in err, err
    assert err.startswith(("sb3-iql: error: ", f"sb3-iql {argv[0]}: error: "))
    assert expected.format(**paths) in err
    assert time.perf_counter() - t0 < 20  # refused before any training


def test_bad_save_path_is_refused_before_training(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    (tmp_path / "file").write_text("x")
    t0 = time.perf_counter()  # 10^9 steps would take hours: the check must come first
    assert main(["train", "S10", "--timesteps", "1000000000", "--save", str(tmp_path / "file" / "m")]) == 2
    assert time.perf_counter() - t0 < 5 and "--save" in capsys.readouterr().err


def test_unreachable_dask_scheduler_fails_fast(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    pytest.importorskip("distributed")
    t0 = time.perf_counter()
    argv = ["compare", "--maps", "S10", "--seeds", "1", "--variants", "a", "--out", str(tmp_path)]
    assert main([*argv, "--dask-scheduler", "tcp://127.0.0.1:9", "--dask-timeout", "1"]) == 2
    err = capsys.readouterr().err.strip()
    assert time.perf_counter() - t0 < 10 and len(err.splitlines()) == 1
    assert "dask scheduler 'tcp://127.0.0.1:9': no scheduler answered within 1 s" in err
    assert not (tmp_path / "cells.jsonl").exists()  # nothing started


@pytest.mark.parametrize("argv", [["demo", "--env", "bad"], ["compare", "--seeds", "0"], ["plot", "--results", "."]])
def test_real_process_prints_no_traceback(argv: list[str], tmp_path: Path) -> None:
    done = subprocess.run(
        [sys.executable, "-m", "sb3_iql.cli.commands", *argv], capture_output=True, text=True, cwd=tmp_path
    )
    assert done.returncode == 2 and done.stdout == ""
    assert len(done.stderr.strip().splitlines()) == 1 and "Traceback" not in done.stderr


@pytest.mark.parametrize("algo", ["dqn", "ppo"])
def test_another_algorithms_zip_is_a_clear_error(algo: str, tmp_path: Path) -> None:
    from stable_baselines3 import DQN, PPO

    cls = {"dqn": DQN, "ppo": PPO}[algo]
    kwargs = {"learning_starts": 10, "buffer_size": 100} if algo == "dqn" else {"n_steps": 16, "batch_size": 16}
    cls("MlpPolicy", "GridS10-v0", **kwargs).save(tmp_path / algo)
    policy = "DQN stable_baselines3.dqn.policies.DQNPolicy" if algo == "dqn" else "policy stable_baselines3.common"
    with pytest.raises(ValueError, match=rf"{algo}: saved by another algorithm \({policy}"):
        check_saved_policy(str(tmp_path / algo))
    IQL("GridS10-v0").save(tmp_path / "iql")
    check_saved_policy(tmp_path / "iql.zip")  # an IQL zip passes


@pytest.mark.xfail(
    "load" not in IQL.__dict__, reason="IQL.load must call check_saved_policy (sb3_iql/iql/iql.py)", strict=True
)
def test_iql_load_of_a_dqn_zip_names_the_file(tmp_path: Path) -> None:
    from stable_baselines3 import DQN

    DQN("MlpPolicy", "GridS10-v0", learning_starts=10, buffer_size=100).save(tmp_path / "dqn")
    with pytest.raises(ValueError, match="saved by another algorithm"):
        IQL.load(tmp_path / "dqn")


def test_api_bad_inputs_name_the_argument() -> None:
    from sb3_iql.experiments.cells import make_cells
    from sb3_iql.grid.maps import GridMap, load_builtin_map

    for kwargs, name in (
        ({"seeds": 0}, "seeds must be at least 1"),
        ({"seeds": [-1]}, "seeds must be non-negative"),
        ({"seeds": 1, "variants": ""}, "nothing to run"),
        ({"seeds": 1, "deep": ["dqn"], "deep_seeds": 0}, "deep seeds must be at least 1"),
    ):
        with pytest.raises(ValueError, match=name):
            make_cells(["S10"], **kwargs)  # type: ignore[arg-type]
    s20 = load_builtin_map("S20")
    with pytest.raises(ValueError, match="map name 'S10' is taken by a built-in map"):
        make_cells([GridMap(s20.grid, s20.start, s20.goal, name="S10")], 1)
