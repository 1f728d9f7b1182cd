"""PACO (sb3_iql.paco.search): eq. 5 schedule, eq. 6 update, valid best paths, quality, errors, runtime."""

from __future__ import annotations

import dataclasses
import itertools
import math
import time

import numpy as np
import pytest

from sb3_iql.grid.astar import shortest_path
from sb3_iql.grid.maps import GridMap, load_builtin_map
from sb3_iql.grid.moves import transition_tables
from sb3_iql.paco.search import PACOResult, check_paco_args, rho_schedule, run_paco, shortcut_path, update_pheromone

SQRT2 = math.sqrt(2.0)
MAPS = ("S10", "S20", "S30")


@pytest.fixture(scope="module")
def maps() -> dict[str, GridMap]:
    return {name: load_builtin_map(name) for name in MAPS}


@pytest.fixture(scope="module")
def optimal(maps) -> dict[str, float]:
    return {name: shortest_path(gm)[0] for name, gm in maps.items()}


def assert_legal_path(gm: GridMap, cells, actions, ref, connectivity: int = 8) -> float:
    """Start → goal, no cell twice, every step a legal non-blocked move (independent reference
    rules) whose action leads to the next cell; returns the summed move lengths."""
    grid = gm.grid.tolist()
    deltas = ref.deltas(connectivity)
    assert cells[0] == gm.start
    assert cells[-1] == gm.goal
    assert len(set(cells)) == len(cells)
    total = 0.0
    for cell, nxt, action in zip(cells, cells[1:], actions, strict=False):
        moved, cost, blocked = ref.move(grid, cell, deltas[int(action)])
        assert not blocked, f"{cell} -> action {action} is blocked"
        assert moved == nxt
        total += cost
    return total


def assert_valid_result(gm: GridMap, res: PACOResult, ref, connectivity: int = 8) -> None:
    """A legal path (:func:`assert_legal_path`), the actions match the cells, and the length is the
    sum of the move lengths."""
    assert len(res.best_actions) == len(res.best_path) - 1
    total = assert_legal_path(gm, res.best_path, res.best_actions, ref, connectivity)
    assert res.best_length == pytest.approx(total, abs=1e-9)


# ----------------------------------------------------------------------------- eq. 5
@pytest.mark.parametrize(("lambda1", "lam", "m"), [(1.0, 30.0, 128), (0.5, 10.0, 20), (2.0, 1.0, 1)])
def test_rho_schedule_matches_eq5(lambda1, lam, m):
    for t in (0, 1, 7, 59, 300):
        assert rho_schedule(t, lambda1, lam, m) == pytest.approx(lambda1 / (1 + math.exp(lam * t / (3 * m))))
    assert rho_schedule(0, lambda1, lam, m) == pytest.approx(lambda1 / 2)


def test_rho_schedule_strictly_decreasing_and_vectorised():
    t = np.arange(200)
    rho = rho_schedule(t, 1.0, 30.0, 64)
    assert isinstance(rho, np.ndarray) and rho.shape == t.shape
    assert np.all(np.diff(rho) < 0)
    assert np.all((rho > 0) & (rho <= 0.5))
    assert isinstance(rho_schedule(3, 1.0, 30.0, 64), float)
    assert rho_schedule(10**6, 1.0, 30.0, 1) == pytest.approx(0.0, abs=1e-300)  # no overflow
    assert np.all(rho_schedule(t, 0.8, 0.0, 5) == pytest.approx(0.4))  # λ = 0: constant


