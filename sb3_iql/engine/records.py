"""A run's per-episode records, in bounded memory: the kernel's buffers, what they are flushed into, and
the :class:`Episodes` a run returns; and :class:`GreedyCheck`, one greedy check, as every layer names it.
No numba here (the metrics and the callbacks import this module).

The kernel writes each episode's results into buffers of at most :data:`FLUSH_EPISODES` episodes; when they
are full their episodes are fed to the caller's trackers (exact d, settled rule, time to the optimum) and
to the run's records, which keep every episode up to ``keep_episodes`` and then every ``stride``-th one
(:mod:`sb3_iql.utils.episode_sample`), so a run of any budget holds bounded memory.
"""

from __future__ import annotations

import os
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from typing import Any, NamedTuple

import numpy as np

from sb3_iql.utils.episode_sample import DEFAULT_LIMIT, EpisodeSample, check_limit


class GreedyCheck(NamedTuple):
    """One greedy check (:func:`sb3_iql.engine.greedy_check`): the deterministic greedy path played
    from the start after an episode. A tuple, so ``(success, length, path_id, residual) = check`` unpacks it."""

    #: the path reached the goal
    success: bool
    #: its length (the sum of its steps' costs)
    length: float
    #: a hash of its cells: two checks with the same id and length played the same path
    path_id: int
    #: the largest Bellman residual along it (the settled rule's bound)
    residual: float

    @classmethod
    def of(cls, values: Sequence[Any]) -> GreedyCheck:
        """A check of four values in field order (the kernel's, numpy's or Python's scalars) as Python's
        ``bool``, ``float``, ``int`` and ``float``."""
        success, length, path_id, residual = values
        return cls(bool(success), float(length), int(path_id), float(residual))


#: the greedy check's values beside an episode's: :class:`GreedyCheck`'s fields with the prefix ``greedy_``
GREEDY_FIELDS = tuple(f"greedy_{name}" for name in GreedyCheck._fields)
#: the per-episode record, one name per value in every layer: the kernel's buffers (:class:`EpisodeBuffers`), the
#: records a run keeps (:attr:`Episodes.tail`, :attr:`Episodes.running`), a tracker's history and checks
#: (:class:`~sb3_iql.common.metrics.ConvergenceTracker`); :data:`RESULT_NAMES` gives :class:`Episodes`' attribute
EPISODE_FIELDS: dict[str, Any] = {
    "length": np.int64,  # env steps of the episode
    "ret": np.float64,  # its unshaped return
    "success": np.bool_,  # it reached the goal
    "collisions": np.int64,  # its blocked moves
    "td_sum": np.float64,  # Σ|TD| of its updates
    "td_count": np.int64,  # its TD updates
    **dict(zip(GREEDY_FIELDS, (np.bool_, np.float64, np.int64, np.float64), strict=True)),  # the check after it
    "backups": np.int64,  # its planning backups
}
#: the :class:`Episodes` attribute holding each field of :data:`EPISODE_FIELDS` (its plural, where it has one)
RESULT_NAMES = {"length": "lengths", "ret": "returns", "success": "successes", "td_sum": "td_sums",
                "td_count": "td_counts"}  # fmt: skip


class EpisodeBuffers(NamedTuple):
    """The kernel's per-episode output, one array per field of :data:`EPISODE_FIELDS` (the same names, in the
    same order): slot ``i`` is episode ``base + i`` (all ``(capacity,)``)."""

    length: np.ndarray
    ret: np.ndarray
    success: np.ndarray
    collisions: np.ndarray
    td_sum: np.ndarray
    td_count: np.ndarray
    greedy_success: np.ndarray
    greedy_length: np.ndarray
    greedy_path_id: np.ndarray
    greedy_residual: np.ndarray
    backups: np.ndarray


