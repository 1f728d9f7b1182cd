"""A model zip saved before the layer folders (0.2.0) still loads and trains on.

``tests/data/saved_models/iql_s10_before_layout.zip`` was saved by the old layout. Its pickled attributes name module
paths (below ``sb3_iql``: engine.sweeping, history, iql.policies, metrics, warm_start); those that moved are answered by
the top-level package with the
modules that hold them now.
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np

from sb3_iql import IQL

ZIP = Path(__file__).resolve().parent / "data" / "saved_models" / "iql_s10_before_layout.zip"


def test_a_zip_saved_before_the_layout_loads() -> None:
    expected = json.loads(ZIP.with_suffix(".json").read_text())
    model = IQL.load(ZIP, env="GridS10-v0")
    q = np.asarray(model.policy.q_table, dtype=float)
    assert list(q.shape) == expected["shape"] and np.isclose(q.sum(), expected["sum"])
    assert type(model.convergence).__module__ == "sb3_iql.common.metrics"
    assert type(model.warm_start).__module__ == "sb3_iql.iql.warm_start"
    model.learn(200)  # it trains on