# ----------------------------------------------------------------------------- eq. 6
def test_update_pheromone_hand_computed_3x3():
    # 3×3 map, states 0..8 row-major, 8 actions. Ant 1: 6 -N-> 3 -N-> 0 (L = 2).
    # Ant 2: 6 -NE-> 4 -NE-> 2 (L = 2√2). Both share nothing; ρ = 0.25, Q = 2.
    tau = np.full((9, 8), 0.8)
    new = update_pheromone(tau, [[(6, 0), (3, 0)], np.array([[6, 1], [4, 1]])], [2.0, 2 * SQRT2], 0.25, 2.0)
    expected = np.full((9, 8), 0.6)  # (1 − 0.25) · 0.8
    expected[6, 0] = expected[3, 0] = 0.6 + 2 / 2
    expected[6, 1] = expected[4, 1] = 0.6 + 2 / (2 * SQRT2)
    np.testing.assert_allclose(new, expected, rtol=0, atol=1e-12)
    assert np.all(tau == 0.8)  # input untouched


def test_update_pheromone_shared_edge_gets_every_deposit():
    tau = np.ones((9, 8))
    new = update_pheromone(tau, [[(6, 0), (3, 0)], [(6, 0), (3, 1)]], [2.0, 1 + SQRT2], 0.5, 1.0)
    assert new[6, 0] == pytest.approx(0.5 + 1 / 2 + 1 / (1 + SQRT2))
    assert new[3, 0] == pytest.approx(1.0)
    assert new[3, 1] == pytest.approx(0.5 + 1 / (1 + SQRT2))
    assert new[0, 0] == pytest.approx(0.5)
    np.testing.assert_allclose(update_pheromone(tau, [], [], 0.3, 1.0), 0.7 * tau)


@pytest.mark.parametrize(
    ("args", "match"),
    [
        ((np.ones(9), [], [], 0.5, 1.0), "2-D"),
        ((np.ones((9, 8)), [[(0, 0)]], [], 0.5, 1.0), "lengths"),
        ((np.ones((9, 8)), [], [], 1.5, 1.0), "rho"),
        ((np.ones((9, 8)), [], [], 0.5, 0.0), "deposit"),
        ((np.ones((9, 8)), [[(0, 0)]], [0.0], 0.5, 1.0), "lengths must be > 0"),
        ((np.ones((9, 8)), [[(9, 0)]], [1.0], 0.5, 1.0), "outside"),
        ((np.ones((9, 8)), [[(0, 8)]], [1.0], 0.5, 1.0), "outside"),
    ],
)
def test_update_pheromone_errors(args, match):
    with pytest.raises(ValueError, match=match):
        update_pheromone(*args)


def test_run_paco_applies_eq6_with_eq5():
    """One ant, one iteration, no polish: τ = (1 − ρ(0)) τ0 + Q/L on the ant's edges, 0 on blocked."""
    gm = load_builtin_map("S10")
    res = run_paco(gm, n_ants=1, n_iterations=1, deposit=3.0, tau0=2.0, lambda1=0.6, seed=5, polish="none")
    blocked = transition_tables(gm).blocked
    edges = [(gm.to_state(c), a) for c, a in zip(res.best_path, res.best_actions, strict=False)]
    expected = update_pheromone(np.where(blocked, 0.0, 2.0), [edges], [res.best_length], 0.3, 3.0)
    np.testing.assert_allclose(res.pheromone, expected, rtol=0, atol=1e-12)
    fixed = run_paco(gm, n_ants=1, n_iterations=1, deposit=3.0, tau0=2.0, rho=0.9, seed=5, polish="none")
    expected = update_pheromone(np.where(blocked, 0.0, 2.0), [edges], [res.best_length], 0.9, 3.0)
    np.testing.assert_allclose(fixed.pheromone, expected, rtol=0, atol=1e-12)


