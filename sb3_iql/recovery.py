"""How fast a learner recovers from a map change: time to the new optimum per map version (numpy).

A run on a changing map is cut at its switches (``Episodes.extra["switches"]``: the episode index at
which each new version starts). The greedy check after an episode plays the map that episode ran
on, so the checks of one segment measure that version. A change's **recovery** is
:func:`~sb3_iql.metrics.time_to_optimum` of its segment: the episodes and env steps from the change
until the greedy path is optimal for the new map and stays so until the next change (or the end).
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import numpy as np

from sb3_iql.metrics import time_to_optimum


def segments(n_episodes: int, switches: Sequence[tuple[int, int, int]], version: int = 0) -> list[tuple[int, int, int]]:
    """``(version, first episode, end episode)`` of every stretch of episodes on one map version."""
    edges = [0, *(ep for ep, _, _ in switches), int(n_episodes)]
    versions = [int(version), *(new for _, _, new in switches)]
    return [(versions[k], edges[k], edges[k + 1]) for k in range(len(versions))]


def recoveries(episodes: Any, optimal_lengths: Sequence[float], version: int = 0) -> list[dict[str, Any]]:
    """One record per switch of ``episodes`` (an :class:`~sb3_iql.engine.Episodes` with greedy checks):
    ``version``, ``episode`` (where it starts), ``optimal_length``, ``episodes`` and ``steps`` to the new
    optimum (None: not optimal at the end of its segment), and the segment's ``n_episodes``."""
    switches = episodes.extra.get("switches", [])
    out = []
    for v, lo, hi in segments(episodes.n_episodes, switches, version)[1:]:
        opt = float(optimal_lengths[v])
        found = time_to_optimum(
            episodes.greedy_success[lo:hi], episodes.greedy_length[lo:hi], episodes.lengths[lo:hi], opt
        )
        out.append(
            {
                "version": v,
                "episode": lo,
                "optimal_length": opt,
                "episodes": None if found is None else found[0],
                "steps": None if found is None else found[1],
                "n_episodes": hi - lo,
                "steps_run": int(np.sum(episodes.lengths[lo:hi])),
            }
        )
    return out
