"""How fast a learner recovers from a map change: time to the new optimum per map version (numpy).

:class:`OptimumWatch` measures it while a run goes, whatever its records keep (a run of any length);
:func:`recoveries` from a run's complete records.

A run on a changing map is cut at its switches (``Episodes.extra["switches"]``: the episode index at
which each new version starts). The greedy check after an episode plays the map that episode ran
on, so the checks of one segment measure that version. A change's **recovery** is
:func:`~sb3_iql.common.metrics.time_to_optimum` of its segment: the episodes and env steps from the change
until the greedy path is optimal for the new map and stays so until the next change (or the end).
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import numpy as np

from sb3_iql.common.metrics import time_to_optimum


def segments(n_episodes: int, switches: Sequence[tuple[int, int, int]], version: int = 0) -> list[tuple[int, int, int]]:
    """``(version, first episode, end episode)`` of every stretch of episodes on one map version."""
    edges = [0, *(ep for ep, _, _ in switches), int(n_episodes)]
    versions = [int(version), *(new for _, _, new in switches)]
    return [(versions[k], edges[k], edges[k + 1]) for k in range(len(versions))]


def recoveries(episodes: Any, optimal_lengths: Sequence[float], version: int = 0) -> list[dict[str, Any]]:
    """One record per switch of ``episodes`` (an :class:`~sb3_iql.engine.Episodes` with greedy checks):
    ``version``, ``episode`` (where it starts), ``optimal_length``, ``episodes`` and ``steps`` to the new
    optimum (None: not optimal at the end of its segment), and the segment's ``n_episodes``."""
    if not getattr(episodes, "complete", True):
        raise ValueError(
            "recoveries needs every episode's records, and these were decimated (a run past keep_episodes); "
            "run_batch's episodes.extra['recoveries'] is exact for a run of any length"
        )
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