# ----------------------------------------------------------------------------- shortcut
def test_shortcut_path_hand_case():
    gm = GridMap(np.zeros((3, 3)), (2, 0), (0, 2))
    t = transition_tables(gm)
    # 6 -N-> 3 -E-> 4 -N-> 1 -E-> 2 (length 4) becomes 6 -NE-> 4 -NE-> 2 (length 2√2)
    states, actions, length = shortcut_path([6, 3, 4, 1, 2], t.next_state, t.blocked, t.cost)
    assert states.tolist() == [6, 4, 2]
    assert actions.tolist() == [1, 1]
    assert length == pytest.approx(2 * SQRT2)
    # no corner cutting: with (1, 0) blocked, 6 -> 4 is not a legal move
    gm2 = GridMap(np.array([[0, 0, 0], [1, 0, 0], [0, 0, 0]]), (2, 0), (0, 2))
    t2 = transition_tables(gm2)
    states, actions, length = shortcut_path([6, 7, 4, 2], t2.next_state, t2.blocked, t2.cost)
    assert states.tolist() == [6, 7, 4, 2]  # 6 -> 4 cuts the corner, 7 -> 2 is not one move
    assert actions.tolist() == [2, 0, 1]
    assert length == pytest.approx(2 + SQRT2)


# ----------------------------------------------------------------------------- run_paco
@pytest.mark.parametrize("name", MAPS)
@pytest.mark.parametrize(("engine", "polish"), [("compiled", "octile"), ("compiled", "shortcut"), ("numpy", "none")])
def test_best_path_valid_and_within_5_percent(maps, optimal, ref, name, engine, polish):
    gm = maps[name]
    for seed in (0, 1):
        kw = {"heuristic": "inverse", "n_ants": 128, "n_iterations": 60, "relink": False} if engine == "numpy" else {}
        res = run_paco(gm, seed=seed, engine=engine, polish=polish, **kw)
        assert_valid_result(gm, res, ref)
        assert res.best_length <= 1.05 * optimal[name] + 1e-9, (name, seed, res.best_length, optimal[name])
        assert res.best_length >= optimal[name] - 1e-9
        # backtracking at dead ends: every ant reaches the goal on a solvable map
        assert np.all(res.n_successful == res.n_successful[0]) and res.n_successful[0] > 0
        assert res.ant_steps >= res.n_successful.sum() * (len(res.best_path) - 1)


def test_result_fields(maps):
    gm = maps["S20"]
    res = run_paco(gm, n_ants=16, n_iterations=12, seed=3)
    assert dataclasses.is_dataclass(res)
    with pytest.raises(dataclasses.FrozenInstanceError):
        res.best_length = 0.0  # type: ignore[misc]
    assert res.pheromone.shape == (gm.n_states, 8) and res.pheromone.dtype == np.float64
    blocked = transition_tables(gm).blocked
    assert np.all(res.pheromone[blocked] == 0) and np.all(res.pheromone[~blocked] > 0)
    assert res.iterations == 12 and res.seconds > 0
    for arr in (res.best_lengths, res.mean_lengths, res.n_successful, res.n_dead_ends):
        assert isinstance(arr, np.ndarray) and arr.shape == (12,)
    assert np.all(np.diff(res.best_lengths) <= 0)
    assert res.best_lengths[-1] == res.best_length
    assert np.all(res.mean_lengths >= res.best_lengths - 1e-9)
    assert all(isinstance(a, int) for a in res.best_actions)
    assert all(isinstance(c, tuple) and len(c) == 2 for c in res.best_path)


def test_four_connected(ref):
    gm = load_builtin_map("S20")
    res = run_paco(gm, n_ants=32, n_iterations=20, seed=0, connectivity=4)
    assert res.pheromone.shape == (gm.n_states, 4)
    assert_valid_result(gm, res, ref, connectivity=4)
    assert res.best_length <= 1.10 * shortest_path(gm, connectivity=4)[0]


def test_same_seed_same_result(maps):
    gm = maps["S30"]
    a, b = run_paco(gm, seed=42, n_iterations=15), run_paco(gm, seed=42, n_iterations=15)
    np.testing.assert_array_equal(a.pheromone, b.pheromone)
    assert a.best_path == b.best_path and a.best_actions == b.best_actions
    np.testing.assert_array_equal(a.best_lengths, b.best_lengths)
    np.testing.assert_array_equal(a.mean_lengths, b.mean_lengths)
    c = run_paco(gm, seed=43, n_iterations=15)
    assert not np.array_equal(a.pheromone, c.pheromone)


