"""GridEnv: move model, rewards, truncation, episode info, checkers, rendering and registration."""

from __future__ import annotations

import itertools
import math
import subprocess
import sys
import warnings
from pathlib import Path

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env as gym_check_env
from hypothesis import given
from hypothesis import strategies as st
from stable_baselines3.common.env_checker import check_env as sb3_check_env

import sb3_iql
from sb3_iql import GridEnv, GridMap, shortest_path
from sb3_iql.envs import ENV_IDS, EPISODE_INFO_KEYS
from sb3_iql.grid.maps import builtin_map_path

SQRT2 = math.sqrt(2.0)

# 5×5 open map, start in the centre, goal in a corner no single move from the centre reaches.
OPEN5 = """\
.....
.....
..S..
.....
....G
"""

random_maps = st.builds(
    GridMap.random,
    size=st.tuples(st.integers(2, 12), st.integers(2, 12)),
    obstacle_density=st.floats(0.0, 0.35, allow_nan=False),
    seed=st.integers(0, 2**32 - 1),
)


def make_env(text: str, **kwargs) -> GridEnv:
    return GridEnv(GridMap.from_text(text), **kwargs)


def one_step(env: GridEnv, action: int, start: tuple[int, int] | None = None):
    """Reset (optionally at ``start``), take one step, return (cell, reward, terminated, truncated, info)."""
    env.reset(options={"start": start} if start is not None else None)
    obs, reward, terminated, truncated, info = env.step(action)
    return env.grid_map.to_cell(obs), reward, terminated, truncated, info


# ---------------------------------------------------------------------------- single moves
@pytest.mark.parametrize("action", range(8))
def test_every_action_from_a_free_cell(action, ref):
    env = make_env(OPEN5, max_steps=1)  # one step ends the episode, so its info is the episode's
    dr, dc = ref.DELTAS_8[action]
    cell, reward, terminated, truncated, info = one_step(env, action)
    assert cell == (2 + dr, 2 + dc)
    expected_cost = SQRT2 if dr and dc else 1.0
    assert reward == pytest.approx(-expected_cost, abs=1e-12)
    assert isinstance(reward, float)
    assert (terminated, truncated) == (False, True)
    assert info["collisions"] == 0
    assert info["path_length"] == pytest.approx(expected_cost, abs=1e-12)
    assert env.action_names[action] == ("N", "NE", "E", "SE", "S", "SW", "W", "NW")[action]


def test_every_action_from_every_free_cell_of_s10_matches_the_reference(ref):
    """Exhaustive: all (cell, action) pairs of a real map, borders, walls and corners included."""
    env = GridEnv("S10", max_steps=1)
    gm = env.grid_map
    grid = gm.grid.tolist()
    checked = 0
    for r in range(gm.n_rows):
        for c in range(gm.n_cols):
            if grid[r][c] or (r, c) == gm.goal:
                continue
            for action, delta in ref.DELTAS_8.items():
                want_cell, want_cost, want_blocked = ref.move(grid, (r, c), delta)
                cell, reward, terminated, truncated, info = one_step(env, action, start=(r, c))
                assert cell == want_cell, ((r, c), action)
                assert reward == pytest.approx(-want_cost, abs=1e-12)
                assert info["collisions"] == int(want_blocked)
                assert terminated == (want_cell == gm.goal)
                assert truncated == (not terminated)
                checked += 1
    assert checked == 8 * (int((gm.grid == 0).sum()) - 1)


# (diagonal action, the two orthogonal cells it passes, from the centre (2, 2))
DIAGONALS = {1: [(1, 2), (2, 3)], 3: [(3, 2), (2, 3)], 5: [(3, 2), (2, 1)], 7: [(1, 2), (2, 1)]}


@pytest.mark.parametrize(("action", "side"), [(a, s) for a, sides in DIAGONALS.items() for s in sides])
def test_corner_cutting_is_blocked_on_either_side(action, side, ref):
    grid = np.zeros((5, 5), dtype=np.uint8)
    grid[side] = 1
    env = GridEnv(GridMap(grid, (2, 2), (4, 4) if action != 3 else (0, 0)), max_steps=1)
    cell, reward, _, _, info = one_step(env, action)
    assert cell == (2, 2)  # stays in place
    assert reward == pytest.approx(-SQRT2)  # and pays the attempted diagonal
    assert info["collisions"] == 1
    assert info["path_length"] == 0.0
    # the same diagonal with both sides free moves
    free_env = GridEnv(GridMap(np.zeros((5, 5)), (2, 2), (4, 0)), max_steps=1)
    dr, dc = ref.DELTAS_8[action]
    assert one_step(free_env, action)[0] == (2 + dr, 2 + dc)


