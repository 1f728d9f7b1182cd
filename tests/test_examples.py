"""The example scripts run (smoke mode: small budgets)."""

from __future__ import annotations

import runpy
import sys
from pathlib import Path

import pytest

EXAMPLES = Path(__file__).resolve().parents[1] / "examples"


@pytest.mark.parametrize(
    ("script", "argv", "expect"),
    [
        ("quickstart.py", ["--timesteps", "500000"], "loaded model: return -35.0711"),
        ("custom_map.py", ["--index", "3", "--timesteps", "60000"], "scenario file says"),
        ("compare_deep_baselines.py", ["--seeds", "1", "--deep-steps", "1500", "--out", "{tmp}"], "summary"),
    ],
)
def test_example_runs(script: str, argv: list[str], expect: str, monkeypatch, capsys, tmp_path) -> None:
    monkeypatch.setattr(sys, "argv", [script, *(a.format(tmp=tmp_path) for a in argv)])
    runpy.run_path(str(EXAMPLES / script), run_name="__main__")
    assert expect in capsys.readouterr().out
