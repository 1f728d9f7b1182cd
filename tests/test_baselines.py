"""The literature baselines (sb3_iql.baselines): hand-computed pieces, goal reached on S10–S30, registry, errors."""

from __future__ import annotations

import math

import gymnasium as gym
import numpy as np
import pytest

from sb3_iql import IQL, GridEnv, GridMap
from sb3_iql.baselines import (
    BASELINES,
    QMABC,
    baseline_kwargs,
    grid_map_of,
    make_baseline,
    run_baseline,
    summarise,
)
from sb3_iql.baselines.dfql import APFWarmStart, apf_potential, apf_table, obstacle_distance
from sb3_iql.baselines.fiql import (
    FPAWarmStart,
    decode_path,
    levy_step,
    mantegna_sigma,
    path_table,
    polyline_cost,
    run_fpa,
)
from sb3_iql.baselines.hao import HaoReward, static_dynamic_offset
from sb3_iql.baselines.ppql import PredatorPreyReward, boundary_reward, predation_reward, smoothness_reward
from sb3_iql.baselines.qmabc import run_qmabc, strategy_best1, strategy_de, strategy_gbest, strategy_rand
from sb3_iql.iql.many_seeds import greedy_info, run_batch

SQRT2 = math.sqrt(2.0)
N, NE, E, SE, S, SW, W, NW = range(8)
#: step budget per seed within which every Q-learning baseline's greedy policy reaches the goal
BUDGET = {"S10": 200_000, "S20": 600_000, "S30": 1_500_000}


def open_map(n: int = 5, obstacles: tuple[tuple[int, int], ...] = ()) -> GridMap:
    grid = np.zeros((n, n), dtype=np.uint8)
    for cell in obstacles:
        grid[cell] = 1
    return GridMap(grid, start=(n - 1, 0), goal=(0, n - 1))


# ----------------------------------------------------------------------------- Hao static + dynamic reward
def test_hao_offset_hand_computed():
    grid = GridEnv(open_map(5, ((2, 2),)))  # start (4,0), goal (0,4)
    s = grid.grid_map.to_state
    off = static_dynamic_offset(grid, 100.0, 50.0, 2.0, "manhattan")
    assert off[s((4, 0)), N] == pytest.approx(2.0 * 1)  # Manhattan 8 → 7
    assert off[s((4, 0)), NE] == pytest.approx(2.0 * 2)  # 8 → 6
    assert off[s((4, 0)), S] == pytest.approx(-50.0)  # off the map: blocked, s' = s
    assert off[s((1, 3)), NE] == pytest.approx(100.0)  # into the goal: bonus, no dynamic term
    assert off[s((2, 1)), E] == pytest.approx(-50.0)  # into the obstacle
    assert off[s((3, 1)), NE] == pytest.approx(-50.0)  # diagonal cutting the obstacle's corner
    euc = static_dynamic_offset(grid, 100.0, 50.0, 1.0, "euclidean")
    assert euc[s((4, 0)), N] == pytest.approx(math.hypot(4, 4) - math.hypot(3, 4))
    sign = static_dynamic_offset(grid, 0.0, 0.0, 3.0, "manhattan", "sign")
    assert sign[s((3, 0)), S] == -3.0 and sign[s((3, 0)), NE] == 3.0
    shaping = HaoReward(distance="euclidean")(grid, 0.99)
    assert shaping.shape(-1.0, s((4, 0)), N, shaping.mu(7)) == pytest.approx(-1.0 + euc[s((4, 0)), N])


# ----------------------------------------------------------------------------- DFQL: APF
def test_obstacle_distance_and_potential_hand_computed():
    gm = open_map(5, ((2, 2),))
    d = obstacle_distance(gm).reshape(5, 5)
    assert d[2, 2] == 0.0 and d[0, 0] == 1.0  # the ring outside the map counts as obstacles
    assert d[2, 1] == 1.0 and d[1, 1] == pytest.approx(min(SQRT2, 2.0))
    u = apf_potential(gm, k_att=1.0, k_rep=0.0)  # attraction only: normalised Euclidean distance
    free = gm.grid.ravel() == 0
    rows, cols = np.divmod(np.arange(25), 5)
    rho = np.hypot(rows, cols - 4)
    np.testing.assert_allclose(u[free], rho[free] / rho[free].max())
    assert u[gm.goal_state] == 0.0 and u[gm.to_state((2, 2))] == 1.0
    rep = apf_potential(gm, k_att=1.0, k_rep=10.0, rho0=2.0)
    assert rep[gm.to_state((2, 1))] > u[gm.to_state((2, 1))]  # next to the obstacle: pushed up


