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


def test_the_model_state_of_an_old_zip_reads_through_the_public_properties() -> None:
    model = IQL.load(ZIP, env="GridS10-v0")
    assert model.warm_started is model._warm_started is True  # what the zip saved, under its private name
    model.learn(200)
    assert model.tracker is model._tracker and model.checks_greedy and model.map_adapter is None


VOCABULARY_ZIP = ZIP.with_name("iql_s10_before_vocabulary.zip")


def test_a_zip_saved_before_the_greedy_vocabulary_loads() -> None:
    """``iql_s10_before_vocabulary.zip`` was saved at commit c9ec3cb (3,000 steps on S10, seed 3), when a
    tracker's history held ``ok`` and its checks ``ok``, ``length``, ``id``, ``res``: they load under the
    record's names (``success``; ``greedy_success``, ``greedy_length``, ``greedy_path_id``, ``greedy_residual``)."""
    expected = json.loads(VOCABULARY_ZIP.with_suffix(".json").read_text())
    model = IQL.load(VOCABULARY_ZIP, env="GridS10-v0")
    tracker = model._tracker
    assert list(tracker.history.fields) == ["length", "ret", "success"]
    assert list(tracker.checks.fields) == ["greedy_success", "greedy_length", "greedy_path_id", "greedy_residual"]
    assert (tracker.n_episodes, len(tracker.greedy), tracker.settled) == (
        expected["n_episodes"], expected["checks"], expected["settled"]
    )  # fmt: skip
    assert tracker.result is not None and tracker.result.d == expected["d"]
    assert list(tracker.greedy[-1]) == expected["last_check"]
    assert int(tracker.lengths.sum()) == expected["lengths_sum"]
    assert int(tracker.successes.sum()) == expected["successes"]
    xor = 0
    for check in tracker.greedy:
        xor ^= check.path_id
    assert xor == expected["path_ids_xor"]
    model.learn(200, reset_num_timesteps=False, engine="python")  # the step loop goes on feeding the loaded tracker
    assert tracker.n_episodes > expected["n_episodes"] and len(tracker.checks["greedy_path_id"]) == tracker.n_episodes