@dataclass
class Episodes:
    """Per-episode results of :func:`train_table` (arrays of the episodes run, in order).

    The arrays are the fields of :data:`EPISODE_FIELDS` (under their :data:`RESULT_NAMES`): ``greedy_*`` hold the
    greedy check after each episode (empty unless it was played); ``initial_greedy`` is the check of the table
    before training.
    """

    lengths: np.ndarray
    returns: np.ndarray
    successes: np.ndarray
    collisions: np.ndarray
    td_sums: np.ndarray
    td_counts: np.ndarray
    greedy_success: np.ndarray
    greedy_length: np.ndarray
    greedy_path_id: np.ndarray
    greedy_residual: np.ndarray
    timesteps: int
    stopped: bool
    td_sum: float
    td_count: int
    exploration_rate: float
    initial_greedy: GreedyCheck | None = None
    extra: dict[str, Any] = field(default_factory=dict)
    #: planning backups of each episode (zeros without planning)
    backups: np.ndarray = field(default_factory=lambda: np.zeros(0, dtype=np.int64))
    #: env steps at the end of each episode (counted from the run's start)
    ends: np.ndarray = field(default_factory=lambda: np.zeros(0, dtype=np.int64))
    #: the arrays hold every ``stride``-th episode (1: all; :class:`~sb3_iql.utils.episode_sample.EpisodeSample`)
    stride: int = 1
    #: episodes run and planning backups taken (None: the arrays' own counts)
    episodes_run: int | None = None
    backups_run: int | None = None
    #: the last episodes' ``length``, ``ret`` and ``success`` in full, whatever the stride
    tail: dict[str, np.ndarray] = field(default_factory=dict)
    #: the run's ``td_sum`` (Σ|TD|), ``td_count`` (TD updates) and ``backups`` up to each entry's episode
    running: dict[str, np.ndarray] = field(default_factory=dict)
    #: states the exact planner settled over the run (0 for the sweep and without planning)
    expansions: int = 0

    @property
    def n_episodes(self) -> int:
        return len(self.lengths) if self.episodes_run is None else self.episodes_run

    @property
    def complete(self) -> bool:
        """The arrays hold every episode (not decimated)."""
        return self.stride == 1

    @property
    def episode_index(self) -> np.ndarray:
        """The 0-based episode of each entry of the arrays."""
        return np.arange(len(self.lengths), dtype=np.int64) * self.stride

    @property
    def total_backups(self) -> int:
        """Planning backups over the whole run (beside :attr:`timesteps`, the env steps)."""
        return int(self.backups.sum()) if self.backups_run is None else self.backups_run


assert EpisodeBuffers._fields == tuple(EPISODE_FIELDS)


def available_memory() -> int | None:
    """Bytes of memory available to a new allocation now (Linux ``MemAvailable``; elsewhere the free
    physical pages), or None where neither is known."""
    try:
        with open("/proc/meminfo") as f:
            for line in f:
                if line.startswith("MemAvailable:"):
                    return int(line.split()[1]) * 1024
    except OSError:
        pass
    try:
        return int(os.sysconf("SC_AVPHYS_PAGES")) * int(os.sysconf("SC_PAGE_SIZE"))
    except (ValueError, OSError, AttributeError):
        return None


def _check_room(capacity: int, limit: int | None, done: int, total: int) -> None:
    """Refuse, with one clear line, to grow the records to ``capacity`` episodes when the new buffers
    would not fit in ``limit`` bytes (half of it: the old buffers live while they are copied)."""
    need = capacity * EPISODE_BYTES
    if limit is not None and need > limit // 2:
        raise MemoryError(
            f"the per-episode records of {capacity:,} episodes need {need / 1e9:.2f} GB, more than the "
            f"{limit / 2e9:.2f} GB that can be spared (after {done:,} of {total:,} steps): train with a smaller "
            "total_timesteps or a stopping rule; the Q-table keeps what was learned so far"
        )


