"""What a run does at the kernel's pauses on a map that changes: switch the tables and shaping at the
episode boundaries where changes are due, let the learner's change handler react (a told change, a
surprising transition, a re-opening round) and bring its planning up to date — the same for both
engines (SB3's step loop calls :func:`reopen_round` and the planning's :func:`~sb3_iql.engine.planning.after_change`
in the same order)."""

from __future__ import annotations

from typing import Any

import numpy as np

from sb3_iql.engine.planning import after_change
from sb3_iql.engine.settings import LearnSettings
from sb3_iql.engine.sweeping import UNKNOWN, ShapingTables, SweepArrays, record
from sb3_iql.engine.tables import GridTables
from sb3_iql.engine.versions import ChangeHandler

#: "far away" for a pause point that will not come
NEVER = np.iinfo(np.int64).max // 4


class MapChangeDriver:
    """What :func:`train_table` does at the kernel's pauses: a changing map's switches (the current
    version's tables and shaping), a detecting learner's surprises (its belief and detections) and a
    noticed learner's re-opening rounds, each told to the learner's handler (and its planning model)."""

    def __init__(
        self, q: np.ndarray, tables: GridTables, shaping: Any, settings: LearnSettings, planner: Any, versions: Any,
        handler: ChangeHandler | None,
    ) -> None:  # fmt: skip
        self.q, self.settings, self.versions, self.handler = q, settings, versions, handler
        self.planner = planner if int(settings.planning_steps) > 0 else None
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
        gamma, theta = self.settings.gamma, float(self.settings.planning_threshold)
        exact = bool(self.settings.planning_exact)
        if pause & 2 and handler is not None:  # the learner reacts to the transition first (on the old version)
            move = (int(st["det_s"]), int(st["det_a"]), int(st["det_s2"]))
            self.detections.append((n_ep - 1 if st["t_ep"] == 0 else n_ep, steps, *move))
            handler.on_detect(q, *move)
            self.belief = self._belief()
            _forget_untried(self.planner, handler)
            if self.planner is not None:
                st["ep_backups"] += after_change(q, self.planner, gamma, self._shaping_pair(), mu, theta, None, exact)
        reopener = self.reopener
        if (
            reopener is not None
        ):  # the stopping episode is not counted: the step loop stops before its end's bookkeeping
            reopener.episodes = self.seen + n_ep - (1 if st["stopped"] else 0)
        if self.versions is not None and pause & 1:
            self._switch(st, self.versions.due(self.version, n_ep, steps), steps, mu)
        if pause & 1 and reopener is not None and reopener.episodes >= reopener.next_reopen:
            self.belief, backups = reopen_round(q, reopener, self.planner, self.settings, self._shaping_pair(), mu)
            st["ep_backups"] += backups

    def _switch(self, st: Any, new: int, steps: int, mu: float) -> None:
        """The map moves to version ``new`` (if it differs) at the episode boundary after ``st``."""
        if new == self.version:
            return
        versions, handler, old_tables = self.versions, self.handler, self.tables
        if handler is not None:
            handler.on_change(self.q, self.version, new)
            if self.detect:
                self.belief = self._belief()
        self.version = new
        versions.switches.append((int(st["n_ep"]), steps, new))
        st["streak"] = st["settled_streak"] = st["last_ok"] = 0  # both rules start afresh (ConvergenceTracker.restart)
        self.tables = tables = versions.tables[new]
        if self.shaping.active and versions.shaping_of(new) is not None:
            self.shaping = ShapingTables(True, *versions.shaping_of(new))
        if self.planner is not None and handler is not None:
            told = None
            if told_of(handler):
                told = (old_tables.next_state, tables.next_state, tables.reward, tables.blocked, tables.goal)
            theta, exact = float(self.settings.planning_threshold), bool(self.settings.planning_exact)
            st["ep_backups"] += after_change(
                self.q, self.planner, self.settings.gamma, self._shaping_pair(), mu, theta, told, exact
            )


def reopen_round(
    q: np.ndarray,
    handler: Any,
    planner: SweepArrays | None,
    settings: LearnSettings,
    shaping: tuple[np.ndarray, np.ndarray] | None,
    mu: float,
) -> tuple[np.ndarray, int]:
    """A noticed learner's re-opening round (:meth:`sb3_iql.changing.adapter.NoticingAdapter.reopen`): its planning
    model forgets the moves whose outcome is untried again, and the planning is brought up to date
    (:func:`~sb3_iql.engine.planning.after_change`). The new belief, and the backups taken now."""
    handler.reopen(q)
    _forget_untried(planner, handler)
    backups = 0
    if planner is not None:
        theta, exact = float(settings.planning_threshold), bool(settings.planning_exact)
        backups = after_change(q, planner, settings.gamma, shaping, mu, theta, None, exact)
    return np.ascontiguousarray(handler.belief_next, dtype=np.int64), backups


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
