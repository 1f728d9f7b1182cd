"""The sb3-iql command line: train, demo, errors."""

from __future__ import annotations

import subprocess
import sys

import pytest

from sb3_iql import IQL
from sb3_iql.cli.commands import main


def test_train_saves_a_loadable_model(tmp_path, capsys) -> None:
    path = tmp_path / "m"
    assert main(["train", "S10", "--timesteps", "5000", "--no-progress", "--save", str(path)]) == 0
    out = capsys.readouterr().out
    assert "greedy / optimal" in out and "1.0000" in out
    assert IQL.load(str(path)).q_table.shape == (100, 8)


def test_train_plain_q_learning_until_convergence(capsys) -> None:
    main(["train", "GridS10-v0", "--algo", "ql", "--timesteps", "100000", "--no-progress", "--stop-on-convergence"])
    out = capsys.readouterr().out
    assert "not converged" not in out


@pytest.mark.parametrize(
    ("argv", "message"),
    [
        (["train", "S99"], "unknown env 'S99'; use one of"),
        (["train", "S10", "--algo", "sac"], "invalid choice: 'sac' (choose from 'iql', 'ql', 'dqn', 'ppo')"),
        (["train", "S10", "--variant", "e"], "invalid choice: 'e'"),
        (["train", "S10", "--distance", "cosine"], "invalid choice: 'cosine'"),
    ],
)
def test_bad_names_give_one_line_errors(argv: list[str], message: str, capsys) -> None:
    with pytest.raises(SystemExit) as exc:
        main(argv)
    assert exc.value.code == 2
    err = capsys.readouterr().err
    assert message in err and "Traceback" not in err


def test_demo_smoke(capsys, tmp_path) -> None:
    figure = tmp_path / "path.png"
    main(["demo", "--env", "GridS10-v0", "--timesteps", "60000", "--figure", str(figure)])
    out = capsys.readouterr().out
    assert "J (paper eq. 9) of the paper's IQL over Q-learning" in out
    assert "d) the paper's IQL" in out and "IQL's defaults" in out and "planning backups" in out
    assert figure.stat().st_size > 0


def test_compare_reports_the_planning_backups_to_the_optimum(tmp_path, capsys) -> None:
    import json

    out = tmp_path / "results"
    argv = ["compare", "--maps", "S10", "--variants", "d,d-planning", "--seeds", "2", "--jobs", "1"]
    assert main([*argv, "--out", str(out)]) == 0
    records = [json.loads(line) for line in (out / "cells.jsonl").read_text().splitlines()]
    planned = sorted((r for r in records if r["variant"] == "d-planning"), key=lambda r: r["seed"])
    plain = sorted((r for r in records if r["variant"] == "d"), key=lambda r: r["seed"])
    assert len(planned) == len(plain) == 2
    assert all(
        r["backups_to_optimum"] > 0 and r["steps_to_optimum"] < p["steps_to_optimum"]
        for r, p in zip(planned, plain, strict=True)
    )
    assert all(r["backups"] == 0 for r in plain)
    assert "backups to optimum" in (out / "summary.md").read_text()


def test_console_script_help() -> None:
    result = subprocess.run(
        [sys.executable, "-m", "sb3_iql.cli.commands", "--help"], capture_output=True, text=True, check=True
    )
    assert "train" in result.stdout and "zoo" in result.stdout
