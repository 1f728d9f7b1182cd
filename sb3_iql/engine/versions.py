"""A changing grid as the kernel sees it: the tables of every map version and when each is due.

:func:`~sb3_iql.engine.training.train_table` runs the kernel on the current version's tables and
pauses it at the episode boundary where the next change is due (and, for a learner that watches its
transitions, after a step that contradicts its belief); it then switches tables and lets the
learner's :class:`ChangeHandler` react before it resumes. No map objects here: arrays and counts.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Protocol

import numpy as np

from sb3_iql.engine.tables import GridTables

#: "far away" for a pause point that will not come
NEVER = np.iinfo(np.int64).max // 4


@dataclass
class VersionedTables:
    """Every map version of one env, the shaping tables of each, and the changes' triggers.

    :param tables: :class:`GridTables` of versions ``0 .. V-1`` (same start, goal and horizon).
    :param offsets: the shaping's ``offset`` table of each version (None: no shaping).
    :param scales: the shaping's ``scale`` table of each version.
    :param kind: ``"episode"`` or ``"step"``: what the triggers count.
    :param triggers: change ``k`` (to version ``k + 1``) is due for an episode starting once the env's
        count reaches ``triggers[k]``.
    :param version: the env's version when training starts.
    :param episodes_done: the env's ended episodes when training starts.
    :param steps_done: the env's steps when training starts.
    """

    tables: list[GridTables]
    offsets: list[np.ndarray] | None
    scales: list[np.ndarray] | None
    kind: str
    triggers: list[int]
    version: int = 0
    episodes_done: int = 0
    steps_done: int = 0
    #: ``(episode index, step, new version)`` of every switch during training (filled by train_table)
    switches: list[tuple[int, int, int]] = field(default_factory=list)

    def __post_init__(self) -> None:
        if self.kind not in ("episode", "step"):
            raise ValueError(f"kind must be 'episode' or 'step', got {self.kind!r}")
        if len(self.triggers) != len(self.tables) - 1:
            raise ValueError(
                f"{len(self.tables)} versions need {len(self.tables) - 1} triggers, got {len(self.triggers)}"
            )

    @property
    def last(self) -> int:
        return len(self.tables) - 1

    def due(self, version: int, n_ep: int, steps: int) -> int:
        """The version of an episode starting after ``n_ep`` episodes and ``steps`` steps of training."""
        count = (self.episodes_done + n_ep) if self.kind == "episode" else (self.steps_done + steps)
        v = version
        while v < self.last and count >= self.triggers[v]:
            v += 1
        return v

    def pause_points(self, version: int, n_ep: int, steps: int) -> tuple[int, int]:
        """``(pause_episode, pause_step)`` of the kernel: training counts at which the next change is due."""
        if version >= self.last:
            return NEVER, NEVER
        if self.kind == "episode":
            return max(n_ep, self.triggers[version] - self.episodes_done), NEVER
        return NEVER, max(steps, self.triggers[version] - self.steps_done)

    def shaping_of(self, version: int) -> tuple[np.ndarray, np.ndarray] | None:
        if self.offsets is None or self.scales is None:
            return None
        return self.offsets[version], self.scales[version]


class ChangeHandler(Protocol):
    """The learner's reaction to a changing map (``sb3_iql.changing.adapter``'s
    ``TellingAdapter`` and ``NoticingAdapter`` implement it).

    ``detect``: pause after every step whose next state differs from ``belief_next[s, a]``; ``knowledge``:
    ``"told"`` (given each new map), ``"noticed"`` or ``"ignore"``; ``reopening``: it runs re-opening rounds,
    the next due at its ``next_reopen``-th episode (``episodes``: the episodes it has seen), and a stop waits
    while ``may_stop`` is False.
    """

    belief_next: np.ndarray
    knowledge: str
    episodes: int
    next_reopen: int

    @property
    def detect(self) -> bool:
        """Whether the engine pauses after a step whose outcome differs from ``belief_next``."""

    @property
    def reopening(self) -> bool:
        """Whether it runs re-opening rounds (:meth:`reopen`)."""

    @property
    def round_due(self) -> bool:
        """Whether a re-opening round is due now (it runs them, and has seen its ``next_reopen``-th episode)."""

    @property
    def may_stop(self) -> bool:
        """Whether a stopping rule may stop the learner now (not while a round is due after a change)."""

    def reopen(self, q: np.ndarray) -> None:
        """A re-opening round: walls that could shorten the path become untried again (update ``q`` in place)."""

    def take_untried(self) -> list[tuple[int, int]]:
        """The moves made untried since the last call, once (a planning model forgets them)."""

    def on_change(self, q: np.ndarray, old: int, new: int) -> None:
        """The env moved from version ``old`` to ``new`` at an episode boundary (update ``q`` in place)."""

    def on_detect(self, q: np.ndarray, s: int, a: int, s2: int) -> None:
        """The move ``(s, a)`` led to ``s2``, not to ``belief_next[s, a]``."""