def test_unreachable_goal_and_step_budget():
    grid = np.zeros((5, 5), dtype=np.uint8)
    grid[:, 2] = 1  # a wall: the goal cannot be reached
    gm = GridMap(grid, (4, 0), (0, 4), check_reachable=False)
    res = run_paco(gm, n_ants=8, n_iterations=3, seed=0)
    assert res.best_length == math.inf and res.best_path == [] and res.best_actions == []
    assert np.all(res.n_successful == 0) and np.all(np.isnan(res.mean_lengths))
    assert np.all(res.best_lengths == math.inf)
    # S10's optimum needs 11 moves: a budget of 5 steps makes every ant fail
    short = run_paco(load_builtin_map("S10"), n_ants=8, n_iterations=2, seed=0, max_path_steps=5)
    assert short.best_length == math.inf and np.all(short.n_successful == 0)


def test_dead_end_pocket_backtracks(ref):
    # The heuristic pulls the ants into the pocket to the goal's left; they must back out.
    text = "\n".join(
        [
            "........",
            ".######.",
            ".#....#.",
            ".#.##.#G",
            ".#.#S.##",
            ".#.####.",
            "........",
        ]
    )
    gm = GridMap.from_text(text)
    res = run_paco(gm, n_ants=16, n_iterations=10, seed=1)
    assert res.n_dead_ends[0] > 0  # some ants did get cornered ...
    assert np.all(res.n_successful == 16)  # ... and still reached the goal
    assert_valid_result(gm, res, ref)
    assert res.best_length <= 1.05 * shortest_path(gm)[0]


def test_long_serpentine_path(ref):
    # a one-cell-wide serpentine corridor: the only path has > 256 cells (the stacks must grow)
    n = 25
    grid = np.zeros((n, n), dtype=np.uint8)
    for r in range(1, n, 2):
        grid[r, :] = 1
        grid[r, n - 1 if r % 4 == 1 else 0] = 0
    gm = GridMap(grid, (0, 0), (n - 1, n - 1))
    res = run_paco(gm, n_ants=4, n_iterations=2, seed=0)
    assert len(res.best_path) > 256
    assert_valid_result(gm, res, ref)
    assert res.best_length == pytest.approx(shortest_path(gm)[0])


BAD = [
    ({"n_ants": 0}, "n_ants"),
    ({"n_ants": -3}, "n_ants"),
    ({"n_ants": 2.5}, "n_ants"),
    ({"n_ants": True}, "n_ants"),
    ({"n_iterations": 0}, "n_iterations"),
    ({"alpha": -1.0}, "alpha"),
    ({"alpha": math.nan}, "alpha"),
    ({"beta": -0.5}, "beta"),
    ({"deposit": 0.0}, "deposit"),
    ({"deposit": -1.0}, "deposit"),
    ({"deposit": math.inf}, "deposit"),
    ({"lambda1": 0.0}, "lambda1"),
    ({"lambda1": 2.5}, "lambda1"),
    ({"lam": -1.0}, "lam"),
    ({"rho": 0.0}, "rho"),
    ({"rho": 1.5}, "rho"),
    ({"rho": -0.1}, "rho"),
    ({"tau0": 0.0}, "tau0"),
    ({"tau0": -2.0}, "tau0"),
    ({"max_path_steps": 0}, "max_path_steps"),
    ({"connectivity": 6}, "connectivity"),
]


@pytest.mark.parametrize(("kwargs", "match"), BAD, ids=[f"{next(iter(k))}={next(iter(k.values()))}" for k, _ in BAD])
def test_parameter_errors(maps, kwargs, match):
    with pytest.raises(ValueError, match=match):
        run_paco(maps["S10"], **kwargs)


@pytest.mark.parametrize(("kwargs", "match"), BAD, ids=[f"{next(iter(k))}={next(iter(k.values()))}" for k, _ in BAD])
def test_check_paco_args_same_errors(kwargs, match):
    with pytest.raises(ValueError, match=match):
        check_paco_args(**kwargs)