@pytest.mark.parametrize("action", sorted(DIAGONALS))
def test_diagonal_into_an_obstacle_is_blocked(action, ref):
    dr, dc = ref.DELTAS_8[action]
    grid = np.zeros((5, 5), dtype=np.uint8)
    grid[2 + dr, 2 + dc] = 1
    env = GridEnv(GridMap(grid, (2, 2), (0, 2)), max_steps=1)
    cell, reward, _, _, info = one_step(env, action)
    assert (cell, info["collisions"]) == ((2, 2), 1)
    assert reward == pytest.approx(-SQRT2)


def test_corner_cutting_map_is_unreachable():
    """A goal only reachable by cutting a corner is not reachable at all."""
    with pytest.raises(ValueError, match="unreachable"):
        GridMap.from_text("S#\n#G\n")


@pytest.mark.parametrize(
    ("start", "action"),
    [((0, 0), 0), ((0, 0), 1), ((0, 0), 6), ((0, 0), 7), ((0, 0), 5), ((4, 4), 2), ((4, 4), 3), ((4, 4), 4)],
)
def test_moves_off_the_map_stay_in_place(start, action):
    env = GridEnv(GridMap(np.zeros((5, 5)), (2, 2), (0, 4)), max_steps=1)
    cell, reward, _, _, info = one_step(env, action, start=start)
    assert cell == start
    assert info["collisions"] == 1
    assert reward == pytest.approx(-(SQRT2 if action % 2 else 1.0))


def test_walls_block_orthogonal_moves():
    text = """\
.....
..#..
.#S#.
..#..
....G
"""
    env = GridEnv(GridMap.from_text(text, check_reachable=False), max_steps=1)  # start walled in
    assert env.optimal_length == math.inf
    for action in (0, 2, 4, 6):
        cell, reward, _, _, info = one_step(env, action)
        assert (cell, reward, info["collisions"]) == ((2, 2), -1.0, 1)
    for action in (1, 3, 5, 7):  # every diagonal cuts a wall corner
        cell, reward, _, _, info = one_step(env, action)
        assert (cell, info["collisions"]) == ((2, 2), 1)


def test_goal_reward_and_termination():
    env = make_env("S.G\n", goal_reward=10.0)
    env.reset()
    assert env.step(2)[1:4] == (-1.0, False, False)
    obs, reward, terminated, truncated, info = env.step(2)
    assert obs == env.grid_map.goal_state
    assert reward == pytest.approx(9.0)
    assert (terminated, truncated) == (True, False)
    assert info["success"] is True and info["is_success"] is True
    with pytest.raises(RuntimeError, match="reset"):
        env.step(0)


@pytest.mark.parametrize(
    ("action", "error"),
    [
        (3.5, TypeError), (2.0, TypeError), (float("nan"), TypeError), ("1", TypeError), (None, TypeError),
        (True, TypeError), (np.bool_(True), TypeError), (np.array([2]), TypeError), (np.array(1.0), TypeError),
        (np.float32(1), TypeError), (-1, ValueError), (8, ValueError), (np.int64(9), ValueError),
    ],
)  # fmt: skip
def test_step_refuses_every_non_integer_action(action, error):
    env = make_env(OPEN5)
    env.reset()
    with pytest.raises(error, match=r"action.*(must be an integer|outside Discrete\(8\))"):
        env.step(action)
    for ok in (np.array(2), np.uint8(2), 2):  # a 0-d integer array is what model.predict(obs) gives
        assert type(env.step(ok)[0]) is int


def test_invalid_actions_and_numpy_actions():
    env = make_env(OPEN5)
    env.reset()
    for bad in (-1, 8):
        with pytest.raises(ValueError, match="outside Discrete"):
            env.step(bad)
    obs, reward, *_ = env.step(np.int64(2))  # what a VecEnv passes
    assert type(obs) is int and type(reward) is float
    assert obs == 2 * 5 + 3


def test_reset_options_start():
    env = make_env(OPEN5)
    obs, info = env.reset(seed=3, options={"start": (0, 1)})
    assert (obs, info) == (1, {})
    assert env.reset()[0] == env.grid_map.start_state == 12
    grid = np.zeros((3, 3))
    grid[1, 1] = 1
    env = GridEnv(GridMap(grid, (0, 0), (2, 2)))
    for bad in ((1, 1), (2, 2)):
        with pytest.raises(ValueError, match="free cell other than the goal"):
            env.reset(options={"start": bad})


