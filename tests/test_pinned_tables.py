"""Behaviour pinned across refactors: the Q-table of every variant on S10-S30, on both engines, is
bit for bit the one recorded with the code before the layout move (tests/data/pinned_tables.json:
the first 16 hex digits of the SHA-256 of the table's bytes, same seed, same budget)."""

from __future__ import annotations

import hashlib
import json
from pathlib import Path

import pytest

from sb3_iql import IQL
from sb3_iql.iql.variants import variant_kwargs

PINS = json.loads((Path(__file__).parent / "data" / "pinned_tables.json").read_text())
TABLES = PINS["sha256_16_of_q_table_bytes"]


def _kwargs(variant: str) -> dict:
    return {"planning_steps": 8} if variant == "d+planning8" else variant_kwargs(variant)


@pytest.mark.parametrize("key", sorted(TABLES))
def test_the_table_is_the_one_recorded_before_the_move(key: str) -> None:
    name, variant, engine = key.split("/")
    budget = PINS["budgets"][f"{name}/{variant}" if variant == "d+planning8" else name]
    model = IQL(f"Grid{name}-v0", seed=PINS["seed"], **_kwargs(variant)).learn(budget, engine=engine)
    assert hashlib.sha256(model.q_table.tobytes()).hexdigest()[:16] == TABLES[key]