def test_check_paco_args_accepts_valid_and_rejects_unknown():
    check_paco_args()
    check_paco_args(n_ants=4, rho=0.2, connectivity=4, polish="shortcut", max_path_steps=100)
    for bad, match in (
        ({"heuristic": "manhattan"}, "unknown heuristic"),
        ({"polish": "spline"}, "unknown polish"),
        ({"engine": "gpu"}, "unknown engine"),
        ({"window": 1}, "window"),
        ({"engine": "numpy", "polish": "octile"}, "reference"),
        ({"engine": "numpy", "polish": "none", "heuristic": "inverse"}, "relink=False"),
        ({"relink": 1}, "relink must be"),
        ({"connectivity": 4, "polish": "octile"}, "needs 8-connected"),
    ):
        with pytest.raises(ValueError, match=match):
            check_paco_args(**bad)
    with pytest.raises(ValueError, match=r"unknown PACO argument\(s\) ants.*valid: n_ants"):
        check_paco_args(ants=3)


def test_settings_as_a_record_or_keywords_are_the_same_run(maps):
    """run_paco(gm, PACOParams(...)) and run_paco(gm, n_ants=..., ...) are one run; keywords override the record."""
    from sb3_iql.paco.search import PACOParams

    kw = {"n_ants": 8, "n_iterations": 4, "relink": False}
    plain = run_paco(maps["S20"], seed=3, **kw)
    for res in (
        run_paco(maps["S20"], PACOParams(**kw), seed=3),
        run_paco(maps["S20"], PACOParams(n_ants=8, n_iterations=4), seed=3, relink=False),
    ):
        np.testing.assert_array_equal(res.pheromone, plain.pheromone)
        assert res.best_path == plain.best_path and res.ant_steps == plain.ant_steps
    with pytest.raises(ValueError, match="n_ants"):
        PACOParams(n_ants=0)
    with pytest.raises(ValueError, match="n_ants"):
        run_paco(maps["S10"], PACOParams(), n_ants=0)
    with pytest.raises(TypeError, match="by keyword"):
        run_paco(maps["S10"], 16)  # type: ignore[arg-type]
    with pytest.raises(ValueError, match=r"unknown PACO argument\(s\) ants"):
        run_paco(maps["S10"], ants=3)


def test_grid_map_type_error():
    with pytest.raises(ValueError, match="GridMap"):
        run_paco(np.zeros((3, 3)))  # type: ignore[arg-type]


def test_rho_one_is_allowed(maps):
    res = run_paco(maps["S10"], rho=1.0, n_ants=8, n_iterations=3, seed=0)
    assert np.isfinite(res.best_length)


def test_default_runtime_on_s30(maps):
    run_paco(maps["S30"], seed=0, n_iterations=2)  # warm-up
    t0 = time.perf_counter()
    res = run_paco(maps["S30"], seed=1)
    elapsed = time.perf_counter() - t0
    # target < 1 s (docs/paco.md measures ≈ 0.25 s); generous bound against CI noise
    assert elapsed < 3.0, elapsed
    assert res.seconds <= elapsed


# ----------------------------------------------------------------------------- compiled vs numpy, polish
def test_compiled_colony_and_numpy_reference_agree_in_distribution(maps, optimal):
    """Same settings (inverse heuristic, one-move shortcuts), 24 seeds each on S30: the two engines
    draw their random numbers in another order, so compare the distributions of what they find."""
    gm = maps["S30"]
    kw = {"n_ants": 16, "n_iterations": 8, "heuristic": "inverse", "polish": "none", "relink": False}
    runs = {e: [run_paco(gm, seed=s, engine=e, **kw) for s in range(24)] for e in ("compiled", "numpy")}
    for stat in ("first_mean", "best", "steps"):
        values = {}
        for engine, rs in runs.items():
            if stat == "first_mean":  # the mean walk of the first iteration: τ is still uniform
                values[engine] = np.array([r.mean_lengths[0] for r in rs])
            elif stat == "best":
                values[engine] = np.array([r.best_length for r in rs])
            else:
                values[engine] = np.array([r.ant_steps / (16 * 8) for r in rs], dtype=float)
        a, b = values["compiled"], values["numpy"]
        # means within 3 standard errors of their difference
        se = math.sqrt(a.var(ddof=1) / len(a) + b.var(ddof=1) / len(b))
        assert abs(a.mean() - b.mean()) <= 3 * se + 1e-9, (stat, a.mean(), b.mean(), se)
    for rs in runs.values():
        assert all(r.best_length >= optimal["S30"] - 1e-9 for r in rs)


