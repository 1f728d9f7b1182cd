"""The ablation's parts (docs/variants.md): the bound alone and the colony bound never start an entry
below its true value (exact values from value iteration, for measurement only) and reach the
optimum; a pessimistic entry locks a greedy learner out; b and d act and stop alike; Table 7's
convergence target is inert under the paper's rule, and said so."""

from __future__ import annotations

import numpy as np
import pytest

from sb3_iql import IQL, GridMap
from sb3_iql.envs import GridEnv
from sb3_iql.experiments.cells import make_cells
from sb3_iql.grid.bounds import free_space_distance, goal_distance
from sb3_iql.grid.mapgen import maze
from sb3_iql.grid.maps import load_builtin_map
from sb3_iql.iql.many_seeds import run_batch
from sb3_iql.iql.settings import preset_settings
from sb3_iql.iql.uch import UCHShaping
from sb3_iql.iql.variants import ABLATION, inert_settings, variant_kwargs
from sb3_iql.iql.warm_start import QTableWarmStart, WarmTable, colony_cells


def exact_q(grid: GridEnv, gamma: float) -> np.ndarray:
    """``Q*`` by value iteration on the env's tables (−inf where the goal cannot be reached)."""
    t, goal = grid.tables, grid.goal_state
    v = np.full(t.next_state.shape[0], -np.inf)
    v[goal] = 0.0
    for _ in range(20 * t.next_state.shape[0]):
        q = -t.cost + np.where(t.next_state == goal, 0.0, gamma * v[t.next_state])
        new = q.max(axis=1)
        new[goal] = 0.0
        if np.array_equal(new, v):
            return q
        v = new
    raise AssertionError("value iteration did not converge")


def initial_table(gm: GridMap, **iql_kwargs: object) -> np.ndarray:
    """The warm start's table of a real IQL model on ``gm``, built as ``learn`` builds it."""
    model = IQL(GridEnv(gm), seed=0, **iql_kwargs)
    callback, _ = model.variant_on(model.env)
    assert callback is not None
    callback.init_callback(model)
    return callback.build(GridEnv(gm), model.q_table.copy(), 0).table


def legal_reachable(grid: GridEnv, q_star: np.ndarray) -> np.ndarray:
    free = grid.grid_map.grid.ravel() == 0
    return np.isfinite(q_star) & ~grid.tables.blocked & free[:, None]


RANDOM_MAPS = [GridMap.random(n, 0.3, seed=seed) for n, seed in ((12, 1), (16, 2), (20, 3), (24, 4))]


@pytest.mark.parametrize("gamma", [1.0, 0.95])
@pytest.mark.parametrize("gm", RANDOM_MAPS, ids=lambda m: f"{m.name}")
def test_bound_alone_is_never_below_a_true_value(gm: GridMap, gamma: float) -> None:
    grid = GridEnv(gm)
    q_star = exact_q(grid, gamma)
    table = initial_table(gm, warm_start="bound", reward_shaping=None, gamma=gamma)
    ok = legal_reachable(grid, q_star)
    assert ok.sum() > 100
    assert np.all(table[ok] >= q_star[ok] - 1e-9)
    assert np.any(table[ok] > q_star[ok] + 0.5)  # a bound, not the exact values


@pytest.mark.parametrize("gm", RANDOM_MAPS[:2], ids=lambda m: f"{m.name}")
def test_bound_under_potential_uch_is_never_below_the_shaped_true_value(gm: GridMap) -> None:
    grid = GridEnv(gm)
    shaping = UCHShaping(gm, grid.tables, "euclidean", np.pi, "potential", 1.0)
    q_shaped = exact_q(grid, 1.0) - shaping.potential[:, None]  # Q' = Q − Φ(s) (Ng et al. 1999)
    table = initial_table(gm, warm_start="bound", reward_shaping="uch")
    ok = legal_reachable(grid, exact_q(grid, 1.0))
    assert np.all(table[ok] >= q_shaped[ok] - 1e-9)


