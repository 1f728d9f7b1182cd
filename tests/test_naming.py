"""The name IQL is spelled out as Improved Q-learning wherever a listing could read it as Implicit Q-Learning."""

from __future__ import annotations

import importlib.metadata

import pytest

import sb3_iql
from sb3_iql.cli.commands import build_parser


def test_package_and_cli_say_improved_q_learning(capsys) -> None:
    assert "Improved Q-learning (IQL" in importlib.metadata.metadata("sb3-iql")["Summary"]
    assert sb3_iql.__doc__ is not None and "Improved Q-learning (IQL)" in sb3_iql.__doc__.splitlines()[0]
    help_text = " ".join(build_parser().format_help().split())
    assert "Improved Q-learning (IQL" in help_text and "not Implicit Q-Learning" in help_text
    with pytest.raises(SystemExit):
        build_parser().parse_args(["train", "-h"])
    assert "iql: Improved Q-learning" in " ".join(capsys.readouterr().out.split())


def test_zoo_listing_says_improved_q_learning(capsys) -> None:
    pytest.importorskip("rl_zoo3")
    from sb3_iql.cli.zoo import main

    assert main(["--help"]) == 0
    assert "iql = sb3_iql.IQL (tabular Improved Q-learning" in capsys.readouterr().out
    with pytest.raises(SystemExit):  # rl_zoo3's own help follows the note
        main(["train", "-h"])
    out = capsys.readouterr().out
    assert out.index("iql = sb3_iql.IQL (tabular Improved Q-learning") < out.index("--algo")