class OptimumWatch:
    """:func:`~sb3_iql.common.metrics.time_to_optimum` streamed: fed the greedy check after each episode, it
    keeps only where the last non-optimal check was (per map version on a changing map).

    :param optimal_lengths: the optimal length of each map version (an exact planner's, for
        measurement only); one value for a static map.
    :param version: the map version the run starts on.
    :param initial_optimal: whether the table's greedy path was optimal before training.
    """

    def __init__(self, optimal_lengths: Sequence[float], version: int = 0, initial_optimal: bool = False) -> None:
        self.optimal_lengths = [float(x) for x in optimal_lengths]
        self._segments: list[dict[str, Any]] = []
        self._steps = 0  # env steps and backups before the next episode
        self._backups = 0
        self._opened: set[tuple[int, int]] = set()
        self._open(int(version), 0, bool(initial_optimal))

    def initial_optimal(self, optimal: bool) -> None:
        """Say whether the table's greedy path was optimal before training (known once the run started)."""
        self._segments[0]["initial_optimal"] = bool(optimal)

    def _open(self, version: int, episode: int, initial_optimal: bool = False) -> None:
        self._segments.append(
            {
                "version": version,
                "episode": episode,
                "steps0": self._steps,
                "backups0": self._backups,
                "n": 0,
                "initial_optimal": initial_optimal,
                "last_ok": None,  # the last check's optimality (None: no check yet)
                "bad": None,  # 0-based check index (in the segment) of the last non-optimal check
                "at": None,  # (steps, backups) through the episode after it, once that episode is seen
            }
        )

    def extend(
        self,
        greedy_success: np.ndarray,
        greedy_length: np.ndarray,
        lengths: np.ndarray,
        backups: np.ndarray | None = None,
        switches: Sequence[tuple[int, int, int]] = (),
        first_episode: int = 0,
    ) -> None:
        """Feed the next episodes and their greedy checks; ``switches`` ``(episode, step, version)``
        with episodes counted from the run's start (``first_episode`` is this block's first)."""
        lengths = np.asarray(lengths, dtype=np.int64)
        backups = np.zeros(len(lengths), np.int64) if backups is None else np.asarray(backups, dtype=np.int64)
        due = [(int(ep), int(v)) for ep, _, v in switches if (int(ep), int(v)) not in self._opened]
        due = [(ep, v) for ep, v in due if first_episode <= ep <= first_episode + len(lengths)]
        lo = 0
        for ep, v in [*due, (first_episode + len(lengths), None)]:
            edge = ep - first_episode
            self._feed(greedy_success[lo:edge], greedy_length[lo:edge], lengths[lo:edge], backups[lo:edge])
            if v is not None:
                self._opened.add((ep, v))
                self._open(v, ep)
            lo = edge

    def _feed(
        self, greedy_success: np.ndarray, greedy_length: np.ndarray, lengths: np.ndarray, backups: np.ndarray
    ) -> None:
        m = len(lengths)
        if m == 0:
            return
        seg = self._segments[-1]
        opt = self.optimal_lengths[seg["version"]]
        length = np.asarray(greedy_length, dtype=np.float64)
        good = np.asarray(greedy_success, dtype=bool) & (np.abs(length - opt) <= 1e-9 * max(1.0, abs(opt)))
        steps = self._steps + np.cumsum(lengths)
        baks = self._backups + np.cumsum(backups)
        if seg["n"] == 0:  # the costs through the segment's first episode
            seg["first"] = (int(steps[0]), int(baks[0]))
        if seg["bad"] is not None and seg["at"] is None:  # the episode after the last bad check
            seg["at"] = (int(steps[0]), int(baks[0]))
        bad = np.flatnonzero(~good)
        if len(bad):
            j = int(bad[-1])
            seg["bad"] = seg["n"] + j
            seg["at"] = (int(steps[j + 1]), int(baks[j + 1])) if j + 1 < m else None
        seg["n"] += m
        seg["last_ok"] = bool(good[-1])
        self._steps, self._backups = int(steps[-1]), int(baks[-1])

    @staticmethod
    def _result(seg: dict[str, Any]) -> tuple[int, int, int] | None:
        """``(episodes, env steps, backups)`` of a segment to its optimum, or None."""
        if seg["last_ok"] is None:
            return (0, 0, 0) if seg["initial_optimal"] else None
        if not seg["last_ok"]:
            return None
        if seg["bad"] is None:
            if seg["initial_optimal"]:
                return 0, 0, 0
            k, at = 1, seg["first"]  # optimal from the first check on: after the first episode
        else:
            k, at = seg["bad"] + 2, seg["at"]  # set: the last check is optimal, so an episode followed
        return k, at[0] - seg["steps0"], at[1] - seg["backups0"]

    def to_optimum(self) -> tuple[int, int] | None:
        """``(episodes, env steps)`` of the last segment, as :func:`~sb3_iql.common.metrics.time_to_optimum`."""
        found = self._result(self._segments[-1])
        return None if found is None else (found[0], found[1])

    def backups_to_optimum(self) -> int | None:
        """Planning backups over the episodes counted by :meth:`to_optimum`."""
        found = self._result(self._segments[-1])
        return None if found is None else found[2]

    def recoveries(self) -> list[dict[str, Any]]:
        """One record per map change, as :func:`sb3_iql.common.recovery.recoveries` gives from full records."""
        out = []
        later = self._segments[1:]
        for i, seg in enumerate(later):
            found = self._result(seg)
            end = self._steps if i + 1 == len(later) else later[i + 1]["steps0"]
            out.append(
                {
                    "version": seg["version"],
                    "episode": seg["episode"],
                    "optimal_length": self.optimal_lengths[seg["version"]],
                    "episodes": None if found is None else found[0],
                    "steps": None if found is None else found[1],
                    "n_episodes": seg["n"],
                    "steps_run": end - seg["steps0"],
                }
            )
        return out
