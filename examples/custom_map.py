"""Plan on your own map: a MovingAI benchmark map with a scenario row, IQL against A*.

python examples/custom_map.py [--map tests/data/movingai/random-32-32-20.map]
    [--scen tests/data/movingai/random-32-32-20-random-1.scen] [--index 40] [--timesteps 400000]
"""

from __future__ import annotations

import argparse
from pathlib import Path

import gymnasium as gym

import sb3_iql  # noqa: F401
from sb3_iql import IQL, GridEnv, GridMap, shortest_path
from sb3_iql.common.callbacks import greedy_rollout
from sb3_iql.grid.maps import read_scenarios

DATA = Path(__file__).resolve().parents[1] / "tests" / "data" / "movingai"


def main(map_path: Path, scen: Path, index: int, timesteps: int) -> None:
    grid_map = GridMap.from_file(map_path, scen=scen, index=index)
    expected = read_scenarios(scen)[index]["optimal_length"]
    length, _ = shortest_path(grid_map)
    print(f"{grid_map}: A* {length:.4f}, scenario file says {expected:.4f}")
    model = IQL(gym.make("Grid-v0", grid_map=grid_map), seed=0)
    model.learn(timesteps)
    info = greedy_rollout(model, GridEnv(grid_map))
    verdict = f"{info['path_length']:.4f} ({info['path_length'] / length:.4f}× optimal)" if info["success"] else "no"
    print(f"IQL greedy path: {verdict}; convergence: {model.convergence}")


if __name__ == "__main__":
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--map", type=Path, default=DATA / "random-32-32-20.map")
    parser.add_argument("--scen", type=Path, default=DATA / "random-32-32-20-random-1.scen")
    parser.add_argument("--index", type=int, default=40)
    parser.add_argument("--timesteps", type=int, default=400_000)
    args = parser.parse_args()
    main(args.map, args.scen, args.index, args.timesteps)
