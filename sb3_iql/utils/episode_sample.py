"""A run's per-episode records in bounded memory (numpy).

A learner's budget may be 10¹² steps with no stopping rule: tens of billions of episodes. Nothing
here keeps them all.

* :class:`EpisodeSample` keeps **every** episode's values while a run has at most ``limit``
  episodes (:data:`DEFAULT_LIMIT`, 2¹⁸ = 262,144); past that it **decimates**: it keeps episodes
  0, ``stride``, 2·``stride``, … and doubles ``stride`` each time the sample fills, so it never holds
  more than ``limit`` entries per value. The last ``tail`` episodes are kept in full beside it
  (SB3's episode info buffers and the rolling means need them). Curves drawn from a decimated sample
  are every ``stride``-th episode's, and say so (:attr:`EpisodeSample.stride`).
* The numbers a run reports are **streamed**, exact whatever the sample keeps: the paper's d and the
  settled rule (:class:`~sb3_iql.common.metrics.ConvergenceTracker`, O(W) state) and the time to the
  optimum (:class:`~sb3_iql.common.recovery.OptimumWatch`: the last greedy check that was not optimal, with
  the env steps and planning backups up to it), per map version on a changing map.

This module imports nothing of sb3_iql: the engine keeps its records in an :class:`EpisodeSample`.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np

#: episodes an :class:`EpisodeSample` keeps in full before it decimates (2¹⁸)
DEFAULT_LIMIT = 1 << 18
#: the last episodes an :class:`EpisodeSample` keeps in full beside the sample
DEFAULT_TAIL = 1024


def check_limit(limit: int | None, name: str = "keep_episodes") -> int | None:
    """``limit`` if it is None or an integer >= 2; else one clear ``ValueError`` naming ``name``."""
    if limit is None:
        return None
    if isinstance(limit, bool) or not isinstance(limit, int | np.integer) or limit < 2:
        raise ValueError(f"{name} must be an integer >= 2 or None (keep every episode), got {limit!r}")
    return int(limit)


class EpisodeSample:
    """Per-episode values of a run, all of them up to ``limit`` episodes, then every ``stride``-th.

    :param fields: name → dtype of each per-episode value.
    :param limit: entries kept per value before the stride doubles (None: every episode, unbounded).
    :param tail: the last episodes kept in full beside the sample (:meth:`last`).
    """

    def __init__(self, fields: Mapping[str, Any], limit: int | None = DEFAULT_LIMIT, tail: int = DEFAULT_TAIL) -> None:
        self.limit = check_limit(limit)
        self.fields = dict(fields)
        self.tail = int(tail)
        self.stride = 1
        #: episodes seen (kept or not)
        self.n_episodes = 0
        self._kept = 0
        first = 256 if self.limit is None else min(256, self.limit)
        self._data = {name: np.zeros(first, dtype=dtype) for name, dtype in fields.items()}
        self._tail = {name: np.zeros(0, dtype=dtype) for name, dtype in fields.items()}

    @property
    def complete(self) -> bool:
        """Every episode is kept (the sample never decimated)."""
        return self.stride == 1

    @property
    def episodes(self) -> np.ndarray:
        """The 0-based episode index of each kept entry."""
        return np.arange(self._kept, dtype=np.int64) * self.stride

    def __getitem__(self, name: str) -> np.ndarray:
        """The kept values of ``name`` (a view: copy it to keep it past the next :meth:`extend`)."""
        return self._data[name][: self._kept]

    def last(self, name: str) -> np.ndarray:
        """The values of ``name`` of the last ``min(tail, n_episodes)`` episodes, in full."""
        return self._tail[name]

    def rename(self, names: Mapping[str, str]) -> None:
        """Give the fields in ``names`` (old name → new) their new names, in place and in order (an old sample
        unpickled under a record's new names); fields it does not hold are skipped."""

        def renamed(values: dict[str, Any]) -> dict[str, Any]:
            return {names.get(k, k): v for k, v in values.items()}

        self.fields, self._data, self._tail = renamed(self.fields), renamed(self._data), renamed(self._tail)

    def extend(self, block: Mapping[str, np.ndarray]) -> None:
        """Append the next episodes (one equal-length array per field, in episode order)."""
        sizes = {len(v) for v in block.values()}
        if len(sizes) > 1 or set(block) != set(self._data):
            raise ValueError(f"a block needs the fields {sorted(self._data)} of one length")
        m = sizes.pop() if sizes else 0
        if m == 0:
            return
        start = (-self.n_episodes) % self.stride
        take = {k: np.asarray(v)[start :: self.stride] for k, v in block.items()}
        self.n_episodes += m
        if self.tail:
            for k, v in block.items():
                self._tail[k] = np.concatenate([self._tail[k], np.asarray(v)[-self.tail :]])[-self.tail :]
        self._append(take)
        while self.limit is not None and self._kept > self.limit:
            self._halve()

    def append(self, values: Sequence[Any]) -> None:
        """Append one episode's values, in the order of ``fields`` (the step loop's fast path)."""
        if self.tail:
            self.extend({k: np.array([v], dtype=a.dtype) for (k, a), v in zip(self._data.items(), values, strict=True)})
            return
        if self.n_episodes % self.stride:
            self.n_episodes += 1
            return
        self.n_episodes += 1
        i = self._kept
        if i >= len(next(iter(self._data.values()))):
            for k, arr in self._data.items():
                grown = np.zeros(2 * len(arr), dtype=arr.dtype)
                grown[:i] = arr[:i]
                self._data[k] = grown
        for arr, v in zip(self._data.values(), values, strict=True):
            arr[i] = v
        self._kept = i + 1
        if self.limit is not None and self._kept > self.limit:
            self._halve()

    def _halve(self) -> None:
        """Keep every other entry and double the stride."""
        keep = self._kept
        for arr in self._data.values():
            half = arr[:keep:2].copy()
            arr[: len(half)] = half
        self._kept = (keep + 1) // 2
        self.stride *= 2

    def _append(self, take: Mapping[str, np.ndarray]) -> None:
        m = len(next(iter(take.values())))
        need = self._kept + m
        for k, arr in self._data.items():
            if need > len(arr):
                grown = np.zeros(max(2 * len(arr), need), dtype=arr.dtype)
                grown[: self._kept] = arr[: self._kept]
                self._data[k] = arr = grown
            arr[self._kept : need] = take[k]
        self._kept = need

    def nbytes(self) -> int:
        """Bytes held (sample and tail)."""
        return sum(a.nbytes for a in self._data.values()) + sum(a.nbytes for a in self._tail.values())