def test_octile_polish_is_legal_never_longer_and_straightens(ref):
    from sb3_iql.engine.colony import ColonyMap, PathBuffers, smooth_path

    gm = GridMap(np.zeros((6, 9), dtype=np.uint8), (5, 0), (0, 8))
    t = transition_tables(gm)
    # a staircase of straight moves N,E,N,E,... then E: length 13, octile optimum 5·√2 + 3
    cells = [(5, 0)]
    for k in range(10):
        r, c = cells[-1]
        cells.append((r - 1, c) if k % 2 == 0 else (r, c + 1))
    cells += [(0, c) for c in range(6, 9)]
    states = np.array([gm.to_state(c) for c in cells] + [0] * 5, dtype=np.int64)
    actions = np.array([ref.action_for(a, b) for a, b in itertools.pairwise(cells)] + [0] * 5, dtype=np.int64)
    n0 = len(cells) - 1
    before = float(t.cost[states[:n0], actions[:n0]].sum())
    grid = ColonyMap(t.next_state, t.cost, t.blocked, np.zeros(t.cost.shape), gm.n_cols, gm.start_state, gm.goal_state)
    n, length = smooth_path(PathBuffers(states, actions), n0, grid, 32, np.zeros(gm.n_states, dtype=np.int64), 1)
    assert length < before and length == pytest.approx(5 * SQRT2 + 3)
    assert_legal_path(gm, [gm.to_cell(int(s)) for s in states[: n + 1]], actions[:n], ref)


def test_octile_polish_beats_shortcuts_on_a_large_random_map():
    gm = GridMap.random(64, 0.25, seed=5)
    opt = shortest_path(gm)[0]
    kw = {"n_ants": 16, "n_iterations": 10, "seed": 0}
    oct_, short, raw = (run_paco(gm, polish=p, **kw) for p in ("octile", "shortcut", "none"))
    assert opt - 1e-9 <= oct_.best_length <= short.best_length + 1e-9 and short.best_length <= raw.best_length + 1e-9
    assert oct_.best_length < raw.best_length


@pytest.mark.parametrize("heuristic", ["inverse", "exponential"])
def test_heuristics_and_progress_bar(maps, optimal, ref, heuristic, capsys):
    res = run_paco(maps["S20"], seed=0, heuristic=heuristic, n_ants=32, n_iterations=20, progress=True)
    assert_valid_result(maps["S20"], res, ref)
    assert res.best_length <= 1.05 * optimal["S20"]
    again = run_paco(maps["S20"], seed=0, heuristic=heuristic, n_ants=32, n_iterations=20)
    np.testing.assert_array_equal(res.pheromone, again.pheromone)  # the bar does not change the run


