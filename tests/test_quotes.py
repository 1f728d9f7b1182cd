"""What the docs quote from the paper is the paper's wording, and the same wherever it is quoted.

The paper (Liu et al., arXiv:2501.05411) is not in the repository: the passages below are copied
from its text, each with its section, step or table. docs/paper.md's reading table must quote them;
the README, every page of docs/ and the package's docstrings may quote only those words where they
name the step, and never the old misquote of Step 7.
"""

from __future__ import annotations

import re
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
#: where in the paper → its words (as printed, case aside)
PAPER = {
    "Step 6": "the best solution found is output as the initial value of the Q table",
    "Step 7": "The initial utility value of the ant taking different actions in each state is the IQL "
    "algorithm's initial value",
    "§3.1": "the probability of choosing a path is proportional to the pheromone concentration on that path",
    "Step 3": "randomly place ants at the start of the map",
    "Table 7": "Convergence target",
}
MISQUOTES = ("raise q in proportion to the pheromone", 'step 7 says "in proportion')


def texts() -> dict[str, str]:
    files = [ROOT / "README.md", *sorted((ROOT / "docs").glob("*.md")), *sorted((ROOT / "sb3_iql").rglob("*.py"))]
    return {str(f.relative_to(ROOT)): " ".join(f.read_text(encoding="utf-8").split()) for f in files}


def _norm(text: str) -> str:
    return " ".join(text.lower().replace("’", "'").split())


@pytest.mark.parametrize("where", list(PAPER))
def test_the_reading_table_quotes_the_paper(where: str) -> None:
    assert _norm(PAPER[where]) in _norm((ROOT / "docs" / "paper.md").read_text(encoding="utf-8"))


def test_no_page_repeats_the_step_7_misquote() -> None:
    found = [(name, m) for name, text in texts().items() for m in MISQUOTES if m in _norm(text)]
    assert not found


def test_every_quote_beside_step_6_or_7_is_the_papers_wording() -> None:
    """A quotation of four words or more within 200 characters after "Step 6"/"Step 7"/"Steps 6–7" is
    part of one of the quoted passages (README, docs/ and docstrings alike)."""
    passages = [_norm(p) for p in PAPER.values()]
    checked = 0
    for name, text in texts().items():
        for step in re.finditer(r"Steps? ?6|Steps? ?7|Steps 6–7", text):
            window = text[step.end() : step.end() + 200]
            for quote in re.findall(r"\"([^\"]{12,})\"", window):
                if len(quote.split()) < 4:
                    continue
                checked += 1
                assert any(_norm(quote) in p for p in passages), f"{name}: {quote!r} beside {step.group()}"
    assert checked >= 3  # the README, docs/paper.md and warm_start.py quote them
