"""The optimal-path reference: shortest_path (A*) and cost_to_go (Dijkstra) on the env's move rules."""

from __future__ import annotations

import itertools
import math

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

from sb3_iql import GridMap, cost_to_go, shortest_path
from sb3_iql.grid.maps import load_builtin_map, read_scenarios
from sb3_iql.grid.moves import transition_tables

SQRT2 = math.sqrt(2.0)

random_maps = st.builds(
    GridMap.random,
    size=st.tuples(st.integers(2, 14), st.integers(2, 14)),
    obstacle_density=st.floats(0.0, 0.35, allow_nan=False),
    seed=st.integers(0, 2**32 - 1),
)


def assert_valid_path(gm: GridMap, length: float, cells, ref, connectivity: int = 8) -> None:
    """Consecutive cells are single legal moves whose lengths add up to ``length``."""
    grid = gm.grid.tolist()
    total = 0.0
    for a, b in itertools.pairwise(cells):
        action = ref.action_for(a, b, connectivity)
        nxt, cost, blocked = ref.move(grid, a, ref.deltas(connectivity)[action])
        assert not blocked and nxt == b, (a, b)
        total += cost
    assert total == pytest.approx(length, abs=1e-9)


def test_open_map_is_octile(ref):
    gm = GridMap(np.zeros((6, 9)), (5, 0), (0, 8))
    length, cells = shortest_path(gm)
    assert length == pytest.approx(5 * SQRT2 + 3, abs=1e-12)
    assert cells[0] == (5, 0) and cells[-1] == (0, 8) and len(cells) == 9
    assert_valid_path(gm, length, cells, ref)
    assert shortest_path(gm, connectivity=4)[0] == 13.0


def test_no_corner_cutting_forces_a_detour(ref):
    gm = GridMap.from_text("S..\n.#.\n..G\n")
    length, cells = shortest_path(gm)
    assert length == 4.0  # cutting the obstacle's corners would give 2 + √2
    assert_valid_path(gm, length, cells, ref)


def test_single_corner_blocks_a_diagonal(ref):
    # the diagonal (1,0)->(0,1) passes the obstacle at (0,0): the path goes around through (1,1)
    gm = GridMap.from_text("#G.\nS..\n...\n")
    length, cells = shortest_path(gm)
    assert length == 2.0 and cells == [(1, 0), (1, 1), (0, 1)]


def test_explicit_endpoints_and_errors():
    gm = load_builtin_map("S10")
    length, cells = shortest_path(gm, start=(9, 0), goal=(9, 5))
    assert length == 5.0 and cells[0] == (9, 0) and cells[-1] == (9, 5)
    assert shortest_path(gm, start=gm.goal, goal=gm.goal) == (0.0, [gm.goal])
    with pytest.raises(ValueError, match=r"start \(10, 0\) is off the map"):
        shortest_path(gm, start=(10, 0))
    with pytest.raises(ValueError, match=r"goal \(2, 3\) is on an obstacle"):
        shortest_path(gm, goal=(2, 3))


def test_unreachable_returns_inf():
    gm = GridMap([[0, 0, 1, 0], [0, 0, 1, 0]], (0, 0), (1, 3), check_reachable=False)
    assert shortest_path(gm) == (math.inf, [])
    dist = cost_to_go(gm)
    assert dist[gm.goal_state] == 0.0
    assert np.isinf(dist[gm.start_state])


def test_deterministic_cells():
    gm = load_builtin_map("S30")
    assert shortest_path(gm) == shortest_path(gm)