@pytest.mark.parametrize("name", ["S10", "S20", "S30"])
def test_apf_greedy_policy_descends_the_potential(name):
    grid = GridEnv(name)
    u = apf_potential(grid.grid_map)
    q = apf_table(grid, u, q_init=0.0, q_scale=10.0)
    nxt, blocked = grid.tables.next_state, grid.tables.blocked
    free = np.flatnonzero((grid.grid_map.grid.ravel() == 0) & (np.arange(grid.grid_map.n_states) != grid.goal_state))
    greedy = q[free].argmax(axis=1)
    assert not blocked[free, greedy].any()  # never a blocked move
    u_next = u[nxt[free, greedy]]
    u_best = np.where(blocked[free], np.inf, u[nxt[free]]).min(axis=1)
    np.testing.assert_array_equal(u_next, u_best)  # steepest descent among the legal neighbours
    has_lower = u_best < u[free]
    assert has_lower.mean() > 0.9 and np.all(u_next[has_lower] < u[free][has_lower])
    assert np.all(q[blocked] < q[~blocked].min())


# ----------------------------------------------------------------------------- FIQL: FPA
def test_mantegna_levy_step_hand_computed():
    # λ = 1.5: Γ(2.5) sin(0.75π) / (Γ(1.25) · 1.5 · 2^0.25) = 0.581367... → σ = 0.6965745
    assert mantegna_sigma(1.5) == pytest.approx(0.6965745, abs=1e-6)
    assert mantegna_sigma(1.0) == pytest.approx(1.0)  # Γ(2) sin(π/2) / (Γ(1)·1·1) = 1
    assert levy_step(1.0, 1.0, 1.5) == pytest.approx(0.6965745, abs=1e-6)
    assert levy_step(0.5, -2.0, 1.5) == pytest.approx(0.6965745 * 0.5 / 2 ** (2 / 3), abs=1e-6)
    assert levy_step(np.array([2.0, -1.0]), np.array([0.5, 4.0]), 1.0) == pytest.approx([4.0, -0.25])
    rng = np.random.default_rng(0)
    steps = levy_step(rng.standard_normal(200_000), rng.standard_normal(200_000), 1.5)
    assert np.median(np.abs(steps)) < 1.0 < np.abs(steps).max() / 100  # heavy tail


def test_waypoint_decoding_hand_computed():
    gm = open_map(5, ((4, 2),))  # start (4,0), goal (0,4), obstacle on the bottom row
    via_corner = np.array([[[4.0, 4.0]]])  # start → (4,4) → goal: 4 E + 4 N, one move into (4,2)
    length, bad = polyline_cost(gm, via_corner)
    assert length[0] == pytest.approx(8.0) and bad[0] == 1
    straight = np.array([[[2.2, 1.8]]])  # rounds to (2,2): two diagonals, two diagonals
    length, bad = polyline_cost(gm, straight)
    assert length[0] == pytest.approx(4 * SQRT2) and bad[0] == 0
    path = decode_path(gm, straight[0])
    assert path.cells == [(4, 0), (3, 1), (2, 2), (1, 3), (0, 4)] and path.actions == [NE] * 4 and path.feasible
    cut = open_map(5, ((3, 0),))  # the first diagonal cuts (3,0)'s corner
    assert polyline_cost(cut, straight)[1][0] == 1
    loop = decode_path(gm, np.array([[0.0, 4.0], [0.0, 2.0]]))  # past the goal and back: the loop is cut
    assert loop.cells[-1] == (0, 4) and len(set(loop.cells)) == len(loop.cells)
    assert loop.length == pytest.approx(4 * SQRT2)


def test_fpa_deterministic_and_path_table_followed():
    grid = GridEnv("S10")
    a, b = run_fpa(grid.grid_map, seed=3), run_fpa(grid.grid_map, seed=3)
    assert np.array_equal(a.waypoints, b.waypoints) and a.path == b.path
    assert not np.array_equal(a.waypoints, run_fpa(grid.grid_map, seed=4).waypoints)
    assert np.all(np.diff(a.history) <= 0) and a.path.feasible
    q = path_table(grid, a.path, q_init=0.0, gamma=0.9, path_value=100.0)
    t = len(a.path.actions)
    assert q.max() == pytest.approx(100.0) and q[grid.grid_map.to_state(a.path.cells[0]), a.path.actions[0]] == (
        pytest.approx(100.0 * 0.9 ** (t - 1))
    )
    info = greedy_info(q, grid)
    assert info["success"] and info["path_length"] == pytest.approx(a.path.length)


