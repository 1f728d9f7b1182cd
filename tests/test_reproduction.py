"""`sb3-iql reproduce` at smoke size: one seed, a small budget, the report's tables written."""

from __future__ import annotations

from pathlib import Path

import pytest

from sb3_iql.cli.commands import main
from sb3_iql.common.metrics import improvement_index
from sb3_iql.paper import tables as paper
from sb3_iql.paper.reproduction import TABLE_ROWS, plan, run_reproduction


def test_reproduce_smoke_writes_every_table(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    out = tmp_path / "reproduction.md"
    argv = ["reproduce", "--seeds", "1", "--maps", "S10,S20", "--timesteps", "20000", "--out", str(out)]
    assert main([*argv, "--command-line", "sb3-iql " + " ".join(argv)]) == 0
    text = out.read_text()
    for heading in (
        "## Machine (Table 8)",
        "## What can be compared, and what cannot",
        "## The presets",
        "## Tables 9–11: the variants on S10",
        "## Tables 9–11: the variants on S20",
        "## Table 12: d against a, per distance",
        "## The literature baselines on S10 (Table 13)",
        "## The literature baselines on S20 (Table 14)",
    ):
        assert heading in text, heading
    assert "157 / 147 / 2,543.26" in text  # Table 9's row a beside ours
    assert "165 / 155 / 2,543.26" in text  # Table 13's row a (not Table 9's: printed so)
    assert "i5-8265U" in text and "sb3-iql reproduce --seeds 1" in text
    assert text.count("`paper-converging` |") >= 2 * (len(TABLE_ROWS) + 4)  # every row under both presets
    assert "(colony iterations)" in text  # QMABC's d is in other units: no J
    printed = capsys.readouterr().out
    assert "wrote" in printed and "converged" in printed


def test_plan_and_bad_names() -> None:
    rows = plan(["S10"], ["paper"], ["fiql", "qmabc"])
    assert rows[0] == ("paper", "S10", "iql", "a", "-") and rows[-1] == ("paper", "S10", "qmabc", "-", "-")
    assert len(rows) == len(TABLE_ROWS) + 2
    with pytest.raises(ValueError, match="unknown preset 'fast'"):
        run_reproduction(1, ["S10"], ["fast"])
    with pytest.raises(ValueError, match="unknown map 'S40'"):
        run_reproduction(1, ["S40"])


def test_paper_tables_are_consistent_where_the_paper_is() -> None:
    """Table 12 follows from Tables 9–11 (with eq. 9's return term read as (e2 − e1)/|e1|); §4.3's
    reductions follow from Tables 13–14, except its "20.11 %" for IQL on 20×20 (23.11 % by Table 14)."""
    for m in ("S10", "S20", "S30"):
        a = paper.paper_row("9-11", m, "a")
        d = paper.paper_row("9-11", m, "d", "chebyshev")
        assert a is not None and d is not None
        assert improvement_index(a, d) == pytest.approx(paper.TABLE_12_J[m], abs=0.006)
        assert 100 * (a[1] - d[1]) / a[1] == pytest.approx(paper.TABLE_12[("chebyshev", "d")][m], abs=0.006)
    for m, reductions in paper.TEXT_D_REDUCTION.items():
        base = paper.paper_row("13-14", m, "a")
        assert base is not None
        for algo, printed in reductions.items():
            row = paper.paper_row("13-14", m, algo)
            assert row is not None
            got = 100 * (base[1] - row[1]) / base[1]
            if (m, algo) == ("S20", "d"):
                assert got == pytest.approx(23.11, abs=0.006) and printed == 20.11  # the text's typo
            else:
                assert got == pytest.approx(printed, abs=0.006), (m, algo)
    # Table 13's Q-learning row on 10×10 is not Table 9's
    assert paper.paper_row("13-14", "S10", "a")[:2] == (165, 155)  # type: ignore[index]
    assert paper.paper_row("9-11", "S10", "a")[:2] == (157, 147)  # type: ignore[index]


def test_baselines_run_under_the_presets_exploration() -> None:
    """§4.3 Step 3, "all algorithms run under the same conditions": a baseline's own ε schedule is
    dropped, so the preset's α, γ, Q0 and ε apply to it as to IQL."""
    from sb3_iql import IQL
    from sb3_iql.paper.reproduction import EXPLORATION_KEYS, _iql_kwargs

    for name in ("fiql", "dfql", "ppql"):
        kw = _iql_kwargs(name, "-", "-")
        assert not set(kw) & set(EXPLORATION_KEYS)
        model = IQL("GridS10-v0", preset="paper", **kw)
        iql = IQL("GridS10-v0", preset="paper")
        keys = ("learning_rate", "gamma", "q_init", "exploration_initial_eps", "exploration_decay")
        assert all(getattr(model, k) == getattr(iql, k) for k in keys), name
