"""The paper presets: every Table 7 value, the ε schedule and the initialisation docs/paper.md states,
overrides, save/load, and what "paper-converging" changes."""

from __future__ import annotations

import math
import re
from pathlib import Path

import numpy as np
import pytest

from sb3_iql import IQL
from sb3_iql.common.callbacks import StopTrainingOnConvergence
from sb3_iql.iql.many_seeds import run_batch
from sb3_iql.iql.settings import DEFAULTS, preset_settings
from sb3_iql.iql.variants import BASELINE_EXPLORATION, CONVERGING_CHANGES, PRESETS, variant_kwargs
from sb3_iql.iql.warm_start import pheromone_to_q

DOC = Path(__file__).resolve().parents[1] / "docs" / "paper.md"


def paper(**kw: object) -> IQL:
    return IQL("GridS10-v0", preset="paper", seed=0, **kw)


# ------------------------------------------------------------------ Table 7, one test per value
def test_table7_learning_rate_is_0_3() -> None:
    assert paper().learning_rate == 0.3


def test_table7_discount_factor_is_0_95() -> None:
    assert paper().gamma == 0.95


def test_table7_q_table_initialisation_is_9_3397_on_every_entry() -> None:
    model = paper(**variant_kwargs("a"))
    assert model.q_init == 9.3397
    assert np.all(model.q_table == 9.3397)


def test_table7_rho0_is_the_mu0_of_the_paper_mode_uch() -> None:
    model = paper()
    assert model.mu0 == 0.016
    assert model._shaping is not None and model._shaping.mu0 == 0.016
    assert (model.uch_mode, model.distance) == ("paper", "chebyshev")


def test_table7_convergence_iterations_average_is_the_window_of_10() -> None:
    model = paper()
    assert model.convergence_window == 10
    assert model._tracker.window == 10


def test_table7_convergence_target_is_the_settled_tolerance_0_25() -> None:
    model = paper()
    assert model.convergence_tolerance == 0.25
    assert model._tracker.tolerance == 0.25


# ------------------------------------------------------------------ the readings docs/paper.md states
def test_the_literal_preset_is_epsilon_greedy_with_the_baselines_decay() -> None:
    model = paper(**variant_kwargs("a")).learn(3_000)
    assert (model.exploration_initial_eps, model.exploration_decay, model.exploration_final_eps) == (0.5, 0.99, 0.0)
    assert {k: PRESETS["paper"][k] for k in BASELINE_EXPLORATION} == BASELINE_EXPLORATION
    k = model._episode_num
    assert k > 0
    assert model.exploration_rate == pytest.approx(0.5 * 0.99**k)


def test_the_literal_preset_initialises_by_steps_6_7_bonus_mapping() -> None:
    """Q0 = q_init + scale · τ/max τ everywhere, plus scale on PACO's path (scale = its best length)."""
    model = paper(**variant_kwargs("b"))
    assert model.paco_kwargs == {"mapping": "bonus"}
    model.learn(0)
    callback = model.variant_on(model.env).warm_start
    assert callback is not None and callback.mapping == "bonus"
    built = model.q_table.copy()
    # the same warm start again, rebuilt by hand from PACO's result
    again = paper(**variant_kwargs("b"))
    warm = again.variant_on(again.env).warm_start
    warm.init_callback(again)
    res = warm.build(again.env.envs[0].unwrapped, again.q_table.copy(), 0)
    grid = again.env.envs[0].unwrapped
    states = [grid.grid_map.to_state(c) for c in res.detail.best_path]
    detail = res.detail
    by_hand = pheromone_to_q(detail.pheromone, states, detail.best_actions, 9.3397, detail.best_length, "bonus")
    np.testing.assert_array_equal(built, by_hand)
    assert np.all(built >= 9.3397)  # the literal reading only raises: every entry stays optimistic


def test_the_literal_preset_stops_at_the_papers_d() -> None:
    model = paper(**variant_kwargs("a"))
    assert model.convergence_rule == "paper"
    cb = StopTrainingOnConvergence()
    model.learn(400_000, callback=cb)
    assert cb.rule_for(model) == "paper"
    assert cb.stopped_episode == model.convergence.d + 9  # stopped when the 10-episode window closed
    lr = run_batch("GridS10-v0", [0], 400_000, preset="paper", **variant_kwargs("a")).learners[0]
    assert lr.stopped and len(lr.episode_lengths) == lr.convergence.d + 9


def test_docs_paper_md_lists_the_presets_values() -> None:
    text = DOC.read_text()
    lit, conv = preset_settings("paper"), preset_settings("paper-converging")
    for key, default in DEFAULTS.items():
        line = f"| `{key}` | `{default!r}` | `{lit[key]!r}` | `{conv[key]!r}` |"
        assert line in text, line
    for key in CONVERGING_CHANGES:
        assert re.search(rf"^\* `{key}`", text, re.M), key