def test_structured_map_generators(ref):
    from sb3_iql.grid.mapgen import maze, rooms

    m = maze(31, loops=0.0, seed=4)
    assert m.shape == (31, 31) and m.grid[0].all() and m.grid[:, 0].all()
    assert np.array_equal(m.grid, maze(31, loops=0.0, seed=4).grid)
    assert not np.array_equal(m.grid, maze(31, loops=0.0, seed=5).grid)
    # a perfect maze: the free cells form a tree (edges = cells - 1 over 4-neighbourhoods)
    free = m.grid == 0
    edges = int((free[1:, :] & free[:-1, :]).sum() + (free[:, 1:] & free[:, :-1]).sum())
    assert edges == int(free.sum()) - 1
    looped = maze(31, loops=0.3, seed=4)
    assert int((looped.grid == 0).sum()) > int(free.sum())
    assert shortest_path(looped)[0] <= shortest_path(m)[0]
    r = rooms(60, room=9, door=2, seed=1)
    assert r.grid[9, :].sum() >= 60 - 2 * 6 and np.isfinite(shortest_path(r)[0])
    for bad, match in (
        (lambda: maze(3), "size"),
        (lambda: rooms(60, room=1), "room"),
        (lambda: rooms(60, door=0), "door"),
    ):
        with pytest.raises(ValueError, match=match):
            bad()


def test_relink_splices_the_cheaper_segments(ref):
    """Two paths around the two sides of two obstacles, each short on one side only: the splice
    takes the short side of each (and is a legal, loop-free path no longer than either)."""
    from sb3_iql.engine.colony import PathBuffers, Splice, relink

    rows = [  # both paths must pass the gap in the middle wall
        "......#.......",
        "S##...#...###.",
        ".##.......###.",
        ".##...#...###G",
        "......#.......",
    ]
    gm = GridMap.from_text("\n".join(rows))
    t = transition_tables(gm)

    def forced(extra_blocked):  # the shortest path with some cells blocked: a path on gm too
        grid = gm.grid.copy()
        for cell in extra_blocked:
            grid[cell] = 1
        return shortest_path(GridMap(grid, gm.start, gm.goal))[1]

    # A: over both obstacles (short at the first, long at the second); B: under both (the reverse)
    over_then_over = forced([(3, 0), (4, 0), (4, 13)])
    under_then_under = forced([(0, 1), (0, 2), (0, 12), (0, 13), (1, 13)])
    assert over_then_over[1][0] == 0 and under_then_under[1][0] == 2

    def encode(cells):
        s = np.array([gm.to_state(c) for c in cells] + [0] * 60, dtype=np.int64)
        a = np.array([ref.action_for(x, y) for x, y in itertools.pairwise(cells)] + [0] * 60, dtype=np.int64)
        return s, a, len(cells) - 1

    a_s, a_a, na = encode(over_then_over)
    b_s, b_a, nb = encode(under_then_under)
    length = lambda s, a, n: float(t.cost[s[:n], a[:n]].sum())  # noqa: E731
    out_s, out_a = np.empty(120, dtype=np.int64), np.empty(120, dtype=np.int64)
    where = np.zeros(gm.n_states, dtype=np.int64)
    work = Splice(
        where, np.empty(120), np.empty(120), PathBuffers(np.empty(1, dtype=np.int64), np.empty(1, dtype=np.int64))
    )
    n = relink(PathBuffers(a_s, a_a), na, PathBuffers(b_s, b_a), nb, t.cost, PathBuffers(out_s, out_a), work, 1)
    spliced = length(out_s, out_a, n)
    assert spliced < min(length(a_s, a_a, na), length(b_s, b_a, nb)) - 1e-9
    assert_legal_path(gm, [gm.to_cell(int(x)) for x in out_s[: n + 1]], out_a[:n], ref)


def test_relinking_reaches_a_loopy_mazes_optimum_where_walks_alone_do_not():
    from sb3_iql.grid.mapgen import maze

    gm = maze(61, seed=0)
    opt = shortest_path(gm)[0]
    kw = {"n_ants": 16, "n_iterations": 10, "seed": 0, "heuristic": "exponential", "beta": 0.5}
    plain, relinked = run_paco(gm, relink=False, **kw), run_paco(gm, relink=True, **kw)
    assert relinked.best_length <= plain.best_length + 1e-9
    assert relinked.best_length == pytest.approx(opt, abs=1e-9) and plain.best_length > opt + 1e-9