# ---------------------------------------------------------------------------- truncation
@pytest.mark.parametrize("through_make", [False, True])
def test_truncation_at_default_max_steps(through_make):
    env = gym.make("GridS10-v0") if through_make else GridEnv("S10")
    base = env.unwrapped
    assert base.max_steps == 4 * 10 * 10
    obs, _ = env.reset(seed=0)
    assert base.grid_map.to_cell(obs) == (9, 0)  # bottom-left start: S runs into the border
    for _ in range(399):
        obs, reward, terminated, truncated, info = env.step(4)
        assert (terminated, truncated, info) == (False, False, {})
        assert reward == -1.0
    obs, reward, terminated, truncated, info = env.step(4)
    assert (terminated, truncated) == (False, True)
    assert info == {
        "path_length": 0.0,
        "optimal_length": pytest.approx(13.899494936611667, abs=1e-9),
        "collisions": 400,
        "success": False,
        "is_success": False,
        "turns": 0,
        "turning_angle": 0.0,
        "map_version": 0,
    }
    with pytest.raises((RuntimeError, gym.error.ResetNeeded)):
        env.step(0)
    assert env.reset()[0] == base.grid_map.start_state


def test_custom_max_steps_and_validation():
    env = GridEnv("S10", max_steps=3)
    env.reset()
    assert [env.step(2)[3] for _ in range(3)] == [False, False, True]
    for bad in (0, -1, 2.5):
        with pytest.raises(ValueError, match="max_steps"):
            GridEnv("S10", max_steps=bad)
    with pytest.raises(ValueError, match="goal_reward"):
        GridEnv("S10", goal_reward=math.inf)


# ---------------------------------------------------------------------------- episode info
def run(env: GridEnv, actions):
    env.reset()
    total, info, terminated, truncated = 0.0, {}, False, False
    for i, a in enumerate(actions):
        _, reward, terminated, truncated, info = env.step(a)
        total += reward
        if terminated or truncated:
            assert i == len(actions) - 1, "episode ended early"
    return total, terminated, truncated, info


EMPTY5 = """\
....G
.....
.....
.....
S....
"""


def test_episode_info_exact_on_success():
    env = make_env(EMPTY5)
    # W hits the border; E, E; NE (45°), N (45°), NE (45°), N (45°) reaches the goal.
    total, terminated, truncated, info = run(env, [6, 2, 2, 1, 0, 1, 0])
    assert (terminated, truncated) == (True, False)
    assert total == pytest.approx(-(5 + 2 * SQRT2), abs=1e-12)
    assert set(EPISODE_INFO_KEYS) <= set(info)
    assert info["path_length"] == pytest.approx(4 + 2 * SQRT2, abs=1e-12)
    assert info["optimal_length"] == pytest.approx(4 * SQRT2, abs=1e-12)
    assert info["collisions"] == 1
    assert info["success"] is True
    assert info["turns"] == 4
    assert info["turning_angle"] == pytest.approx(180.0, abs=1e-9)
    assert env.trajectory == [(4, 0), (4, 1), (4, 2), (3, 3), (2, 3), (1, 4), (0, 4)]


def test_episode_info_exact_on_truncation():
    env = make_env(EMPTY5, max_steps=5)
    # E; S into the border (collision, heading unchanged); W (180°); N (90°); SE (135°)
    total, terminated, truncated, info = run(env, [2, 4, 6, 0, 3])
    assert (terminated, truncated) == (False, True)
    assert total == pytest.approx(-(4 + SQRT2), abs=1e-12)
    assert info["path_length"] == pytest.approx(3 + SQRT2, abs=1e-12)
    assert info["collisions"] == 1
    assert info["success"] is False
    assert info["turns"] == 3
    assert info["turning_angle"] == pytest.approx(405.0, abs=1e-9)
    assert isinstance(info["turns"], int) and isinstance(info["collisions"], int)
    assert isinstance(info["path_length"], float) and isinstance(info["turning_angle"], float)


def test_straight_path_has_no_turns():
    env = make_env("S....G\n")
    _, terminated, _, info = run(env, [2] * 5)
    assert terminated
    assert (info["turns"], info["turning_angle"], info["path_length"], info["collisions"]) == (0, 0.0, 5.0, 0)