@pytest.mark.parametrize("gm", [*RANDOM_MAPS[:3], maze(21, seed=4)], ids=lambda m: f"{m.name}")
def test_colony_bound_is_never_below_a_true_value_and_tighter_than_octile(gm: GridMap) -> None:
    grid = GridEnv(gm)
    q_star = exact_q(grid, 1.0)
    octile = initial_table(gm, warm_start="bound", reward_shaping=None)
    colony = initial_table(gm, warm_start="paco", reward_shaping=None, paco_kwargs={"mapping": "colony"})
    ok = legal_reachable(grid, q_star)
    assert np.all(colony[ok] >= q_star[ok] - 1e-9)
    assert np.all(colony[ok] <= octile[ok] + 1e-3 + 1e-9)  # + PACO's path bonus
    assert (colony[ok] < octile[ok] - 1e-6).sum() > 10


def test_free_space_distance_is_exact_when_every_cell_is_seen_and_octile_when_none() -> None:
    gm = maze(21, seed=1)
    grid = GridEnv(gm)
    v_star = exact_q(grid, 1.0).max(axis=1)
    reach = np.isfinite(v_star) & (gm.grid.ravel() == 0)
    reach[gm.goal_state] = False  # V*(goal) = 0: the episode ends there
    seen_all = free_space_distance(gm, grid.tables, np.ones(gm.n_states, dtype=bool))
    np.testing.assert_allclose(seen_all[reach], -v_star[reach], atol=1e-9)
    none = free_space_distance(gm, grid.tables, np.zeros(gm.n_states, dtype=bool))
    np.testing.assert_allclose(none, goal_distance(gm), atol=1e-9)
    with pytest.raises(ValueError, match="known must be"):
        free_space_distance(gm, grid.tables, np.ones(3, dtype=bool))


def test_colony_cells_are_the_cells_of_deposited_edges() -> None:
    gm = load_builtin_map("S10")
    grid = GridEnv(gm)
    tau = np.where(grid.tables.blocked, 0.0, 0.5)
    assert not colony_cells(tau, grid.tables).any()  # evaporation only: nobody walked
    s, a = gm.start_state, int(np.nonzero(~grid.tables.blocked[gm.start_state])[0][0])
    tau[s, a] = 0.9
    seen = colony_cells(tau, grid.tables)
    assert set(np.nonzero(seen)[0]) == {s, int(grid.tables.next_state[s, a])}


@pytest.mark.parametrize("part", ["bound", "colony"])
@pytest.mark.parametrize("gm", [RANDOM_MAPS[1], maze(21, seed=2)], ids=lambda m: f"{m.name}")
def test_bound_parts_reach_the_optimum(gm: GridMap, part: str) -> None:
    lr = run_batch(gm, [0], 2_000_000, n_jobs=1, track_greedy=True, **variant_kwargs(part)).learners[0]
    assert lr.stopped and lr.optimal and lr.to_optimum is not None


class _Pessimistic(QTableWarmStart):
    """The bound, with one entry set ``depth`` below its true value (a real warm start)."""

    def __init__(self, state: int, action: int, value: float) -> None:
        super().__init__()
        self.state, self.action, self.value = state, action, value

    def build(self, grid: GridEnv, q_table: np.ndarray, seed: int | None) -> WarmTable:
        from sb3_iql.grid.bounds import q_upper_bound

        table = q_upper_bound(grid.grid_map, grid.tables, 1.0)
        table[self.state, self.action] = self.value
        return WarmTable(table)


def test_one_pessimistic_entry_locks_a_greedy_learner_out_of_the_optimum() -> None:
    gm = GridMap(np.zeros((10, 10), dtype=np.uint8), start=(0, 0), goal=(9, 9))  # one optimal path: the diagonal
    grid = GridEnv(gm)
    q_star = exact_q(grid, 1.0)
    s = gm.start_state
    best = int(np.argmax(q_star[s]))
    assert np.sum(q_star[s] >= q_star[s, best] - 1e-9) == 1
    fair = run_batch(gm, [0], 200_000, n_jobs=1, warm_start="bound", reward_shaping=None).learners[0]
    assert fair.optimal
    low = q_star[s, best] - 10.0  # below every other first move's true value
    locked = run_batch(gm, [0], 200_000, n_jobs=1, warm_start=_Pessimistic(s, best, low), reward_shaping=None)
    assert not locked.learners[0].optimal
    assert locked.learners[0].q_table[s, best] == low  # never tried