@pytest.mark.parametrize("name", ["S10", "S20", "S30"])
@pytest.mark.parametrize("connectivity", [8, 4])
def test_cost_to_go_matches_shortest_path_from_every_cell(name, connectivity, ref):
    gm = load_builtin_map(name)
    dist = cost_to_go(gm, connectivity=connectivity)
    assert dist.shape == (gm.n_states,)
    assert dist[gm.goal_state] == 0.0
    assert np.isinf(dist[gm.grid.ravel() == 1]).all()
    free = [(r, c) for r in range(gm.n_rows) for c in range(gm.n_cols) if not gm.grid[r, c]]
    for cell in free:
        length, cells = shortest_path(gm, start=cell, connectivity=connectivity)
        assert dist[gm.to_state(cell)] == pytest.approx(length, abs=1e-9)
        if math.isfinite(length):
            assert_valid_path(gm, length, cells, ref, connectivity)
    # Bellman optimality: cost_to_go(s) = min over legal moves of cost + cost_to_go(s')
    t = transition_tables(gm, connectivity)
    backup = np.where(t.blocked, np.inf, t.cost + dist[t.next_state]).min(axis=1)
    reachable = np.isfinite(dist)
    reachable[gm.goal_state] = False
    np.testing.assert_allclose(dist[reachable], backup[reachable], atol=1e-9)


@given(grid_map=random_maps, connectivity=st.sampled_from([8, 4]))
def test_shortest_path_matches_an_independent_dijkstra(grid_map, connectivity, ref):
    grid = grid_map.grid.tolist()
    expected = ref.dijkstra(grid, grid_map.start, grid_map.goal, connectivity)
    length, cells = shortest_path(grid_map, connectivity=connectivity)
    if math.isinf(expected):
        assert connectivity == 4  # GridMap.random guarantees 8-connected solvability
        assert (length, cells) == (math.inf, [])
        return
    assert length == pytest.approx(expected, abs=1e-9)
    assert cells[0] == grid_map.start and cells[-1] == grid_map.goal
    assert_valid_path(grid_map, length, cells, ref, connectivity)
    assert cost_to_go(grid_map, connectivity)[grid_map.start_state] == pytest.approx(expected, abs=1e-9)


def test_transition_tables_match_the_reference_on_a_random_map(ref):
    gm = GridMap.random(17, 0.3, seed=11)
    grid = gm.grid.tolist()
    for connectivity in (8, 4):
        t = transition_tables(gm, connectivity)
        for s in range(gm.n_states):
            cell = gm.to_cell(s)
            if grid[cell[0]][cell[1]]:
                assert t.blocked[s].all() and (t.next_state[s] == s).all()
                continue
            for a, delta in ref.deltas(connectivity).items():
                nxt, cost, blocked = ref.move(grid, cell, delta)
                assert (gm.to_cell(int(t.next_state[s, a])), t.cost[s, a], bool(t.blocked[s, a])) == (
                    nxt,
                    pytest.approx(cost),
                    blocked,
                )


# ---------------------------------------------------------------------------- MovingAI ground truth
SCENARIOS = ["empty-16-16-random-1.scen", "random-32-32-10-random-1.scen", "random-32-32-20-random-1.scen"]


@pytest.mark.parametrize("scen_name", SCENARIOS)
def test_movingai_optimal_lengths(scen_name, movingai_dir):
    """Every row of every .scen file: the optimum under 8-connected, no-corner-cutting moves."""
    scen = movingai_dir / scen_name
    rows = read_scenarios(scen)
    assert len(rows) > 100
    gm = GridMap.from_file(movingai_dir / rows[0]["map"], scen=scen, index=0)
    assert shortest_path(gm)[0] == pytest.approx(rows[0]["optimal_length"], abs=1e-4)
    wrong = []
    for row in rows:
        assert row["map"] == rows[0]["map"]
        length, _ = shortest_path(gm, start=row["start"], goal=row["goal"])
        if abs(length - row["optimal_length"]) > 1e-4:
            wrong.append((row["line"], row["optimal_length"], length))
    assert not wrong, f"{scen_name}: (line, expected, got) {wrong[:5]} ({len(wrong)} rows)"


def test_movingai_scenario_loading_by_index(movingai_dir):
    scen = movingai_dir / "random-32-32-10-random-1.scen"
    rows = read_scenarios(scen)
    for index in (0, 1, 17, len(rows) - 1):
        gm = GridMap.from_file(movingai_dir / "random-32-32-10.map", scen=scen, index=index)
        assert (gm.start, gm.goal) == (rows[index]["start"], rows[index]["goal"])
        assert shortest_path(gm)[0] == pytest.approx(rows[index]["optimal_length"], abs=1e-4)
