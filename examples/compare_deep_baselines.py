"""Q-learning, IQL, DQN and PPO on one map, side by side, with TensorBoard logs.

    python examples/compare_deep_baselines.py [--map S10] [--seeds 3] [--deep-steps 30000] [--out /tmp/cmp]
    tensorboard --logdir /tmp/cmp/runs          # the same tags for every algorithm

The tabular runs use the compiled engine; DQN and PPO run SB3 with one torch thread and stop at
the first greedy path that is A*-optimal ("not reached" otherwise). Rerunning resumes.
"""

from __future__ import annotations

import argparse
from pathlib import Path

from sb3_iql.experiments import runner as experiments


def main(map_name: str, seeds: int, deep_steps: int, out: Path) -> list[dict]:
    cells = experiments.make_cells([map_name], seeds, variants="ad", deep=("dqn", "ppo"))
    config = {"deep_steps": deep_steps, "greedy_every": 1_000, "tensorboard_log": str(out / "runs")}
    return experiments.compare(cells, out / "results", config, jobs=2, command="examples/compare_deep_baselines.py")


if __name__ == "__main__":
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--map", default="S10")
    parser.add_argument("--seeds", type=int, default=3)
    parser.add_argument("--deep-steps", type=int, default=30_000)
    parser.add_argument("--out", type=Path, default=Path("/tmp/sb3_iql_compare"))
    args = parser.parse_args()
    main(args.map, args.seeds, args.deep_steps, args.out)