# ----------------------------------------------------------------------------- PP-QL
def test_predator_prey_terms_hand_computed():
    grid = GridEnv(open_map(5, ((2, 2),)))  # predator = start (4,0)
    s = grid.grid_map.to_state
    pa = predation_reward(grid)
    assert (
        pa[s((4, 0))] == 0.0 and pa[s((0, 4))] == pytest.approx(1.0) and pa[s((4, 2))] == pytest.approx(2 / 4 / SQRT2)
    )
    b = boundary_reward(grid)
    assert b[s((1, 1))] == 1.0 and b[s((3, 3))] == 1.0 and b[s((0, 0))] == 1.0  # near (2,2) / the edge
    assert boundary_reward(GridEnv(open_map(5)))[s((2, 2))] == 0.0
    sm = smoothness_reward(grid, "predator")  # at (4,1) the prey flees east
    assert sm[s((4, 1)), E] == 0.0 and sm[s((4, 1)), W] == -1.0 and sm[s((4, 1)), N] == pytest.approx(-0.5)
    assert sm[s((4, 1)), NE] == pytest.approx(-0.25) and np.all(sm[s((4, 0))] == 0.0)
    goal_ref = smoothness_reward(grid, "goal")  # at (4,0) the goal lies exactly NE
    assert goal_ref[s((4, 0)), NE] == pytest.approx(0.0, abs=1e-12) and goal_ref[s((4, 0)), SW] == -1.0
    off = PredatorPreyReward(w_pa=1.0, w_s=0.5, w_b=0.2, boundary_bonus=0.5).offset(grid)
    expected = pa[s((3, 1))] + 0.5 * sm[s((4, 0)), NE] + 0.2 * 0.5 * b[s((3, 1))]
    assert off[s((4, 0)), NE] == pytest.approx(expected)
    assert off[s((1, 4)), N] == pytest.approx(100.0 + pa[s((0, 4))] + 0.5 * sm[s((1, 4)), N] + 0.1)
    assert off[s((4, 0)), S] == pytest.approx(-100.0 + 0.5 * sm[s((4, 0)), S] + 0.1)


# ----------------------------------------------------------------------------- QMABC
def test_abc_strategies_hand_computed():
    x_i = np.array([[1.0, 2.0, 3.0]])
    x_k, x_r = np.array([[3.0, 1.0, 0.0]]), np.array([[0.0, 5.0, 0.0]])
    g, j, phi = np.array([0.0, 4.0, 0.0]), np.array([1]), np.array([0.5])
    np.testing.assert_allclose(strategy_rand(x_i, x_k, j, phi), [[1.0, 2.5, 3.0]])  # 2 + 0.5·(2 − 1)
    np.testing.assert_allclose(strategy_gbest(x_i, x_k, g, j, phi, np.array([1.0])), [[1.0, 4.5, 3.0]])
    np.testing.assert_allclose(strategy_best1(x_i, x_r, x_k, g, j, phi), [[1.0, 6.0, 3.0]])  # 4 + 0.5·(5 − 1)
    mask = np.array([[True, False, True]])
    got = strategy_de(x_i, np.array([[2.0, 2.0, 2.0]]), np.array([[0.0, 1.0, 4.0]]), mask, 0.5)
    np.testing.assert_allclose(got, [[2.0, 2.0, 2.0]])
    assert x_i.tolist() == [[1.0, 2.0, 3.0]]  # inputs untouched


def test_qmabc_controller_update_and_trials():
    planner = QMABC(grid_map_of("S10"), seed=0, q_alpha=0.5, q_gamma=0.9)
    q = np.zeros((4, 4))
    q[2] = [0.0, 0.0, 2.0, 0.0]
    planner._learn(q, np.array([0, 0]), np.array([2, 2]), np.array([1.0, -1.0]))
    first = 0.5 * (1.0 + 0.9 * 2.0)  # 1.4
    assert q[0, 2] == pytest.approx(first + 0.5 * (-1.0 + 1.8 - first))
    assert planner._rewards(np.array([10.0, 5.0]), np.array([8.0, 6.0])).tolist() == [1.0, -1.0]
    res = run_qmabc(grid_map_of("S10"), seed=1, window=10, stop_on_convergence=True)
    assert res.converged and res.eta == res.trials + 10 and res.iterations == res.eta - 1
    assert len(set(res.history[res.trials - 1 :].tolist())) == 1 and res.e == -res.best_length
    again = run_qmabc(grid_map_of("S10"), seed=1, window=10, stop_on_convergence=True)
    assert again.best_path == res.best_path and np.array_equal(again.history, res.history)


