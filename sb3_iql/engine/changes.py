"""What a run does on a map that changes: switch the tables and shaping at the episode boundaries where
changes are due, let the learner's change handler react (a told change, a surprising transition, a
re-opening round) and bring its planning up to date. :class:`Replanning` holds the reactions, the same for
both engines: :class:`MapChangeDriver` calls them at the kernel's pauses, SB3's step loop
(:class:`sb3_iql.iql.adaptive.StepLoopChanges`) after each step, in the same order."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np

from sb3_iql.engine.planning import after_change
from sb3_iql.engine.settings import LearnSettings
from sb3_iql.engine.sweeping import UNKNOWN, ShapingTables, SweepArrays, record
from sb3_iql.engine.tables import GridTables
from sb3_iql.engine.versions import NEVER, ChangeHandler


def told_change(old_next: np.ndarray, new: GridTables) -> tuple[Any, ...]:
    """What the planning is told of a change the learner was given (:func:`~sb3_iql.engine.planning.after_change`'s
    ``told``): the moves' next states before it, and the new map's tables."""
    return old_next, new.next_state, new.reward, new.blocked, new.goal


@dataclass(frozen=True)
class Replanning:
    """A learner's reactions to a changing map, the same in every engine: its change handler reacts first,
    then its planning model forgets the moves the handler made untried and the planning is brought up to
    date (:func:`~sb3_iql.engine.planning.after_change`). Each reaction returns the planning backups taken;
    ``shaping``: the ``(offset, scale)`` tables of the map version the learner is on (None: unshaped), ``mu``
    the weight of the next episode.

    :param planner: the learner's planning model (None: it does not plan).
    :param gamma: its discount; :param threshold: its planning threshold; :param exact: it plans exactly.
    """

    planner: SweepArrays | None
    gamma: float
    threshold: float
    exact: bool

    @classmethod
    def of(cls, planner: SweepArrays | None, settings: LearnSettings) -> Replanning:
        """The reactions of a learner with ``settings`` (no planner when it takes no planning steps)."""
        planner = planner if int(settings.planning_steps) > 0 else None
        return cls(planner, settings.gamma, float(settings.planning_threshold), bool(settings.planning_exact))

    def after(self, q: np.ndarray, handler: ChangeHandler | None, shaping: Any, mu: float, told: Any = None) -> int:
        """The planning after ``handler`` reacted (its untried moves drained either way); ``told``: a change it was
        given (:func:`told_change`)."""
        if handler is not None:
            _forget_untried(self.planner, handler)
        if self.planner is None:
            return 0
        return after_change(q, self.planner, self.gamma, shaping, mu, self.threshold, told, self.exact)

    def detected(
        self, q: np.ndarray, handler: ChangeHandler, move: tuple[int, int, int], shaping: Any, mu: float
    ) -> int:
        """A surprising transition ``move = (s, a, s2)`` (on the version it ran on)."""
        handler.on_detect(q, *move)
        return self.after(q, handler, shaping, mu)

    def switched(
        self, q: np.ndarray, handler: ChangeHandler, old: int, new: int, tables: tuple[GridTables, GridTables],
        shaping: Any, mu: float,
    ) -> int:  # fmt: skip
        """The map moved from version ``old`` to ``new`` (``tables``: theirs; ``shaping``: the new one's)."""
        handler.on_change(q, old, new)
        told = told_change(tables[0].next_state, tables[1]) if told_of(handler) else None
        return self.after(q, handler, shaping, mu, told)

    def reopened(self, q: np.ndarray, handler: ChangeHandler, shaping: Any, mu: float) -> int:
        """A noticed learner's re-opening round (:meth:`sb3_iql.changing.adapter.NoticingAdapter.reopen`)."""
        handler.reopen(q)
        return self.after(q, handler, shaping, mu)


class MapChangeDriver:
    """What :func:`train_table` does at the kernel's pauses: a changing map's switches (the current
    version's tables and shaping), a detecting learner's surprises (its belief and detections) and a
    noticed learner's re-opening rounds, each told to the learner's handler (and its planning model)."""

    def __init__(
        self, q: np.ndarray, tables: GridTables, shaping: Any, settings: LearnSettings, planner: Any, versions: Any,
        handler: ChangeHandler | None,
    ) -> None:  # fmt: skip
        self.q, self.settings, self.versions, self.handler = q, settings, versions, handler
        self.replanning = Replanning.of(planner, settings)
        self.version = 0 if versions is None else int(versions.version)
        self.tables = tables if versions is None else versions.tables[self.version]
        self.shaping = ShapingTables.of(shaping)
        if versions is not None and shaping is not None and versions.shaping_of(self.version) is not None:
            self.shaping = ShapingTables(True, *versions.shaping_of(self.version))
        self.detect = handler is not None and bool(handler.detect)
        self.belief = self._belief() if self.detect else np.zeros((1, 1), np.int64)
        self.detections: list[tuple[int, int, int, int, int]] = []
        #: the handler when it holds re-opening rounds (a noticed learner's), else None
        self.reopener = handler if handler is not None and handler.reopening else None
        self.seen = int(self.reopener.episodes) if self.reopener is not None else 0  # its episodes before this run

    def _belief(self) -> np.ndarray:
        assert self.handler is not None
        return np.ascontiguousarray(self.handler.belief_next, dtype=np.int64)

    def _shaping_pair(self) -> tuple[np.ndarray, np.ndarray] | None:
        return (self.shaping.offset, self.shaping.scale) if self.shaping.active else None

    def limits(self, rule: int, n_ep: int, steps: int) -> tuple[int, int, int]:
        """``(pause_episode, pause_step, rule)`` of the next kernel call after ``n_ep`` episodes and
        ``steps`` steps: the next change is due, or a re-opening round; no stop before the last change."""
        pause_ep = pause_step = NEVER
        versions, reopener = self.versions, self.reopener
        if versions is not None:
            pause_ep, pause_step = versions.pause_points(self.version, n_ep, steps)
            rule = rule if self.version >= versions.last else 0
        if (
            reopener is not None
        ):  # a noticed learner's next re-opening round (sb3_iql.changing.adapter.NoticingAdapter.reopen)
            pause_ep = min(pause_ep, max(n_ep, int(reopener.next_reopen) - self.seen))
            rule = rule if reopener.may_stop else 0
        return pause_ep, pause_step, rule

    def after_pause(self, st: Any, pause: int, steps: int, mu: float) -> None:
        """React to the kernel's ``pause`` (``st``: its state; ``mu``: μ of the next episode)."""
        q, handler, n_ep = self.q, self.handler, int(st["n_ep"])
        if pause & 2 and handler is not None:  # the learner reacts to the transition first (on the old version)
            move = (int(st["det_s"]), int(st["det_a"]), int(st["det_s2"]))
            self.detections.append((n_ep - 1 if st["t_ep"] == 0 else n_ep, steps, *move))
            st["ep_backups"] += self.replanning.detected(q, handler, move, self._shaping_pair(), mu)
            self.belief = self._belief()
        reopener = self.reopener
        if (
            reopener is not None
        ):  # the stopping episode is not counted: the step loop stops before its end's bookkeeping
            reopener.episodes = self.seen + n_ep - (1 if st["stopped"] else 0)
        if self.versions is not None and pause & 1:
            self._switch(st, self.versions.due(self.version, n_ep, steps), steps, mu)
        if pause & 1 and reopener is not None and reopener.round_due:
            st["ep_backups"] += self.replanning.reopened(q, reopener, self._shaping_pair(), mu)
            self.belief = self._belief()

    def _switch(self, st: Any, new: int, steps: int, mu: float) -> None:
        """The map moves to version ``new`` (if it differs) at the episode boundary after ``st``."""
        if new == self.version:
            return
        versions, handler, old, old_tables = self.versions, self.handler, self.version, self.tables
        self.version = new
        versions.switches.append((int(st["n_ep"]), steps, new))
        st["streak"] = st["settled_streak"] = st["last_success"] = 0  # both rules afresh (ConvergenceTracker.restart)
        self.tables = versions.tables[new]
        if self.shaping.active and versions.shaping_of(new) is not None:
            self.shaping = ShapingTables(True, *versions.shaping_of(new))
        if handler is not None:
            tables = (old_tables, self.tables)
            st["ep_backups"] += self.replanning.switched(self.q, handler, old, new, tables, self._shaping_pair(), mu)
            if self.detect:
                self.belief = self._belief()


def _forget_untried(planner: SweepArrays | None, handler: ChangeHandler) -> None:
    """The planning model (if any) forgets the moves the handler made untried; the list is drained
    either way."""
    for s, a in handler.take_untried():
        if planner is not None:
            record(planner, s, a, UNKNOWN, 0.0)


def told_of(handler: ChangeHandler | None) -> bool:
    """Whether a change handler is given each new map (a ``"told"`` learner), not left to notice it."""
    return handler is not None and handler.knowledge == "told"


def extra_of(versions: Any, version: int, handler: Any, detections: list) -> dict[str, Any]:
    """``Episodes.extra`` of a changing map: the final ``version``, the ``switches`` (episode, step, new
    version) and the learner's ``detections`` (episode, step, state, action, observed next state)."""
    out: dict[str, Any] = {}
    if versions is not None:
        out |= {"version": version, "switches": list(versions.switches)}
    if handler is not None:
        out["detections"] = detections
    return out