#: the fields summed over the run up to each episode's end (``running_<field>``): env steps (:attr:`Episodes.ends`),
#: Σ|TD|, TD updates and planning backups (:attr:`Episodes.running`)
_RUNNING = ("length", "td_sum", "td_count", "backups")
#: fields of the records a run keeps: the kernel's buffers and the run's totals at each episode's end
_SAMPLE_FIELDS = {**EPISODE_FIELDS, **{f"running_{name}": EPISODE_FIELDS[name] for name in _RUNNING}}
#: episodes the kernel's buffers hold before they are flushed into the records (≈ 5 MB)
FLUSH_EPISODES = 1 << 16
#: bytes of the records of one episode
EPISODE_BYTES = sum(np.dtype(dtype).itemsize for dtype in _SAMPLE_FIELDS.values())


def _grow(buffers: EpisodeBuffers | None, capacity: int) -> EpisodeBuffers:
    """Buffers of ``capacity`` episodes that start with the episodes of ``buffers``."""
    out = []
    for i, dtype in enumerate(EPISODE_FIELDS.values()):
        new: np.ndarray = np.zeros(capacity, dtype=dtype)
        if buffers is not None:
            new[: len(buffers[i])] = buffers[i]
        out.append(new)
    return EpisodeBuffers(*out)


@dataclass(frozen=True)
class RunOptions:
    """How :func:`train_table` runs and what it reports beside the table: none of it changes what is
    learned.

    :param track_greedy: play the greedy check after every episode even when the rule does not need it.
    :param trackers: :class:`~sb3_iql.common.metrics.ConvergenceTracker` s fed every episode in order (with
        the restarts of a changing map): exact d and settled rule whatever the records keep.
    :param watch: an :class:`~sb3_iql.common.recovery.OptimumWatch` fed every episode's greedy check (exact
        time to the optimum); needs the greedy checks (``track_greedy`` or the settled rule).
    :param chunk_steps: steps per kernel call; ``progress(steps_done, total)`` is called after each.
    :param progress: called between two kernel calls (it may raise to cancel the run).
    :param initial_capacity: episodes the buffers hold before they first double.
    :param keep_episodes: per-episode records kept in full (the returned :class:`Episodes`' arrays);
        past that many episodes they are decimated (:class:`~sb3_iql.utils.episode_sample.EpisodeSample`), so a run
        of any budget holds bounded memory. None: keep every episode (``memory_limit`` guards it).
    :param memory_limit: bytes the per-episode records may take (None: the memory available when they
        grow, :func:`available_memory`); a run that would need more stops with a ``MemoryError``
        (``q`` keeps what was learned) instead of exhausting the machine.
    """

    track_greedy: bool = False
    trackers: Sequence[Any] = ()
    watch: Any = None
    chunk_steps: int = 1 << 24
    progress: Callable[[int, int], None] | None = None
    initial_capacity: int = 1024
    keep_episodes: int | None = DEFAULT_LIMIT
    memory_limit: int | None = None

    def __post_init__(self) -> None:
        if int(self.chunk_steps) != self.chunk_steps or self.chunk_steps < 1:
            raise ValueError(f"chunk_steps must be a positive integer, got {self.chunk_steps!r}")
        if int(self.initial_capacity) != self.initial_capacity or self.initial_capacity < 1:
            raise ValueError(f"initial_capacity must be a positive integer, got {self.initial_capacity!r}")