@pytest.mark.parametrize("seed", [0, 1, 2])
@pytest.mark.parametrize(
    "gm", [load_builtin_map("S10"), load_builtin_map("S20"), GridMap.random(24, 0.25, seed=7)], ids=lambda m: m.name
)
def test_b_and_d_act_alike_and_d_stops_later_only_by_the_greedy_checks_ties(gm: GridMap, seed: int) -> None:
    """Potential UCH on top of the bound changes no choice (Wiewiora 2003): the same episodes and the
    same step to the optimum. d's settled stop comes later only because its greedy check's path flips
    between equally short paths whose shaped values differ by rounding (docs/variants.md)."""
    runs = {v: run_batch(gm, [seed], 2_000_000, n_jobs=1, track_greedy=True, **variant_kwargs(v)) for v in "bd"}
    b, d = runs["b"].learners[0], runs["d"].learners[0]
    assert b.stopped and d.stopped and b.optimal and d.optimal
    n = min(len(b.episode_lengths), len(d.episode_lengths))
    np.testing.assert_array_equal(b.episode_lengths[:n], d.episode_lengths[:n])
    np.testing.assert_allclose(b.episode_returns[:n], d.episode_returns[:n], atol=1e-9)  # unshaped returns
    assert b.to_optimum == d.to_optimum
    assert b.timesteps <= d.timesteps <= 1.10 * b.timesteps
    lengths = {v: r.learners[0].episodes.greedy_length for v, r in runs.items()}
    ids = {v: r.learners[0].episodes.greedy_path_id for v, r in runs.items()}
    tail = slice(b.to_optimum[0] if b.to_optimum else 0, n)  # once optimal: equally short paths, other cells
    np.testing.assert_allclose(lengths["b"][tail], lengths["d"][tail], atol=1e-9)
    if d.timesteps > b.timesteps:
        assert np.any(ids["b"][tail] != ids["d"][tail])


def test_paper_preset_convergence_target_is_inert_and_said_so() -> None:
    gm = load_builtin_map("S10")
    stops = [
        run_batch(gm, [0], 400_000, n_jobs=1, preset="paper", convergence_tolerance=tol).learners[0]
        for tol in (0.25, 1e-3, 100.0)
    ]
    assert all(lr.stopped for lr in stops)
    assert len({(lr.convergence.d, lr.timesteps) for lr in stops}) == 1  # the same stop with any tolerance
    assert IQL("GridS10-v0", preset="paper").inert_settings().keys() == {"convergence_tolerance"}
    assert "convergence_tolerance" in inert_settings(preset_settings("paper"))
    assert IQL("GridS10-v0").inert_settings() == {}


def test_ablation_parts_are_compare_variants() -> None:
    parts = [p for p in ABLATION if p not in "abcd"]
    cells = make_cells(["S10"], 1, parts, ["euclidean", "chebyshev"])
    assert [c.variant for c in cells] == parts  # the parts carry their own distance
    assert all(c.distance == "-" for c in cells)
    with pytest.raises(ValueError, match="unknown variant 'nope'"):
        make_cells(["S10"], 1, ["nope"])
    with pytest.raises(ValueError, match="unknown variant"):
        variant_kwargs("nope")
    with pytest.raises(ValueError, match="no closed form"):
        run_batch(
            load_builtin_map("S10"), [0], 1000, n_jobs=1, warm_start="bound", reward_shaping="uch", uch_mode="paper"
        )


def test_compare_cells_of_the_parts_run_and_report_their_costs() -> None:
    from sb3_iql.experiments.runner import run_cell

    recs = {c.variant: run_cell(c, {}) for c in make_cells(["S10"], [0], ["bound", "colony"])}
    assert recs["bound"]["greedy_success"] and recs["bound"]["paco_ant_steps"] is None  # no colony run
    assert recs["bound"]["label"].startswith("bound) ")
    assert recs["colony"]["paco_ant_steps"] > 0
    assert recs["colony"]["steps_to_optimum"] <= recs["bound"]["steps_to_optimum"]