# ------------------------------------------------------------------ the mechanism
def test_get_settings_lists_every_preset_setting() -> None:
    settings = paper().get_settings()
    assert set(settings) == set(DEFAULTS)
    assert settings == preset_settings("paper")
    assert IQL("GridS10-v0").get_settings() == DEFAULTS


def test_explicit_arguments_beat_the_preset_and_paco_kwargs_merge() -> None:
    model = paper(gamma=1.0, exploration_initial_eps=0.0, paco_kwargs={"n_ants": 8}, convergence_rule="settled")
    assert (model.gamma, model.exploration_initial_eps, model.convergence_rule) == (1.0, 0.0, "settled")
    assert model.paco_kwargs == {"mapping": "bonus", "n_ants": 8}
    assert model.q_init == 9.3397


def test_epsilon_zero_under_the_preset_stays_zero() -> None:
    model = paper(exploration_initial_eps=0.0, **variant_kwargs("a")).learn(2_000)
    assert model.exploration_decay == 0.99 and model.exploration_rate == 0.0


def test_save_load_keeps_the_resolved_settings(tmp_path: Path) -> None:
    model = paper()
    model.save(tmp_path / "m")
    loaded = IQL.load(tmp_path / "m")
    assert loaded.get_settings() == model.get_settings()
    assert loaded.preset == "paper"


def test_unknown_convergence_rule() -> None:
    with pytest.raises(ValueError, match="unknown convergence_rule 'soon'; valid: settled, paper"):
        IQL("GridS10-v0", convergence_rule="soon")


def test_paper_converging_changes_only_what_it_lists() -> None:
    lit, conv = preset_settings("paper"), preset_settings("paper-converging")
    changed = {k for k in DEFAULTS if lit[k] != conv[k]}
    assert changed == set(CONVERGING_CHANGES)
    assert all(len(why) > 40 for why in CONVERGING_CHANGES.values())  # each with its reason
    for key in ("learning_rate", "gamma", "q_init", "paco_kwargs", "exploration_decay", "convergence_rule"):
        assert conv[key] == lit[key], key  # the rest of Table 7 and the literal readings stay


@pytest.mark.slow
@pytest.mark.parametrize("name", ["S10", "S20"])
def test_paper_converging_converges_where_the_literal_preset_does_not(name: str) -> None:
    budget = {"S10": 200_000, "S20": 600_000}[name]
    kw = variant_kwargs("d")
    conv = run_batch(f"Grid{name}-v0", 4, budget, preset="paper-converging", **kw).learners
    assert all(lr.convergence.converged for lr in conv)
    lit = run_batch(f"Grid{name}-v0", 2, budget, preset="paper", **kw).learners
    assert not any(lr.convergence.converged for lr in lit)
    assert all(math.isfinite(lr.ratio) for lr in conv)


# ---------------------------------------------------------------------------------------------- the record
def test_the_signature_shows_the_defaults_and_the_record_holds_them() -> None:
    """IQL.__init__ states each setting's default as SB3's algorithms do; those are IQLSettings' field defaults
    and at most 8 parameters default to None (each meaning "none", not "look it up")."""
    import dataclasses
    import inspect

    from sb3_iql.iql.settings import IQLSettings

    params = inspect.signature(IQL.__init__).parameters
    assert sum(p.default is None for p in params.values()) <= 8
    for field in dataclasses.fields(IQLSettings):
        assert params[field.name].default == field.default, field.name
    record = IQL("GridS10-v0").settings
    assert record == IQLSettings(q_init=0.0) and record.as_dict() == DEFAULTS
    with pytest.raises(dataclasses.FrozenInstanceError):
        record.gamma = 0.5  # type: ignore[misc]


def test_a_setting_passed_at_its_default_value_beats_the_preset() -> None:
    """``gamma=1.0`` is IQL's default and also what the caller asked for: the preset's 0.95 must not replace it;
    a setting passed as None is the preset's, as before."""
    passed = IQL("GridS10-v0", preset="paper", gamma=1.0, convergence_rule="settled")
    assert passed.gamma == 1.0 and passed.convergence_rule == "settled"
    assert passed.learning_rate == PRESETS["paper"]["learning_rate"]  # not passed: the preset's
    assert IQL("GridS10-v0", preset="paper", gamma=None).gamma == PRESETS["paper"]["gamma"]
    merged = IQL("GridS10-v0", preset="paper", paco_kwargs={"n_ants": 8}).paco_kwargs
    assert merged == {"mapping": "bonus", "n_ants": 8}  # merged over the preset's