def test_episode_info_survives_wrappers_and_vecenv():
    from stable_baselines3.common.monitor import Monitor
    from stable_baselines3.common.vec_env import DummyVecEnv

    venv = DummyVecEnv([lambda: Monitor(GridEnv("S10", max_steps=7))])
    venv.reset()
    for _ in range(7):
        _, _, dones, infos = venv.step(np.array([4]))
    assert dones[0]
    assert set(EPISODE_INFO_KEYS) <= set(infos[0])
    assert infos[0]["collisions"] == 7
    assert infos[0]["TimeLimit.truncated"] is True
    assert infos[0]["terminal_observation"] == 90
    assert infos[0]["episode"]["l"] == 7


# ---------------------------------------------------------------------------- properties
@given(
    grid_map=random_maps,
    actions=st.lists(st.integers(0, 7), min_size=1, max_size=150),
    connectivity=st.sampled_from([8, 4]),
)
def test_random_walk_properties(grid_map, actions, connectivity, ref):
    if connectivity == 4:
        actions = [a % 4 for a in actions]
    env = GridEnv(grid_map, max_steps=len(actions), connectivity=connectivity)
    grid = grid_map.grid.tolist()
    deltas = ref.deltas(connectivity)
    obs, _ = env.reset()
    cell = grid_map.to_cell(obs)
    total = attempted = executed = 0.0
    collisions = 0
    info: dict = {}
    for a in actions:
        want_cell, cost, blocked = ref.move(grid, cell, deltas[a])
        obs, reward, terminated, truncated, info = env.step(a)
        assert env.observation_space.contains(obs)
        cell = grid_map.to_cell(obs)
        assert cell == want_cell
        assert not grid[cell[0]][cell[1]], "agent on an obstacle"
        total += reward
        attempted += cost
        executed += 0.0 if blocked else cost
        collisions += blocked
        if terminated or truncated:
            break
    assert terminated or truncated
    assert terminated == (cell == grid_map.goal)
    assert total == pytest.approx(-attempted, abs=1e-9)
    assert info["path_length"] == pytest.approx(executed, abs=1e-9)
    assert info["collisions"] == collisions
    assert info["success"] == terminated
    assert 0 <= info["turns"] <= max(len(env.trajectory) - 2, 0)
    assert 0.0 <= info["turning_angle"] <= 180.0 * info["turns"] + 1e-9


@given(grid_map=random_maps, connectivity=st.sampled_from([8, 4]))
def test_replaying_shortest_path_reaches_goal_with_optimal_return(grid_map, connectivity, ref):
    length, cells = shortest_path(grid_map, connectivity=connectivity)
    if not math.isfinite(length):  # GridMap.random is 8-connected solvable; 4-connected may not be
        assert connectivity == 4 and cells == []
        return
    env = GridEnv(grid_map, connectivity=connectivity)
    obs, _ = env.reset()
    assert grid_map.to_cell(obs) == cells[0] == grid_map.start
    total, terminated, info = 0.0, False, {}
    for a_cell, b_cell in itertools.pairwise(cells):
        obs, reward, terminated, _truncated, info = env.step(ref.action_for(a_cell, b_cell, connectivity))
        assert grid_map.to_cell(obs) == b_cell
        total += reward
    assert terminated
    assert total == pytest.approx(-length, abs=1e-9)
    assert info["optimal_length"] == pytest.approx(length, abs=1e-12)
    assert info["path_length"] == pytest.approx(length, abs=1e-9)
    assert info["collisions"] == 0
    assert info["success"] is True


# ---------------------------------------------------------------------------- checkers
@pytest.mark.parametrize("env_id", ["GridS10-v0", "GridS20-v0", "GridS30-v0", "GridRandom-v0"])
@pytest.mark.parametrize("render_mode", [None, "ansi", "rgb_array"])
@pytest.mark.parametrize("connectivity", [8, 4])
def test_checkers_pass_without_warnings(env_id, render_mode, connectivity):
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        env = gym.make(env_id, render_mode=render_mode, connectivity=connectivity)
        gym_check_env(env.unwrapped)
        sb3_check_env(env.unwrapped, warn=True)
        sb3_check_env(env, warn=True)
        env.close()


def test_spaces():
    env = gym.make("GridS20-v0")
    assert env.observation_space == gym.spaces.Discrete(400)
    assert env.action_space == gym.spaces.Discrete(8)
    assert gym.make("GridS20-v0", connectivity=4).action_space == gym.spaces.Discrete(4)
    with pytest.raises(ValueError, match="connectivity"):
        GridEnv("S10", connectivity=6)