@pytest.mark.parametrize("name", ["S10", "S20", "S30"])
def test_qmabc_reaches_the_goal(name):
    """Budget: 300 colony iterations (the default); seeds 0–3 (on S30 17 of 20 seeds do, docs/baselines.md)."""
    grid = GridEnv(name)
    for seed in range(4):
        res = run_qmabc(grid.grid_map, seed=seed, iterations=300)
        assert res.feasible and res.best_path[0] == grid.grid_map.start and res.best_path[-1] == grid.grid_map.goal
        assert res.best_length >= grid.optimal_length - 1e-9
        assert res.strategy_counts.sum() == 2 * 20 * res.iterations


# ----------------------------------------------------------------------------- goal reached by the Q-learners
@pytest.mark.parametrize("baseline", ["fiql", "dfql", "ppql"])
@pytest.mark.parametrize("name", ["S10", "S20", "S30"])
def test_q_learning_baselines_reach_the_goal(baseline, name):
    runs = run_baseline(baseline, name, [0, 1], BUDGET[name])
    assert all(r.success and r.settled is not None for r in runs), runs
    assert all(r.ratio < 1.25 for r in runs)


@pytest.mark.parametrize("baseline", ["fiql", "dfql", "ppql"])
def test_kernel_equals_iql_learn_with_baseline_parts(baseline):
    """The compiled engine runs the baselines' warm starts and rewards exactly as IQL.learn does."""
    model = make_baseline(baseline, "GridS10-v0", seed=5).learn(3_000)
    learner = run_batch("GridS10-v0", [5], 3_000, stop_on_convergence=False, **baseline_kwargs(baseline)).learners[0]
    assert learner.q_table.tobytes() == model.q_table.tobytes()
    assert learner.episode_lengths.tolist() == model._tracker.lengths.tolist()
    if model.warm_start is not None:
        assert learner.initial_table.tobytes() == model.warm_start.table.tobytes()


def test_deterministic_per_seed_and_seeds_differ():
    def key(runs):
        return [(r.seed, r.d, r.eta, r.e, r.success, r.path_length, r.settled) for r in runs]

    for name, kw in (("fiql", {"total_timesteps": 600_000}), ("qmabc", {"iterations": 60})):
        a = run_baseline(name, "S20", [0, 1, 2], **kw)
        assert key(a) == key(run_baseline(name, "S20", [0, 1, 2], **kw))
        assert len({(r.d, r.settled, r.path_length) for r in a}) > 1


# ----------------------------------------------------------------------------- registry and errors
def test_registry_and_overrides(tmp_path):
    assert set(BASELINES) == {"fiql", "dfql", "ppql", "qmabc"}
    assert all("doi:" in info.citation for info in BASELINES.values())
    kw = baseline_kwargs("dfql", q_scale=3.0, gamma=0.9, exploration_decay=0.95)
    assert isinstance(kw["warm_start"], APFWarmStart) and kw["warm_start"].q_scale == 3.0
    assert kw["gamma"] == 0.9 and kw["exploration_decay"] == 0.95 and isinstance(kw["reward_shaping"], HaoReward)
    assert isinstance(baseline_kwargs("fiql", fpa_kwargs={"iterations": 5})["warm_start"], FPAWarmStart)
    assert baseline_kwargs("ppql")["warm_start"] is None
    model = make_baseline("dfql", GridMap.random(8, 0.2, seed=1), seed=2)
    assert isinstance(model, IQL) and model.seed == 2
    model.learn(500)
    model.save(tmp_path / "dfql")
    loaded = IQL.load(tmp_path / "dfql")
    assert np.array_equal(loaded.q_table, model.q_table)
    planner = make_baseline("qmabc", "GridS10-v0", seed=0, iterations=20)
    assert isinstance(planner, QMABC) and planner.run().iterations == 20
    s = summarise(run_baseline("qmabc", "S10", [0, 1], iterations=40))
    assert s["n"] == 2 and s["success"] == 2