class EpisodeRecords:
    """The kernel's episode buffers and what they are flushed into when full: the run's trackers and
    optimum watch (every episode) and the records the run returns (every episode up to
    ``keep_episodes``, then every ``stride``-th one)."""

    def __init__(self, options: RunOptions, greedy: bool, versions: Any, total: int) -> None:
        self.options, self.greedy, self.versions, self.total = options, greedy, versions, total
        self.keep = check_limit(options.keep_episodes)
        self.sample = EpisodeSample(_SAMPLE_FIELDS, self.keep)
        self.capacity = max(1, int(options.initial_capacity))
        self.buffers = _grow(None, self.capacity)
        self.base = 0  # episodes already flushed into the sample
        self.totals = {f"running_{name}": EPISODE_FIELDS[name](0) for name in _RUNNING}  # of the flushed episodes
        self._mu: tuple[np.ndarray, int] = (np.zeros(1), -1)

    def mu_table(self, shaping: Any, episode_offset: int) -> np.ndarray:
        """μ(t) of the episodes the buffers hold (and one more)."""
        table, first = self._mu
        if len(table) < self.capacity + 1 or first != self.base:
            self._mu = table, first = _mu_table(shaping, episode_offset + self.base, self.capacity + 1), self.base
        return table

    def make_room(self, st: Any, steps: int) -> None:
        """When the buffers are full: double them (up to :data:`FLUSH_EPISODES`), or flush them."""
        if st["n_ep"] - self.base < self.capacity:
            return
        if self.capacity < FLUSH_EPISODES:
            self.capacity *= 2
            self.buffers = _grow(self.buffers, self.capacity)
        else:
            self.flush(int(st["n_ep"]), steps)
            self.base = int(st["n_ep"])
            st["base"] = self.base

    def flush(self, n_ep: int, steps: int, last: bool = False) -> None:
        """Feed the buffered episodes (up to ``n_ep``) to the trackers, the watch and the sample."""
        n_new, base, opts = n_ep - self.base, self.base, self.options
        if n_new <= 0 and not last:  # the last one still tells the trackers of a change after the last episode
            return
        if self.keep is None:
            limit = opts.memory_limit if opts.memory_limit is not None else available_memory()
            _check_room(self.sample.n_episodes + n_new, limit, steps, self.total)
        block = {k: v[:n_new] for k, v in self.buffers._asdict().items()}
        block["ret"] = np.round(block["ret"], 6)  # Monitor rounds episode returns to 6 decimals
        for name in _RUNNING:
            total = f"running_{name}"
            block[total] = self.totals[total] + np.cumsum(block[name])
            self.totals[total] = block[total][-1] if n_new else self.totals[total]
        switches = self.versions.switches if self.versions is not None else ()
        checks = tuple(block[name] for name in GREEDY_FIELDS) if self.greedy else None
        for tracker in opts.trackers:
            tracker.extend_run(block["length"], block["ret"], block["success"], checks, switches, first_episode=base)
        if opts.watch is not None:
            watched = block["greedy_success"], block["greedy_length"], block["length"], block["backups"]
            opts.watch.extend(*watched, switches, first_episode=base)
        self.sample.extend(block)

    def episodes(self, st: Any, steps: int, initial: Any, extra: dict[str, Any], expanded: int) -> Episodes:
        """The run's :class:`Episodes` (after the last flush); ``expanded``: the exact planner's expansions."""
        sample = self.sample
        cut = {k: sample[k] for k in sample.fields}
        if not self.greedy:
            for k in GREEDY_FIELDS:
                cut[k] = cut[k][:0]
        arrays = {RESULT_NAMES.get(name, name): cut[name] for name in EPISODE_FIELDS}
        return Episodes(
            **arrays,
            timesteps=steps,
            stopped=bool(st["stopped"]),
            td_sum=float(st["td_sum"]),
            td_count=int(st["td_count"]),
            exploration_rate=float(st["eps"]),
            initial_greedy=initial,
            extra=extra,
            ends=cut["running_length"],
            stride=sample.stride,
            episodes_run=sample.n_episodes,
            backups_run=int(self.totals["running_backups"]),
            running={name: cut[f"running_{name}"] for name in _RUNNING[1:]},
            tail={name: sample.last(name) for name in ("length", "ret", "success")},
            expansions=expanded,
        )


def _mu_table(shaping: Any, first: int, n: int) -> np.ndarray:
    """μ(t) for the episodes ``first .. first + n - 1`` (zeros without shaping)."""
    if shaping is None:
        return np.zeros(n)
    mu_array = getattr(shaping, "mu_array", None)
    if mu_array is not None:
        return np.ascontiguousarray(mu_array(np.arange(first, first + n)), dtype=np.float64)
    return np.array([shaping.mu(t) for t in range(first, first + n)], dtype=np.float64)