# ---------------------------------------------------------------------------- rendering
def test_render_ansi():
    env = gym.make("GridS10-v0", render_mode="ansi")
    env.reset()
    map_rows = [ln for ln in builtin_map_path("S10").read_text().splitlines() if not ln.startswith(";")]
    frame = env.render()
    assert isinstance(frame, str)
    lines = frame.splitlines()
    assert lines[:9] == map_rows[:9]
    assert lines[9] == "A" + map_rows[9][1:]  # the agent stands on the start
    env.step(2)
    env.step(2)
    env.step(4)  # a collision leaves no trail
    lines = env.render().splitlines()
    assert lines[9] == "S*A......."
    assert lines[0] == map_rows[0]


def test_render_rgb_array():
    cell = 8
    env = gym.make("GridS10-v0", render_mode="rgb_array", cell_pixels=cell)
    env.reset()
    env.step(2)
    env.step(2)
    frame = env.render()
    assert isinstance(frame, np.ndarray)
    assert frame.shape == (10 * cell, 10 * cell, 3) and frame.dtype == np.uint8

    def px(r, c):
        return tuple(int(v) for v in frame[r * cell + cell // 2, c * cell + cell // 2])

    gm = env.unwrapped.grid_map
    assert px(2, 3) == (0, 0, 0) and gm.grid[2, 3] == 1  # obstacle
    assert px(5, 5) == (255, 255, 255) and gm.grid[5, 5] == 0  # free
    r, g, b = px(*gm.goal)
    assert r > g and r > b  # goal red
    r, g, b = px(*gm.start)
    assert g > r and g > b  # start green
    r, g, b = px(9, 1)
    assert b > r and b > g  # trajectory blue
    assert px(9, 2) not in {(255, 255, 255), px(9, 1), px(*gm.start)}  # the agent
    small = GridEnv("S10", render_mode="rgb_array", cell_pixels=1)
    small.reset()
    assert small.render().shape == (10, 10, 3)


def test_render_none_and_bad_mode():
    env = GridEnv("S10")
    env.reset()
    assert env.render() is None
    with pytest.raises(ValueError, match="render_mode"):
        GridEnv("S10", render_mode="human")


# ---------------------------------------------------------------------------- registration
def test_all_envs_registered():
    for env_id in ENV_IDS:
        assert env_id in gym.registry
    assert set(ENV_IDS) == {"GridS10-v0", "GridS20-v0", "GridS30-v0", "GridRandom-v0", "Grid-v0"}


def test_registration_is_idempotent():
    before = {env_id: gym.registry[env_id] for env_id in ENV_IDS}
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        sb3_iql.register_envs()
        sb3_iql.register_envs()
    assert {env_id: gym.registry[env_id] for env_id in ENV_IDS} == before
    assert all(gym.registry[env_id] is spec for env_id, spec in before.items())


def test_make_with_module_prefix_in_a_fresh_interpreter(tmp_path):
    code = (
        "import sys, gymnasium as gym\n"
        "assert 'sb3_iql' not in sys.modules\n"
        "env = gym.make('sb3_iql:GridS20-v0')\n"
        "obs, _ = env.reset(seed=0)\n"
        "print(obs, env.observation_space.n, env.action_space.n)\n"
    )
    out = subprocess.run([sys.executable, "-I", "-c", code], cwd=tmp_path, capture_output=True, text=True, timeout=120)
    assert out.returncode == 0, out.stderr
    assert out.stdout.split() == ["380", "400", "8"]


def test_builtin_envs_use_the_builtin_maps():
    for name in ("S10", "S20", "S30"):
        env = gym.make(f"Grid{name}-v0")
        assert env.unwrapped.grid_map == GridMap.from_file(builtin_map_path(name))
        assert env.unwrapped.grid_map.name == name


def test_grid_random_same_seed_same_map():
    def grid_map(**kw):
        return gym.make("GridRandom-v0", **kw).unwrapped.grid_map

    a = grid_map(size=12, obstacle_density=0.3, seed=7)
    assert a == grid_map(size=12, obstacle_density=0.3, seed=7)
    assert a == GridMap.random(12, 0.3, 7)
    assert a != grid_map(size=12, obstacle_density=0.3, seed=8)
    assert a.shape == (12, 12)
    assert grid_map() == grid_map()  # the default seed is fixed too
    rect = gym.make("GridRandom-v0", size=(6, 9), obstacle_density=0.2, seed=1)
    assert rect.observation_space == gym.spaces.Discrete(54)
    assert math.isfinite(rect.unwrapped.optimal_length)


def test_grid_v0_with_a_gridmap_and_paths(tmp_path):
    gm = GridMap.from_text(EMPTY5, name="empty5")
    env = gym.make("Grid-v0", grid_map=gm)
    assert env.unwrapped.grid_map is gm
    assert env.observation_space == gym.spaces.Discrete(25)
    p = tmp_path / "mine.txt"
    p.write_text(EMPTY5)
    for path in (p, str(p)):
        env = gym.make("Grid-v0", grid_map=path)
        assert env.unwrapped.grid_map == gm
        assert env.unwrapped.grid_map.name == "mine"
        assert env.reset()[0] == 20
    npy = tmp_path / "mine.npy"
    np.save(npy, gm.grid)
    with pytest.raises(ValueError, match=r"mine\.npy: this format stores no start"):
        gym.make("Grid-v0", grid_map=npy)
    with pytest.raises(ValueError, match=r"missing\.txt: no such map file"):
        gym.make("Grid-v0", grid_map=tmp_path / "missing.txt")
    with pytest.raises(ValueError, match="grid_map must be"):
        gym.make("Grid-v0", grid_map=123)


def test_grid_v0_connectivity_4(ref):
    env = gym.make("Grid-v0", grid_map=GridMap.from_text(OPEN5), connectivity=4, max_steps=1)
    assert env.action_space == gym.spaces.Discrete(4)
    assert env.unwrapped.action_names == ("N", "E", "S", "W")
    for action, (dr, dc) in ref.DELTAS_4.items():
        env.reset()
        obs, reward, *_ = env.step(action)
        assert env.unwrapped.grid_map.to_cell(obs) == (2 + dr, 2 + dc)
        assert reward == -1.0
    s10 = GridEnv("S10", connectivity=4)
    grid = s10.grid_map.grid.tolist()
    assert s10.optimal_length == ref.dijkstra(grid, s10.grid_map.start, s10.grid_map.goal, 4) == 18.0


def test_package_data_path_is_inside_the_package():
    p = builtin_map_path("S20")
    assert p.name == "S20.txt" and p.is_file()
    assert Path(sb3_iql.__file__).exists()


def test_save_png_of_map_with_path(tmp_path) -> None:
    from PIL import Image

    from sb3_iql import shortest_path

    env = GridEnv("S10", cell_pixels=8)
    _, cells = shortest_path(env.grid_map)
    env.save_png(tmp_path / "path.png", path=cells)
    img = np.asarray(Image.open(tmp_path / "path.png"))
    assert img.shape == (80, 80, 3)
    r, c = cells[len(cells) // 2]
    assert tuple(img[r * 8 + 4, c * 8 + 4]) == (80, 140, 255)  # the path's colour


def test_as_grid_env_builds_once_and_passes_envs_on(tmp_path: Path) -> None:
    from sb3_iql.envs import as_grid_env, grid_map_of

    gm = GridMap.from_file(builtin_map_path("S10"), name="S10")
    assert as_grid_env(gm).grid_map is gm
    assert as_grid_env("s10").grid_map == gm
    assert as_grid_env(str(builtin_map_path("S10"))).grid_map.grid.tolist() == gm.grid.tolist()
    made = as_grid_env("GridS10-v0")
    assert isinstance(made.unwrapped, GridEnv) and made is not made.unwrapped  # gymnasium's wrappers kept
    env = GridEnv(gm, max_steps=77)
    assert as_grid_env(env) is env and as_grid_env(made) is made  # no copy
    fresh = as_grid_env(env, fresh=True)
    assert fresh is not env and (fresh.grid_map, fresh.max_steps) == (gm, 77)
    changing = as_grid_env("S30", schedule="block-path")
    changing.map_version = 1  # as if it had run into the change
    assert as_grid_env(changing, fresh=True).map_version == 0 and as_grid_env(changing, fresh=True).schedule is not None
    assert grid_map_of(env) is gm and grid_map_of(gm) is gm and grid_map_of("S10") == gm
    for bad, match in ((42, "x needs a grid env .* got int"), ("CliffWalking-v1", "x needs a grid env"),
                       ("NoSuchEnv-v0", "x needs a grid env: 'NoSuchEnv-v0' is no env id")):  # fmt: skip
        with pytest.raises(ValueError, match=match):
            as_grid_env(bad, what="x")