def test_builders_take_their_parts_parameters():
    """``dfql``/``fiql``/``ppql`` take the parts' parameters (declared once, on the classes) by name or position."""
    import inspect

    from sb3_iql.baselines import dfql, fiql, ppql

    def names(cls):
        return [n for n in inspect.signature(cls).parameters if n != "verbose"]

    assert list(inspect.signature(dfql).parameters) == names(APFWarmStart) + names(HaoReward)
    assert list(inspect.signature(fiql).parameters) == [*names(FPAWarmStart)[:-1], "fpa_kwargs", *names(HaoReward)]
    assert list(inspect.signature(ppql).parameters) == names(PredatorPreyReward)
    kw = dfql(2.0, "quadratic", dynamic_form="sign")
    assert kw["warm_start"].k_att == 2.0 and kw["warm_start"].attractive == "quadratic"
    assert kw["reward_shaping"].dynamic_form == "sign"
    kw = fiql(50.0, fpa_kwargs={"iterations": 5})
    assert kw["warm_start"].path_value == 50.0 and kw["warm_start"].fpa_kwargs == {"iterations": 5}
    assert kw["reward_shaping"].distance == "euclidean" and dfql()["reward_shaping"].distance == "manhattan"
    assert ppql(w_b=0.0)["reward_shaping"].w_b == 0.0 and ppql()["warm_start"] is None
    with pytest.raises(TypeError, match=r"dfql\(\) .*unexpected keyword argument 'verbose'"):
        dfql(verbose=1)


@pytest.mark.parametrize(
    ("call", "match"),
    [
        (lambda: make_baseline("sarsa", "S10"), "unknown baseline"),
        (lambda: baseline_kwargs("qmabc"), "planner"),
        (lambda: baseline_kwargs("dfql", k_repulse=1.0), "unknown arguments"),
        (lambda: make_baseline("dfql", "CliffWalking-v1"), "needs a grid env"),
        (lambda: make_baseline("qmabc", gym.make("FrozenLake-v1")), "needs a grid env"),
        (lambda: make_baseline("qmabc", 42), "needs a grid env"),
        (lambda: run_baseline("dfql", "S10", 1), "total_timesteps"),
        (lambda: APFWarmStart(rho0=0.0), "rho0"),
        (lambda: APFWarmStart(attractive="cubic"), "attractive"),
        (lambda: FPAWarmStart(seed=1), "model's seed"),
        (lambda: FPAWarmStart(n_ants=4), "unknown FPA"),
        (lambda: run_fpa(grid_map_of("S10"), population=1), "population"),
        (lambda: run_fpa(grid_map_of("S10"), switch_prob=1.5), "switch_prob"),
        (lambda: run_fpa(grid_map_of("S10"), levy_lambda=3.0), "levy_lambda"),
        (lambda: HaoReward(distance="octile"), "distance"),
        (lambda: HaoReward(goal_reward=float("nan")), "goal_reward"),
        (lambda: HaoReward(dynamic_form="log"), "dynamic_form"),
        (lambda: PredatorPreyReward(w_pa=-1.0), "w_pa"),
        (lambda: PredatorPreyReward(smoothness_reference="north"), "smoothness_reference"),
        (lambda: QMABC(grid_map_of("S10"), strategies=("rand", "levy")), "strategies"),
        (lambda: QMABC(grid_map_of("S10"), q_epsilon=2.0), "q_epsilon"),
        (lambda: QMABC(grid_map_of("S10"), food_sources=2), "food_sources"),
        (lambda: QMABC(grid_map_of("S10"), reward="log"), "reward"),
        (lambda: QMABC(np.zeros((5, 5))), "GridMap"),
        (lambda: HaoReward()(gym.make("CliffWalking-v1"), 0.9), "needs a grid env"),
    ],
)
def test_errors(call, match):
    with pytest.raises(ValueError, match=match):
        call()


def test_the_registry_does_not_load_the_batch_runner() -> None:
    import subprocess
    import sys

    code = (
        "import sys, sb3_iql.baselines as b; print('sb3_iql.iql.many_seeds' in sys.modules);"
        "from sb3_iql.baselines import run_baseline; import sb3_iql.baselines.run as r;"
        "print(run_baseline is r.run_baseline)"
    )
    out = subprocess.run([sys.executable, "-c", code], check=True, capture_output=True, text=True).stdout.split()
    assert out == ["False", "True"]
